//! What the page gets from the lab server: runs, their checkpoints (loaded
//! into the worker), evaluation episodes (replayed), training curves
//! (fetched, then streamed), and the person's demonstrations (listed,
//! uploaded).

use dqrm_shared::api::{CheckpointList, DemoCreated, EpisodeFile, EpisodeFileList, MetricsPage, RunDetail, RunList};
use dqrm_shared::net::checkpoint::{CheckpointMeta, META_FILE, WEIGHTS_FILE};
use dqrm_shared::rm::RewardMachine;
use wasm_bindgen::closure::Closure;
use wasm_bindgen::JsCast;
use web_sys::{Event, MessageEvent};

use super::dom;
use super::io::{get_bytes, get_json, get_text, post_json, seg};
use super::lab::{refresh, update, Shared};
use crate::app::{Mode, Policy};

/// The most demonstrations fetched at start to build the person's RM.
const MAX_DEMOS_FETCHED: usize = 50;

pub fn wire(lab: &Shared) {
    let l = lab.clone();
    dom::on_id::<Event>("run", "change", move |_| {
        let l = l.clone();
        wasm_bindgen_futures::spawn_local(async move { report(select_run(&l).await) });
    });
    let l = lab.clone();
    dom::on_id::<Event>("checkpoint", "change", move |_| {
        let l = l.clone();
        wasm_bindgen_futures::spawn_local(async move { report(load_checkpoint(&l).await) });
    });
    let l = lab.clone();
    dom::on_id::<Event>("episode-file", "change", move |_| {
        let l = l.clone();
        wasm_bindgen_futures::spawn_local(async move { report(load_episode_file(&l).await) });
    });
    let l = lab.clone();
    dom::on_id::<Event>("episode-index", "change", move |_| report(open_episode(&l)));
    let l = lab.clone();
    dom::on_click_async("upload", move || {
        let l = l.clone();
        async move { upload(&l).await }
    });
}

fn report(result: Result<(), String>) {
    if let Err(e) = result {
        dom::show_error(&e);
    }
}

/// The runs and the demonstrations, at start.
pub async fn load_lists(lab: &Shared) {
    match get_json::<RunList>("/api/runs").await {
        Ok(list) => {
            let mut options = vec![(String::new(), "—".to_string())];
            options.extend(list.runs.iter().map(|r| {
                (
                    r.name.clone(),
                    format!("{} ({}, {} batch steps)", r.name, r.variant, r.latest_batch_steps.unwrap_or(0)),
                )
            }));
            dom::set_options("run", &options);
            *lab.runs.borrow_mut() = list.runs;
            dom::set_text("status", "connected to the lab server");
        }
        Err(e) => {
            dom::set_text("status", "offline: demonstrations only");
            dom::show_error(&e.to_string());
        }
    }
    report(load_demos(lab).await);
}

/// Selecting a run: its checkpoints (the latest loads), its episode files,
/// its training curves.
async fn select_run(lab: &Shared) -> Result<(), String> {
    let run = dom::select("run").value();
    if let Some(old) = lab.stream.borrow_mut().take() {
        old.close();
    }
    if run.is_empty() {
        return Ok(());
    }
    let list: CheckpointList =
        get_json(&format!("/api/runs/{}/checkpoints", seg(&run))).await.map_err(|e| e.to_string())?;
    let options: Vec<_> = list
        .checkpoints
        .iter()
        .rev()
        .map(|c| (c.name.clone(), format!("{} ({} episodes)", c.name, c.episodes)))
        .collect();
    dom::set_options("checkpoint", &options);
    if let Some(latest) = list.latest.or_else(|| list.checkpoints.last().map(|c| c.name.clone())) {
        dom::select("checkpoint").set_value(&latest);
    }
    let files: EpisodeFileList =
        get_json(&format!("/api/runs/{}/episodes", seg(&run))).await.map_err(|e| e.to_string())?;
    let mut options = vec![(String::new(), "—".to_string())];
    options.extend(
        files.files.iter().map(|f| (f.name.clone(), format!("{} ({}/{} succeeded)", f.name, f.successes, f.episodes))),
    );
    dom::set_options("episode-file", &options);
    load_metrics(lab, &run).await?;
    load_checkpoint(lab).await
}

/// Loads the selected checkpoint into the worker, with its run's RM.
async fn load_checkpoint(lab: &Shared) -> Result<(), String> {
    let (run, name) = (dom::select("run").value(), dom::select("checkpoint").value());
    if run.is_empty() || name.is_empty() {
        return Ok(());
    }
    let Some(infer) = lab.infer.as_ref() else { return Err("the inference worker is not running".into()) };
    let base = format!("/api/runs/{}/checkpoints/{}", seg(&run), seg(&name));
    let meta_json = get_text(&format!("{base}/{META_FILE}")).await.map_err(|e| e.to_string())?;
    let incompatible = |e: String| format!("checkpoint {run}/{name} is incompatible with this build: {e}");
    let meta = CheckpointMeta::from_json(&meta_json).map_err(|e| incompatible(e.to_string()))?;
    let weights = get_bytes(&format!("{base}/{WEIGHTS_FILE}")).await.map_err(|e| e.to_string())?;
    let rm_json = get_text(&format!("/api/runs/{}/rm", seg(&run))).await.map_err(|e| e.to_string())?;
    let rm = RewardMachine::from_json(&rm_json).map_err(|e| incompatible(e.to_string()))?;
    let detail: RunDetail = get_json(&format!("/api/runs/{}", seg(&run))).await.map_err(|e| e.to_string())?;
    let mask_invalid = detail.config.get("mask_invalid").and_then(|v| v.as_bool()).unwrap_or(false);
    dom::set_attr("pick-heat", "data-state", "loading");
    let key = format!("{run}/{name}");
    infer.load(&key, &meta_json, &weights).await.map_err(incompatible)?;
    *lab.policy_key.borrow_mut() = key;
    update(lab, move |app, _| {
        let policy = Policy { run, checkpoint: name, meta, rm, mask_invalid };
        if policy.mismatch(app.timeline.config()).is_some() && app.is_live() {
            // Show the policy a scene it knows: its task at its resolution.
            let seed = app.timeline.seed();
            app.go_live(policy.meta.task, policy.meta.input.resolution, seed);
        }
        app.heat = None;
        app.policy = Some(policy);
        Ok(())
    });
    Ok(())
}

