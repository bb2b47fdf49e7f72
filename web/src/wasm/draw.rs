//! Drawing the page from the app state, reading it only: the parts the
//! frame loop found out of date ([`page`]), and the 3D view on every frame
//! ([`render_scene`]).

use super::dom;
use super::state::{heat_scale, obs_scale, Lab};
use crate::app::{App, Mode};
use crate::dirty::Dirty;
use crate::{chart, heat, rmview};

/// Redraws the parts of the page in `dirty`.
pub fn page(app: &App, dirty: Dirty) {
    if dirty.has(Dirty::STATE) {
        readouts(app);
    }
    if dirty.has(Dirty::STATE | Dirty::HEAT) {
        draw_obs(app);
        draw_heat(app);
    }
    if dirty.has(Dirty::STATE | Dirty::DEMOS) {
        draw_rm(app);
    }
    if dirty.has(Dirty::DEMOS) {
        dom::set_html("demo-list", &app.catalog.demo_items());
    }
    if dirty.has(Dirty::LISTS) {
        lists(app);
    }
    if dirty.has(Dirty::CHARTS) {
        charts(app);
    }
    if dirty.has(Dirty::READOUT | Dirty::HEAT) {
        if let Some(text) = app.readout() {
            dom::set_text("heat-readout", &text);
        }
    }
}

/// Every readout of the state: the scene's controls, the step, the hash,
/// the goal, the mode, the upload button, the training command, the link.
fn readouts(app: &App) {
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
    let goal_text = if goal {
        "goal reached"
    } else if env.is_done() {
        "episode over"
    } else {
        "not at the goal"
    };
    dom::set_text("goal", goal_text);
    let spec = config.task.spec();
    dom::set_text("features", &format!("abstract state: {}", env.features().describe(spec.propositions)));
    dom::set_text("step-info", &step_text(app));
    let live = app.is_live();
    dom::set_attr("status", "data-mode", if live { "live" } else { "replay" });
    if let Mode::Replay { file, index, .. } = &app.mode {
        dom::set_attr("status", "data-replay", &format!("{file}#{index}"));
    }
    dom::set_text(
        "mode-hint",
        if live {
            "Click a block on the camera image to pick it, click a spot to place it."
        } else {
            "Replaying a recorded episode: use the timeline, or 'live scene' to act."
        },
    );
    dom::set_disabled("upload", app.upload().is_none() || !app.catalog.server.is_connected());
    dom::set_text(
        "train-cmd",
        &format!("trainer train --task {} --variant dqrm --demos-from demos --seed 0", config.task.name()),
    );
    dom::input("share-url").set_value(&share_link(app));
}

/// A link to the page that reopens the current state.
pub fn share_link(app: &App) -> String {
    let loc = dom::window().location();
    let page = format!("{}{}", loc.origin().unwrap_or_default(), loc.pathname().unwrap_or_default());
    format!("{page}#{}", app.share().to_fragment())
}

/// What the server lists, the connection line and the upload's status.
fn lists(app: &App) {
    let c = &app.catalog;
    dom::set_text("status", &c.status());
    dom::set_select("run", &c.run_options(), &c.run);
    dom::set_text("run-recipe", &c.run_recipe());
    dom::set_disabled("runs-refresh", !c.server.is_connected());
    dom::set_select("checkpoint", &c.checkpoint_options(), &c.checkpoint);
    dom::set_select("episode-file", &c.episode_file_options(), &c.episode_file);
    let index = c.episode_index.map(|i| i.to_string()).unwrap_or_default();
    dom::set_select("episode-index", &c.episode_options(), &index);
    let (text, id) = c.upload_status();
    dom::set_text("upload-status", &text);
    dom::set_attr("upload-status", "data-id", &id);
}

/// Draws the 3D view now (the camera following the tool tip when asked).
pub fn render_scene(lab: &Lab, now: f64) {
    let mut gpu = lab.gpu.borrow_mut();
    let Some(gpu) = gpu.as_mut() else { return };
    let canvas = dom::canvas("scene");
    let (w, h) = (canvas.client_width().max(1) as u32, canvas.client_height().max(1) as u32);
    if w > 1 && h > 1 && (canvas.width(), canvas.height()) != (w, h) {
        canvas.set_width(w);
        canvas.set_height(h);
        gpu.resize(w, h);
    }
    let app = lab.app.borrow();
    let mut camera = app.camera;
    if camera.follow {
        camera.target = app.tool_tip(now).into();
    }
    let (w, h) = gpu.size();
    let view_proj = camera.view_proj(w as f32 / h as f32);
    let eye = camera.eye();
    if let Err(e) = gpu.render(&app.boxes(now), &view_proj, [eye.x, eye.y, eye.z]) {
        dom::show_error(&e);
    }
}

