//! The lab in a real browser: the built web app (`web/dist`) served by the
//! real `trainer serve` over the shipped runs, driven by a headless
//! Chromium through WebDriver. One browser session walks through the
//! scenarios in order: the page loads and draws its scene; a person
//! authors a whole stacking demonstration by clicking the camera image,
//! the browser's world ends bit-equal to the native one and the upload is
//! stored; the Q heatmaps of a shipped checkpoint show; a shipped episode
//! replays to its recorded final state. Each scenario leaves a screenshot
//! in `target/e2e/`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dqrm_e2e::lab::{lab_dir, target_dir, web_dist, Served};
use dqrm_e2e::webdriver::{png_stats, Browser, PngStats};
use dqrm_e2e::workspace_root;
use dqrm_shared::api::{EpisodeFile, EpisodeFileList};
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Action, Env, EnvConfig};
use dqrm_shared::episode::{format_hash, parse_jsonl, rollout, Episode, Source};
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::{OracleOrder, TaskKind};
use serde_json::json;

/// The longest any one thing the page does may take (loading, a step, an
/// inference); the waits poll, so a fast machine never sleeps it out. The
/// CI machine has two slow cores and renders WebGL in software.
const PATIENCE: Duration = Duration::from_secs(60);
/// The shipped run whose checkpoint and episodes the page shows.
const RUN: &str = "stack__dqrm__0__default";
/// Fewer colours than this in a canvas's screenshot means it is blank.
const MIN_COLOURS: usize = 16;

// ---------------------------------------------------------------------------
// The lab: server, browser, artefacts.

/// Where the screenshots go.
fn artefacts_dir() -> PathBuf {
    let dir = target_dir().join("e2e");
    std::fs::create_dir_all(&dir).expect("create target/e2e");
    dir
}

/// The server, the browser on its page and the screenshot folder. When a
/// scenario panics, dropping it saves `failure.png` and prints what the
/// page and the server said.
struct Lab {
    browser: Browser,
    server: Served,
    artefacts: PathBuf,
    dir: PathBuf,
}

impl Lab {
    fn start() -> Self {
        let web = web_dist();
        let dir = lab_dir("dqrm-browser");
        let server = Served::start(&dir, &web);
        let browser = Browser::start().expect("a headless Chromium under chromedriver");
        Self { browser, server, artefacts: artefacts_dir(), dir }
    }

    /// Saves a screenshot of the viewport as `target/e2e/<name>.png`.
    fn save_page(&self, name: &str) {
        let png = self.browser.screenshot().expect("a page screenshot");
        self.save(name, &png);
    }

    fn save(&self, name: &str, png: &[u8]) {
        let path = self.artefacts.join(format!("{name}.png"));
        std::fs::write(&path, png).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
    }

    /// Screenshots the canvas `css`, saves it as `<name>.png`, and asserts
    /// it shows something.
    fn assert_canvas_drawn(&self, css: &str, name: &str) -> PngStats {
        let canvas = self.browser.find(css).expect("the canvas");
        let png = self.browser.screenshot_element(&canvas).expect("an element screenshot");
        self.save(name, &png);
        let stats = png_stats(&png).expect("the screenshot is a PNG");
        assert!(stats.is_varied(MIN_COLOURS), "{css} looks blank (see target/e2e/{name}.png): {stats:?}");
        stats
    }

    /// The trimmed `textContent` of `css` (`None` when there is no such
    /// element).
    fn text_of(&self, css: &str) -> Option<String> {
        let js = "const el = document.querySelector(arguments[0]); return el ? el.textContent.trim() : null;";
        self.browser.execute(js, &[json!(css)]).expect("read text").as_str().map(str::to_string)
    }

    /// The attribute `name` of `css` (`None` when either is missing).
    fn attr_of(&self, css: &str, name: &str) -> Option<String> {
        let js = "const el = document.querySelector(arguments[0]); return el ? el.getAttribute(arguments[1]) : null;";
        self.browser.execute(js, &[json!(css), json!(name)]).expect("read attribute").as_str().map(str::to_string)
    }

