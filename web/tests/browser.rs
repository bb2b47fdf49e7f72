//! Tests that run in headless Chromium (`wasm-bindgen-test`; scripts/test.sh
//! runs them): the world's hashes, the network's heatmaps and the 3D view,
//! computed by the browser.
#![cfg(target_arch = "wasm32")]

use dqrm_shared::episode::{format_hash, parse_jsonl};
use dqrm_shared::net::checkpoint::CheckpointMeta;
use dqrm_shared::rm::RewardMachine;
use dqrm_shared::task::TaskKind;
use dqrm_wasm_golden::episode_hash;
use dqrm_web::timeline::Timeline;
use wasm_bindgen::JsCast;
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};

wasm_bindgen_test_configure!(run_in_browser);

const GOLDEN: &str = include_str!("golden/episode-hashes.json");
const META: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../static/runs/stack__dqrm__0__default/checkpoints/step-100/checkpoint.json"
));
const WEIGHTS: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../static/runs/stack__dqrm__0__default/checkpoints/step-100/model.bpk"
));
const RM: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../static/runs/stack__dqrm__0__default/rm.json"));
const EPISODES: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../static/runs/stack__dqrm__0__default/episodes/eval-step-100.jsonl"
));

#[wasm_bindgen_test]
fn the_browsers_world_hashes_equal_the_native_ones_on_20_episodes_per_task() {
    let golden: Vec<serde_json::Value> = serde_json::from_str(GOLDEN).expect("golden JSON");
    assert_eq!(golden.len(), 20 * TaskKind::ALL.len());
    for row in &golden {
        let name = row["task"].as_str().expect("task");
        let task = TaskKind::ALL.into_iter().find(|t| t.name() == name).expect("known task");
        let seed = row["seed"].as_u64().expect("seed");
        assert_eq!(Some(format_hash(episode_hash(task, seed)).as_str()), row["hash"].as_str(), "{task} seed {seed}");
    }
}

#[wasm_bindgen_test]
fn the_shipped_policy_chooses_in_the_browser_what_it_chose_in_training() {
    let meta = CheckpointMeta::from_json(META).expect("checkpoint description");
    let net = meta.load(WEIGHTS, &burn::prelude::Device::flex()).expect("weights load");
    let older = (!meta.is_complete()).then(|| (RewardMachine::from_json(RM).expect("rm.json"), false));
    let policy = meta.policy(older).expect("the description and the RM make a policy");
    let episodes = parse_jsonl(EPISODES).expect("episodes");
    let mut checked = 0;
    for episode in episodes.iter().take(5) {
        let mut timeline = Timeline::from_episode(episode).expect("replays");
        for (k, recorded) in episode.steps.iter().enumerate() {
            timeline.seek(k).expect("seek");
            let env = timeline.env();
            let heatmaps = net.heatmaps(&meta.input, policy.observe(env), &burn::prelude::Device::flex());
            let (action, q) = policy.greedy(&heatmaps, env);
            assert_eq!(action, recorded.action, "seed {} step {k}", episode.seed);
            let q_rec = recorded.q_value.expect("agents record Q");
            assert!((q - q_rec).abs() < 1e-4, "seed {} step {k}: Q {q} in the browser, {q_rec} natively", episode.seed);
            checked += 1;
        }
    }
    assert!(checked >= 5, "{checked} steps checked");
}

#[wasm_bindgen_test]
async fn the_3d_view_draws_the_scene_with_webgpu_or_webgl2() {
    let document = web_sys::window().and_then(|w| w.document()).expect("a document");
    let canvas: web_sys::HtmlCanvasElement =
        document.create_element("canvas").expect("canvas").dyn_into().expect("a canvas element");
    canvas.set_width(320);
    canvas.set_height(200);
    document.body().expect("body").append_child(&canvas).expect("attached");
    let mut gpu = dqrm_web::wasm::gpu::Gpu::new(canvas.clone()).await.expect("a WebGPU or WebGL2 adapter");
    assert!(["webgpu", "webgl2"].contains(&gpu.backend), "{}", gpu.backend);
    let app = dqrm_web::app::App::new(TaskKind::Kitting, dqrm_shared::camera::Resolution::SMALL, 3);
    let eye = app.camera.eye();
    gpu.render(&app.boxes(0.0), &app.camera.view_proj(1.6), [eye.x, eye.y, eye.z]).expect("renders");
    // Copy the frame in the same task, before the canvas is composited.
    let copy: web_sys::HtmlCanvasElement =
        document.create_element("canvas").expect("canvas").dyn_into().expect("a canvas element");
    copy.set_width(320);
    copy.set_height(200);
    let ctx: web_sys::CanvasRenderingContext2d =
        copy.get_context("2d").expect("2d").expect("2d").dyn_into().expect("a 2D context");
    ctx.draw_image_with_html_canvas_element(&canvas, 0.0, 0.0).expect("drawn");
    let pixels = ctx.get_image_data(0.0, 0.0, 320.0, 200.0).expect("pixels").data().0;
    let mut colours: Vec<[u8; 3]> = pixels.chunks(4).map(|p| [p[0], p[1], p[2]]).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 20, "the frame has {} colours: blank", colours.len());
}
