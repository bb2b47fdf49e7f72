//! The paper's properties and theorems, checked on random planning graphs
//! (proptest): graphs are built from random demonstrations, each a random
//! walk that ends in a goal.

use dqrm_shared::features::FeatureSet;
use dqrm_shared::rm::{gamma_pow, AbstractDemo, PlanningGraph, RewardMachine, RmState};
use dqrm_shared::task::TaskKind;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

/// Random demonstrations over `n` abstract states (`FeatureSet(i)`); node 0
/// is the goal; each demonstration ends there.
fn demos_strategy() -> impl Strategy<Value = (usize, Vec<AbstractDemo>)> {
    (2usize..10).prop_flat_map(|n| {
        let demo = prop::collection::vec(1..n as u64, 0..8).prop_map(|mut path| {
            path.push(0);
            path.into_iter().map(FeatureSet).collect::<AbstractDemo>()
        });
        (Just(n), prop::collection::vec(demo, 1..6))
    })
}

fn machine(demos: &[AbstractDemo], gamma: f32) -> RewardMachine {
    let graph = PlanningGraph::from_demonstrations(demos, |f| f == FeatureSet(0));
    RewardMachine::from_graph(TaskKind::Stack, gamma, graph, demos.len())
}

fn known(i: usize) -> RmState {
    RmState::Known(i as u32)
}

/// The first initial state that is not a goal (a demonstration may be empty).
fn start_of(rm: &RewardMachine) -> Option<usize> {
    rm.graph.initial.iter().copied().find(|&i| !rm.states[i].goal)
}

proptest! {
    // The checked-in `rm_theorems.proptest-regressions` is read and its
    // cases run first (and a new failure is added to it).
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    /// Theorem 2 (zero-valued optimal Q): every edge that brings the goal
    /// one step nearer has shaped reward exactly 0; every other feasible
    /// step (an edge that does not, staying put, leaving the graph) is
    /// negative.
    #[test]
    fn optimal_steps_are_zero_and_suboptimal_steps_negative((_, demos) in demos_strategy(), gamma in 0.3f32..0.99) {
        let rm = machine(&demos, gamma);
        for &(a, b) in &rm.graph.edges {
            if rm.states[a].goal { continue; }
            let r = rm.shaped_reward(known(a), known(b));
            let (da, db) = (rm.states[a].dist.expect("demos reach the goal"), rm.states[b].dist.expect("reach"));
            if db + 1 == da {
                prop_assert_eq!(r, 0.0);
            } else {
                prop_assert!(db >= da && r < 0.0, "edge {}->{}: dist {}->{}, r {}", a, b, da, db, r);
            }
        }
        for i in (0..rm.len()).filter(|&i| !rm.states[i].goal) {
            prop_assert!(rm.shaped_reward(known(i), known(i)) < 0.0);
            prop_assert!(rm.shaped_reward(known(i), RmState::Unseen) < 0.0);
        }
    }

    /// Section 5's telescoping sums: a path reaching the goal after `n`
    /// steps collects `−Pot(u0) + γ^n c + γ^(n−1)`; a path that has not
    /// reached it collects `γ^n Pot(u_n) − Pot(u0)`.
    #[test]
    fn shaped_returns_telescope((_, demos) in demos_strategy(), gamma in 0.3f32..0.99, picks in prop::collection::vec(0usize..100, 1..12)) {
        telescope(&demos, gamma, &picks)?;
    }

    /// Property 1: the unshaped machine gives reward 1 to an execution that
    /// reaches the goal and 0 to one that does not.
    #[test]
    fn unshaped_reward_is_one_iff_the_goal_is_reached((_, demos) in demos_strategy(), picks in prop::collection::vec(0usize..100, 0..12)) {
        let rm = machine(&demos, 0.7);
        let succ = rm.graph.successors();
        let start = start_of(&rm);
        prop_assume!(start.is_some());
        let mut u = start.expect("assumed");
        let mut total = 0.0;
        for p in picks {
            if rm.states[u].goal || succ[u].is_empty() { break; }
            let v = succ[u][p % succ[u].len()];
            total += rm.goal_reward(known(v));
            u = v;
        }
        prop_assert_eq!(total, if rm.states[u].goal { 1.0 } else { 0.0 });
    }

    /// Value iteration on the abstract graph (actions: each edge, or stay)
    /// with shaped rewards and goals terminal gives max-Q = 0 everywhere.
    #[test]
    fn value_iteration_gives_zero_optimal_values((_, demos) in demos_strategy(), gamma in 0.3f32..0.99) {
        let rm = machine(&demos, gamma);
        let succ = rm.graph.successors();
        let mut v = vec![0.0f64; rm.len()];
        for _ in 0..500 {
            let next: Vec<f64> = (0..rm.len()).map(|u| {
                if rm.states[u].goal { return 0.0; }
                succ[u].iter().copied().chain([u]).map(|w| {
                    let r = f64::from(rm.shaped_reward(known(u), known(w)));
                    r + f64::from(gamma) * if rm.states[w].goal { 0.0 } else { v[w] }
                }).fold(f64::NEG_INFINITY, f64::max)
            }).collect();
            v = next;
        }
        for (u, &value) in v.iter().enumerate() {
            prop_assert!(value.abs() < 1e-6, "V(u{}) = {}", u, value);
        }
    }

    /// Transitions are a set: repeating a demonstrated edge in other
    /// demonstrations never drops or replaces another edge.
    #[test]
    fn every_demonstrated_transition_is_kept((_, demos) in demos_strategy()) {
        let rm = machine(&demos, 0.7);
        for d in &demos {
            for w in d.windows(2).filter(|w| w[0] != w[1]) {
                let a = rm.graph.node_of(w[0]).expect("node");
                let b = rm.graph.node_of(w[1]).expect("node");
                prop_assert!(rm.graph.edges.contains(&(a, b)));
            }
        }
        let text = rm.to_reference_text();
        let pairs: Vec<&str> = text.lines().filter(|l| l.starts_with('(')).map(|l| {
            let end = l.match_indices(',').nth(1).expect("u1,u2,").0;
            &l[..end]
        }).collect();
        let unique: std::collections::BTreeSet<&&str> = pairs.iter().collect();
        prop_assert_eq!(unique.len(), pairs.len());
    }
}

