//! The GPU path (`--features gpu`, `--device wgpu`), on whatever adapter
//! wgpu finds: Mesa's software Vulkan (lavapipe) on a machine without a
//! GPU. It trains (the decoder's upsampling has a backward there since
//! 2026-12-17), and a shipped checkpoint's greedy episodes are the same on
//! the GPU and on the CPU. Run by `scripts/check-gpu.sh`, a step of
//! `scripts/test.sh` (and so of CI).
#![cfg(feature = "gpu")]

use std::path::Path;
use std::process::Command;

fn trainer(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_trainer")).args(args).output().expect("the trainer starts");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "trainer {args:?} failed:\n{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Three Adam steps on batches of 8: each a forward and a backward pass
/// through both networks on the GPU, the decoder's upsampling included. A
/// batch step on lavapipe took about 10 s here, whatever the batch size.
#[test]
fn a_short_run_trains_on_the_gpu() {
    let runs = std::env::temp_dir().join(format!("dqrm-gpu-train-{}", std::process::id()));
    #[rustfmt::skip]
    trainer(&[
        "train", "--recipe", "cpu-base", "--task", "stack", "--variant", "dqrm", "--device", "wgpu", "--batch-steps", "3",
        "--batch-size", "8", "--eval-every", "3", "--eval-episodes", "1",
        "--runs-dir", runs.to_str().expect("utf-8"),
    ]);
    let run = std::fs::read_dir(&runs).expect("the runs folder").flatten().next().expect("a run folder").path();
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("result.json")).expect("result.json")).expect("JSON");
    assert_eq!(result["batch_steps"], 3, "{result}");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics.jsonl");
    let records = dqrm_shared::metrics::parse_complete_lines(&metrics);
    let losses: Vec<f32> = records.iter().filter_map(|r| r.train()).map(|t| t.td_loss).collect();
    assert_eq!(losses.len(), 3, "one train record per batch step");
    assert!(losses.iter().all(|l| l.is_finite() && *l > 0.0), "TD losses {losses:?}");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn a_checkpoint_acts_the_same_on_the_gpu_and_the_cpu() {
    let checkpoint = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/runs/stack__dqrm__0__default");
    let dir = std::env::temp_dir().join(format!("dqrm-gpu-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp folder");
    let episodes = |device: &str| {
        let out = dir.join(format!("{device}.jsonl"));
        #[rustfmt::skip]
        trainer(&[
            "eval", "--checkpoint", checkpoint.to_str().expect("utf-8"), "--episodes", "5",
            "--device", device, "--out", out.to_str().expect("utf-8"),
        ]);
        let text = std::fs::read_to_string(&out).expect("the episodes");
        dqrm_shared::episode::parse_jsonl(&text).expect("episodes")
    };
    let (cpu, gpu) = (episodes("flex"), episodes("wgpu"));
    assert_eq!(cpu.len(), 5);
    for (c, g) in cpu.iter().zip(&gpu) {
        let actions = |e: &dqrm_shared::episode::Episode| e.steps.iter().map(|s| s.action).collect::<Vec<_>>();
        assert_eq!(actions(c), actions(g), "seed {}: the greedy actions differ", c.seed);
        for (sc, sg) in c.steps.iter().zip(&g.steps) {
            let (qc, qg) = (sc.q_value.expect("a greedy Q"), sg.q_value.expect("a greedy Q"));
            assert!(
                (qc - qg).abs() <= 1e-4 * qc.abs().max(1e-2),
                "seed {}: Q {qc} on the CPU, {qg} on the GPU",
                c.seed
            );
        }
        assert_eq!(c.final_state_hash, g.final_state_hash, "seed {}: the worlds differ", c.seed);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
