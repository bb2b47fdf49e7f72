//! The frame loop (`requestAnimationFrame`): playback between frames
//! ([`crate::app::App::advance`]), the heatmaps of a changed state asked
//! of the worker (the answer lands in the app and marks the heatmaps
//! dirty), the parts of the page that are out of date redrawn, the 3D view
//! rendered, and the frame counters of the page contract.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::closure::Closure;
use wasm_bindgen::JsCast;

use super::dom::{self, now_ms};
use super::draw;
use super::state::Shared;
use crate::app::{Advance, HeatState};
use crate::dirty::Dirty;

/// Frames between fps readouts.
const FPS_WINDOW: usize = 60;

type FrameCallback = Closure<dyn FnMut(f64)>;

/// Runs [`frame`] on every animation frame, for the page's lifetime.
pub fn start(lab: &Shared) {
    let f: Rc<RefCell<Option<FrameCallback>>> = Rc::default();
    let g = f.clone();
    let lab = lab.clone();
    *g.borrow_mut() = Some(Closure::new(move |_t: f64| {
        frame(&lab);
        if let Some(cb) = f.borrow().as_ref() {
            let _ = dom::window().request_animation_frame(cb.as_ref().unchecked_ref());
        }
    }));
    let first = g.borrow();
    if let Some(cb) = first.as_ref() {
        let _ = dom::window().request_animation_frame(cb.as_ref().unchecked_ref());
    }
}

fn frame(lab: &Shared) {
    let now = now_ms();
    let advanced = lab.app.borrow_mut().advance(now);
    match advanced {
        Advance::Idle => {}
        Advance::Moved => {
            dom::show_error("");
            lab.mark(Dirty::STATE);
        }
        Advance::Failed(e) => {
            dom::show_error(&e);
            lab.mark(Dirty::STATE);
        }
    }
    if lab.is_dirty(Dirty::STATE) {
        request_heat(lab);
    }
    let dirty = lab.take_dirty();
    if !dirty.is_empty() {
        draw::page(&lab.app.borrow(), dirty);
    }
    draw::render_scene(lab, now);
    count(lab, now);
}

/// The frame counters: `#scene[data-fps, data-frames]`, `body[data-ready]`.
fn count(lab: &Shared, now: f64) {
    let n = lab.frames.get() + 1;
    lab.frames.set(n);
    let mut times = lab.frame_times.borrow_mut();
    times.push(now);
    if times.len() > FPS_WINDOW {
        let fps = FPS_WINDOW as f64 * 1000.0 / (now - times[0]).max(1e-3);
        times.clear();
        dom::set_attr("scene", "data-fps", &format!("{fps:.1}"));
    }
    if n == 1 || n.is_multiple_of(30) {
        dom::set_attr("scene", "data-frames", &n.to_string());
    }
    if n == 2 {
        // The first frames are on screen: the page is interactive.
        let body = dom::document().body().expect("a body");
        let _ = body.set_attribute("data-ready", "1");
        let _ = body.set_attribute("data-ready-ms", &format!("{now:.0}"));
    }
}

/// Asks the worker for the current state's heatmaps, unless they are in
/// or on their way; a policy that cannot read the scene says why instead.
fn request_heat(lab: &Shared) {
    let asked = {
        let app = lab.app.borrow();
        let Some(policy) = app.policy.as_ref() else { return };
        if app.current_heat().is_some() {
            return;
        }
        policy
            .input(app.timeline.env())
            .map(|input| (policy.key(), app.heat_key(), input, policy.spec.input.resolution))
    };
    let (policy_key, key, input, res) = match asked {
        Ok(asked) => asked,
        Err(why) => {
            lab.change(Dirty::HEAT, |app| app.heat_note = Some(format!("no heatmaps: {why}")));
            return;
        }
    };
    if lab.infer.is_none() {
        return;
    }
    let request = (policy_key.clone(), key.clone());
    if lab.heat_asked.borrow().as_ref() == Some(&request) {
        return;
    }
    *lab.heat_asked.borrow_mut() = Some(request.clone());
    lab.change(Dirty::HEAT, |app| app.heat_note = None);
    let lab = lab.clone();
    let sent = now_ms();
    wasm_bindgen_futures::spawn_local(async move {
        let Some(infer) = lab.infer.as_ref() else { return };
        let answer = infer.heatmaps(&policy_key, &input, res).await;
        let roundtrip_ms = now_ms() - sent;
        if lab.heat_asked.borrow().as_ref() == Some(&request) {
            *lab.heat_asked.borrow_mut() = None;
        }
        lab.change(Dirty::HEAT, |app| {
            let current = app.heat_key() == key && app.policy.as_ref().is_some_and(|p| p.key() == policy_key);
            // An answer about a state the page has left is dropped; that
            // state's own request answers for it.
            match answer {
                Ok((heatmaps, ms)) if current => app.heat = Some(HeatState { key, heatmaps, ms, roundtrip_ms }),
                Err(e) if current => app.heat_note = Some(format!("inference failed: {e}")),
                _ => {}
            }
        });
    });
}
