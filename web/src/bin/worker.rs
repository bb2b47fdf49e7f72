//! The inference worker: `trunk` builds this binary as a Web Worker that
//! runs the Q networks off the page's thread.

#[cfg(target_arch = "wasm32")]
fn main() {
    dqrm_web::wasm::worker::start();
}

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    eprintln!("the dqrm-web worker runs in the browser, started by the lab's page");
    std::process::exit(2);
}
