//! The page's controls: scene and seed, clicks on the camera image, the
//! timeline, the policy buttons, the 3D camera, export and share.

use std::cell::Cell;
use std::rc::Rc;

use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::TaskKind;
use wasm_bindgen::JsCast;
use web_sys::{Event, MouseEvent, PointerEvent, WheelEvent};

use super::dom;
use super::lab::{update, Shared, HEAT_SCALE, OBS_SCALE};
use crate::view::{OrbitCamera, Preset};

pub fn wire(lab: &Shared) {
    wire_scene(lab);
    wire_timeline(lab);
    wire_policy(lab);
    wire_camera(lab);
    super::server::wire(lab);
    super::export::wire(lab);
}

fn selected_task() -> TaskKind {
    let v = dom::select("task").value();
    TaskKind::ALL.into_iter().find(|t| t.name() == v).unwrap_or(TaskKind::Stack)
}

fn wire_scene(lab: &Shared) {
    let go = |lab: &Shared, seed: Option<u64>| {
        let l = lab.clone();
        update(lab, move |app, _| {
            let res = app.timeline.config().resolution;
            let seed = match seed {
                Some(s) => s,
                None => dom::input("seed").value().trim().parse().map_err(|_| "the seed must be a whole number ≥ 0")?,
            };
            app.go_live(selected_task(), res, seed);
            l.autoplay_policy.set(false);
            Ok(())
        });
    };
    let l = lab.clone();
    dom::on_id::<Event>("seed-go", "click", move |_| go(&l, None));
    let l = lab.clone();
    dom::on_id::<Event>("task", "change", move |_| go(&l, None));
    let l = lab.clone();
    dom::on_id::<Event>("new-seed", "click", move |_| {
        let seed = train_seed((js_sys::Math::random() * 1e6) as u64);
        go(&l, Some(seed));
    });
    let l = lab.clone();
    dom::on_id::<Event>("reset", "click", move |_| {
        let seed = l.app.borrow().timeline.seed();
        go(&l, Some(seed));
    });
    let l = lab.clone();
    dom::on_id::<Event>("live", "click", move |_| {
        let seed = l.app.borrow().timeline.seed();
        go(&l, Some(seed));
    });
    let l = lab.clone();
    dom::on_id::<Event>("undo", "click", move |_| update(&l, |app, _| app.undo().map(|_| ())));
    let l = lab.clone();
    dom::on_id::<MouseEvent>("obs", "click", move |e| {
        let (u, v) = (e.offset_x().max(0) as u32 / OBS_SCALE, e.offset_y().max(0) as u32 / OBS_SCALE);
        update(&l, |app, now| app.click(u, v, now));
    });
}

fn wire_timeline(lab: &Shared) {
    let seek = |lab: &Shared, to: fn(usize, usize) -> usize| {
        let l = lab.clone();
        move |_: Event| {
            update(&l, |app, now| {
                app.playing = false;
                let k = to(app.timeline.cursor(), app.timeline.len());
                app.seek(k, now)
            })
        }
    };
    dom::on_id("step-start", "click", seek(lab, |_, _| 0));
    dom::on_id("step-back", "click", seek(lab, |c, _| c.saturating_sub(1)));
    dom::on_id("step-fwd", "click", seek(lab, |c, _| c + 1));
    dom::on_id("step-end", "click", seek(lab, |_, n| n));
    let l = lab.clone();
    dom::on_id::<Event>("timeline", "input", move |_| {
        let k = dom::input("timeline").value().parse().unwrap_or(0);
        update(&l, |app, now| {
            app.playing = false;
            app.seek(k, now)
        });
    });
    let l = lab.clone();
    dom::on_id::<Event>("play", "click", move |_| {
        update(&l, |app, now| {
            if app.timeline.cursor() == app.timeline.len() {
                app.seek(0, now)?;
            }
            app.playing = true;
            Ok(())
        })
    });
    let l = lab.clone();
    dom::on_id::<Event>("pause", "click", move |_| {
        l.autoplay_policy.set(false);
        update(&l, |app, _| {
            app.playing = false;
            Ok(())
        })
    });
}

