//! The page's controller: the plain [`App`] plus what lives in the browser
//! (the GPU view, the worker, the server's lists), and the one `refresh`
//! that brings the page up to date after every change.

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use dqrm_shared::api::RunSummary;
use dqrm_shared::camera::Resolution;
use dqrm_shared::episode::Episode;
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::TaskKind;

use super::dom::{self, now_ms};
use super::gpu::Gpu;
use super::infer::Inference;
use crate::app::{App, HeatState};
use crate::share::SharedState;

/// CSS pixels per camera pixel on the clickable camera image.
pub const OBS_SCALE: u32 = 8;
/// CSS pixels per camera pixel on each heatmap.
pub const HEAT_SCALE: u32 = 4;

/// The page.
pub struct Lab {
    pub app: RefCell<App>,
    pub gpu: RefCell<Option<Gpu>>,
    pub infer: Option<Inference>,
    pub runs: RefCell<Vec<RunSummary>>,
    /// The episodes of the selected episode file.
    pub episodes: RefCell<Vec<Episode>>,
    /// The worker's key of the loaded checkpoint (`run/checkpoint`).
    pub policy_key: RefCell<String>,
    /// Metric points of the selected run: (batch step, value).
    pub success: RefCell<Vec<(f64, f64)>>,
    pub loss: RefCell<Vec<(f64, f64)>>,
    pub stream: RefCell<Option<web_sys::EventSource>>,
    /// The greedy policy acts by itself until the episode ends.
    pub autoplay_policy: Cell<bool>,
    pub frames: Cell<u64>,
    /// Recent frame times, for the fps readout.
    pub frame_times: RefCell<Vec<f64>>,
}

pub type Shared = Rc<Lab>;

/// Builds the page: the scene from the link (or seed 0), the worker, the
/// 3D view, the controls, the server's lists, the frame loop.
pub async fn start() -> Result<(), String> {
    let mut app = App::new(TaskKind::Stack, Resolution::SMALL, train_seed(0));
    let hash = dom::window().location().hash().unwrap_or_default();
    let mut link_error = None;
    if hash.len() > 1 {
        match SharedState::from_fragment(&hash) {
            Ok(shared) => app.open_shared(&shared).map_err(|e| e.to_string()).unwrap_or_else(|e| link_error = Some(e)),
            Err(e) => link_error = Some(e.to_string()),
        }
    }
    let infer = Inference::start().map_err(|e| dom::show_error(&e)).ok();
    let lab: Shared = Rc::new(Lab {
        app: RefCell::new(app),
        gpu: RefCell::new(None),
        infer,
        runs: RefCell::default(),
        episodes: RefCell::default(),
        policy_key: RefCell::default(),
        success: RefCell::default(),
        loss: RefCell::default(),
        stream: RefCell::default(),
        autoplay_policy: Cell::new(false),
        frames: Cell::new(0),
        frame_times: RefCell::default(),
    });
    super::controls::wire(&lab);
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
    refresh(&lab);
    super::draw::start_frame_loop(&lab);
    super::server::load_lists(&lab).await;
    Ok(())
}

/// Brings every part of the page up to date with the app state, and asks
/// for the heatmaps of the current state.
pub fn refresh(lab: &Shared) {
    {
        let app = lab.app.borrow();
        let tl = &app.timeline;
        let config = tl.config();
        dom::select("task").set_value(config.task.name());
        dom::input("seed").set_value(&tl.seed().to_string());
        dom::set_text("step-count", &tl.cursor().to_string());
        dom::set_text("step-total", &tl.len().to_string());
        let slider = dom::input("timeline");
        slider.set_max(&tl.len().to_string());
        slider.set_value(&tl.cursor().to_string());
        dom::set_text("state-hash", &tl.state_hash());
        let env = tl.env();
        let goal = env.is_goal();
        dom::set_attr("goal", "data-goal", if goal { "1" } else { "0" });
        dom::set_text(
            "goal",
            if goal {
                "goal reached"
            } else if env.is_done() {
                "episode over"
            } else {
                "not at the goal"
            },
        );
        let spec = config.task.spec();
        dom::set_text("features", &format!("abstract state: {}", env.features().describe(spec.propositions)));
        dom::set_text("step-info", &super::draw::step_text(&app));
        let live = app.is_live();
        let mode = if live { "live".to_string() } else { "replay".to_string() };
        dom::set_attr("status", "data-mode", &mode);
        dom::set_text(
            "mode-hint",
            if live {
                "Click a block on the camera image to pick it, click a spot to place it."
            } else {
                "Replaying a recorded episode: use the timeline, or 'live scene' to act."
            },
        );
        dom::set_disabled("upload", app.upload().is_none());
        dom::set_text(
            "train-cmd",
            &format!("trainer train --task {} --variant dqrm --demos-from demos --seed 0", config.task.name()),
        );
        let link = format!("{}#{}", page_url(), app.share().to_fragment());
        dom::input("share-url").set_value(&link);
    }
    super::draw::draw_obs(lab);
    super::draw::draw_heat(lab);
    super::draw::draw_rm(lab);
    request_heat(lab);
}

fn page_url() -> String {
    let loc = dom::window().location();
    format!("{}{}", loc.origin().unwrap_or_default(), loc.pathname().unwrap_or_default())
}

/// Asks the worker for the current state's heatmaps (once per state).
pub fn request_heat(lab: &Shared) {
    let (key, input, res) = {
        let app = lab.app.borrow();
        let Some(policy) = app.policy.as_ref() else { return };
        if app.current_heat().is_some() {
            return;
        }
        match policy.input(app.timeline.env()) {
            Ok(input) => (app.heat_key(), input, policy.meta.input.resolution),
            Err(why) => {
                super::draw::heat_message(&format!("no heatmaps: {why}"));
                return;
            }
        }
    };
    if lab.infer.is_none() {
        return;
    }
    let policy_key = lab.policy_key.borrow().clone();
    dom::set_attr("pick-heat", "data-state", "loading");
    dom::set_attr("place-heat", "data-state", "loading");
    let lab = lab.clone();
    let asked = now_ms();
    wasm_bindgen_futures::spawn_local(async move {
        let Some(infer) = lab.infer.as_ref() else { return };
        match infer.heatmaps(&policy_key, &input, res).await {
            Ok((heatmaps, ms)) => {
                // The page's wait: messages both ways and the forward pass.
                dom::set_attr("pick-heat", "data-roundtrip-ms", &format!("{:.1}", now_ms() - asked));
                let current = lab.app.borrow().heat_key() == key;
                if current && *lab.policy_key.borrow() == policy_key {
                    lab.app.borrow_mut().heat = Some(HeatState { key, heatmaps, ms });
                    super::draw::draw_heat(&lab);
                    super::draw::draw_obs(&lab);
                }
            }
            Err(e) => super::draw::heat_message(&format!("inference failed: {e}")),
        }
    });
}

/// Runs `f` on the app and refreshes; its error goes to the banner.
pub fn update(lab: &Shared, f: impl FnOnce(&mut App, f64) -> Result<(), String>) {
    let result = f(&mut lab.app.borrow_mut(), now_ms());
    match result {
        Ok(()) => dom::show_error(""),
        Err(e) => dom::show_error(&e),
    }
    refresh(lab);
}
