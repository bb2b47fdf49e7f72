//! The trainer's commands, run as a user runs them.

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
    let out = trainer(&["demos", "--task", "juggling", "--out", "x.jsonl"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("known tasks: stack, kitting"), "{}", stderr(&out));
    let out = trainer(&["render", "--task", "stack", "--res", "100x80", "--out", "x.png"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("not 2:1"), "{}", stderr(&out));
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
    assert!(run.file_name().expect("name").to_string_lossy().starts_with("stack__dqrm__0__"));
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