/// Takes the greedy action, once the current state's heatmaps are in.
fn greedy_step(lab: &Shared) -> Result<(), String> {
    let greedy = lab.app.borrow().greedy();
    let Some((action, _)) = greedy else {
        let app = lab.app.borrow();
        return Err(match &app.policy {
            None => "load a checkpoint first (Policy: run and checkpoint)".into(),
            Some(p) => p.mismatch(app.timeline.config()).unwrap_or_else(|| "the heatmaps are still coming".into()),
        });
    };
    let mut result = Ok(());
    update(lab, |app, now| {
        result = app.act(action, now);
        result.clone()
    });
    result
}

fn wire_policy(lab: &Shared) {
    let l = lab.clone();
    dom::on_click("greedy-step", move || greedy_step(&l));
    let l = lab.clone();
    dom::on_click("greedy-run", move || {
        if !l.app.borrow().is_live() {
            return Err("this is a replay: press 'live scene' to run the policy".into());
        }
        l.autoplay_policy.set(true);
        Ok(())
    });
    let l = lab.clone();
    dom::on_id::<MouseEvent>("pick-heat", "mousemove", move |e| readout(&l, "pick", &e));
    let l = lab.clone();
    dom::on_id::<MouseEvent>("place-heat", "mousemove", move |e| readout(&l, "place", &e));
}

/// Shows the Q value under the mouse.
fn readout(lab: &Shared, which: &str, e: &MouseEvent) {
    let app = lab.app.borrow();
    let Some(h) = app.current_heat() else { return };
    let res = h.heatmaps.resolution;
    let (u, v) = (e.offset_x().max(0) as u32 / HEAT_SCALE, e.offset_y().max(0) as u32 / HEAT_SCALE);
    if !res.contains(u, v) {
        return;
    }
    let values = if which == "pick" { &h.heatmaps.pick } else { &h.heatmaps.place };
    dom::set_text("heat-readout", &format!("{which} Q at pixel ({u}, {v}) = {:.4}", values[res.index(u, v)]));
}

/// Plays the timeline and lets the policy act, between frames.
pub fn advance(lab: &Shared, now: f64) {
    let (animating, playing, live) = {
        let app = lab.app.borrow();
        (app.animating(now), app.playing, app.is_live())
    };
    if animating {
        return;
    }
    if playing {
        update(lab, |app, now| {
            let k = app.timeline.cursor();
            if k >= app.timeline.len() {
                app.playing = false;
                return Ok(());
            }
            app.seek(k + 1, now)
        });
    } else if lab.autoplay_policy.get() && live {
        let (done, ready) = {
            let app = lab.app.borrow();
            (app.timeline.env().is_done(), app.greedy().is_some())
        };
        // Stop at the end of the episode, or when the policy cannot act.
        if done || (ready && greedy_step(lab).is_err()) {
            lab.autoplay_policy.set(false);
        }
    }
}

fn wire_camera(lab: &Shared) {
    let buttons = dom::document().query_selector_all("[data-camera]").expect("a valid selector");
    for i in 0..buttons.length() {
        let Some(b) = buttons.item(i).and_then(|n| n.dyn_into::<web_sys::Element>().ok()) else { continue };
        let preset = b.get_attribute("data-camera").and_then(|p| Preset::parse(&p)).unwrap_or(Preset::Front);
        let l = lab.clone();
        dom::on::<Event>(&b, "click", move |_| l.app.borrow_mut().camera = OrbitCamera::preset(preset));
    }
    let drag: Rc<Cell<Option<(i32, i32)>>> = Rc::default();
    let scene = dom::el("scene");
    let d = drag.clone();
    dom::on::<PointerEvent>(&scene, "pointerdown", move |e| d.set(Some((e.client_x(), e.client_y()))));
    let d = drag.clone();
    dom::on::<PointerEvent>(&dom::window(), "pointerup", move |_| d.set(None));
    let (d, l) = (drag, lab.clone());
    dom::on::<PointerEvent>(&scene, "pointermove", move |e| {
        if let Some((x, y)) = d.get() {
            let (dx, dy) = (e.client_x() - x, e.client_y() - y);
            d.set(Some((e.client_x(), e.client_y())));
            l.app.borrow_mut().camera.orbit(dx as f32 * 0.01, dy as f32 * 0.01);
        }
    });
    let l = lab.clone();
    dom::on::<WheelEvent>(&scene, "wheel", move |e| {
        e.prevent_default();
        l.app.borrow_mut().camera.zoom((e.delta_y() * 0.001).exp() as f32);
    });
}
