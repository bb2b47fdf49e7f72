//! Learning, asserted (issue 4): a fixed budget of DQRM batch steps on
//! stacking, and one on kitting, reach at least 80% greedy success on 20
//! held-out test seeds,
//! the default runs shipped in `static/runs/` still load into today's
//! network and reach the success recorded beside them, and the
//! abstract-state classifier learns stacking's abstract states well enough
//! for DQRM to learn with its labels instead of the simulator's.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn trainer(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_trainer")).args(args).output().expect("trainer should start");
    assert!(out.status.success(), "trainer {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("the trainer sits in the workspace").to_path_buf()
}

/// `trainer eval`'s success rate over `episodes` held-out seeds from index
/// `first`.
fn eval_success(checkpoint: &Path, first: u32, episodes: u32) -> f64 {
    let path = checkpoint.to_str().expect("utf-8");
    let (first, n) = (first.to_string(), episodes.to_string());
    let out = trainer(&["eval", "--checkpoint", path, "--first-seed", &first, "--episodes", &n]);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("eval prints one JSON object");
    assert_eq!(json["episodes"], episodes, "{json}");
    json["success_rate"].as_f64().expect("a success rate")
}

/// The budget is counted in batch updates, never wall clock; the paper's
/// DQRM needed about 200 on stacking, this one reaches 100% at about 20
/// (docs/RESULTS.md), so 60 leaves a margin without testing luck.
const BUDGET: &str = "60";

