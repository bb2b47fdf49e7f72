//! The lab server as the browser and a user meet it: the real `trainer
//! serve` and `trainer train --serve` binaries on an ephemeral loopback
//! port, spoken to over real HTTP (and raw TCP where a client would tidy the
//! request up). One tiny training run, made once, is shared by the tests
//! that read runs; the SIGKILL test makes its own.
//!
//! Over 400 lines on purpose: one test binary whose tests share one trained
//! run (made once, `trained()`) and one set of HTTP helpers; its sections
//! (reads, demonstrations, a crash) are marked below.

mod common;

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use common::http::*;
use dqrm_shared::api::*;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::Action;
use dqrm_shared::episode::{parse_jsonl, Episode, Source};
use dqrm_shared::metrics::MetricRecord;
use dqrm_shared::net::checkpoint::{weights_hash, CheckpointMeta};
use dqrm_shared::rm::RewardMachine;
use dqrm_shared::task::TaskKind;

// ---------------------------------------------------------------------------
// The shared run: demonstrations uploaded through the server, then
// `trainer train --serve --demos-from <demos>` while threads download its
// checkpoints.

struct Trained {
    dir: PathBuf,
    run_name: String,
    demo_ids: Vec<String>,
    downloads: Downloads,
}

#[derive(Default)]
struct Downloads {
    verified: usize,
    /// Verified downloads made while training ran, per downloader.
    during_training: [usize; DOWNLOADERS],
    checkpoints: BTreeSet<String>,
    failures: Vec<String>,
}

const BUDGET: u64 = 5;
const DOWNLOADERS: usize = 3;

fn trained() -> &'static Trained {
    static TRAINED: OnceLock<Trained> = OnceLock::new();
    TRAINED.get_or_init(|| {
        let dir = tmp_dir("trained");
        let demo_ids: Vec<String> = {
            let server = serve(&dir, None);
            oracle_uploads(2)
                .iter()
                .map(|u| post_json(&server.url("/api/demos"), &to_json(u), None))
                .map(|r| {
                    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
                    r.json::<DemoCreated>().id
                })
                .collect()
        };
        let (runs, demos, web) = (dir.join("runs"), dir.join("demos"), dir.join("web"));
        let budget = BUDGET.to_string();
        #[rustfmt::skip]
        let args = [
            "train", "--recipe", "cpu-base", "--serve", "--runs-dir", s(&runs), "--demos-dir", s(&demos), "--web-dir", s(&web),
            "--task", "stack", "--variant", "dqrm", "--demos-from", s(&demos), "--base", "4", "--batch-size", "8",
            "--batch-steps", &budget, "--eval-every", "2", "--eval-episodes", "2", "--checkpoint-every", "1",
        ];
        let mut served = Served::start(&dir, &args);
        let training = AtomicBool::new(true);
        let downloads = Mutex::new(Downloads::default());
        let base = served.base.clone();
        std::thread::scope(|scope| {
            for downloader in 0..DOWNLOADERS {
                let (base, training, downloads) = (&base, &training, &downloads);
                scope.spawn(move || download_until_done(downloader, base, training, downloads));
            }
            served.wait_for_line("stack DQRM: greedy success");
            training.store(false, Ordering::SeqCst);
        });
        let run_name = get(&served.url("/api/runs")).ok::<RunList>().runs[0].name.clone();
        Trained { dir, run_name, demo_ids, downloads: downloads.into_inner().expect("no thread panicked") }
    })
}

/// Downloads every listed checkpoint over and over, checking each against
/// its description, until training is over and the final one was checked.
fn download_until_done(downloader: usize, base: &str, training: &AtomicBool, out: &Mutex<Downloads>) {
    let final_name = format!("step-{BUDGET}");
    let deadline = Instant::now() + PATIENCE;
    while Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
        let still_training = training.load(Ordering::SeqCst);
        let runs: RunList = get(&format!("{base}/api/runs")).ok();
        let Some(run) = runs.runs.first() else { continue };
        let list: CheckpointList = get(&format!("{base}/api/runs/{}/checkpoints", run.name)).ok();
        for c in &list.checkpoints {
            let url = format!("{base}/api/runs/{}/checkpoints/{}", run.name, c.name);
            let weights = get(&format!("{url}/model.bpk"));
            let meta: CheckpointMeta = get(&format!("{url}/checkpoint.json")).ok();
            let mut out = out.lock().expect("lock");
            if weights.status == 200
                && weights.body.len() as u64 == c.weights_len
                && weights_hash(&weights.body) == c.weights_hash
                && meta.weights_hash == c.weights_hash
            {
                out.verified += 1;
                out.during_training[downloader] += usize::from(still_training);
                out.checkpoints.insert(c.name.clone());
            } else {
                out.failures.push(format!("{}: status {} {} bytes", c.name, weights.status, weights.body.len()));
            }
        }
        if !still_training && list.checkpoints.iter().any(|c| c.name == final_name) {
            return;
        }
    }
    out.lock().expect("lock").failures.push("the final checkpoint never appeared".into());
}

