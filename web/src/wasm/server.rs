//! What the page gets from the lab server: runs, their checkpoints (loaded
//! into the worker as the app's policy), evaluation episodes (replayed),
//! training curves (fetched, then streamed), and the person's
//! demonstrations (listed, uploaded). Every answer lands in the app (its
//! [`crate::catalog::Catalog`] mostly) and marks what it changed; nothing
//! here draws.

use std::future::Future;

use dqrm_shared::api::run_files::{CHECKPOINTS_DIR, EPISODES_DIR, METRICS_FILE, RM_FILE};
use dqrm_shared::api::{
    CheckpointList, DemoCreated, EpisodeFile, EpisodeFileList, MetricsPage, RunDetail, RunList, ShippedRun,
    ShippedRuns, SHIPPED_DIR, SHIPPED_INDEX,
};
use dqrm_shared::episode::parse_jsonl;
use dqrm_shared::metrics::{parse_complete_lines, MetricRecord};
use dqrm_shared::net::checkpoint::{CheckpointMeta, META_FILE, WEIGHTS_FILE};
use dqrm_shared::rm::RewardMachine;
use wasm_bindgen::closure::Closure;
use wasm_bindgen::JsCast;
use web_sys::MessageEvent;

use super::dom;
use super::io::{get_bytes, get_json, get_text, post_json, seg, with_token};
use super::state::{Lab, Shared};
use crate::app::{LoadedPolicy, Mode};
use crate::catalog::{Server, Upload};
use crate::dirty::Dirty;

/// The most demonstrations fetched at start to build the person's RM.
const MAX_DEMOS_FETCHED: usize = 50;

/// Runs `job` off the handler; its error goes to the banner.
fn spawn(job: impl Future<Output = Result<(), String>> + 'static) {
    wasm_bindgen_futures::spawn_local(async move {
        if let Err(e) = job.await {
            dom::show_error(&e);
        }
    });
}

fn text<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The runs and the demonstrations, at start; with no server, the runs
/// shipped with the page.
pub async fn load_lists(lab: &Shared) {
    let error = match load_runs(lab).await {
        Ok(()) => {
            if let Err(e) = load_demos(lab).await {
                dom::show_error(&e);
            }
            return;
        }
        Err(e) => e,
    };
    let index = format!("{SHIPPED_DIR}/{SHIPPED_INDEX}");
    match get_text(&index).await.map_err(text).and_then(|t| ShippedRuns::from_json(&t)) {
        Ok(shipped) => lab.change(Dirty::LISTS, |app| app.catalog.set_shipped(shipped)),
        Err(e) => {
            lab.change(Dirty::LISTS, |app| app.catalog.server = Server::Offline);
            dom::show_error(&format!("{error}; and no shipped runs: {e}"));
        }
    }
}

/// The server's run list again, keeping what is selected: runs started
/// since the page loaded appear, and a chosen run since deleted is
/// unchosen, its curves' stream closed (with no server, there is none to
/// ask).
pub fn refresh_runs(lab: &Shared) {
    if !lab.app.borrow().catalog.server.is_connected() {
        return;
    }
    let lab = lab.clone();
    spawn(async move {
        load_runs(&lab).await?;
        if lab.app.borrow().catalog.run.is_empty() {
            if let Some(old) = lab.stream.borrow_mut().take() {
                old.close();
            }
        }
        Ok(())
    });
}

/// The server's run list into the catalog (the page connected).
async fn load_runs(lab: &Shared) -> Result<(), String> {
    let list = get_json::<RunList>("/api/runs").await.map_err(text)?;
    // CHARTS too: a chosen run gone from the list is unchosen, its curves cleared.
    lab.change(Dirty::LISTS | Dirty::CHARTS, |app| app.catalog.set_runs(list));
    Ok(())
}

/// Whether the page works without a server, from the bundled runs.
fn shipped(lab: &Lab) -> bool {
    lab.app.borrow().catalog.shipped.is_some()
}

/// The bundled run `run`'s index entry (without a server).
fn shipped_run(lab: &Lab, run: &str) -> Result<ShippedRun, String> {
    let app = lab.app.borrow();
    let index = app.catalog.shipped.as_ref().ok_or("the page has a server; it lists no shipped runs")?;
    index.run(run).cloned().ok_or_else(|| format!("no shipped run named {run:?}"))
}

/// A run's checkpoints and episode files: from the server, or the index.
async fn run_lists(lab: &Lab, run: &str) -> Result<(CheckpointList, EpisodeFileList), String> {
    if shipped(lab) {
        let r = shipped_run(lab, run)?;
        return Ok((r.checkpoints, r.episodes));
    }
    let list = get_json(&format!("/api/runs/{}/checkpoints", seg(run))).await.map_err(text)?;
    let files = get_json(&format!("/api/runs/{}/episodes", seg(run))).await.map_err(text)?;
    Ok((list, files))
}

