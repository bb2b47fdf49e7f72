//! The lab in a real browser: the built web app (`web/dist`) served by the
//! real `trainer serve` over the shipped runs, driven by a headless
//! Chromium through WebDriver. One browser session walks through the
//! scenarios in order: the page loads and draws its scene; a person
//! authors a whole stacking demonstration by clicking the camera image,
//! the browser's world ends bit-equal to the native one and the upload is
//! stored; the Q heatmaps of a shipped checkpoint show; a shipped episode
//! replays to its recorded final state; its share link opens that state
//! again and the PNG exports hold pictures; a run trained with `--serve`
//! behind a token shows its curves growing; the app served as plain files,
//! with no server, explores the shipped runs. The page must log no error
//! (but, with no server, the one request that found none).
//! Each scenario leaves a screenshot in `target/e2e/`.

use std::path::Path;
use std::time::{Duration, Instant};

use dqrm_e2e::lab::{copy_dir, lab_dir, web_dist, Served, StaticSite};
use dqrm_e2e::page::{timed, Lab, MIN_COLOURS, PATIENCE};
use dqrm_e2e::webdriver::{base64_decode, png_stats};
use dqrm_e2e::workspace_root;
use dqrm_shared::api::{EpisodeFile, EpisodeFileList};
use dqrm_shared::env::{Action, Env, EnvConfig};
use dqrm_shared::episode::{format_hash, parse_jsonl, rollout, Episode, Source};
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::{OracleOrder, TaskKind};
use serde_json::json;

/// The shipped run whose checkpoint and episodes the page shows.
const RUN: &str = "stack__dqrm__0__default";
const KITTING_RUN: &str = "kitting__dqrm__0__default";

// ---------------------------------------------------------------------------
// The scenarios.

#[test]
fn the_lab_loads_authors_and_uploads_a_demo_shows_heatmaps_and_replays_in_a_browser() {
    let started = Instant::now();
    let lab = Lab::start();
    eprintln!("server and browser started in {:.1?}", started.elapsed());
    timed("a. the page loads", || page_loads(&lab));
    timed("b. a stacking demonstration by clicks", || author_and_upload_a_demo(&lab));
    timed("c. heatmaps", || heatmaps(&lab, RUN, "03"));
    let episode = timed("d. replay", || replay(&lab));
    timed("e. a share link and the PNG exports", || share_and_export(&lab, &episode));
    timed("f. the curves of a run as it trains, behind a token", || live_training(&lab));
    // Regression: errors (a 404 for /favicon.ico) were printed, not failed.
    let errors = lab.browser.console_errors().expect("read the console");
    assert!(errors.is_empty(), "the page logged errors: {errors:#?}");
    timed("g. the page alone, with no server: the shipped runs", || no_server(&lab));
    eprintln!("all scenarios in {:.1?}", started.elapsed());
}

/// a. The app starts, reports no error and draws the scene with WebGPU or
/// WebGL 2.
fn page_loads(lab: &Lab) {
    lab.browser.goto(&lab.server.url("/")).expect("open the lab");
    lab.browser.wait_until("return document.body.dataset.ready === '1'", PATIENCE).expect("the app gets ready");
    let error = lab.browser.find("#error").expect("the page has #error");
    assert_eq!(lab.browser.text(&error).expect("#error's text"), "", "the app shows an error");
    let backend = lab.attr_of("#scene", "data-backend");
    assert!(matches!(backend.as_deref(), Some("webgpu" | "webgl2")), "#scene's data-backend is {backend:?}");
    let stats = lab.assert_canvas_drawn("#scene", "01-scene-canvas");
    eprintln!("  backend {backend:?}, scene {stats:?}");
    lab.save_page("01-scene");
}

/// The world the lab's authoring panel simulates: stacking at the paper's
/// camera, 320×160, the shipped policies' resolution.
fn authoring_config() -> EnvConfig {
    EnvConfig::paper(TaskKind::Stack)
}

/// The oracle's stacking episode from a training seed; the first seed from
/// 1 on that the oracle solves (1, not 0, so that the seed box has to
/// change the world).
fn oracle_episode() -> Episode {
    let config = authoring_config();
    (1..20)
        .map(train_seed)
        .map(|seed| {
            let mut env = Env::new(config, seed);
            let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Stack, OracleOrder::Fixed, seed);
            rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Fixed })
        })
        .find(|episode| episode.success)
        .expect("the oracle solves one of the seeds 1..20")
}