#[test]
fn concurrent_checkpoint_downloads_during_training_are_never_corrupt() {
    let t = trained();
    let d = &t.downloads;
    eprintln!("{} verified downloads, {:?} during training, of {:?}", d.verified, d.during_training, d.checkpoints);
    assert!(d.failures.is_empty(), "{:?}", d.failures);
    assert!(d.checkpoints.contains(&format!("step-{BUDGET}")), "{:?}", d.checkpoints);
    assert!(d.verified >= DOWNLOADERS, "every downloader checked the final checkpoint at least");
    // Regression: nothing asserted that any download overlapped training.
    assert!(
        d.during_training.iter().all(|&n| n >= 1),
        "each downloader verified one while training ran: {:?}",
        d.during_training
    );
}

#[test]
fn uploaded_demonstrations_train_a_run_and_build_its_rm() {
    let t = trained();
    let run = t.dir.join("runs").join(&t.run_name);
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).expect("config")).expect("json");
    let mut used: Vec<String> = config["demos_from"]
        .as_array()
        .expect("a list of files")
        .iter()
        .map(|p| Path::new(p.as_str().expect("a path")).file_stem().expect("a stem").to_string_lossy().into_owned())
        .collect();
    used.sort();
    let mut ids = t.demo_ids.clone();
    ids.sort();
    assert_eq!(used, ids, "the folder was expanded into exactly the uploaded files");
    let rm = RewardMachine::from_json(&std::fs::read_to_string(run.join("rm.json")).expect("rm")).expect("an RM");
    assert_eq!(rm.len(), 3, "stacking's chain: both on the table, one held, stacked");

    let out = trainer()
        .args(["rm", "build", "--demos", s(&t.dir.join("demos")), "--out", s(&t.dir.join("rm-from-demos.json"))])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("stack: 3 states, 2 edges"));
}

#[test]
fn health_runs_config_rm_and_plots() {
    let t = trained();
    let server = serve(&t.dir, None);
    let health: Health = get(&server.url("/api/health")).ok();
    assert_eq!((health.status.as_str(), health.api_version), ("ok", API_VERSION));
    assert!(!health.web_app && !health.writes_need_token);

    let runs: RunList = get(&server.url("/api/runs")).ok();
    assert_eq!(runs.runs.len(), 1);
    let summary = &runs.runs[0];
    assert!(summary.name.starts_with("stack__dqrm__s0__"), "{}", summary.name);
    assert_eq!((summary.task, summary.seed, summary.resolution), (TaskKind::Stack, 0, Resolution::SMALL));
    assert_eq!(summary.batch_steps_budget, BUDGET);
    assert_eq!(summary.latest_checkpoint.as_deref(), Some(format!("step-{BUDGET}").as_str()));
    assert_eq!(summary.latest_batch_steps, Some(BUDGET));
    assert!(summary.checkpoints >= 1 && summary.checkpoints as u64 <= BUDGET, "{summary:?}");

    let run_url = server.url(&format!("/api/runs/{}", t.run_name));
    let detail: RunDetail = get(&run_url).ok();
    assert_eq!(&detail.summary, summary);
    assert_eq!(detail.config["batch_steps"], BUDGET);
    assert_eq!(detail.config["task"], "stack");

    let rm = get(&format!("{run_url}/rm"));
    assert_eq!((rm.status, rm.header("content-type")), (200, "application/json"));
    let rm = RewardMachine::from_json(std::str::from_utf8(&rm.body).expect("utf-8")).expect("the RM parses");
    assert_eq!(rm.task, TaskKind::Stack);

    let plots: PlotList = get(&format!("{run_url}/plots")).ok();
    assert_eq!(plots.plots, ["success_vs_batch_steps.svg", "success_vs_episodes.svg", "td_loss.svg"]);
    let svg = get(&format!("{run_url}/plots/td_loss.svg"));
    assert_eq!((svg.status, svg.header("content-type")), (200, "image/svg+xml"));
    assert!(svg.header("content-security-policy").starts_with("default-src 'none'"));
    assert!(String::from_utf8_lossy(&svg.body).contains("<svg"));
    get(&format!("{run_url}/plots/config.json")).assert_error(404, ErrorCode::NotFound, "plots are .svg files");
    get(&format!("{run_url}/plots/nope.svg")).assert_error(404, ErrorCode::NotFound, "has no nope.svg");
    get(&server.url("/api/runs/no-such-run")).assert_error(404, ErrorCode::NotFound, "no run named");
}

/// Copies the folder `from` to `to`, files and sub-folders.
fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("folder");
    for entry in std::fs::read_dir(from).expect("readable").flatten() {
        let target = to.join(entry.file_name());
        match entry.file_type().expect("a type").is_dir() {
            true => copy_tree(&entry.path(), &target),
            false => drop(std::fs::copy(entry.path(), target).expect("copied")),
        }
    }
}

