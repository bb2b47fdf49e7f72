//! Everything that touches the browser: start-up, the DOM, the wgpu view,
//! the server and the inference worker. Builds for wasm32 only.

mod controls;
pub mod dom;
mod draw;
mod export;
pub mod gpu;
mod infer;
mod io;
mod lab;
mod server;
pub mod worker;

/// The page's entry point: errors and panics go to the page's error banner
/// (and the console), never to a blank canvas.
pub fn start_app() {
    std::panic::set_hook(Box::new(|info| {
        console_error_panic_hook::hook(info);
        dom::show_error(&format!("The lab hit a bug and stopped; reload the page. ({info})"));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = lab::start().await {
            dom::show_error(&e);
        }
    });
}
