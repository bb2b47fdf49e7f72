//! A sweep through a real Slurm cluster (`scripts/test-slurm.sh` starts a
//! one-node one and runs this with `--ignored`): four cells submitted with
//! `trainer sweep slurm --submit`, one task requeued in the middle of its
//! training, and the result equal, bit for bit, to the same sweep run
//! locally with `--jobs 2`.

mod common;

use common::deterministic_metrics;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const PATIENCE: Duration = Duration::from_secs(900);

fn run(program: &str, args: &[&str]) -> Output {
    let out = Command::new(program).args(args).output().unwrap_or_else(|e| panic!("{program} runs: {e}"));
    assert!(out.status.success(), "{program} {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn trainer(args: &[&str]) -> Output {
    run(env!("CARGO_BIN_EXE_trainer"), args)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8")
}

/// Waits for `done`, polling.
fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + PATIENCE;
    while !done() {
        assert!(Instant::now() < deadline, "gave up waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn latest_step(cell: &Path) -> u64 {
    let latest = std::fs::read_to_string(cell.join("latest")).unwrap_or_default();
    latest.trim().strip_prefix("step-").and_then(|n| n.parse().ok()).unwrap_or(0)
}

fn plan(dir: &Path, name: &str) -> PathBuf {
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "[fixed]\ntask = \"stack\"\ndemos = 2\nbase = 4\nbatch_size = 8\nbatch_steps = 24\neval_every = 6\n\
         eval_episodes = 1\ncheckpoint_every = 1\n[axes]\nvariant = [\"dqn-rs\", \"dqrm\"]\nseed = [0, 1]\n",
    )
    .expect("spec");
    let sweep = dir.join(name);
    trainer(&["sweep", "plan", s(&spec), "--out", s(&sweep)]);
    sweep
}

#[test]
#[ignore = "needs a Slurm cluster: run scripts/test-slurm.sh"]
fn a_sweep_on_slurm_survives_a_requeue_and_equals_the_local_run() {
    let dir = std::env::temp_dir().join(format!("dqrm-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");

    // The same sweep, locally.
    let local = plan(&dir, "local");
    trainer(&["sweep", "run", s(&local), "--jobs", "2"]);
    trainer(&["compare", s(&local)]);

    // Through Slurm: one array task per cell.
    let slurm = plan(&dir, "slurm");
    let out = trainer(&["sweep", "slurm", s(&slurm), "--submit", "--cpus-per-task", "1"]);
    let job = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(job.parse::<u64>().is_ok(), "sbatch gave job id {job:?}");
    let script = std::fs::read_to_string(slurm.join("slurm.sbatch")).expect("slurm.sbatch");
    assert!(script.contains("#SBATCH --array=0-3") && script.contains("#SBATCH --requeue"), "{script}");

    // Requeue cell 0 in the middle of its training.
    let cell0 = slurm.join("c000__stack__dqn-rs__s0");
    wait_for("cell 0 to pass its 5th checkpoint", || latest_step(&cell0) >= 5);
    assert!(!cell0.join("result.json").exists(), "cell 0 finished before it could be requeued: make it longer");
    let stopped_at = latest_step(&cell0);
    let task0 = format!("{job}_0");
    run("scontrol", &["requeue", &task0]);
    // Slurm holds a requeued job for 120 s (pending, reason BeginTime), then
    // waits for its next scheduling pass: the task started again 175 s after
    // the requeue, measured here with squeue. An administrator's
    // `StartTime=now` lets it start at once; the resume is the same either
    // way.
    wait_for("the requeued task to be held", || {
        let out = Command::new("squeue").args(["-h", "-j", &task0, "-o", "%r"]).output().expect("squeue runs");
        String::from_utf8_lossy(&out.stdout).contains("BeginTime")
    });
    run("scontrol", &["update", &format!("JobId={task0}"), "StartTime=now"]);
    wait_for("the job to leave the queue", || {
        let out = Command::new("squeue").args(["-h", "-j", &job]).output().expect("squeue runs");
        out.status.success() && out.stdout.iter().all(u8::is_ascii_whitespace)
    });

    // Every cell done, cell 0 resumed, and the same results as locally.
    let status = String::from_utf8_lossy(&trainer(&["sweep", "status", s(&slurm)]).stdout).into_owned();
    assert!(status.contains("4 done, 0 running, 0 pending, 0 failed"), "{status}");
    let logs: String = std::fs::read_dir(slurm.join("logs"))
        .expect("logs")
        .filter_map(|e| std::fs::read_to_string(e.ok()?.path()).ok())
        .collect();
    assert!(logs.contains("cell 0 (c000__stack__dqn-rs__s0): resuming"), "cell 0 resumed after the requeue:\n{logs}");
    let resumed_at: Vec<u64> = logs
        .lines()
        .filter_map(|l| l.strip_prefix("resuming at batch step ")?.split(' ').next()?.parse().ok())
        .collect();
    assert!(resumed_at.iter().any(|&n| n >= stopped_at), "resumed at {resumed_at:?}, stopped after {stopped_at}");
    for cell in ["c000__stack__dqn-rs__s0", "c001__stack__dqn-rs__s1", "c002__stack__dqrm__s0", "c003__stack__dqrm__s1"]
    {
        assert_eq!(
            deterministic_metrics(&slurm.join(cell)),
            deterministic_metrics(&local.join(cell)),
            "{cell}: Slurm and local metrics differ"
        );
    }
    trainer(&["compare", s(&slurm)]);
    let summary = |sweep: &Path| std::fs::read_to_string(sweep.join("summary.json")).expect("summary.json");
    assert_eq!(summary(&slurm), summary(&local), "summary.json of the Slurm run and the local run");
    let _ = std::fs::remove_dir_all(&dir);
}