/// A line about the step before the cursor.
fn step_text(app: &App) -> String {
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
fn draw_obs(app: &App) {
    let frame = app.timeline.env().frame();
    let res = frame.resolution;
    let canvas = dom::canvas("obs");
    let scale = obs_scale(res);
    let (w, h) = (res.width * scale, res.height * scale);
    if (canvas.width(), canvas.height()) != (w, h) {
        canvas.set_width(w);
        canvas.set_height(h);
    }
    let _ = canvas.set_attribute("data-scale", &scale.to_string());
    let _ = dom::put_rgba(&canvas, &heat::rgba(&frame.rgb), res.width, res.height);
    if let Some((action, q)) = app.greedy() {
        mark(&canvas, action.u, action.v, scale, &format!("greedy {:?} Q {q:.3}", action.primitive));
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

/// Both heatmaps over the camera image on one shared colour scale, the
/// argmax of each marked, the legend with the range.
fn draw_heat(app: &App) {
    let Some(h) = app.current_heat() else {
        // Without heatmaps: why not, or that they are coming.
        if let Some(note) = &app.heat_note {
            dom::set_text("heat-readout", note);
        }
        let state = if app.policy.is_some() && app.heat_note.is_none() { "loading" } else { "none" };
        for id in ["pick-heat", "place-heat"] {
            dom::set_attr(id, "data-state", state);
        }
        return;
    };
    let frame = app.timeline.env().frame();
    let res = h.heatmaps.resolution;
    let (pick, place) = (heat::range(&h.heatmaps.pick), heat::range(&h.heatmaps.place));
    let scale = (pick.min.min(place.min), pick.max.max(place.max));
    let px = heat_scale(res);
    for (id, values, r) in [("pick-heat", &h.heatmaps.pick, pick), ("place-heat", &h.heatmaps.place, place)] {
        let canvas = dom::canvas(id);
        canvas.set_width(res.width * px);
        canvas.set_height(res.height * px);
        let _ = dom::put_rgba(&canvas, &heat::overlay(values, &frame.rgb, res, scale, 0.8), res.width, res.height);
        let w = res.width as usize;
        mark(&canvas, (r.argmax % w) as u32, (r.argmax / w) as u32, px, "");
        let _ = canvas.set_attribute("data-min", &format!("{}", r.min));
        let _ = canvas.set_attribute("data-max", &format!("{}", r.max));
        let _ = canvas.set_attribute("data-ms", &format!("{:.1}", h.ms));
        let _ = canvas.set_attribute("data-scale", &px.to_string());
        let _ = canvas.set_attribute("data-state", "ready");
    }
    dom::set_attr("pick-heat", "data-roundtrip-ms", &format!("{:.1}", h.roundtrip_ms));
    let legend = dom::canvas("legend");
    let _ = dom::put_rgba(&legend, &heat::legend(256), 256, 1);
    dom::set_text(
        "legend-range",
        &format!("Q {:.3} … {:.3} · forward pass {:.1} ms in the worker", scale.0, scale.1, h.ms),
    );
}

/// The RM graph with the current state.
fn draw_rm(app: &App) {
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
fn charts(app: &App) {
    if app.catalog.run.is_empty() {
        dom::set_html("chart-success", "");
        dom::set_html("chart-loss", "");
        return;
    }
    let curves = &app.catalog.curves;
    dom::set_html(
        "chart-success",
        &chart::line_chart("greedy success rate vs batch steps", &curves.success, Some((0.0, 1.0))),
    );
    dom::set_html("chart-loss", &chart::line_chart("TD loss vs batch steps", &curves.loss, None));
    // How many points each curve has, for people's tools and the tests.
    dom::set_attr("chart-success", "data-points", &curves.success.len().to_string());
    dom::set_attr("chart-loss", "data-points", &curves.loss.len().to_string());
}
