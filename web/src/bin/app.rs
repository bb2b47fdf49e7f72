//! The lab's page: `trunk` builds this binary as the app's main module.

#[cfg(target_arch = "wasm32")]
fn main() {
    dqrm_web::wasm::start_app();
}

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    eprintln!("dqrm-web runs in the browser: build it with `trunk build --release` in web/, or run scripts/lab.sh");
    std::process::exit(2);
}