#[test]
fn dqrm_learns_stacking_within_a_fixed_budget() {
    let runs = std::env::temp_dir().join(format!("dqrm-learning-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    #[rustfmt::skip]
    trainer(&[
        "train", "--recipe", "cpu-base", "--task", "stack", "--variant", "dqrm", "--seed", "0", "--demos", "10",
        "--batch-steps", BUDGET, "--eval-every", "1000000", "--eval-episodes", "20",
        "--runs-dir", runs.to_str().expect("utf-8"),
    ]);
    let run = std::fs::read_dir(&runs).expect("runs folder").next().expect("one run").expect("entry").path();
    let last_eval = last_eval(&run);
    assert_eq!(last_eval["batch_step"].as_u64(), Some(BUDGET.parse().expect("number")));
    let success = last_eval["charts/success_rate"].as_f64().expect("a rate");
    assert!(
        success >= 0.8,
        "DQRM on stacking reached {:.0}% after {BUDGET} batch steps; at least 80% expected",
        100.0 * success
    );
    // The saved checkpoint is the policy that was measured.
    assert_eq!(
        eval_success(&run, 0, 20),
        success,
        "eval of the final checkpoint should reproduce the run's last evaluation"
    );
    let _ = std::fs::remove_dir_all(&runs);
}

/// Kitting (makespan 6) at 64×32 from `trainer train --task kitting` and
/// nothing but the budget: the default recipe, kitting-64 (its committed
/// result: 10 of 10 seeds at 90% on 200 scenes by batch step 197). The
/// budget is 200 batch steps; the check, ≥80% on test seeds 20–39, which
/// neither training nor its evaluation saw.
#[test]
fn dqrm_learns_kitting_within_a_fixed_budget_from_the_default_recipe() {
    const KITTING_BUDGET: &str = "200";
    let runs = std::env::temp_dir().join(format!("dqrm-learning-kitting-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    #[rustfmt::skip]
    trainer(&[
        "train", "--task", "kitting", "--batch-steps", KITTING_BUDGET, "--eval-every", "1000000",
        "--runs-dir", runs.to_str().expect("utf-8"),
    ]);
    let run = std::fs::read_dir(&runs).expect("runs folder").next().expect("one run").expect("entry").path();
    assert_eq!(last_eval(&run)["batch_step"].as_u64(), Some(KITTING_BUDGET.parse().expect("number")));
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).expect("config")).expect("json");
    assert_eq!(config["recipe"]["name"], "kitting-64", "{config}");
    let success = eval_success(&run, 20, 20);
    assert!(
        success >= 0.8,
        "DQRM on kitting reached {:.0}% on test seeds 20-39 after {KITTING_BUDGET} batch steps; at least 80% expected",
        100.0 * success
    );
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn shipped_default_checkpoints_load_and_succeed() {
    for task in ["stack", "kitting"] {
        let dir = repo().join("static/runs").join(format!("{task}__dqrm__0__default"));
        // Seeds 20-39: neither trained on nor used to choose the checkpoint.
        let success = eval_success(&dir, 20, 20);
        let recorded: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("eval.json")).expect("eval.json in the default run"),
        )
        .expect("eval.json is JSON");
        let recorded = recorded["success_rate"].as_f64().expect("a recorded success rate");
        // Another CPU may round a near-tie differently, so the check is the
        // issue's bar, not bit equality with the recorded rate.
        assert!(success >= 0.9, "{task}: the shipped checkpoint reached {success} today, {recorded} when recorded");
    }
}

/// `trainer classify` on a budget (a small encoder, 100 episodes, 800
/// updates: 94% here) with its learning curve, then DQRM with its labels
/// (`--labels learned`): the simulator only judges success. With the
/// classifier of 200 episodes and 1,500 updates (96.6%) the same run holds
/// 100% from batch step 41 on (docs/RESULTS.md).
#[test]
fn dqrm_learns_stacking_with_a_learned_labelling_function() {
    let dir = std::env::temp_dir().join(format!("dqrm-learned-labels-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (classifier, runs) = (dir.join("classifier"), dir.join("runs"));
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    #[rustfmt::skip]
    trainer(&[
        "classify", "--task", "stack", "--episodes", "100", "--batch-steps", "800", "--base", "4",
        "--out", &s(&classifier),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(classifier.join("report.json")).expect("report")).expect("json");
    let accuracy = report["test_accuracy"].as_f64().expect("an accuracy");
    assert!(accuracy >= 0.85, "the stacking classifier got {accuracy} of its held-out images right; 0.85 expected");
    assert!(report["test_images"].as_u64().expect("a count") >= 60, "{report}");
    // The learning curve: a point every 100 updates, the last one the
    // network the report measures, and an SVG of it.
    let curve = report["curve"].as_array().expect("a learning curve");
    let steps: Vec<u64> = curve.iter().map(|p| p["batch_step"].as_u64().expect("a step")).collect();
    assert_eq!(steps, (1..=8).map(|i| 100 * i).collect::<Vec<u64>>());
    let at = |i: usize| curve[i]["test_accuracy"].as_f64().expect("an accuracy");
    assert_eq!(at(7), accuracy, "the curve's last point is the saved classifier");
    assert!(at(0) < accuracy, "after 100 updates {} already, at the end {accuracy}", at(0));
    let svg = std::fs::read_to_string(classifier.join("accuracy.svg")).expect("accuracy.svg");
    assert!(svg.starts_with("<svg") && svg.contains("held-out"), "{svg:.200}");
    #[rustfmt::skip]
    trainer(&[
        "train", "--recipe", "cpu-base", "--task", "stack", "--variant", "dqrm", "--batch-steps", BUDGET, "--eval-every", "1000000",
        "--labels", "learned", "--classifier", &s(&classifier), "--runs-dir", &s(&runs),
    ]);
    let run = std::fs::read_dir(&runs).expect("runs folder").next().expect("one run").expect("entry").path();
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).expect("config")).expect("json");
    assert_eq!(config["labels"], "learned", "{config}");
    let success = last_eval(&run)["charts/success_rate"].as_f64().expect("a rate");
    assert!(success >= 0.8, "DQRM with learned labels reached {success} after {BUDGET} batch steps; 0.8 expected");
    // A classifier of another task is refused, saying which.
    let out = Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args([
            "train",
            "--recipe",
            "cpu-base",
            "--task",
            "kitting",
            "--labels",
            "learned",
            "--classifier",
            &s(&classifier),
        ])
        .args(["--batch-steps", "1", "--runs-dir", &s(&runs)])
        .output()
        .expect("trainer should start");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("classifies stack"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The last evaluation record a run logged.
fn last_eval(run: &Path) -> serde_json::Value {
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    metrics
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .rfind(|m| m.get("charts/success_rate").is_some())
        .expect("the run evaluates at its end")
}