#[test]
fn runs_written_by_older_trainers_list_and_load_and_unreadable_ones_say_why() {
    let dir = tmp_dir("older-runs");
    let (repo, runs) = (Path::new(env!("CARGO_MANIFEST_DIR")).join(".."), dir.join("runs"));
    // A run of the trainer before `skips` existed, and the default run
    // shipped until 2026-12-17 (version 1 config, metrics and checkpoint).
    copy_tree(&repo.join("trainer/tests/fixtures/runs-v1"), &runs);
    let shipped = "trainer/tests/fixtures/shipped-v1/stack__dqrm__0__default";
    copy_tree(&repo.join(shipped), &runs.join("stack__dqrm__0__default"));
    // A run of a newer trainer, and one whose config is cut short.
    let newer = runs.join("stack__dqrm__1__newer");
    std::fs::create_dir_all(&newer).expect("folder");
    std::fs::write(newer.join("config.json"), r#"{"format":"dqrm-run-config","version":99,"task":"stack"}"#)
        .expect("w");
    let cut = runs.join("stack__dqrm__2__cut");
    std::fs::create_dir_all(&cut).expect("folder");
    std::fs::write(cut.join("config.json"), r#"{"task":"stack","se"#).expect("w");
    let server = serve(&dir, None);

    let list: RunList = get(&server.url("/api/runs")).ok();
    let names: Vec<&str> = list.runs.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["stack__dqn-rs__3__20261101-120000", "stack__dqrm__0__default"]);
    assert_eq!(list.runs[0].variant, dqrm_shared::rm::RewardScheme::DqnRs);
    assert_eq!(list.runs[1].latest_batch_steps, Some(100));
    let unreadable: Vec<(&str, &str)> = list.unreadable.iter().map(|u| (u.name.as_str(), u.error.as_str())).collect();
    assert_eq!(unreadable.len(), 2, "{unreadable:?}");
    assert!(unreadable[0].0 == "stack__dqrm__1__newer" && unreadable[0].1.contains("newer than this trainer"));
    assert!(unreadable[1].0 == "stack__dqrm__2__cut" && unreadable[1].1.contains("not JSON"));
    assert!(list.unreadable.iter().all(|u| !u.error.contains(s(&dir))), "errors name no absolute path");

    let older = server.url("/api/runs/stack__dqn-rs__3__20261101-120000");
    let detail: RunDetail = get(&older).ok();
    assert_eq!((detail.config["seed"].as_u64(), detail.config["skips"].is_null()), (Some(3), true));
    let page: MetricsPage = get(&format!("{older}/metrics")).ok();
    let evals: Vec<(u64, f64)> = dqrm_shared::metrics::success_curve(&page.records);
    assert_eq!(evals.first().map(|e| e.0), Some(10), "{evals:?}");
    let newer = server.url("/api/runs/stack__dqrm__1__newer");
    get(&newer).assert_error(500, ErrorCode::Corrupt, "newer than this trainer");

    // The shipped version 1 checkpoint still loads as a policy and acts.
    let run = runs.join("stack__dqrm__0__default");
    let out = trainer().args(["eval", "--checkpoint", s(&run), "--episodes", "3"]).output().expect("eval runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(json["episodes"], 3);
}

#[test]
fn metrics_page_by_cursor() {
    let t = trained();
    let server = serve(&t.dir, None);
    let text = std::fs::read_to_string(t.dir.join("runs").join(&t.run_name).join("metrics.jsonl")).expect("metrics");
    let lines: Vec<MetricRecord> = text.lines().map(|l| MetricRecord::from_json_line(l).expect("a record")).collect();
    let url = server.url(&format!("/api/runs/{}/metrics", t.run_name));
    let all: MetricsPage = get(&url).ok();
    assert_eq!((all.records.len(), all.next, all.more), (lines.len(), lines.len() as u64, false));
    assert_eq!(all.records, lines);
    let tail: MetricsPage = get(&format!("{url}?since=2")).ok();
    assert_eq!(tail.records, lines[2..]);
    let none: MetricsPage = get(&format!("{url}?since={}", all.next)).ok();
    assert_eq!((none.records.len(), none.next), (0, all.next));
    assert_eq!(lines.iter().filter(|r| r.train().is_some()).count(), BUDGET as usize);
    get(&format!("{url}?since=abc")).assert_error(400, ErrorCode::BadRequest, "since");
    get(&format!("{url}?bogus=1")).assert_error(400, ErrorCode::BadRequest, "unknown field `bogus`");
}

#[test]
fn checkpoints_download_with_etags_and_load() {
    let t = trained();
    let server = serve(&t.dir, None);
    let run_url = server.url(&format!("/api/runs/{}", t.run_name));
    let list: CheckpointList = get(&format!("{run_url}/checkpoints")).ok();
    // A checkpoint after every episode, named by batch steps (episodes that
    // end early share one), in order, the last at the budget.
    let steps: Vec<u64> = list.checkpoints.iter().map(|c| c.batch_steps).collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]) && steps.last() == Some(&BUDGET), "{steps:?}");
    assert!(list.checkpoints.iter().all(|c| c.name == format!("step-{}", c.batch_steps)));
    assert_eq!(list.latest, Some(format!("step-{BUDGET}")));

    let last = list.checkpoints.last().expect("a checkpoint");
    let url = format!("{run_url}/checkpoints/{}", last.name);
    let meta_reply = get(&format!("{url}/checkpoint.json"));
    let meta: CheckpointMeta = meta_reply.ok();
    assert_eq!((meta.batch_steps, &meta.weights_hash), (BUDGET, &last.weights_hash));
    let weights = get(&format!("{url}/model.bpk"));
    assert_eq!((weights.status, weights.header("content-type")), (200, "application/octet-stream"));
    assert_eq!(weights.header("etag"), format!("\"{}\"", last.weights_hash));
    assert_eq!(weights.header("cache-control"), "public, max-age=31536000, immutable");
    let device = burn::prelude::Device::flex();
    meta.load(&weights.body, &device).expect("the download loads into the network");

    let etag = weights.header("etag").to_string();
    let cached = Reply::of(agent().get(&format!("{url}/model.bpk")).header("if-none-match", &etag).call());
    assert_eq!((cached.status, cached.body.len()), (304, 0));
    assert_eq!(cached.header("etag"), etag);
    let meta_etag = meta_reply.header("etag").to_string();
    assert_ne!(meta_etag, etag);
    let cached = Reply::of(agent().get(&format!("{url}/checkpoint.json")).header("if-none-match", &meta_etag).call());
    assert_eq!(cached.status, 304);
    let stale = Reply::of(agent().get(&format!("{url}/model.bpk")).header("if-none-match", "\"0\"").call());
    assert_eq!(stale.body, weights.body);

    get(&format!("{url}/optimizer.bpk")).assert_error(404, ErrorCode::NotFound, "serves checkpoint.json and model.bpk");
    get(&format!("{run_url}/checkpoints/step-99/model.bpk")).assert_error(404, ErrorCode::NotFound, "no checkpoint");
    get(&format!("{run_url}/checkpoints/latest/model.bpk")).assert_error(404, ErrorCode::NotFound, "step-<batch");
}

