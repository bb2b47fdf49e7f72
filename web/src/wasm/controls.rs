//! What the page's controls do: scene and seed, clicks on the camera image,
//! the timeline, the policy buttons, the heatmap readout and the 3D camera.
//! Each handler only changes the [`crate::app::App`] and marks what it
//! changed; start-up wires them to the DOM, the frame loop draws.

use dqrm_shared::action::Primitive;
use dqrm_shared::seeds::live_seed;
use dqrm_shared::task::TaskKind;
use web_sys::{MouseEvent, PointerEvent, WheelEvent};

use super::dom;
use super::state::{heat_scale, obs_scale, Lab};
use crate::app::Hover;
use crate::dirty::Dirty;
use crate::view::{OrbitCamera, Preset};

fn selected_task() -> TaskKind {
    let v = dom::select("task").value();
    TaskKind::ALL.into_iter().find(|t| t.name() == v).unwrap_or(TaskKind::Stack)
}

/// A fresh live scene of `task` at `seed`, at the current resolution.
fn open(lab: &Lab, task: TaskKind, seed: u64) {
    lab.update(|app, _| {
        let res = app.timeline.config().resolution;
        app.go_live(task, res, seed);
        Ok(())
    });
}

/// The seed typed in the seed box ("open", and a change of task).
pub fn open_typed_seed(lab: &Lab) {
    match dom::input("seed").value().trim().parse() {
        Ok(seed) => open(lab, selected_task(), seed),
        Err(_) => lab.update(|_, _| Err("the seed must be a whole number ≥ 0".into())),
    }
}

pub fn new_seed(lab: &Lab) {
    open(lab, selected_task(), live_seed(js_sys::Math::random()));
}

/// The current seed's scene from its start ("reset", "live scene").
pub fn reopen(lab: &Lab) {
    let (task, seed) = {
        let app = lab.app.borrow();
        (app.timeline.config().task, app.timeline.seed())
    };
    open(lab, task, seed);
}

pub fn undo(lab: &Lab) {
    lab.update(|app, _| app.undo().map(|_| ()));
}

/// A click on the camera image: pick or place at its pixel.
pub fn click_obs(lab: &Lab, e: &MouseEvent) {
    let scale = obs_scale(lab.app.borrow().timeline.env().config().resolution);
    let (u, v) = (e.offset_x().max(0) as u32 / scale, e.offset_y().max(0) as u32 / scale);
    lab.update(|app, now| app.click(u, v, now));
}

/// Moves the cursor to `to(cursor, len)`, stopping playback.
pub fn seek(lab: &Lab, to: fn(usize, usize) -> usize) {
    lab.update(|app, now| {
        app.playing = false;
        let k = to(app.timeline.cursor(), app.timeline.len());
        app.seek(k, now)
    });
}

/// The timeline slider.
pub fn slide(lab: &Lab) {
    let k = dom::input("timeline").value().parse().unwrap_or(0);
    lab.update(|app, now| {
        app.playing = false;
        app.seek(k, now)
    });
}

pub fn play(lab: &Lab) {
    lab.update(|app, now| {
        if app.timeline.cursor() == app.timeline.len() {
            app.seek(0, now)?;
        }
        app.playing = true;
        Ok(())
    });
}

pub fn pause(lab: &Lab) {
    lab.update(|app, _| {
        app.playing = false;
        app.autoplay = false;
        Ok(())
    });
}

pub fn greedy_step(lab: &Lab) {
    lab.update(|app, now| app.greedy_step(now));
}

/// The greedy policy acts until the episode ends (see `App::advance`).
pub fn greedy_run(lab: &Lab) {
    lab.update(|app, _| {
        if !app.is_live() {
            return Err("this is a replay: press 'live scene' to run the policy".into());
        }
        app.autoplay = true;
        Ok(())
    });
}

/// The mouse over the pick or place heatmap.
pub fn hover(lab: &Lab, map: Primitive, e: &MouseEvent) {
    let scale = heat_scale(lab.app.borrow().timeline.env().config().resolution);
    let (u, v) = (e.offset_x().max(0) as u32 / scale, e.offset_y().max(0) as u32 / scale);
    lab.change(Dirty::READOUT, |app| app.hover = Some(Hover { map, u, v }));
}

pub fn camera_preset(lab: &Lab, preset: Preset) {
    lab.app.borrow_mut().camera = OrbitCamera::preset(preset);
}

pub fn drag_start(lab: &Lab, e: &PointerEvent) {
    lab.drag.set(Some((e.client_x(), e.client_y())));
}

pub fn drag_end(lab: &Lab) {
    lab.drag.set(None);
}

/// Orbits the 3D view while a drag is on.
pub fn drag_move(lab: &Lab, e: &PointerEvent) {
    if let Some((x, y)) = lab.drag.get() {
        let (dx, dy) = (e.client_x() - x, e.client_y() - y);
        lab.drag.set(Some((e.client_x(), e.client_y())));
        lab.app.borrow_mut().camera.orbit(dx as f32 * 0.01, dy as f32 * 0.01);
    }
}

pub fn zoom(lab: &Lab, e: &WheelEvent) {
    e.prevent_default();
    lab.app.borrow_mut().camera.zoom((e.delta_y() * 0.001).exp() as f32);
}