/// b. Choose the stacking task and a seed, click the oracle's actions on
/// the camera image, check the browser's world against the native one, and
/// upload the demonstration.
fn author_and_upload_a_demo(lab: &Lab) {
    let episode = oracle_episode();
    let actions: Vec<Action> = episode.actions().collect();
    let seed = episode.seed.to_string();
    let initial_hash = format_hash(Env::new(authoring_config(), episode.seed).state_hash());
    eprintln!("  seed {seed}, {} actions", actions.len());

    lab.choose("#task", "stack");
    let seed_box = lab.browser.wait_for("#seed", PATIENCE).expect("#seed");
    lab.browser.clear(&seed_box).expect("empty #seed");
    lab.browser.send_keys(&seed_box, &seed).expect("type the seed");
    lab.click("#seed-go");
    lab.wait_text("#step-count", "0", "a reset world has taken no steps");
    lab.wait_text("#state-hash", &initial_hash, "the reset world is the native world of that seed");

    for (i, action) in actions.iter().enumerate() {
        let obs = lab.browser.wait_for("#obs", PATIENCE).expect("#obs");
        let scale = lab.number_attr("#obs", "data-scale");
        let (x, y) = ((action.u as f64 + 0.5) * scale, (action.v as f64 + 0.5) * scale);
        lab.browser.click_at(&obs, x, y).unwrap_or_else(|e| panic!("click {action:?} at ({x}, {y}): {e:#}"));
        lab.wait_text("#step-count", &(i + 1).to_string(), &format!("step {i} ({action:?}) was taken"));
    }
    lab.wait_attr("#goal", "data-goal", "1", "the demonstration reaches the goal");
    lab.wait_text("#state-hash", &episode.final_state_hash, "the browser's world is bit-equal to the native one");
    lab.save_page("02-demo");

    lab.click("#upload");
    let id = lab.wait_attr_set("#upload-status", "data-id", "the upload is stored");
    eprintln!("  uploaded as {id}");
    let list: EpisodeFileList =
        serde_json::from_value(lab.server.get_json("/api/demos")).expect("GET /api/demos is a file list");
    assert!(list.files.iter().any(|f| f.name == id), "GET /api/demos lacks {id}: {list:?}");
    let file: EpisodeFile = serde_json::from_value(lab.server.get_json(&format!("/api/demos/{id}")))
        .expect("GET /api/demos/{id} is a file");
    assert_eq!(file.episodes.len(), 1, "{file:?}");
    let stored: Vec<Action> = file.episodes[0].actions().collect();
    assert_eq!(stored, actions, "the stored demonstration is the oracle's actions");
    assert_eq!(file.episodes[0].seed, episode.seed);
}

/// c. A shipped checkpoint's pick and place Q maps, computed in the
/// browser (screenshots named after `shot`).
fn heatmaps(lab: &Lab, run: &str, shot: &str) {
    // The maps on screen before, if any: the new run's must replace them.
    let before = lab.attr_of("#pick-heat", "data-max");
    lab.choose("#run", run);
    let checkpoints = lab.wait_options("#checkpoint", "the run's checkpoints are listed");
    let chosen = lab.browser.execute("return document.getElementById('checkpoint').value", &[]).expect("read");
    if chosen.as_str().is_none_or(str::is_empty) {
        let first = checkpoints.iter().find(|c| !c.is_empty()).expect("a checkpoint");
        lab.browser.select_value("#checkpoint", first).expect("choose the checkpoint");
    }
    for canvas in ["#pick-heat", "#place-heat"] {
        lab.wait_attr(canvas, "data-state", "ready", "the heatmap is computed");
    }
    if let Some(before) = before {
        let js = "const h = document.getElementById('pick-heat'); \
                  return h.dataset.state === 'ready' && h.dataset.max !== arguments[0];";
        if let Err(e) = lab.browser.wait_until_with(js, &[json!(before)], PATIENCE) {
            panic!("{run}'s heatmaps never replace the previous run's (max {before}): {e:#}");
        }
    }
    for (canvas, heat) in [("#pick-heat", "pick-heat"), ("#place-heat", "place-heat")] {
        let name = format!("{shot}-{heat}");
        let (min, max) = (lab.number_attr(canvas, "data-min"), lab.number_attr(canvas, "data-max"));
        assert!(min < max, "{canvas}: Q is uniform ({min} … {max})");
        lab.assert_canvas_drawn(canvas, &name);
        eprintln!("  {run} {canvas}: Q {min} … {max}, inference {:?} ms", lab.attr_of(canvas, "data-ms"));
    }
    lab.save_page(&format!("{shot}-heatmaps"));
}

