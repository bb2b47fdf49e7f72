//! The page's shared handle: the plain [`App`] plus what only the browser
//! has (the GPU view, the inference worker, the metrics stream) and the
//! marks of what is out of date. Handlers and server answers change the
//! app through [`Lab::update`] or [`Lab::change`]; the frame loop redraws
//! what they marked. Every other page module sits above this one.

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use super::dom::{self, now_ms};
use super::gpu::Gpu;
use super::infer::Inference;
use crate::app::App;
use crate::dirty::Dirty;
use dqrm_shared::camera::Resolution;

/// About how wide the clickable camera image is drawn, in CSS pixels.
const OBS_WIDTH: u32 = 640;
/// About how wide each heatmap is drawn.
const HEAT_WIDTH: u32 = 320;

/// CSS pixels per camera pixel on the clickable camera image: a whole
/// number, so pixels stay square and clicks map exactly (10 at 64×32, 4 at
/// 160×80, 2 at the paper's 320×160).
pub fn obs_scale(res: Resolution) -> u32 {
    (OBS_WIDTH / res.width).max(1)
}

/// CSS pixels per camera pixel on each heatmap (5, 2 and 1).
pub fn heat_scale(res: Resolution) -> u32 {
    (HEAT_WIDTH / res.width).max(1)
}

/// The page.
pub struct Lab {
    pub app: RefCell<App>,
    /// What to redraw on the next frame.
    dirty: Cell<Dirty>,
    pub gpu: RefCell<Option<Gpu>>,
    pub infer: Option<Inference>,
    /// The selected run's metrics stream.
    pub stream: RefCell<Option<web_sys::EventSource>>,
    /// The `(checkpoint key, state key)` of the heatmaps being computed.
    pub heat_asked: RefCell<Option<(String, String)>>,
    /// Where a drag on the 3D view last was.
    pub drag: Cell<Option<(i32, i32)>>,
    pub frames: Cell<u64>,
    /// Recent frame times, for the fps readout.
    pub frame_times: RefCell<Vec<f64>>,
}

pub type Shared = Rc<Lab>;

impl Lab {
    /// The handle, with every part of the page to draw.
    pub fn new(app: App, infer: Option<Inference>) -> Shared {
        Rc::new(Self {
            app: RefCell::new(app),
            dirty: Cell::new(Dirty::ALL),
            gpu: RefCell::new(None),
            infer,
            stream: RefCell::default(),
            heat_asked: RefCell::default(),
            drag: Cell::default(),
            frames: Cell::new(0),
            frame_times: RefCell::default(),
        })
    }

    pub fn mark(&self, dirty: Dirty) {
        self.dirty.set(self.dirty.get() | dirty);
    }

    /// What to redraw now; the marks are cleared.
    pub fn take_dirty(&self) -> Dirty {
        self.dirty.take()
    }

    pub fn is_dirty(&self, part: Dirty) -> bool {
        self.dirty.get().has(part)
    }

    /// A person's action: `f` changes the app (at the current time), its
    /// error goes to the banner (success clears it), and the state is
    /// redrawn.
    pub fn update(&self, f: impl FnOnce(&mut App, f64) -> Result<(), String>) {
        let result = f(&mut self.app.borrow_mut(), now_ms());
        dom::show_error(result.as_ref().err().map_or("", String::as_str));
        self.mark(Dirty::STATE);
    }

    /// Changes the app and marks `dirty`, leaving the banner alone.
    pub fn change<T>(&self, dirty: Dirty, f: impl FnOnce(&mut App) -> T) -> T {
        let out = f(&mut self.app.borrow_mut());
        self.mark(dirty);
        out
    }
}
