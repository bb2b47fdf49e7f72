//! The same seed and actions give the same world, bit for bit: two runs
//! compared, a snapshot/restore round trip, and golden hashes that the wasm
//! build must reproduce.

use dqrm_shared::env::{Action, Env, EnvConfig};
use dqrm_shared::episode::{format_hash, rollout, Source};
use dqrm_shared::task::{OracleOrder, TaskKind};

/// Oracle actions of one episode.
fn oracle_actions(task: TaskKind, seed: u64) -> Vec<Action> {
    let mut env = Env::new(EnvConfig::paper(task), seed);
    let order = OracleOrder::Arbitrary;
    let mut oracle = dqrm_shared::oracle::oracle(task, order, seed);
    rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order }).actions().collect()
}

/// Per-step state hashes and snapshot bytes of `actions` from `seed`.
fn run(task: TaskKind, seed: u64, actions: &[Action]) -> (Vec<u64>, Vec<Vec<u8>>) {
    let mut env = Env::new(EnvConfig::paper(task), seed);
    let mut hashes = vec![env.state_hash()];
    let mut snaps = vec![env.snapshot().world];
    for &a in actions {
        env.step(a).expect("oracle actions are valid");
        hashes.push(env.state_hash());
        snaps.push(env.snapshot().world);
    }
    (hashes, snaps)
}

#[test]
fn two_runs_are_bit_identical() {
    for task in TaskKind::ALL {
        for seed in 0..5 {
            let actions = oracle_actions(task, seed);
            let (h1, s1) = run(task, seed, &actions);
            let (h2, s2) = run(task, seed, &actions);
            assert_eq!(h1, h2, "{task} seed {seed}: state hashes differ");
            assert!(s1 == s2, "{task} seed {seed}: full snapshots differ");
        }
    }
}

#[test]
fn block_poses_are_bit_identical_across_runs() {
    let actions = oracle_actions(TaskKind::Kitting, 11);
    let poses = || {
        let mut env = Env::new(EnvConfig::paper(TaskKind::Kitting), 11);
        for &a in &actions {
            env.step(a).expect("valid");
        }
        let bits = |b: dqrm_shared::world::BlockState| {
            b.centre.iter().chain(&b.rotation).map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        env.world().blocks().into_iter().map(bits).collect::<Vec<_>>()
    };
    assert_eq!(poses(), poses());
}

#[test]
fn snapshot_restore_continues_exactly() {
    for task in TaskKind::ALL {
        let seed = 21;
        let actions = oracle_actions(task, seed);
        let mut env = Env::new(EnvConfig::paper(task), seed);
        let split = actions.len() / 2;
        for &a in &actions[..split] {
            env.step(a).expect("valid");
        }
        let snap = env.snapshot();
        let mut restored = Env::restore(&snap).expect("a fresh snapshot restores");
        assert_eq!(restored.state_hash(), env.state_hash());
        assert_eq!(restored.frame(), env.frame());
        for &a in &actions[split..] {
            let s1 = env.step(a).expect("valid");
            let s2 = restored.step(a).expect("valid");
            assert_eq!(s1.features, s2.features);
            assert_eq!(env.state_hash(), restored.state_hash(), "{task}: diverged after restore");
        }
        assert!(env.is_goal() && restored.is_goal());
    }
}

#[test]
fn corrupt_snapshot_is_an_error_not_a_panic() {
    let env = Env::new(EnvConfig::paper(TaskKind::Stack), 0);
    let mut snap = env.snapshot();
    snap.world.truncate(snap.world.len() / 2);
    assert!(Env::restore(&snap).is_err());
    snap.world = vec![0xff; 64];
    assert!(Env::restore(&snap).is_err());
}

/// The golden hashes: the final state of an oracle episode per task.
///
/// If this fails, the simulation changed: a rapier/parry/glam upgrade, a
/// scene constant, the physics settings, the spawn sampler or the oracle.
/// If the change is intended, re-mint with
/// `cargo test -p dqrm-shared --test determinism golden -- --nocapture`,
/// copy the printed values here and in the browser test, and note why in
/// the commit. Native and wasm must always agree.
const GOLDEN: [(TaskKind, u64, &str); 2] =
    [(TaskKind::Stack, 7, "124337f54e33e114"), (TaskKind::Kitting, 7, "a5227c2fb398bcfc")];

#[test]
fn golden_state_hashes() {
    let mut wrong = vec![];
    for (task, seed, expected) in GOLDEN {
        let actions = oracle_actions(task, seed);
        let (hashes, _) = run(task, seed, &actions);
        let got = format_hash(*hashes.last().expect("non-empty"));
        println!("golden: ({task:?}, {seed}, \"{got}\")");
        if got != expected {
            wrong.push(format!("{task} seed {seed}: expected {expected}, got {got}"));
        }
    }
    assert!(
        wrong.is_empty(),
        "golden state hashes changed: {wrong:?}.\nThe simulation is no longer bit-identical to the \
         recorded one (a dependency upgrade, a scene constant, physics settings, the spawn sampler \
         or an oracle changed). If intended, re-mint: run \
         `cargo test -p dqrm-shared --test determinism golden -- --nocapture`, copy the printed \
         values into GOLDEN (and the wasm test), and say why in the commit."
    );
}