async fn load_episode_file(lab: &Shared) -> Result<(), String> {
    let (run, name) = (dom::select("run").value(), dom::select("episode-file").value());
    if run.is_empty() || name.is_empty() {
        return Ok(());
    }
    let file: EpisodeFile =
        get_json(&format!("/api/runs/{}/episodes/{}", seg(&run), seg(&name))).await.map_err(|e| e.to_string())?;
    let options: Vec<_> = file
        .episodes
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let outcome = if e.success { "success" } else { "failure" };
            (i.to_string(), format!("#{i} seed {} · {outcome} in {} steps", e.seed, e.steps.len()))
        })
        .collect();
    *lab.episodes.borrow_mut() = file.episodes;
    dom::set_options("episode-index", &options);
    if dom::select("episode-index").value().is_empty() {
        dom::select("episode-index").set_value("0");
    }
    open_episode(lab)
}

/// Replays the selected episode.
fn open_episode(lab: &Shared) -> Result<(), String> {
    let (run, file) = (dom::select("run").value(), dom::select("episode-file").value());
    let index: usize = dom::select("episode-index").value().parse().map_err(|_| "choose an episode")?;
    let episode = lab.episodes.borrow().get(index).cloned().ok_or("no such episode in the file")?;
    update(lab, |app, _| {
        app.open_replay(Mode::Replay { run, file, index }, &episode)
            .map_err(|e| format!("the episode does not replay: {e}"))
    });
    dom::set_attr("status", "data-replay", &format!("{}#{index}", dom::select("episode-file").value()));
    Ok(())
}

/// Every record so far, then the live stream from there.
async fn load_metrics(lab: &Shared, run: &str) -> Result<(), String> {
    lab.success.borrow_mut().clear();
    lab.loss.borrow_mut().clear();
    let mut since = 0;
    loop {
        let page: MetricsPage =
            get_json(&format!("/api/runs/{}/metrics?since={since}", seg(run))).await.map_err(|e| e.to_string())?;
        for r in &page.records {
            add_metric(lab, r);
        }
        since = page.next;
        if !page.more {
            break;
        }
    }
    super::draw::draw_charts(lab);
    let url = format!("/api/runs/{}/metrics/stream?since={since}", seg(run));
    let source = web_sys::EventSource::new(&url).map_err(|e| dom::js_error(&e))?;
    let l = lab.clone();
    let onmessage = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
        if let Some(record) = e.data().as_string().and_then(|s| serde_json::from_str(&s).ok()) {
            add_metric(&l, &record);
            super::draw::draw_charts(&l);
        }
    });
    source.set_onmessage(Some(onmessage.as_ref().unchecked_ref()));
    onmessage.forget();
    *lab.stream.borrow_mut() = Some(source);
    Ok(())
}

fn add_metric(lab: &Shared, record: &serde_json::Value) {
    let Some(x) = record.get("batch_step").and_then(|v| v.as_f64()) else { return };
    if let Some(y) = record.get("charts/success_rate").and_then(|v| v.as_f64()) {
        lab.success.borrow_mut().push((x, y));
    }
    if let Some(y) = record.get("losses/td").and_then(|v| v.as_f64()) {
        lab.loss.borrow_mut().push((x, y));
    }
}

/// The demonstrations on the server: listed, and the most recent fetched
/// so the RM view can be built from them.
async fn load_demos(lab: &Shared) -> Result<(), String> {
    let list: EpisodeFileList = get_json("/api/demos").await.map_err(|e| e.to_string())?;
    let items: Vec<String> = list
        .files
        .iter()
        .map(|f| {
            let task = f.task.map_or("?".to_string(), |t| t.to_string());
            format!("<li data-id=\"{}\">{} · {task}</li>", crate::chart::escape(&f.name), crate::chart::escape(&f.name))
        })
        .collect();
    dom::set_html("demo-list", &items.join(""));
    let mut fetched = vec![];
    for f in list.files.iter().rev().take(MAX_DEMOS_FETCHED) {
        if let Ok(file) = get_json::<EpisodeFile>(&format!("/api/demos/{}", seg(&f.name))).await {
            fetched.extend(file.episodes);
        }
    }
    let mut app = lab.app.borrow_mut();
    for e in fetched {
        app.add_demo(e);
    }
    drop(app);
    super::draw::draw_rm(lab);
    Ok(())
}

/// Uploads the finished live scene as a demonstration.
async fn upload(lab: &Shared) -> Result<(), String> {
    let body = lab.app.borrow().upload().ok_or("reach the goal first: only successful episodes are demonstrations")?;
    dom::set_text("upload-status", "uploading…");
    let created: DemoCreated = post_json("/api/demos", &body).await.map_err(|e| {
        dom::set_text("upload-status", "");
        format!("the server refused the demonstration: {e}")
    })?;
    let note = if created.created { "stored" } else { "already stored" };
    dom::set_text("upload-status", &format!("{note} as {} ({} steps)", created.id, created.steps));
    dom::set_attr("upload-status", "data-id", &created.id);
    lab.app.borrow_mut().keep_demo()?;
    load_demos(lab).await?;
    refresh(lab);
    Ok(())
}
