//! Drawing the page from the app state: the 3D frame loop, the camera
//! image, the heatmaps with their legend, the RM graph and the charts.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::closure::Closure;
use wasm_bindgen::JsCast;

use super::dom::{self, now_ms};
use super::lab::{Shared, HEAT_SCALE, OBS_SCALE};
use crate::app::App;
use crate::{chart, heat, rmview};

/// Frames between fps readouts.
const FPS_WINDOW: usize = 60;

type FrameCallback = Closure<dyn FnMut(f64)>;

/// Renders the 3D view on every animation frame, and plays the timeline.
pub fn start_frame_loop(lab: &Shared) {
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
    super::controls::advance(lab, now);
    render_scene(lab, now);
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

/// Draws the 3D view now.
pub fn render_scene(lab: &Shared, now: f64) {
    let mut gpu = lab.gpu.borrow_mut();
    let Some(gpu) = gpu.as_mut() else { return };
    let canvas = dom::canvas("scene");
    let (w, h) = (canvas.client_width().max(1) as u32, canvas.client_height().max(1) as u32);
    if w > 1 && h > 1 && (canvas.width(), canvas.height()) != (w, h) {
        canvas.set_width(w);
        canvas.set_height(h);
        gpu.resize(w, h);
    }
    let mut app = lab.app.borrow_mut();
    if app.camera.follow {
        app.camera.target = app.tool_tip(now).into();
    }
    let (w, h) = gpu.size();
    let view_proj = app.camera.view_proj(w as f32 / h as f32);
    let eye = app.camera.eye();
    if let Err(e) = gpu.render(&app.boxes(now), &view_proj, [eye.x, eye.y, eye.z]) {
        dom::show_error(&e);
    }
}

/// A line about the step before the cursor.
pub fn step_text(app: &App) -> String {
    let tl = &app.timeline;
    let k = tl.cursor();
    if k == 0 {
        return format!("seed {} · the start of the episode", tl.seed());
    }
    let s = &tl.steps()[k - 1];
    let a = s.record.action;
    let mut text = format!("step {k}: {:?} at ({}, {}) → {:?}", a.primitive, a.u, a.v, s.record.outcome);
    if let Some(r) = s.record.reward {
        text += &format!(" · reward {r:.3}");
    }
    if let Some(u) = s.record.rm_state {
        text += &format!(" · RM state u{u}");
    }
    if let Some(q) = s.record.q_value {
        text += &format!(" · Q {q:.3}");
    }
    text
}

/// The camera image, with the greedy action marked once heatmaps are in.
pub fn draw_obs(lab: &Shared) {
    let app = lab.app.borrow();
    let frame = app.timeline.env().frame();
    let res = frame.resolution;
    let canvas = dom::canvas("obs");
    let (w, h) = (res.width * OBS_SCALE, res.height * OBS_SCALE);
    if (canvas.width(), canvas.height()) != (w, h) {
        canvas.set_width(w);
        canvas.set_height(h);
    }
    let _ = canvas.set_attribute("data-scale", &OBS_SCALE.to_string());
    let _ = dom::put_rgba(&canvas, &heat::rgba(&frame.rgb), res.width, res.height);
    if let Some((action, q)) = app.greedy() {
        mark(&canvas, action.u, action.v, OBS_SCALE, &format!("greedy {:?} Q {q:.3}", action.primitive));
    }
}

/// A ring at pixel `(u, v)` of a canvas drawn at `scale`, with a label.
fn mark(canvas: &web_sys::HtmlCanvasElement, u: u32, v: u32, scale: u32, label: &str) {
    let Ok(ctx) = dom::context_2d(canvas) else { return };
    let (x, y) = ((f64::from(u) + 0.5) * f64::from(scale), (f64::from(v) + 0.5) * f64::from(scale));
    ctx.begin_path();
    let _ = ctx.arc(x, y, f64::from(scale) * 1.5, 0.0, std::f64::consts::TAU);
    ctx.set_stroke_style_str("#ff3860");
    ctx.set_line_width(2.0);
    ctx.stroke();
    if !label.is_empty() {
        ctx.set_fill_style_str("#ffffff");
        ctx.set_font("12px sans-serif");
        let _ = ctx.fill_text(label, 4.0, 14.0);
    }
}

/// Shows `text` instead of heatmaps.
pub fn heat_message(text: &str) {
    dom::set_text("heat-readout", text);
    for id in ["pick-heat", "place-heat"] {
        dom::set_attr(id, "data-state", "none");
    }
}

/// Both heatmaps over the camera image on one shared colour scale, the
/// argmax of each marked, the legend with the range.
pub fn draw_heat(lab: &Shared) {
    let app = lab.app.borrow();
    let Some(h) = app.current_heat() else {
        let state = if app.policy.is_some() { "loading" } else { "none" };
        for id in ["pick-heat", "place-heat"] {
            dom::set_attr(id, "data-state", state);
        }
        return;
    };
    let frame = app.timeline.env().frame();
    let res = h.heatmaps.resolution;
    let (pick, place) = (heat::range(&h.heatmaps.pick), heat::range(&h.heatmaps.place));
    let scale = (pick.min.min(place.min), pick.max.max(place.max));
    for (id, values, r) in [("pick-heat", &h.heatmaps.pick, pick), ("place-heat", &h.heatmaps.place, place)] {
        let canvas = dom::canvas(id);
        canvas.set_width(res.width * HEAT_SCALE);
        canvas.set_height(res.height * HEAT_SCALE);
        let _ = dom::put_rgba(&canvas, &heat::overlay(values, &frame.rgb, res, scale, 0.8), res.width, res.height);
        let w = res.width as usize;
        mark(&canvas, (r.argmax % w) as u32, (r.argmax / w) as u32, HEAT_SCALE, "");
        let _ = canvas.set_attribute("data-min", &format!("{}", r.min));
        let _ = canvas.set_attribute("data-max", &format!("{}", r.max));
        let _ = canvas.set_attribute("data-ms", &format!("{:.1}", h.ms));
        let _ = canvas.set_attribute("data-scale", &HEAT_SCALE.to_string());
        let _ = canvas.set_attribute("data-state", "ready");
    }
    let legend = dom::canvas("legend");
    let _ = dom::put_rgba(&legend, &heat::legend(256), 256, 1);
    dom::set_text(
        "legend-range",
        &format!("Q {:.3} … {:.3} · forward pass {:.1} ms in the worker", scale.0, scale.1, h.ms),
    );
}

/// The RM graph with the current state.
pub fn draw_rm(lab: &Shared) {
    let app = lab.app.borrow();
    match app.rm_view() {
        Some((rm, u, caption)) => {
            dom::set_html("rm-graph", &rmview::rm_svg(&rm, Some(u)));
            dom::set_text(
                "rm-caption",
                &format!("· {caption} ({} states, {} demonstrations)", rm.len(), rm.demonstrations),
            );
        }
        None => {
            dom::set_html(
                "rm-graph",
                r#"<span class="muted">no reward machine yet: load a run or finish a demonstration</span>"#,
            );
            dom::set_text("rm-caption", "");
        }
    }
}

/// The training curves of the selected run.
pub fn draw_charts(lab: &Shared) {
    dom::set_html(
        "chart-success",
        &chart::line_chart("greedy success rate vs batch steps", &lab.success.borrow(), Some((0.0, 1.0))),
    );
    dom::set_html("chart-loss", &chart::line_chart("TD loss vs batch steps", &lab.loss.borrow(), None));
}
