//! Start-up: the app from the page's link, the inference worker, the
//! shared handle, every DOM handler (this is the one place they are
//! wired), the 3D view, the frame loop and the server's lists.
//!
//! Handlers (`controls`, `server`, `export`) change the plain app and mark
//! what they changed; the frame loop (`frame`) draws it (`draw`). Nothing
//! they use imports this module back (see the graph in `wasm/mod.rs`).

use dqrm_shared::action::Primitive;
use dqrm_shared::camera::Resolution;
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::TaskKind;
use wasm_bindgen::JsCast;
use web_sys::{Event, MouseEvent, PointerEvent, WheelEvent};

use super::dom;
use super::gpu::Gpu;
use super::infer::Inference;
use super::state::{Lab, Shared};
use super::{controls, export, frame, io, server};
use crate::app::App;
use crate::share::SharedState;
use crate::view::Preset;

/// The page's entry point: errors and panics go to the page's error banner
/// (and the console), never to a blank canvas.
pub fn start_app() {
    std::panic::set_hook(Box::new(|info| {
        console_error_panic_hook::hook(info);
        dom::show_error(&format!("The lab hit a bug and stopped; reload the page. ({info})"));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = start().await {
            dom::show_error(&e);
        }
    });
}

/// Builds the page: the scene from the link (or seed 0), the worker, the
/// handlers, the 3D view, the frame loop, the server's lists.
async fn start() -> Result<(), String> {
    io::adopt_token();
    let mut app = App::new(TaskKind::Stack, Resolution::PAPER, train_seed(0));
    let hash = dom::window().location().hash().unwrap_or_default();
    let mut link_error = None;
    if hash.len() > 1 {
        match SharedState::from_fragment(&hash) {
            Ok(shared) => app.open_shared(&shared).map_err(|e| e.to_string()).unwrap_or_else(|e| link_error = Some(e)),
            Err(e) => link_error = Some(e.to_string()),
        }
    }
    let infer = Inference::start().map_err(|e| dom::show_error(&e)).ok();
    let lab = Lab::new(app, infer);
    wire(&lab);
    match Gpu::new(dom::canvas("scene")).await {
        Ok(gpu) => {
            dom::set_attr("scene", "data-backend", gpu.backend);
            *lab.gpu.borrow_mut() = Some(gpu);
        }
        Err(e) => dom::show_error(&format!("The 3D view is off: {e}. Everything else works.")),
    }
    if let Some(e) = link_error {
        dom::show_error(&format!("The shared link could not be opened: {e}"));
    }
    frame::start(&lab);
    server::load_lists(&lab).await;
    Ok(())
}

/// Calls `f` on every `event` of `#id`.
fn on<E: JsCast + 'static>(lab: &Shared, id: &str, event: &str, f: impl Fn(&Shared, E) + 'static) {
    let lab = lab.clone();
    dom::on_id::<E>(id, event, move |e| f(&lab, e));
}

/// Calls `f` on every click of `#id`.
fn click(lab: &Shared, id: &str, f: impl Fn(&Shared) + 'static) {
    on::<Event>(lab, id, "click", move |lab, _| f(lab));
}

/// Every handler of the page.
fn wire(lab: &Shared) {
    // The scene.
    click(lab, "seed-go", |lab| controls::open_typed_seed(lab));
    on::<Event>(lab, "task", "change", |lab, _| controls::open_typed_seed(lab));
    click(lab, "new-seed", |lab| controls::new_seed(lab));
    click(lab, "reset", |lab| controls::reopen(lab));
    click(lab, "live", |lab| controls::reopen(lab));
    click(lab, "undo", |lab| controls::undo(lab));
    on::<MouseEvent>(lab, "obs", "click", |lab, e| controls::click_obs(lab, &e));
    // The timeline.
    click(lab, "step-start", |lab| controls::seek(lab, |_, _| 0));
    click(lab, "step-back", |lab| controls::seek(lab, |c, _| c.saturating_sub(1)));
    click(lab, "step-fwd", |lab| controls::seek(lab, |c, _| c + 1));
    click(lab, "step-end", |lab| controls::seek(lab, |_, n| n));
    on::<Event>(lab, "timeline", "input", |lab, _| controls::slide(lab));
    click(lab, "play", |lab| controls::play(lab));
    click(lab, "pause", |lab| controls::pause(lab));
    // The policy.
    click(lab, "greedy-step", |lab| controls::greedy_step(lab));
    click(lab, "greedy-run", |lab| controls::greedy_run(lab));
    on::<MouseEvent>(lab, "pick-heat", "mousemove", |lab, e| controls::hover(lab, Primitive::Pick, &e));
    on::<MouseEvent>(lab, "place-heat", "mousemove", |lab, e| controls::hover(lab, Primitive::Place, &e));
    // The server.
    on::<Event>(lab, "run", "change", |lab, _| server::select_run(lab));
    click(lab, "runs-refresh", server::refresh_runs);
    on::<Event>(lab, "checkpoint", "change", |lab, _| server::select_checkpoint(lab));
    on::<Event>(lab, "episode-file", "change", |lab, _| server::select_episode_file(lab));
    on::<Event>(lab, "episode-index", "change", |lab, _| server::select_episode(lab));
    click(lab, "upload", server::upload);
    // Export and share.
    click(lab, "export-view", |lab| {
        if let Err(e) = export::export_view(lab) {
            dom::show_error(&e);
        }
    });
    click(lab, "export-strip", |lab| {
        let lab = lab.clone();
        wasm_bindgen_futures::spawn_local(async move {
            if let Err(e) = export::export_strip(&lab).await {
                dom::show_error(&e);
            }
        });
    });
    click(lab, "share", |lab| export::share(lab));
    wire_camera(lab);
}

/// The 3D view's presets, drag to orbit, wheel to zoom.
fn wire_camera(lab: &Shared) {
    let buttons = dom::document().query_selector_all("[data-camera]").expect("a valid selector");
    for i in 0..buttons.length() {
        let Some(b) = buttons.item(i).and_then(|n| n.dyn_into::<web_sys::Element>().ok()) else { continue };
        let preset = b.get_attribute("data-camera").and_then(|p| Preset::parse(&p)).unwrap_or(Preset::Front);
        let l = lab.clone();
        dom::on::<Event>(&b, "click", move |_| controls::camera_preset(&l, preset));
    }
    let scene = dom::el("scene");
    let l = lab.clone();
    dom::on::<PointerEvent>(&scene, "pointerdown", move |e| controls::drag_start(&l, &e));
    let l = lab.clone();
    dom::on::<PointerEvent>(&dom::window(), "pointerup", move |_| controls::drag_end(&l));
    let l = lab.clone();
    dom::on::<PointerEvent>(&scene, "pointermove", move |e| controls::drag_move(&l, &e));
    let l = lab.clone();
    dom::on::<WheelEvent>(&scene, "wheel", move |e| controls::zoom(&l, &e));
}
