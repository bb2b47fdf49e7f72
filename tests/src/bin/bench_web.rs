//! The browser lab's benchmark (`scripts/bench-web.sh`): page loads until
//! interactive, heatmaps for one state in the worker (forward pass and the
//! page's round trip), and the 3D view's frame rate, in headless Chromium
//! against the real `trainer serve`. Prints one JSON object per measurement
//! and a Markdown table of medians.

use std::time::Duration;

use anyhow::{Context, Result};
use dqrm_e2e::lab::{lab_dir, web_dist, Served};
use dqrm_e2e::webdriver::Browser;
use serde_json::{json, Value};

const RUN: &str = "stack__dqrm__0__default";
const PATIENCE: Duration = Duration::from_secs(120);
const LOADS: usize = 5;
const STATES: u64 = 20;
/// How long the frame rate is sampled, per condition.
const FPS_WAIT: Duration = Duration::from_secs(4);

fn attr(browser: &Browser, id: &str, name: &str) -> Result<f64> {
    let js = "return document.getElementById(arguments[0])?.getAttribute(arguments[1]) ?? null;";
    let v = browser.execute(js, &[json!(id), json!(name)])?;
    let s = v.as_str().with_context(|| format!("#{id} has no {name}"))?;
    s.parse().with_context(|| format!("#{id}'s {name} is {s:?}"))
}

fn wait_ready(browser: &Browser) -> Result<()> {
    browser.wait_until("return document.body.dataset.ready === '1'", PATIENCE)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() -> Result<()> {
    let dir = lab_dir("dqrm-bench-web");
    let server = Served::start(&dir, &web_dist());
    let browser = Browser::start()?;
    let url = server.url("/");

    let mut ready = vec![];
    for _ in 0..LOADS {
        browser.goto(&url)?;
        wait_ready(&browser)?;
        let body = browser.execute("return Number(document.body.dataset.readyMs)", &[])?;
        ready.push(body.as_f64().context("data-ready-ms")?);
    }
    println!("{}", json!({"measure": "interactive_ms", "samples": ready}));

    browser.select_value("#run", RUN)?;
    let (mut forward, mut roundtrip) = (vec![], vec![]);
    for seed in 0..STATES {
        // The page redraws on its next frame: mark the old heatmaps stale so
        // the wait sees this state's. Seeds far from the page's first one.
        let js = "document.getElementById('pick-heat').dataset.state = 'stale'; \
                  const s = document.getElementById('seed'); s.value = arguments[0]; \
                  document.getElementById('seed-go').click();";
        browser.execute(js, &[json!((900_000 + seed).to_string())])?;
        browser.wait_until("return document.getElementById('pick-heat').dataset.state === 'ready'", PATIENCE)?;
        forward.push(attr(&browser, "pick-heat", "data-ms")?);
        roundtrip.push(attr(&browser, "pick-heat", "data-roundtrip-ms")?);
    }
    println!("{}", json!({"measure": "heatmaps_forward_ms", "samples": forward}));
    println!("{}", json!({"measure": "heatmaps_roundtrip_ms", "samples": roundtrip}));

    std::thread::sleep(FPS_WAIT);
    let idle_fps = attr(&browser, "scene", "data-fps")?;
    // The arm moving: a policy episode played back.
    let latest = std::fs::read_to_string(dqrm_e2e::workspace_root().join("static/runs").join(RUN).join("latest"))?;
    browser.select_value("#episode-file", &format!("eval-{}", latest.trim()))?;
    browser.wait_until("return document.getElementById('status').dataset.mode === 'replay'", PATIENCE)?;
    browser.execute("document.getElementById('play').click()", &[])?;
    std::thread::sleep(FPS_WAIT);
    let moving_fps = attr(&browser, "scene", "data-fps")?;
    let backend = browser.execute("return document.getElementById('scene').dataset.backend", &[])?;
    println!("{}", json!({"measure": "fps", "idle": idle_fps, "moving": moving_fps, "backend": backend}));

    let rows: [(&str, f64); 3] = [
        ("page interactive (navigation → first frames), ms", median(&mut ready)),
        ("heatmaps, one state: forward pass in the worker, ms", median(&mut forward)),
        ("heatmaps, one state: the page's round trip, ms", median(&mut roundtrip)),
    ];
    println!("\n| measurement | median |\n|---|---|");
    for (name, v) in rows {
        println!("| {name} | {v:.1} |");
    }
    let b: &Value = &backend;
    println!(
        "| 3D view, {} in headless Chromium: idle / arm moving, fps | {idle_fps:.1} / {moving_fps:.1} |",
        b.as_str().unwrap_or("?")
    );
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
