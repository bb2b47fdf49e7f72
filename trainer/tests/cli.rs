//! The trainer's commands, run as a user runs them.

mod common;

use common::{deterministic_metrics, the_run};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn trainer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trainer")).args(args).output().expect("the trainer binary runs")
}

fn tmp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dqrm-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("png written");
    assert_eq!(&bytes[1..4], b"PNG");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
    (be(16), be(20))
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn demos_then_replay_reproduces_every_episode() {
    let dir = tmp_dir("demos");
    let file = dir.join("demos.jsonl");
    let f = file.to_str().expect("utf-8 path");
    let args = ["demos", "--task", "kitting", "--n", "12", "--order", "fixed", "--res", "small", "--out", f];
    let out = trainer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&file).expect("demos written");
    assert_eq!(text.lines().count(), 12);
    let out = trainer(&["replay", f]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("all 12 episodes"));
    // The oracle takes its 36 blocks by the pixel over their centres and
    // lands every one.
    let out = trainer(&["grasps", f]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(table.contains("| demos | 12 | 12 | 36 |"), "{table}");
    let pooled = table.lines().find(|l| l.starts_with("all 1 files: 36 grasps |")).expect("the pooled line");
    assert!(pooled.ends_with("| 0 (0%) |"), "{table}");
}

#[test]
fn render_writes_rgb_and_depth_pngs_at_the_chosen_resolution() {
    let dir = tmp_dir("render");
    let path = dir.join("scene.png");
    let p = path.to_str().expect("utf-8");
    let out = trainer(&["render", "--task", "stack", "--seed", "3", "--res", "160x80", "--out", p]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(png_size(&path), (160, 80));
    assert_eq!(png_size(&dir.join("scene-depth.png")), (160, 80));
}

#[test]
fn malformed_demo_file_is_a_clear_error() {
    let dir = tmp_dir("bad");
    let file = dir.join("bad.jsonl");
    std::fs::write(&file, "{\"format\": \"dqrm-episode\", \"version\": 1,\n").expect("write");
    let out = trainer(&["replay", file.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("not a valid episode file") && err.contains("line 1"), "{err}");
}

#[test]
fn bad_arguments_are_rejected_with_a_reason() {
    let runs_dir = tmp_dir("refused").join("runs");
    let runs = runs_dir.to_str().expect("utf-8");
    let out = trainer(&["demos", "--task", "juggling", "--out", "x.jsonl"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("known tasks: stack, kitting"), "{}", stderr(&out));
    let out = trainer(&["render", "--task", "stack", "--res", "100x80", "--out", "x.png"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("not 2:1"), "{}", stderr(&out));
    let out = trainer(&["train", "--recipe", "cpu-base", "--task", "stack", "--double-q", "--runs-dir", runs]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("add --target-update-every"), "{}", stderr(&out));
    let out = trainer(&[
        "train",
        "--recipe",
        "cpu-base",
        "--task",
        "kitting",
        "--explore-occupied",
        "1.5",
        "--runs-dir",
        runs,
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--explore-occupied must be in [0, 1]"), "{}", stderr(&out));
    let out =
        trainer(&["train", "--recipe", "cpu-base", "--task", "kitting", "--demo-margin-radius=-1", "--runs-dir", runs]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--demo-margin-radius must be 0 or more"), "{}", stderr(&out));
    let out = trainer(&["train", "--recipe", "cpu-base", "--task", "kitting", "--stem", "0", "--runs-dir", runs]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--stem must be at least 1"), "{}", stderr(&out));
    let out =
        trainer(&["train", "--recipe", "cpu-base", "--task", "kitting", "--leaky-relu", "1.5", "--runs-dir", "unused"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--leaky-relu must lie strictly between 0 and 1"), "{}", stderr(&out));
    // None of the refused runs left a folder behind.
    assert!(!runs_dir.exists(), "refused settings created {}", runs_dir.display());
    // Nor does a run that fails once created, before its first record.
    let missing = runs_dir.join("no-such-classifier");
    let args =
        ["train", "--recipe", "cpu-base", "--task", "stack", "--demos", "1", "--labels", "learned", "--runs-dir", runs];
    let out = trainer(&[&args[..], &["--classifier", missing.to_str().expect("utf-8")]].concat());
    assert!(!out.status.success());
    assert!(stderr(&out).contains("nothing was trained: removed the new run folder"), "{}", stderr(&out));
    let left: Vec<_> = std::fs::read_dir(&runs_dir).expect("the runs folder").collect();
    assert!(left.is_empty(), "a failed run left {left:?}");
    assert!(trainer(&["--help"]).status.success());
}

#[test]
fn rm_build_then_show_prints_the_chain() {
    let dir = tmp_dir("rm");
    let demos = dir.join("demos.jsonl");
    let rm = dir.join("rm.json");
    let (d, r) = (demos.to_str().expect("utf-8"), rm.to_str().expect("utf-8"));
    let out = trainer(&["demos", "--task", "kitting", "--n", "5", "--res", "small", "--out", d]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = trainer(&["rm", "build", "--demos", d, "--out", r]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("kitting: 7 states, 6 edges, makespan Some(6)"), "{}", stderr(&out));
    let out = trainer(&["rm", "show", r]);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("u0     6   0.11765  I     {red_on_table, green_on_table, blue_on_table}"), "{table}");
    assert!(table.contains("u6     0  -0.42857  G     {red_in_plate1, green_in_plate2, blue_in_plate3}"), "{table}");
    let out = trainer(&["rm", "show", r, "--dot"]);
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("digraph rm_kitting"));
    std::fs::write(&rm, "{\"format\": 3}").expect("write");
    let out = trainer(&["rm", "show", r]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("is not a valid RM file"), "{}", stderr(&out));
}

/// A tiny run (not a learning test): the run folder has every file, the
/// checkpoint loads for `eval`, and `--resume` continues from it.
#[test]
fn train_writes_a_complete_run_that_eval_loads_and_resume_continues() {
    let dir = tmp_dir("train");
    let runs = dir.to_str().expect("utf-8");
    let args = [
        "train",
        "--recipe",
        "cpu-base",
        "--task",
        "stack",
        "--variant",
        "dqrm",
        "--demos",
        "2",
        "--base",
        "4",
        "--batch-size",
        "8",
        "--batch-steps",
        "3",
        "--eval-every",
        "2",
        "--eval-episodes",
        "2",
        "--checkpoint-every",
        "2",
        "--runs-dir",
        runs,
    ];
    let out = trainer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let run = std::fs::read_dir(&dir).expect("runs dir").next().expect("one run").expect("entry").path();
    assert!(run.file_name().expect("name").to_string_lossy().starts_with("stack__dqrm__s0__"));
    for f in ["config.json", "rm.json", "metrics.jsonl", "latest", "success_vs_episodes.svg", "td_loss.svg"] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let latest = std::fs::read_to_string(run.join("latest")).expect("latest");
    assert_eq!(latest, "step-3");
    for f in ["checkpoint.json", "model.bpk", "optimizer.bpk", "config.json"] {
        assert!(run.join("checkpoints/step-3").join(f).is_file(), "{f} missing");
    }
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    assert_eq!(metrics.lines().filter(|l| l.contains("losses/td")).count(), 3);
    assert!(metrics.lines().all(|l| serde_json::from_str::<serde_json::Value>(l).is_ok()));

    let out = trainer(&["eval", "--checkpoint", run.to_str().expect("utf-8"), "--episodes", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let result: serde_json::Value = serde_json::from_slice(&out.stdout).expect("eval prints JSON");
    assert_eq!(result["episodes"], 2);

    // Resume with a bigger budget: continues at step 3, ends at 5.
    let config_path = run.join("config.json");
    let config = std::fs::read_to_string(&config_path).expect("config");
    std::fs::write(&config_path, config.replace("\"batch_steps\": 3", "\"batch_steps\": 5")).expect("write");
    let out = trainer(&["train", "--resume", run.to_str().expect("utf-8")]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("resuming at batch step 3"), "{}", stderr(&out));
    assert_eq!(std::fs::read_to_string(run.join("latest")).expect("latest"), "step-5");

    // A corrupt checkpoint is a clear error, not a panic.
    let weights = run.join("checkpoints/step-5/model.bpk");
    let bytes = std::fs::read(&weights).expect("weights");
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).expect("truncate");
    let out = trainer(&["eval", "--checkpoint", run.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("weights are corrupt"), "{}", stderr(&out));
}

/// `trainer reeval` on the in-run evaluations' own test seeds gives their
/// numbers exactly (the checkpoint is the policy that was evaluated), goes
/// on where it stopped, and `compare --reeval` draws it; a run without that
/// re-evaluation, or a summary of other evaluations, is refused.
#[test]
fn reeval_repeats_the_in_run_evaluations_and_compare_draws_it() {
    let dir = tmp_dir("reeval");
    let runs = dir.join("runs");
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    let args = [
        "train",
        "--recipe",
        "cpu-base",
        "--task",
        "stack",
        "--demos",
        "2",
        "--base",
        "4",
        "--batch-size",
        "8",
        "--batch-steps",
        "4",
        "--eval-every",
        "1",
        "--eval-episodes",
        "3",
        "--checkpoint-every",
        "1",
        "--runs-dir",
        &s(&runs),
    ];
    let out = trainer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let run = the_run(&runs);
    let out = trainer(&["reeval", &s(&runs), "--test-seeds", "0-2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("1 runs, 4 checkpoints to evaluate on test seeds 0-2 (3 episodes each)"),
        "{}",
        stderr(&out)
    );
    let lines = |p: &Path| -> Vec<serde_json::Value> {
        let text = std::fs::read_to_string(p).expect("records");
        text.lines().map(|l| serde_json::from_str(l).expect("JSON")).collect()
    };
    let reeval = lines(&run.join("reeval/test-0-2.jsonl"));
    assert_eq!(reeval.len(), 4, "one record per checkpoint");
    let evals: Vec<serde_json::Value> =
        lines(&run.join("metrics.jsonl")).into_iter().filter(|r| r["kind"] == "eval").collect();
    let mut matched = 0;
    for e in &evals {
        let Some(r) = reeval.iter().find(|r| r["batch_step"] == e["batch_step"]) else { continue };
        for key in ["episode", "charts/success_rate", "charts/mean_return", "charts/steps_to_goal"] {
            assert_eq!(r[key], e[key], "{key} at batch step {}", e["batch_step"]);
        }
        matched += 1;
    }
    assert!(matched >= 2, "{matched} of {} evaluations have a checkpoint", evals.len());
    let out = trainer(&["reeval", &s(&run), "--test-seeds", "0-2"]);
    assert!(stderr(&out).contains("0 checkpoints to evaluate"), "{}", stderr(&out));
    assert_eq!(lines(&run.join("reeval/test-0-2.jsonl")).len(), 4, "nothing evaluated twice");

    let figure = dir.join("figures/reeval.svg");
    let out = trainer(&["compare", &s(&runs), "--reeval", "0-2", "--out", &s(&figure)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary_path = dir.join("figures/summary.json");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary_path).expect("summary")).expect("JSON");
    assert_eq!(
        (summary["version"].clone(), summary["test_seeds"].clone()),
        (serde_json::json!(3), serde_json::json!("0-2"))
    );
    assert_eq!(summary["groups"][0]["curve"].as_array().map(Vec::len), Some(4), "a point per checkpoint");
    let out = trainer(&["compare", &s(&runs), "--reeval", "5-9"]);
    assert!(!out.status.success() && stderr(&out).contains("run `trainer reeval"), "{}", stderr(&out));
    let out = trainer(&["compare", &s(&summary_path), "--out", &s(&dir.join("x.svg"))]);
    assert!(!out.status.success() && stderr(&out).contains("draw it with --reeval 0-2"), "{}", stderr(&out));
    let out = trainer(&["reeval", &s(&run), "--test-seeds", "9-3"]);
    assert!(!out.status.success() && stderr(&out).contains("comes before the first"), "{}", stderr(&out));
}

/// `--buffer-demos 0`: the RM is built from the demonstrations, none of
/// which enter the buffer, and training runs on exploration alone.
#[test]
fn a_run_can_keep_its_demonstrations_out_of_the_buffer() {
    let dir = tmp_dir("buffer-demos");
    let runs = dir.join("runs");
    #[rustfmt::skip]
    let args = [
        "train", "--recipe", "cpu-base", "--task", "stack", "--demos", "3", "--buffer-demos", "0", "--base", "4", "--batch-size", "8",
        "--batch-steps", "4", "--eval-every", "2", "--eval-episodes", "1", "--runs-dir", runs.to_str().expect("utf-8"),
    ];
    let out = trainer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("demonstration buffer: 0 of the 3 demonstrations"), "{}", stderr(&out));
    let run = the_run(&runs);
    let rm = std::fs::read_to_string(run.join("rm.json")).expect("rm.json");
    assert!(rm.contains("\"states\""), "the RM is built all the same: {rm}");
    let result = std::fs::read_to_string(run.join("result.json")).expect("result.json");
    assert!(result.contains("\"batch_steps\": 4"), "{result}");
}

/// `--place block`: demonstrations record their place primitive, a run
/// refuses demonstrations of the other one, and its checkpoints and
/// evaluation episodes carry it.
#[test]
fn a_run_places_with_the_primitive_its_demonstrations_used() {
    let dir = tmp_dir("place-block");
    let (file, runs) = (dir.join("demos.jsonl"), dir.join("runs"));
    let f = file.to_str().expect("utf-8");
    let out = trainer(&["demos", "--task", "kitting", "--n", "2", "--res", "small", "--place", "block", "--out", f]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&file).expect("demos written");
    assert_eq!(text.matches("\"place\":\"block\"").count(), 2, "{text}");
    #[rustfmt::skip]
    let train = |place: &str, runs: &Path| trainer(&[
        "train", "--recipe", "cpu-base", "--task", "kitting", "--demos-from", f, "--place", place, "--base", "4", "--batch-size", "8",
        "--batch-steps", "2", "--eval-every", "2", "--eval-episodes", "1", "--runs-dir", runs.to_str().expect("utf-8"),
    ]);
    let cup = train("cup", &dir.join("refused"));
    assert!(!cup.status.success());
    assert!(stderr(&cup).contains("train with --place block"), "{}", stderr(&cup));
    let block = train("block", &runs);
    assert!(block.status.success(), "{}", stderr(&block));
    let run = the_run(&runs);
    let meta = std::fs::read_dir(run.join("checkpoints")).expect("checkpoints").flatten().next().expect("one");
    let meta = std::fs::read_to_string(meta.path().join("checkpoint.json")).expect("checkpoint.json");
    assert!(meta.contains("\"place\": \"block\""), "{meta}");
    let episodes = std::fs::read_dir(run.join("episodes")).expect("episodes").flatten().next().expect("one");
    let episodes = std::fs::read_to_string(episodes.path()).expect("episodes file");
    assert!(episodes.contains("\"place\":\"block\""), "{episodes}");
}

/// A run stopped after any checkpoint and resumed ends bit for bit as the
/// uninterrupted run: the exploration RNG, the replay buffer (refilled by
/// replaying the logged episodes; small here, so it wraps), the target
/// network, the policy's weight average and Adam all continue where they
/// stood.
#[test]
fn a_resumed_run_ends_exactly_as_the_uninterrupted_one() {
    let dir = tmp_dir("exact-resume");
    let runs = dir.join("runs");
    #[rustfmt::skip]
    let args = [
        "train", "--recipe", "cpu-base", "--task", "kitting", "--variant", "dqrm", "--demos", "2", "--base", "4", "--batch-size", "8",
        "--batch-steps", "12", "--eval-every", "3", "--eval-episodes", "1", "--checkpoint-every", "1",
        "--explore-buffer", "20", "--target-update-every", "5", "--counterfactual",
        "--policy-average", "0.8", "--demo-margin", "0.05", "--demo-margin-radius", "0.02", "--double-q", "--stem", "6", "--leaky-relu", "0.1",
        "--explore-occupied", "0.5", "--runs-dir", runs.to_str().expect("utf-8"),
    ];
    let out = trainer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let whole = the_run(&runs);
    let file = |run: &Path, name: &str| std::fs::read(run.join("checkpoints/step-12").join(name)).expect(name);
    // The saved policy is the weight average, the online network beside it.
    assert!(file(&whole, "model.bpk") != file(&whole, "online.bpk"), "the average differs from the online network");
    let mut steps: Vec<u64> = std::fs::read_dir(whole.join("checkpoints"))
        .expect("checkpoints")
        .filter_map(|e| e.ok()?.file_name().to_str()?.strip_prefix("step-")?.parse().ok())
        .collect();
    steps.sort();
    assert!(steps.len() >= 4, "{steps:?}");
    for &stop in &steps[1..steps.len() - 1] {
        // The run as a kill after checkpoint `stop` would leave it.
        let cut = dir.join(format!("cut-{stop}"));
        let _ = std::fs::remove_dir_all(&cut);
        assert!(Command::new("cp").arg("-r").arg(&whole).arg(&cut).status().expect("cp").success());
        for &later in steps.iter().filter(|&&s| s > stop) {
            std::fs::remove_dir_all(cut.join(format!("checkpoints/step-{later}"))).expect("remove");
        }
        std::fs::write(cut.join("latest"), format!("step-{stop}")).expect("latest");
        let out = trainer(&["train", "--resume", cut.to_str().expect("utf-8")]);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(stderr(&out).contains(&format!("resuming at batch step {stop}")), "{}", stderr(&out));
        assert_eq!(deterministic_metrics(&cut), deterministic_metrics(&whole), "metrics after a stop at {stop}");
        for name in ["model.bpk", "online.bpk", "target.bpk"] {
            assert!(file(&cut, name) == file(&whole, name), "final {name} after a stop at {stop}");
        }
    }
}

/// A sweep of two tiny cells, planned, run in parts (seed 0 with another
/// sweep's, then the rest), run again (it redoes nothing), a finished cell
/// asked again, its status and comparison.
#[test]
fn a_sweep_plans_runs_once_and_compares_over_seeds() {
    let dir = tmp_dir("sweep");
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "[fixed]\ntask = \"stack\"\ndemos = 2\nbase = 4\nbatch_size = 8\nbatch_steps = 4\neval_every = 2\n\
         eval_episodes = 2\ncheckpoint_every = 1\n[axes]\nvariant = [\"dqrm\"]\nseed = [0, 1]\n",
    )
    .expect("spec");
    let sweep = dir.join("sweeps/tiny");
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    let out = trainer(&["sweep", "plan", &s(&spec), "--out", &s(&sweep)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), format!("2 cells in {}", s(&sweep.join("sweep.json"))));
    let names: Vec<String> =
        std::fs::read_dir(&sweep).expect("sweep").map(|e| e.expect("e").file_name().to_string_lossy().into()).collect();
    assert_eq!(names, ["sweep.json"], "plan writes sweep.json and nothing else");
    let status = |sweep: &Path| String::from_utf8_lossy(&trainer(&["sweep", "status", &s(sweep)]).stdout).into_owned();
    assert!(status(&sweep).contains("0 done, 0 running, 2 pending, 0 failed"), "{}", status(&sweep));

    // Two sweeps as one queue, seed 0 only: one cell of each, then the rest.
    let other = dir.join("sweeps/other");
    assert!(trainer(&["sweep", "plan", &s(&spec), "--out", &s(&other)]).status.success());
    let out = trainer(&["sweep", "run", &s(&sweep), &s(&other), "--seeds", "0", "--jobs", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("1 of 1 cells to run (1 of its 2 chosen)"), "{}", stderr(&out));
    for sweep in [&sweep, &other] {
        assert!(status(sweep).contains("1 done, 0 running, 1 pending, 0 failed"), "{}", status(sweep));
        assert!(status(sweep).contains("| 0 | c000__stack__dqrm__s0 | done |"), "{}", status(sweep));
    }
    let out = trainer(&["sweep", "run", &s(&sweep), &s(&sweep.join(".")), "--jobs", "2"]);
    assert!(!out.status.success() && stderr(&out).contains("is given twice"), "{}", stderr(&out));
    let out = trainer(&["sweep", "run", &s(&sweep), "--seeds", "x"]);
    assert!(!out.status.success() && stderr(&out).contains("not a seed"), "{}", stderr(&out));
    let out = trainer(&["sweep", "run", &s(&sweep), "--jobs", "2", "--threads", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("1 of 2 cells to run"), "{}", stderr(&out));
    assert!(stderr(&out).contains("1 cells to run, 2 at a time, 1 thread each"), "{}", stderr(&out));
    let log = std::fs::read_to_string(sweep.join("logs/cell-001.log")).expect("cell 1's log");
    assert!(log.contains("cell 1 (c001__stack__dqrm__s1): starting, 1 thread\n"), "--threads reaches the cell: {log}");
    let out = trainer(&["sweep", "run", &s(&sweep), "--threads", "0"]);
    assert!(!out.status.success(), "--threads 0 is refused");
    assert!(status(&sweep).contains("2 done, 0 running, 0 pending, 0 failed"), "{}", status(&sweep));
    let cell = sweep.join("c000__stack__dqrm__s0");
    let metrics = std::fs::read(cell.join("metrics.jsonl")).expect("the cell's metrics");
    let out = trainer(&["sweep", "cell", &s(&sweep), "--index", "0"]);
    assert!(stderr(&out).contains("cell 0 is done already"), "{}", stderr(&out));
    assert_eq!(std::fs::read(cell.join("metrics.jsonl")).expect("metrics"), metrics, "a done cell is left alone");
    let out = trainer(&["sweep", "run", &s(&sweep), "--jobs", "2"]);
    assert!(stderr(&out).contains("0 of 2 cells to run"), "{}", stderr(&out));
    let out = trainer(&["sweep", "cell", &s(&sweep), "--index", "2"]);
    assert!(!out.status.success() && stderr(&out).contains("no cell 2"), "{}", stderr(&out));

    let out = trainer(&["compare", &s(&sweep)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("| stack DQRM | 2 |"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sweep.join("summary.json")).expect("summary")).expect("JSON");
    assert_eq!(summary["groups"][0]["seeds"], serde_json::json!([0, 1]));
    assert_eq!(summary["groups"][0]["curve"].as_array().map(Vec::len), Some(2), "evaluations at 2 and 4 batch steps");
    // Against episodes: the runs evaluate every 2 episodes, so the first
    // point is at episode 2 for both seeds.
    assert_eq!(summary["groups"][0]["curve_by_episode"][0]["episode"], 2);
    for figure in ["success_vs_batch_steps.svg", "success_vs_episodes.svg"] {
        assert!(std::fs::read_to_string(sweep.join(figure)).expect("figure").contains("<svg"), "{figure}");
    }

    // The committed summary alone redraws the figures and itself.
    let committed = sweep.join("summary.json");
    let redrawn = dir.join("redrawn/figure.svg");
    let again = dir.join("summaries/again.json");
    let out = trainer(&["compare", &s(&committed), "--out", &s(&redrawn), "--summary", &s(&again)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = |p: &Path| std::fs::read_to_string(p).expect("summary");
    assert_eq!(text(&again), text(&committed));
    assert!(text(&dir.join("redrawn/figure-episodes.svg")).contains("<svg"));
    // Its groups with the runs they came from, or written over itself: refused.
    let out = trainer(&["compare", &s(&committed), &s(&sweep), "--out", &s(&redrawn)]);
    assert!(!out.status.success() && stderr(&out).contains("comes from two of the inputs"), "{}", stderr(&out));
    let out = trainer(&["compare", &s(&committed), "--out", &s(&sweep.join("x.svg"))]);
    assert!(!out.status.success() && stderr(&out).contains("is an input"), "{}", stderr(&out));
}

/// The paper's heatmap figure: one row per state of the oracle's kitting
/// episode (six steps, so six states before the goal), the observation and
/// then two columns per checkpoint; checkpoints of different tasks are
/// refused.
#[test]
fn figure_heatmaps_draws_a_row_per_state_and_two_columns_per_checkpoint() {
    let dir = tmp_dir("figure-heatmaps");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let kitting = root.join("static/runs/kitting__dqrm__0__default");
    let stack = root.join("static/runs/stack__dqrm__0__default");
    let out = dir.join("fig.png");
    let (k, s, o) = (kitting.to_str().expect("utf-8"), stack.to_str().expect("utf-8"), out.to_str().expect("utf-8"));
    let run = trainer(&["figure", "heatmaps", "--checkpoints", k, k, "--seed", "0", "--scale", "2", "--out", o]);
    assert!(run.status.success(), "{}", stderr(&run));
    let printed = String::from_utf8_lossy(&run.stdout);
    assert_eq!(printed.lines().filter(|l| l.starts_with("state ")).count(), 6, "{printed}");
    // 5 panels of the run's camera (64 × 32 unless its config says) with
    // 4-pixel gaps, 6 rows, then × 2.
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(kitting.join("config.json")).expect("config")).expect("JSON");
    let side = |k: &str, default: u32| config["resolution"][k].as_u64().map_or(default, |v| v as u32);
    let (w, h) = (side("width", 64), side("height", 32));
    assert_eq!(png_size(&out), ((5 * w + 4 * 4) * 2, (6 * h + 5 * 4) * 2));
    let mixed = trainer(&["figure", "heatmaps", "--checkpoints", k, s, "--out", o]);
    assert!(
        !mixed.status.success()
            && stderr(&mixed).contains("trained on stack at")
            && stderr(&mixed).contains("scene is kitting"),
        "{}",
        stderr(&mixed)
    );
}