/// `#run` changed: its checkpoints (the latest loads), its episode files,
/// its training curves.
pub fn select_run(lab: &Shared) {
    let run = dom::select("run").value();
    if let Some(old) = lab.stream.borrow_mut().take() {
        old.close();
    }
    lab.change(Dirty::LISTS | Dirty::CHARTS, |app| app.catalog.select_run(run.clone()));
    if run.is_empty() {
        return;
    }
    let lab = lab.clone();
    spawn(async move {
        let (list, files) = run_lists(&lab, &run).await?;
        let checkpoint = lab.change(Dirty::LISTS, |app| {
            let catalog = &mut app.catalog;
            (catalog.run == run).then(|| {
                catalog.set_checkpoints(list);
                catalog.episode_files = files.files;
                catalog.checkpoint.clone()
            })
        });
        let Some(checkpoint) = checkpoint else { return Ok(()) };
        load_metrics(&lab, &run).await?;
        load_checkpoint(&lab, run, checkpoint).await
    });
}

/// `#checkpoint` changed.
pub fn select_checkpoint(lab: &Shared) {
    let name = dom::select("checkpoint").value();
    let run = lab.change(Dirty::LISTS, |app| {
        app.catalog.checkpoint = name.clone();
        app.catalog.run.clone()
    });
    let lab = lab.clone();
    spawn(async move { load_checkpoint(&lab, run, name).await });
}

/// The checkpoint's policy: its description, the parts a version 1
/// description lacks (the run's RM and `mask_invalid`), its weights loaded
/// into the worker.
async fn load_checkpoint(lab: &Lab, run: String, name: String) -> Result<(), String> {
    if run.is_empty() || name.is_empty() {
        return Ok(());
    }
    let Some(infer) = lab.infer.as_ref() else { return Err("the inference worker is not running".into()) };
    let index = shipped(lab).then(|| shipped_run(lab, &run)).transpose()?;
    let base = match &index {
        Some(_) => ShippedRuns::path(&run, &format!("{CHECKPOINTS_DIR}/{name}")),
        None => format!("/api/runs/{}/checkpoints/{}", seg(&run), seg(&name)),
    };
    let meta_json = get_text(&format!("{base}/{META_FILE}")).await.map_err(text)?;
    let what = format!("checkpoint {run}/{name}");
    let incompatible = |e: String| format!("{what} is incompatible with this build: {e}");
    let meta = CheckpointMeta::from_json(&meta_json).map_err(|e| incompatible(e.to_string()))?;
    let older = if meta.is_complete() {
        None
    } else {
        let (rm_json, detail) = match index {
            Some(r) => (get_text(&ShippedRuns::path(&run, RM_FILE)).await.map_err(text)?, r.detail),
            None => {
                let rm_json = get_text(&format!("/api/runs/{}/rm", seg(&run))).await.map_err(text)?;
                let detail: RunDetail = get_json(&format!("/api/runs/{}", seg(&run))).await.map_err(text)?;
                (rm_json, detail)
            }
        };
        let rm = RewardMachine::from_json(&rm_json).map_err(|e| incompatible(e.to_string()))?;
        let mask_invalid = detail.config.get("mask_invalid").and_then(|v| v.as_bool()).unwrap_or(false);
        Some((rm, mask_invalid))
    };
    let spec = meta.policy(older).map_err(|e| incompatible(e.to_string()))?;
    let weights = get_bytes(&format!("{base}/{WEIGHTS_FILE}")).await.map_err(text)?;
    let policy = LoadedPolicy { run, checkpoint: name, spec };
    infer.load(&policy.key(), &meta_json, &weights).await.map_err(incompatible)?;
    lab.update(move |app, _| {
        // A later choice wins over a slower load.
        if (app.catalog.run.as_str(), app.catalog.checkpoint.as_str()) == (&policy.run, &policy.checkpoint) {
            app.set_policy(policy);
        }
        Ok(())
    });
    Ok(())
}

/// `#episode-file` changed: its episodes, the selected one replayed.
pub fn select_episode_file(lab: &Shared) {
    let name = dom::select("episode-file").value();
    let run = lab.change(Dirty::LISTS, |app| {
        app.catalog.episode_file = name.clone();
        app.catalog.run.clone()
    });
    if run.is_empty() || name.is_empty() {
        return;
    }
    let lab = lab.clone();
    spawn(async move {
        let file = episode_file(&lab, &run, &name).await?;
        let current = lab.change(Dirty::LISTS, |app| {
            let catalog = &mut app.catalog;
            let current = (catalog.run.as_str(), catalog.episode_file.as_str()) == (&run, &name);
            if current {
                catalog.set_episodes(file.episodes);
            }
            current
        });
        if current {
            open_episode(&lab);
        }
        Ok(())
    });
}

/// A run's episode file: from the server, or the bundled file itself.
async fn episode_file(lab: &Lab, run: &str, name: &str) -> Result<EpisodeFile, String> {
    if !shipped(lab) {
        return get_json(&format!("/api/runs/{}/episodes/{}", seg(run), seg(name))).await.map_err(text);
    }
    let path = ShippedRuns::path(run, &format!("{EPISODES_DIR}/{name}.jsonl"));
    let text = get_text(&path).await.map_err(text)?;
    let episodes = parse_jsonl(&text).map_err(|e| format!("{path}: {e}"))?;
    Ok(EpisodeFile { name: name.to_string(), episodes })
}