/// d. A shipped evaluation episode, jumped to its last step, ends in its
/// recorded state; returns the episode.
fn replay(lab: &Lab) -> Episode {
    let files = lab.wait_options("#episode-file", "the run's episode files are listed");
    let file = files.iter().find(|f| !f.is_empty()).expect("an episode file").clone();
    lab.choose("#episode-file", &file);
    lab.choose("#episode-index", "0");
    let episode = shipped_episode(&file, 0);
    eprintln!("  {file} #0: seed {}, {} steps", episode.seed, episode.steps.len());
    // The episode may still be loading when the button is first clicked;
    // jumping to the end again is harmless, so click until the state shows.
    let deadline = Instant::now() + PATIENCE;
    let js = "return document.getElementById('state-hash')?.textContent.trim() === arguments[0];";
    loop {
        lab.click("#step-end");
        let reached = lab.browser.wait_until_with(js, &[json!(episode.final_state_hash)], Duration::from_secs(5));
        if reached.is_ok() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the replay should end in the recorded state {} but #state-hash reads {:?}: {:#}",
            episode.final_state_hash,
            lab.text_of("#state-hash"),
            reached.expect_err("not reached")
        );
    }
    lab.save_page("04-replay");
    episode
}

/// e. The share link of the replayed state opens that state again (the
/// same world, bit for bit); with the policy loaded, the 3D view and the
/// episode strip (camera image and both heatmaps per state) export as PNGs
/// of the sizes the page says, with something drawn in them.
fn share_and_export(lab: &Lab, episode: &Episode) {
    lab.click("#share");
    let link = lab.wait_attr_value("#share-url", "the share link is shown");
    assert!(link.starts_with(&lab.server.base) && link.contains('#'), "share link {link:?}");
    lab.browser.goto("about:blank").expect("leave the lab");
    lab.browser.goto(&link).expect("open the share link");
    lab.browser.wait_until("return document.body.dataset.ready === '1'", PATIENCE).expect("the app gets ready");
    lab.wait_text("#state-hash", &episode.final_state_hash, "the link opens the replayed state");
    lab.wait_text("#step-count", &episode.steps.len().to_string(), "at its last step");
    // The policy back on, so the strip has its heatmaps.
    lab.choose("#run", RUN);
    lab.wait_options("#checkpoint", "the run's checkpoints are listed");
    lab.wait_attr("#pick-heat", "data-state", "ready", "the heatmap of the shared state is computed");
    // Downloads are anchors clicked with a data: URL; keep them instead.
    let hook = "window.__downloads = []; HTMLAnchorElement.prototype.click = function () { \
                window.__downloads.push({ href: this.href, name: this.download }); };";
    lab.browser.execute(hook, &[]).expect("hook the downloads");
    lab.click("#export-view");
    lab.click("#export-strip");
    lab.browser.wait_until("return window.__downloads.length === 2", PATIENCE).expect("two files are saved");
    let files = lab.browser.execute("return window.__downloads", &[]).expect("read the downloads");
    let strip_size = lab.wait_attr_set("#export-strip", "data-size", "the strip says its size");
    for (file, (prefix, size)) in
        files.as_array().expect("a list").iter().zip([("dqrm-view-", None), ("dqrm-strip-", Some(strip_size))])
    {
        let name = file["name"].as_str().expect("a file name");
        let href = file["href"].as_str().expect("a data URL");
        let png = base64_decode(href.strip_prefix("data:image/png;base64,").expect("a PNG data URL")).expect("base64");
        let stats = png_stats(&png).unwrap_or_else(|e| panic!("{name} is not a PNG: {e:#}"));
        assert!(name.starts_with(prefix) && name.ends_with(".png"), "{name}");
        assert!(stats.is_varied(MIN_COLOURS), "{name} is blank: {stats:?}");
        if let Some(size) = size {
            assert_eq!(format!("{}x{}", stats.width, stats.height), size, "{name}");
        }
        lab.save(name.trim_end_matches(".png"), &png);
        eprintln!("  {name}: {}x{}, {} colours", stats.width, stats.height, stats.distinct_colours);
    }
}

