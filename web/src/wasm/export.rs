//! Export: the 3D view as PNG, the episode as an image strip (camera image
//! and both heatmaps per state), and a link to the current state. These
//! read the app and hand files (or the link) to the browser.

use wasm_bindgen::JsCast;
use web_sys::HtmlCanvasElement;

use super::dom::{self, now_ms};
use super::draw;
use super::state::Lab;
use crate::strip::{compose, StripRow};

/// Camera pixels → strip pixels.
const STRIP_SCALE: usize = 4;

/// Puts the link to the current state in the address bar and on the
/// clipboard.
pub fn share(lab: &Lab) {
    let (fragment, link) = {
        let app = lab.app.borrow();
        (app.share().to_fragment(), draw::share_link(&app))
    };
    let _ = dom::window().location().set_hash(&fragment);
    let url = dom::input("share-url");
    url.set_value(&link);
    url.select();
    let _ = dom::window().navigator().clipboard().write_text(&link);
}

/// Renders a frame and saves the canvas in the same task (a WebGL canvas
/// is cleared once the frame is composited).
pub fn export_view(lab: &Lab) -> Result<(), String> {
    draw::render_scene(lab, now_ms());
    let url = dom::canvas("scene").to_data_url_with_type("image/png").map_err(|e| dom::js_error(&e))?;
    let name = format!("dqrm-view-{}.png", file_stem(lab));
    dom::download(&url, &name).map_err(|e| dom::js_error(&e))
}

fn file_stem(lab: &Lab) -> String {
    let app = lab.app.borrow();
    let c = app.timeline.config();
    format!("{}-seed{}-step{}", c.task.name(), app.timeline.seed(), app.timeline.cursor())
}

/// Every state of the timeline, with heatmaps when a policy is loaded.
pub async fn export_strip(lab: &Lab) -> Result<(), String> {
    let (states, res) = {
        let app = lab.app.borrow();
        let tl = &app.timeline;
        let states = (0..=tl.len()).map(|k| tl.env_at(k)).collect::<Result<Vec<_>, _>>().map_err(|e| e.to_string())?;
        (states, tl.config().resolution)
    };
    let key = lab.app.borrow().policy.as_ref().map(|p| p.key()).unwrap_or_default();
    let mut rows = Vec::with_capacity(states.len());
    for env in &states {
        let input = lab.app.borrow().policy.as_ref().and_then(|p| p.input(env).ok());
        let heat = match (input, lab.infer.as_ref()) {
            (Some(x), Some(infer)) => {
                let (h, _) = infer.heatmaps(&key, &x, res).await?;
                Some((h.pick, h.place))
            }
            _ => None,
        };
        rows.push(StripRow { rgb: env.frame().rgb.clone(), heat });
    }
    let pic = compose(&rows, res, STRIP_SCALE);
    let canvas = dom::document().create_element("canvas").map_err(|e| dom::js_error(&e))?;
    let canvas: HtmlCanvasElement = canvas.dyn_into().map_err(|_| "no canvas")?;
    canvas.set_width(pic.width as u32);
    canvas.set_height(pic.height as u32);
    dom::put_rgba(&canvas, &pic.rgba, pic.width as u32, pic.height as u32).map_err(|e| dom::js_error(&e))?;
    let url = canvas.to_data_url_with_type("image/png").map_err(|e| dom::js_error(&e))?;
    dom::set_attr("export-strip", "data-size", &format!("{}x{}", pic.width, pic.height));
    dom::download(&url, &format!("dqrm-strip-{}.png", file_stem(lab))).map_err(|e| dom::js_error(&e))
}