/// `#episode-index` changed.
pub fn select_episode(lab: &Shared) {
    match dom::select("episode-index").value().parse() {
        Ok(i) => {
            lab.change(Dirty::LISTS, |app| app.catalog.episode_index = Some(i));
            open_episode(lab);
        }
        Err(_) => dom::show_error("choose an episode"),
    }
}

/// Replays the selected episode.
fn open_episode(lab: &Lab) {
    lab.update(|app, _| {
        let catalog = &app.catalog;
        let (episode, index) = match (catalog.episode(), catalog.episode_index) {
            (Some(e), Some(i)) => (e.clone(), i),
            _ => return Err("no such episode in the file".into()),
        };
        let mode = Mode::Replay { run: catalog.run.clone(), file: catalog.episode_file.clone(), index };
        app.open_replay(mode, &episode).map_err(|e| format!("the episode does not replay: {e}"))
    });
}

/// A bundled run's whole `metrics.jsonl` (it no longer grows).
async fn load_shipped_metrics(lab: &Shared, run: &str) -> Result<(), String> {
    let path = ShippedRuns::path(run, METRICS_FILE);
    let text = get_text(&path).await.map_err(text)?;
    let records = parse_complete_lines(&text);
    lab.change(Dirty::CHARTS, |app| {
        if app.catalog.run == run {
            records.iter().for_each(|r| app.catalog.curves.add(r));
        }
    });
    Ok(())
}

/// Every record so far, then the live stream from there (the records of a
/// bundled run, without a server).
async fn load_metrics(lab: &Shared, run: &str) -> Result<(), String> {
    if shipped(lab) {
        return load_shipped_metrics(lab, run).await;
    }
    let mut since = 0;
    loop {
        let page: MetricsPage =
            get_json(&format!("/api/runs/{}/metrics?since={since}", seg(run))).await.map_err(text)?;
        let current = lab.change(Dirty::CHARTS, |app| {
            let current = app.catalog.run == run;
            if current {
                page.records.iter().for_each(|r| app.catalog.curves.add(r));
            }
            current
        });
        since = page.next;
        if !current {
            return Ok(());
        }
        if !page.more {
            break;
        }
    }
    let url = format!("/api/runs/{}/metrics/stream?since={since}", seg(run));
    let source = web_sys::EventSource::new(&with_token(&url)).map_err(|e| dom::js_error(&e))?;
    let (l, run) = (lab.clone(), run.to_string());
    let onmessage = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
        let Some(record) = e.data().as_string().and_then(|s| MetricRecord::from_json_line(&s).ok()) else { return };
        l.change(Dirty::CHARTS, |app| {
            if app.catalog.run == run {
                app.catalog.curves.add(&record);
            }
        });
    });
    source.set_onmessage(Some(onmessage.as_ref().unchecked_ref()));
    onmessage.forget();
    if let Some(old) = lab.stream.borrow_mut().replace(source) {
        old.close();
    }
    Ok(())
}

/// The demonstrations on the server: listed, and the most recent fetched
/// so the RM view can be built from them.
async fn load_demos(lab: &Lab) -> Result<(), String> {
    let list: EpisodeFileList = get_json("/api/demos").await.map_err(text)?;
    let mut fetched = vec![];
    for f in list.files.iter().rev().take(MAX_DEMOS_FETCHED) {
        if let Ok(file) = get_json::<EpisodeFile>(&format!("/api/demos/{}", seg(&f.name))).await {
            fetched.extend(file.episodes);
        }
    }
    lab.change(Dirty::DEMOS, |app| {
        app.catalog.demo_files = list.files;
        fetched.into_iter().for_each(|e| app.add_demo(e));
    });
    Ok(())
}

/// `#upload`: the finished live scene as a demonstration.
pub fn upload(lab: &Shared) {
    let lab = lab.clone();
    spawn(async move {
        if !lab.app.borrow().catalog.server.is_connected() {
            return Err("no lab server stores demonstrations here: start one with `bash scripts/lab.sh`".into());
        }
        let body =
            lab.app.borrow().upload().ok_or("reach the goal first: only successful episodes are demonstrations")?;
        lab.change(Dirty::LISTS, |app| app.catalog.upload = Upload::Sending);
        let created: Result<DemoCreated, _> = post_json("/api/demos", &body).await;
        let created = created.map_err(|e| {
            lab.change(Dirty::LISTS, |app| app.catalog.upload = Upload::None);
            format!("the server refused the demonstration: {e}")
        })?;
        lab.change(Dirty::LISTS | Dirty::STATE | Dirty::DEMOS, |app| {
            app.catalog.upload = Upload::Stored(created);
            app.keep_demo()
        })?;
        load_demos(&lab).await
    });
}
