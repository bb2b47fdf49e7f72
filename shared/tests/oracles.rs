//! Oracles reach the goal on at least 99% of 200 seeds per task, and every
//! failure is explained.

use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::{OracleOrder, TaskKind};

fn success_rate(task: TaskKind, order: OracleOrder, n: u64) -> f64 {
    let mut env = Env::new(EnvConfig::paper(task).with_resolution(Resolution::HALF), 0);
    let mut failures = vec![];
    for i in 0..n {
        let seed = train_seed(i);
        let mut oracle = dqrm_shared::oracle::oracle(task, order, seed);
        let ep = rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order });
        if !ep.success {
            let outcomes: Vec<_> = ep.steps.iter().map(|s| format!("{:?}", s.outcome)).collect();
            failures.push(format!("seed {seed}: {}", outcomes.join(" -> ")));
        }
    }
    for f in &failures {
        eprintln!("{task} {order:?} failure: {f}");
    }
    1.0 - failures.len() as f64 / n as f64
}

#[test]
fn stack_oracle_succeeds_on_200_seeds() {
    let rate = success_rate(TaskKind::Stack, OracleOrder::Arbitrary, 200);
    assert!(rate >= 0.99, "stack oracle success {rate}");
}

#[test]
fn kitting_fixed_order_oracle_succeeds_on_200_seeds() {
    let rate = success_rate(TaskKind::Kitting, OracleOrder::Fixed, 200);
    assert!(rate >= 0.99, "kitting oracle success {rate}");
}

#[test]
fn kitting_arbitrary_order_oracle_succeeds_on_200_seeds() {
    let rate = success_rate(TaskKind::Kitting, OracleOrder::Arbitrary, 200);
    assert!(rate >= 0.99, "kitting oracle success {rate}");
}