/// The body of `shaped_returns_telescope`.
fn telescope(demos: &[AbstractDemo], gamma: f32, picks: &[usize]) -> Result<(), TestCaseError> {
    let rm = machine(demos, gamma);
    let succ = rm.graph.successors();
    let start = start_of(&rm);
    prop_assume!(start.is_some());
    let start = start.expect("assumed");
    let mut u = start;
    let mut ret = 0.0f64;
    let mut n = 0;
    for &p in picks {
        if rm.states[u].goal || succ[u].is_empty() {
            break;
        }
        let v = succ[u][p % succ[u].len()];
        ret += f64::from(gamma_pow(gamma, n)) * f64::from(rm.shaped_reward(known(u), known(v)));
        n += 1;
        u = v;
    }
    let pot0 = f64::from(rm.potential(known(start)));
    let g = f64::from(gamma);
    let expected = if rm.states[u].goal {
        -pot0 + g.powi(n as i32) * f64::from(rm.goal_constant()) + g.powi(n as i32 - 1)
    } else {
        g.powi(n as i32) * f64::from(rm.potential(known(u))) - pot0
    };
    prop_assert!((ret - expected).abs() < 1e-5, "return {} expected {}", ret, expected);
    Ok(())
}

/// The case recorded in `rm_theorems.proptest-regressions` (a lone
/// demonstration that starts at the goal, so no path leaves a non-goal
/// start), spelled out so that it runs whatever proptest's seeds do.
#[test]
fn the_recorded_regression_case_is_rejected_not_failed() {
    let demos = vec![vec![FeatureSet(0)]];
    assert_eq!(start_of(&machine(&demos, 0.3)), None, "the goal is the only start");
    match telescope(&demos, 0.3, &[0]) {
        Err(TestCaseError::Reject(_)) => {}
        other => panic!("the case must be set aside by prop_assume, got {other:?}"),
    }
}