#[test]
fn evaluation_episodes_list_and_fetch() {
    let t = trained();
    let server = serve(&t.dir, None);
    let url = server.url(&format!("/api/runs/{}/episodes", t.run_name));
    let list: EpisodeFileList = get(&url).ok();
    // Every second episode and at the end, named by batch steps.
    let last = format!("eval-step-{BUDGET}");
    assert_eq!(list.files.last().map(|f| f.name.as_str()), Some(last.as_str()), "{list:?}");
    assert!(list.files.iter().all(|f| f.episodes == 2 && f.task == Some(TaskKind::Stack)));
    let on_disk = std::fs::read_dir(t.dir.join("runs").join(&t.run_name).join("episodes")).expect("episodes");
    assert_eq!(on_disk.count(), list.files.len());
    let file: EpisodeFile = get(&format!("{url}/{last}")).ok();
    let on_disk = std::fs::read_to_string(t.dir.join("runs").join(&t.run_name).join(format!("episodes/{last}.jsonl")));
    assert_eq!(file.episodes, parse_jsonl(&on_disk.expect("file")).expect("episodes"));
    let checkpoint = format!("step-{BUDGET}");
    assert!(file.episodes.iter().all(|e| matches!(&e.source, Source::Agent { checkpoint: c, .. } if *c == checkpoint)));
    get(&format!("{url}/eval-step-9")).assert_error(404, ErrorCode::NotFound, "no episode file");
}

// ---------------------------------------------------------------------------
// Demonstrations.

#[test]
fn a_demonstration_uploads_once_and_reads_back() {
    let dir = tmp_dir("demo");
    let server = serve(&dir, None);
    let upload = oracle_upload(3).expect("the oracle solves seed 3");
    let url = server.url("/api/demos");
    let first = post_json(&url, &to_json(&upload), None);
    assert_eq!(first.status, 201, "{}", String::from_utf8_lossy(&first.body));
    let created: DemoCreated = first.json();
    assert!(created.created && created.id.starts_with("stack-3-"), "{created:?}");
    assert_eq!(created.steps, upload.actions.len());
    let again: DemoCreated = post_json(&url, &to_json(&upload), None).ok();
    assert_eq!((again.id.as_str(), again.created), (created.id.as_str(), false), "an identical upload is idempotent");

    let list: EpisodeFileList = get(&url).ok();
    let expected =
        EpisodeFileSummary { name: created.id.clone(), episodes: 1, successes: 1, task: Some(TaskKind::Stack) };
    assert_eq!(list.files, [expected]);
    let file: EpisodeFile = get(&format!("{url}/{}", created.id)).ok();
    let episode: &Episode = &file.episodes[0];
    assert_eq!((episode.source.clone(), episode.success, episode.seed), (Source::Human, true, 3));
    assert_eq!(episode.actions().collect::<Vec<Action>>(), upload.actions);
    let stored = std::fs::read_to_string(dir.join("demos").join(format!("{}.jsonl", created.id))).expect("stored");
    assert_eq!(parse_jsonl(&stored).expect("a valid episode file"), file.episodes);
    let out = trainer().args(["replay", s(&dir.join("demos").join(format!("{}.jsonl", created.id)))]).output();
    assert!(out.expect("runs").status.success(), "the stored file replays exactly");
}