    /// Waits until the trimmed text of `css` is `want`.
    fn wait_text(&self, css: &str, want: &str, why: &str) {
        let js =
            "const el = document.querySelector(arguments[0]); return !!el && el.textContent.trim() === arguments[1];";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(want)], PATIENCE) {
            panic!("{why}: {css} should read {want:?} but reads {:?}: {e:#}", self.text_of(css));
        }
    }

    /// Waits until the attribute `name` of `css` is `want`.
    fn wait_attr(&self, css: &str, name: &str, want: &str, why: &str) {
        let js = "const el = document.querySelector(arguments[0]); return !!el && el.getAttribute(arguments[1]) === arguments[2];";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(name), json!(want)], PATIENCE) {
            panic!("{why}: {css}'s {name} should be {want:?} but is {:?}: {e:#}", self.attr_of(css, name));
        }
    }

    /// Waits until the attribute `name` of `css` is there and not empty,
    /// and returns it.
    fn wait_attr_set(&self, css: &str, name: &str, why: &str) -> String {
        let js = "const el = document.querySelector(arguments[0]); return !!el && !!el.getAttribute(arguments[1]);";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(name)], PATIENCE) {
            panic!("{why}: {css} has no {name}: {e:#}");
        }
        self.attr_of(css, name).expect("the attribute is set")
    }

    /// The values of the options of the `<select>` `css`.
    fn options(&self, css: &str) -> Vec<String> {
        let js =
            "const el = document.querySelector(arguments[0]); return el ? Array.from(el.options, o => o.value) : [];";
        let value = self.browser.execute(js, &[json!(css)]).expect("read options");
        serde_json::from_value(value).expect("a list of strings")
    }

    /// Waits until the `<select>` `css` offers a non-empty value, and
    /// returns its options.
    fn wait_options(&self, css: &str, why: &str) -> Vec<String> {
        let js = "const el = document.querySelector(arguments[0]); return !!el && Array.from(el.options).some(o => o.value !== '');";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css)], PATIENCE) {
            panic!("{why}: {css} offers nothing: {e:#}");
        }
        self.options(css)
    }

    /// Chooses `value` in the `<select>` `css` once it offers it.
    fn choose(&self, css: &str, value: &str) {
        let js = "const el = document.querySelector(arguments[0]); return !!el && Array.from(el.options).some(o => o.value === arguments[1]);";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(value)], PATIENCE) {
            panic!("{css} never offers {value:?}, only {:?}: {e:#}", self.options(css));
        }
        self.browser.select_value(css, value).expect("choose the option");
    }

    /// Clicks the element `css`.
    fn click(&self, css: &str) {
        let element = self.browser.wait_for(css, PATIENCE).expect("the element is there");
        self.browser.click(&element).unwrap_or_else(|e| panic!("click {css}: {e:#}"));
    }

    /// The number in the attribute `name` of `css`.
    fn number_attr(&self, css: &str, name: &str) -> f64 {
        let text = self.attr_of(css, name).unwrap_or_else(|| panic!("{css} has no {name}"));
        text.trim().parse().unwrap_or_else(|e| panic!("{css}'s {name} is {text:?}, not a number: {e}"))
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        if std::thread::panicking() {
            if let Ok(png) = self.browser.screenshot() {
                let _ = std::fs::write(self.artefacts.join("failure.png"), png);
            }
            let error = self.browser.execute("return document.getElementById('error')?.textContent ?? null", &[]);
            eprintln!("#error on the page: {error:?}");
            eprintln!("browser console: {:#?}", self.browser.console().unwrap_or_default());
            eprintln!("trainer stderr:\n{}", self.server.stderr());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Runs a scenario and says how long it took.
fn timed(name: &str, scenario: impl FnOnce()) {
    let started = Instant::now();
    eprintln!("{name}…");
    scenario();
    eprintln!("{name}: {:.1?}", started.elapsed());
}

// ---------------------------------------------------------------------------
// The scenarios.

#[test]
fn the_lab_loads_authors_and_uploads_a_demo_shows_heatmaps_and_replays_in_a_browser() {
    let started = Instant::now();
    let lab = Lab::start();
    eprintln!("server and browser started in {:.1?}", started.elapsed());
    timed("a. the page loads", || page_loads(&lab));
    timed("b. a stacking demonstration by clicks", || author_and_upload_a_demo(&lab));
    timed("c. heatmaps", || heatmaps(&lab));
    timed("d. replay", || replay(&lab));
    eprintln!("console errors: {:#?}", lab.browser.console_errors().unwrap_or_default());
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

/// The world the lab's authoring panel simulates: stacking at the small
/// camera resolution.
fn authoring_config() -> EnvConfig {
    EnvConfig::paper(TaskKind::Stack).with_resolution(Resolution::SMALL)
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
            let mut oracle = (TaskKind::Stack.spec().oracle)(OracleOrder::Fixed, seed);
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

/// c. The shipped checkpoint's pick and place Q maps, computed in the
/// browser.
fn heatmaps(lab: &Lab) {
    lab.choose("#run", RUN);
    let checkpoints = lab.wait_options("#checkpoint", "the run's checkpoints are listed");
    let chosen = lab.browser.execute("return document.getElementById('checkpoint').value", &[]).expect("read");
    if chosen.as_str().is_none_or(str::is_empty) {
        let first = checkpoints.iter().find(|c| !c.is_empty()).expect("a checkpoint");
        lab.browser.select_value("#checkpoint", first).expect("choose the checkpoint");
    }
    for canvas in ["#pick-heat", "#place-heat"] {
        lab.wait_attr(canvas, "data-state", "ready", "the heatmap is computed");
    }
    for (canvas, name) in [("#pick-heat", "03-pick-heat"), ("#place-heat", "03-place-heat")] {
        let (min, max) = (lab.number_attr(canvas, "data-min"), lab.number_attr(canvas, "data-max"));
        assert!(min < max, "{canvas}: Q is uniform ({min} … {max})");
        lab.assert_canvas_drawn(canvas, name);
        eprintln!("  {canvas}: Q {min} … {max}, inference {:?} ms", lab.attr_of(canvas, "data-ms"));
    }
    lab.save_page("03-heatmaps");
}

/// d. A shipped evaluation episode, jumped to its last step, ends in its
/// recorded state.
fn replay(lab: &Lab) {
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