/// f. `trainer train --serve` bound beyond loopback with a token: the lab
/// opened once with `?token=` keeps it out of the address, reads with it
/// (reads need it there), and its curves gain points while the run trains;
/// a run folder made after the page loaded is listed on ↻.
fn live_training(lab: &Lab) {
    const TOKEN: &str = "e2e-secret";
    let dir = lab_dir("dqrm-browser-live");
    #[rustfmt::skip]
    let args = [
        "train", "--recipe", "cpu-base", "--serve", "--bind", "0.0.0.0:0", "--token", TOKEN, "--task", "stack", "--variant", "dqrm",
        "--base", "4", "--batch-size", "8", "--batch-steps", "2000", "--eval-every", "5", "--eval-episodes", "2",
    ];
    let training = Served::run(&dir, &web_dist(), &args);
    let unauthorised = ureq::get(&training.url("/api/runs")).call();
    assert!(matches!(unauthorised, Err(ureq::Error::StatusCode(401))), "reads need the token: {unauthorised:?}");
    lab.browser.goto(&training.url(&format!("/?token={TOKEN}"))).expect("open the training lab");
    lab.browser.wait_until("return document.body.dataset.ready === '1'", PATIENCE).expect("the app gets ready");
    let url = lab.browser.current_url().expect("the address");
    assert!(!url.contains(TOKEN), "the token stays out of the address bar: {url}");
    // The lab lists the shipped runs too; this one is the run the trainer
    // says it made, listed from the moment the server listens.
    let stderr = training.stderr();
    let path = stderr.lines().find_map(|l| l.strip_prefix("run: ")).unwrap_or_else(|| panic!("no run in {stderr}"));
    let run = Path::new(path).file_name().and_then(|n| n.to_str()).expect("a run folder name").to_string();
    let runs = lab.wait_options("#run", "the training run is listed");
    assert!(runs.contains(&run), "the lab lists {runs:?}, not the training run {run}");
    lab.choose("#run", &run);
    let first: usize =
        lab.wait_attr_set("#chart-loss", "data-points", "the loss curve is drawn").parse().expect("a count");
    let js = "return Number(document.getElementById('chart-loss').dataset.points) > arguments[0];";
    if let Err(e) = lab.browser.wait_until_with(js, &[json!(first)], PATIENCE) {
        panic!("the loss curve stays at {first} points while the run trains: {e:#}\n{}", training.stderr());
    }
    eprintln!("  {run}: the loss curve grew from {first} to {:?} points", lab.attr_of("#chart-loss", "data-points"));
    lab.save_page("06-live-curves");
    // A run folder that appears after the page loaded is listed on ↻.
    let copied = "stack__dqrm__1__copied";
    copy_dir(&workspace_root().join("static/runs").join(RUN), &dir.join("runs").join(copied));
    lab.click("#runs-refresh");
    lab.choose("#run", copied);
    // Leave the page before the server goes, so its stream closes cleanly.
    lab.browser.goto("about:blank").expect("leave the training lab");
    drop(training);
    let _ = std::fs::remove_dir_all(&dir);
}

/// g. The built app served as plain files (as `trunk serve` alone does):
/// the page says there is no server, lists the shipped runs from the
/// bundled index, computes a shipped checkpoint's heatmaps, draws its
/// curves, replays its episode to the recorded state, and will not upload.
/// The one error it may log is the run list's request that found no
/// server.
fn no_server(lab: &Lab) {
    let site = StaticSite::start(&web_dist());
    lab.browser.goto(&site.url("/")).expect("open the page with no server");
    lab.browser.wait_until("return document.body.dataset.ready === '1'", PATIENCE).expect("the app gets ready");
    let js = "return document.getElementById('status').textContent.startsWith('no lab server');";
    if let Err(e) = lab.browser.wait_until(js, PATIENCE) {
        panic!("the page should say it has no server, but #status reads {:?}: {e:#}", lab.text_of("#status"));
    }
    let runs = lab.wait_options("#run", "the shipped runs are listed");
    for shipped in [RUN, KITTING_RUN] {
        assert!(runs.iter().any(|r| r == shipped), "{shipped} is not offered: {runs:?}");
    }
    heatmaps(lab, RUN, "07");
    let js = "return Number(document.getElementById('chart-success').dataset.points) > 0;";
    lab.browser.wait_until(js, PATIENCE).expect("the shipped run's success curve is drawn from its metrics.jsonl");
    replay(lab);
    lab.click("#step-end");
    let disabled = lab.browser.execute("return document.getElementById('upload').disabled", &[]).expect("read");
    assert_eq!(disabled, json!(true), "with no server the upload button is disabled");
    lab.save_page("07-no-server");
    // The kitting policy (leaky ReLUs, places by the block) computes too,
    // in a live kitting scene.
    lab.choose("#task", "kitting");
    heatmaps(lab, KITTING_RUN, "07-kitting");
    let link = lab.wait_attr_value("#share-url", "the share link is shown");
    assert!(link.contains("task=kitting") && link.contains("place=block"), "the scene is the policy's: {link}");
    let errors = lab.browser.console_errors().expect("read the console");
    let unexpected: Vec<_> = errors.iter().filter(|e| !(e.contains("/api/runs") && e.contains("502"))).collect();
    assert!(unexpected.is_empty(), "with no server the page logged errors beyond its one probe: {unexpected:#?}");
    lab.browser.goto("about:blank").expect("leave the page");
}

/// Episode `index` of the shipped run's episode file `name` (with or
/// without `.jsonl`).
fn shipped_episode(name: &str, index: usize) -> Episode {
    let file = if name.ends_with(".jsonl") { name.to_string() } else { format!("{name}.jsonl") };
    let path = workspace_root().join("static/runs").join(RUN).join("episodes").join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut episodes = parse_jsonl(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(index < episodes.len(), "{} has {} episodes", path.display(), episodes.len());
    episodes.swap_remove(index)
}