#[test]
fn hundred_concurrent_uploads_are_all_stored_and_readable() {
    let dir = tmp_dir("hundred");
    let server = serve(&dir, None);
    let uploads = oracle_uploads(100);
    let url = server.url("/api/demos");
    let ids: Vec<String> = std::thread::scope(|scope| {
        let handles: Vec<_> = uploads
            .iter()
            .map(|u| {
                let url = &url;
                scope.spawn(move || {
                    // Past the replay queue the answer is 503: wait and retry.
                    let (reply, _) = upload_until_stored(url, &to_json(u));
                    assert_eq!(reply.status, 201, "{}", String::from_utf8_lossy(&reply.body));
                    reply.json::<DemoCreated>().id
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("an upload thread")).collect()
    });
    let distinct: BTreeSet<&String> = ids.iter().collect();
    assert_eq!(distinct.len(), 100);
    let list: EpisodeFileList = get(&url).ok();
    assert_eq!(list.files.len(), 100);
    for (id, upload) in ids.iter().zip(&uploads) {
        let file: EpisodeFile = get(&format!("{url}/{id}")).ok();
        assert_eq!(file.episodes.len(), 1);
        assert_eq!(file.episodes[0].seed, upload.seed);
        assert!(file.episodes[0].success);
    }
    let on_disk: Vec<_> =
        std::fs::read_dir(dir.join("demos")).expect("demos").map(|e| e.expect("entry").path()).collect();
    assert_eq!(on_disk.len(), 100, "no temporary files are left");
    assert!(on_disk.iter().all(|p| p.extension().is_some_and(|e| e == "jsonl")));
}

#[test]
fn hostile_input_gets_a_clear_4xx_and_the_server_keeps_answering() {
    let dir = tmp_dir("hostile");
    let server = serve(&dir, None);
    let url = server.url("/api/demos");
    let valid = oracle_upload(5).expect("the oracle solves seed 5");
    let json = String::from_utf8(to_json(&valid)).expect("utf-8");
    let post = |body: &str| post_json(&url, body.as_bytes(), None);
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_str(&json).expect("json");
        f(&mut v);
        v.to_string()
    };

    post(r#"{"task": "stack",, }"#).assert_error(400, ErrorCode::BadJson, "malformed JSON");
    post(&json[..json.len() / 2]).assert_error(400, ErrorCode::BadJson, "truncated JSON");
    post("").assert_error(400, ErrorCode::BadJson, "truncated JSON");
    post(&with(&|v| v["seed"] = "zero".into())).assert_error(422, ErrorCode::InvalidRequest, "invalid type");
    post(&with(&|v| v["colour"] = 1.into())).assert_error(422, ErrorCode::InvalidRequest, "unknown field `colour`");
    post(&with(&|v| v["task"] = "juggling".into())).assert_error(
        422,
        ErrorCode::InvalidRequest,
        "unknown variant `juggling`",
    );
    post(&with(&|v| v["actions"][0]["u"] = (-1).into())).assert_error(422, ErrorCode::InvalidRequest, "invalid value");
    post(&with(&|v| v["actions"][0]["u"] = (1u64 << 40).into())).assert_error(422, ErrorCode::InvalidRequest, "u32");
    post(&with(&|v| v["actions"][0]["primitive"] = "throw".into())).assert_error(
        422,
        ErrorCode::InvalidRequest,
        "throw",
    );
    post("\"a string\"").assert_error(422, ErrorCode::InvalidRequest, "invalid type: string");
    post("{}").assert_error(422, ErrorCode::InvalidRequest, "missing field `task`");

    post(&with(&|v| v["actions"][1]["u"] = 64.into())).assert_error(
        422,
        ErrorCode::InvalidDemo,
        "outside the 64x32 image",
    );
    post(&with(&|v| v["actions"].as_array_mut().expect("actions").truncate(1))).assert_error(
        422,
        ErrorCode::InvalidDemo,
        "the goal is not reached",
    );
    post(&with(&|v| {
        v["actions"].as_array_mut().expect("actions").push(serde_json::json!({"primitive": "pick", "u": 1, "v": 1}))
    }))
    .assert_error(422, ErrorCode::InvalidDemo, "remove the 1 action(s) after it");
    post(&with(&|v| v["seed"] = 1_000_000_001u64.into())).assert_error(422, ErrorCode::InvalidDemo, "test seed");
    post(&with(&|v| v["resolution"]["width"] = 100.into())).assert_error(422, ErrorCode::InvalidDemo, "not 2:1");
    post(&with(&|v| v["horizon"] = 1000.into())).assert_error(
        422,
        ErrorCode::InvalidDemo,
        "horizon 1000 is out of range",
    );

    let text = Reply::of(agent().post(&url).header("content-type", "text/plain").send(json.as_bytes()));
    text.assert_error(415, ErrorCode::UnsupportedMediaType, "application/json");
    let bare = Reply::of(agent().post(&url).send(json.as_bytes()));
    bare.assert_error(415, ErrorCode::UnsupportedMediaType, "application/json");

    for path in ["/api/runs/..%2F..%2Fetc/rm", "/api/runs/%2Fetc", "/api/demos/..%2Fsecret", "/api/demos/.hidden"] {
        get(&server.url(path)).assert_error(400, ErrorCode::BadName, "name");
    }
    get(&server.url("/api/runs/a%20b/checkpoints")).assert_error(400, ErrorCode::BadName, "contains ' '");
    get(&server.url(&format!("/api/demos/{}", "x".repeat(200)))).assert_error(400, ErrorCode::BadName, "at most 128");
    get(&server.url("/api/runs/x/episodes/..")).assert_error(400, ErrorCode::BadName, "starts with '.'");
    get(&server.url("/api/nothing/here")).assert_error(404, ErrorCode::NotFound, "no API route /api/nothing/here");
    let delete = Reply::of(agent().delete(&url).call());
    delete.assert_error(405, ErrorCode::MethodNotAllowed, "DELETE is not allowed on /api/demos");

    // Raw requests a client would tidy up: dot segments, oversize bodies,
    // a foreign Host.
    std::fs::write(dir.join("secret.txt"), "the secret").expect("write");
    for path in ["/../secret.txt", "/..%2Fsecret.txt", "/api/demos/../../secret.txt", "//etc/passwd"] {
        let (status, body) = raw_get(server.addr(), path);
        assert!((400..500).contains(&status), "{path}: {status}");
        assert!(!body.contains("the secret") && !body.contains("root:"), "{path}: {body}");
    }
    let declared = format!(
        "POST /api/demos HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        2 * MAX_BODY_BYTES
    );
    let (status, body) = raw(server.addr(), declared.as_bytes());
    assert_eq!(status, 413, "{body}");
    assert!(body.contains("\"error\":\"too_large\""), "{body}");
    let mut chunked = b"POST /api/demos HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n".to_vec();
    // Exactly the limit in 64 KiB chunks, then one byte more (and no end).
    for _ in 0..MAX_BODY_BYTES / 65_536 {
        chunked.extend(format!("10000\r\n{}\r\n", " ".repeat(65_536)).as_bytes());
    }
    chunked.extend(b"1\r\n \r\n");
    let (status, body) = raw(server.addr(), &chunked);
    assert_eq!(status, 413, "{body}");
    assert!(body.contains("\"error\":\"too_large\""), "{body}");
    let rebound = "GET /api/health HTTP/1.1\r\nHost: evil.example:8080\r\nConnection: close\r\n\r\n";
    let (status, body) = raw(server.addr(), rebound.as_bytes());
    assert_eq!(status, 403, "{body}");
    assert!(body.contains("forbidden_host"), "{body}");

    // Still up, and nothing was stored.
    let health: Health = get(&server.url("/api/health")).ok();
    assert_eq!(health.status, "ok");
    assert_eq!(get(&url).ok::<EpisodeFileList>().files.len(), 0);
    let stored = post_json(&url, json.as_bytes(), None);
    assert_eq!(stored.status, 201, "a valid upload still works");
}

#[test]
fn writes_need_the_token_when_one_is_set() {
    let dir = tmp_dir("token");
    let server = serve(&dir, Some("s3cret-token"));
    let health: Health = get(&server.url("/api/health")).ok();
    assert!(health.writes_need_token);
    let body = to_json(&oracle_upload(6).expect("the oracle solves seed 6"));
    let url = server.url("/api/demos");
    post_json(&url, &body, None).assert_error(401, ErrorCode::Unauthorized, "Authorization: Bearer");
    post_json(&url, &body, Some("guess")).assert_error(401, ErrorCode::Unauthorized, "--token");
    assert_eq!(post_json(&url, &body, Some("s3cret-token")).status, 201);
    assert_eq!(get(&url).ok::<EpisodeFileList>().files.len(), 1, "reads need no token");
}

#[test]
fn binding_beyond_loopback_needs_a_token() {
    let out = trainer().args(["serve", "--bind", "0.0.0.0:0"]).output().expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("reachable beyond this machine: add --token"), "{err}");
    let out = trainer().args(["serve", "--bind", "not an address"]).output().expect("runs");
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not an address"));
}

#[test]
fn the_web_app_is_served_when_built_and_explained_when_not() {
    let dir = tmp_dir("web");
    let server = serve(&dir, None);
    let missing = get(&server.url("/"));
    assert_eq!(missing.status, 404);
    assert!(missing.header("content-type").starts_with("text/html"));
    assert!(String::from_utf8_lossy(&missing.body).contains("trunk build --release"));
    assert!(!get(&server.url("/api/health")).ok::<Health>().web_app);

    std::fs::create_dir_all(dir.join("web")).expect("web dir");
    std::fs::write(dir.join("web/index.html"), "<h1>the lab</h1>").expect("write");
    std::fs::write(dir.join("web/app.js"), "console.log(1)").expect("write");
    let index = get(&server.url("/"));
    assert_eq!((index.status, index.body.as_slice()), (200, b"<h1>the lab</h1>".as_slice()));
    assert_eq!(get(&server.url("/app.js")).header("x-content-type-options"), "nosniff");
    get(&server.url("/nope.js")).assert_error(404, ErrorCode::NotFound, "no file /nope.js");
    assert!(get(&server.url("/api/health")).ok::<Health>().web_app);
}

#[test]
fn the_metrics_stream_sends_each_complete_new_line_once() {
    let dir = tmp_dir("stream");
    let run = dir.join("runs/stack__dqrm__0__20250101-000000");
    std::fs::create_dir_all(&run).expect("run dir");
    std::fs::write(run.join("config.json"), r#"{"task":"stack"}"#).expect("config");
    let metrics = run.join("metrics.jsonl");
    // Version 1 records of one batch update each, as the trainer wrote them.
    let record = |n: u64| format!("{{\"batch_step\":{n},\"episode\":0,\"losses/td\":0.5}}\n");
    std::fs::write(&metrics, format!("{}{}", record(1), record(2))).expect("metrics");
    let server = serve(&dir, None);
    let url = server.url("/api/runs/stack__dqrm__0__20250101-000000/metrics/stream");
    let next = |events: &Receiver<(String, serde_json::Value)>| {
        let (id, data) = next_event(events);
        (id, data["batch_step"].as_u64().expect("a metric record"))
    };

    let events = open_stream(&url, None, "1");
    assert_eq!(next(&events), ("2".into(), 2));
    let append = |text: &str| {
        let mut f = std::fs::OpenOptions::new().append(true).open(&metrics).expect("open");
        f.write_all(text.as_bytes()).expect("append");
    };
    let (third, fourth) = (record(3), record(4));
    let (head, tail) = fourth.split_at(12);
    append(&format!("{third}{head}"));
    assert_eq!(next(&events), ("3".into(), 3));
    append(tail);
    assert_eq!(next(&events), ("4".into(), 4), "the half line waited");

    // A reconnecting EventSource sends the last id it saw.
    let resumed = open_stream(&url, Some("3"), "0");
    assert_eq!(next(&resumed), ("4".into(), 4));
}

/// Reads Server-Sent Events on a thread: (id, data) pairs.
fn open_stream(url: &str, last_event_id: Option<&str>, since: &str) -> Receiver<(String, serde_json::Value)> {
    let mut request = agent().get(&format!("{url}?since={since}"));
    if let Some(id) = last_event_id {
        request = request.header("last-event-id", id);
    }
    let response = request.call().expect("the stream opens");
    assert_eq!(response.status().as_u16(), 200);
    assert_eq!(response.headers().get("content-type").and_then(|v| v.to_str().ok()), Some("text/event-stream"));
    let (tx, rx) = channel();
    let reader = BufReader::new(response.into_body().into_reader());
    std::thread::spawn(move || {
        let mut id = String::new();
        for line in reader.lines().map_while(Result::ok) {
            if let Some(v) = line.strip_prefix("id: ") {
                id = v.to_string();
            } else if let Some(data) = line.strip_prefix("data: ") {
                let value = serde_json::from_str(data).expect("JSON data");
                if tx.send((std::mem::take(&mut id), value)).is_err() {
                    return;
                }
            }
        }
    });
    rx
}

fn next_event(events: &Receiver<(String, serde_json::Value)>) -> (String, serde_json::Value) {
    events.recv_timeout(Duration::from_secs(60)).expect("an event arrives")
}

// ---------------------------------------------------------------------------
// A crash.

#[test]
fn sigkill_mid_training_leaves_only_complete_files_and_resume_continues() {
    let dir = tmp_dir("sigkill");
    let runs = dir.join("runs");
    #[rustfmt::skip]
    let args = [
        "train", "--recipe", "cpu-base", "--task", "stack", "--variant", "dqrm", "--demos", "2", "--base", "4", "--batch-size", "8",
        "--batch-steps", "40", "--eval-every", "1", "--eval-episodes", "1", "--checkpoint-every", "1",
        "--runs-dir", s(&runs),
    ];
    let mut child = trainer().args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("starts");
    let deadline = Instant::now() + PATIENCE;
    let run = loop {
        let run = std::fs::read_dir(&runs).ok().and_then(|mut d| d.next()).and_then(|e| e.ok()).map(|e| e.path());
        if let Some(run) = run.filter(|r| r.join("latest").is_file()) {
            break run;
        }
        assert!(Instant::now() < deadline, "no checkpoint appeared");
        assert!(child.try_wait().expect("status").is_none(), "the trainer exited early");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(child.try_wait().expect("status").is_none(), "still training when killed");
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");

    let checkpoints = check_every_file(&run);
    let latest = std::fs::read_to_string(run.join("latest")).expect("latest");
    assert!(checkpoints.contains(&latest), "latest names a checkpoint that loads: {latest}");
    let at: u64 = latest.trim_start_matches("step-").parse().expect("step number");

    // The server lists exactly the checkpoints that load, and serves them.
    let server = serve(&dir, None);
    let name = run.file_name().expect("name").to_string_lossy().into_owned();
    let list: CheckpointList = get(&server.url(&format!("/api/runs/{name}/checkpoints"))).ok();
    let listed: BTreeSet<String> = list.checkpoints.iter().map(|c| c.name.clone()).collect();
    assert_eq!(listed, checkpoints);
    drop(server);

    // Resume with a budget two steps past the kill.
    let config_path = run.join("config.json");
    let config = std::fs::read_to_string(&config_path).expect("config");
    std::fs::write(&config_path, config.replace("\"batch_steps\": 40", &format!("\"batch_steps\": {}", at + 2)))
        .expect("write");
    let out = trainer().args(["train", "--resume", s(&run)]).output().expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains(&format!("resuming at batch step {at}")), "{err}");
    assert_eq!(std::fs::read_to_string(run.join("latest")).expect("latest"), format!("step-{}", at + 2));
    check_every_file(&run);
}

/// Every file of a run parses or loads; temporary files (hidden, `.tmp`)
/// are the only others allowed. Returns the checkpoints that load.
fn check_every_file(run: &Path) -> BTreeSet<String> {
    let mut checkpoints = BTreeSet::new();
    let device = burn::prelude::Device::flex();
    for entry in walk(run) {
        let rel = entry.strip_prefix(run).expect("inside").to_string_lossy().into_owned();
        let name = entry.file_name().expect("name").to_string_lossy().into_owned();
        let text = || std::fs::read_to_string(&entry).unwrap_or_else(|e| panic!("{rel}: {e}"));
        match name.as_str() {
            _ if name.starts_with('.') && name.ends_with(".tmp") => {}
            _ if entry.components().any(|c| c.as_os_str().to_string_lossy().ends_with(".tmp")) => {}
            "config.json" => {
                let v: serde_json::Value = serde_json::from_str(&text()).unwrap_or_else(|e| panic!("{rel}: {e}"));
                assert_eq!(v["task"], "stack", "{rel}");
            }
            "rm.json" => assert!(RewardMachine::from_json(&text()).is_ok(), "{rel}"),
            "latest" => assert!(text().starts_with("step-"), "{rel}"),
            "metrics.jsonl" => {
                let text = text();
                let complete = text.rfind('\n').map_or("", |i| &text[..=i]);
                for line in complete.lines() {
                    serde_json::from_str::<serde_json::Value>(line).unwrap_or_else(|e| panic!("{rel}: {e}: {line}"));
                }
            }
            _ if rel.starts_with("episodes/") => {
                assert!(parse_jsonl(&text()).is_ok_and(|e| !e.is_empty()), "{rel}");
            }
            _ if name.ends_with(".svg") => assert!(text().contains("<svg"), "{rel}"),
            "checkpoint.json" => {
                let dir = entry.parent().expect("folder");
                let meta = CheckpointMeta::from_json(&text()).unwrap_or_else(|e| panic!("{rel}: {e}"));
                let weights = std::fs::read(dir.join("model.bpk")).unwrap_or_else(|e| panic!("{rel}: {e}"));
                meta.load(&weights, &device).unwrap_or_else(|e| panic!("{rel}: {e}"));
                assert!(std::fs::metadata(dir.join("optimizer.bpk")).is_ok_and(|m| m.len() > 0), "{rel}");
                checkpoints.insert(dir.file_name().expect("name").to_string_lossy().into_owned());
            }
            "model.bpk" | "optimizer.bpk" | "target.bpk" => {
                assert!(entry.with_file_name("checkpoint.json").is_file(), "{rel}")
            }
            "training-state.json" => {
                let v: serde_json::Value = serde_json::from_str(&text()).unwrap_or_else(|e| panic!("{rel}: {e}"));
                assert_eq!(v["format"], "dqrm-loop-state", "{rel}");
            }
            "result.json" => {
                let v: serde_json::Value = serde_json::from_str(&text()).unwrap_or_else(|e| panic!("{rel}: {e}"));
                assert!(v["success_rate"].is_number(), "{rel}");
            }
            _ => panic!("unexpected file {rel}"),
        }
    }
    checkpoints
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = vec![];
    for entry in std::fs::read_dir(dir).expect("readable").map(|e| e.expect("entry").path()) {
        if entry.is_dir() {
            out.extend(walk(&entry));
        } else {
            out.push(entry);
        }
    }
    out
}
