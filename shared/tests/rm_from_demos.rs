//! Reward machines from the oracles' demonstrations: the graphs the paper
//! describes.

use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::rm::shaping::counterfactuals;
use dqrm_shared::rm::{AbstractDemo, RewardMachine, RewardScheme, RmState, PAPER_GAMMA};
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::{OracleOrder, TaskKind};

fn demos(task: TaskKind, order: OracleOrder, n: u64) -> Vec<AbstractDemo> {
    let mut env = Env::new(EnvConfig::paper(task), 0);
    (0..n)
        .map(|i| {
            let seed = train_seed(i);
            let mut oracle = dqrm_shared::oracle::oracle(task, order, seed);
            let ep = rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order });
            assert!(ep.success);
            ep.abstract_demo()
        })
        .collect()
}

fn is_chain(rm: &RewardMachine) -> bool {
    let n = rm.len();
    rm.graph.edges.len() == n - 1 && rm.states.iter().filter(|s| s.goal).count() == 1
}

#[test]
fn stacking_gives_the_three_state_chain() {
    let rm = RewardMachine::from_demonstrations(
        TaskKind::Stack,
        PAPER_GAMMA,
        &demos(TaskKind::Stack, OracleOrder::Arbitrary, 30),
    );
    assert_eq!(rm.len(), 3);
    assert!(is_chain(&rm));
    assert_eq!(rm.makespan(), Some(2));
    let props = TaskKind::Stack.spec().propositions;
    let names: Vec<String> = rm.states.iter().map(|s| s.features.describe(props)).collect();
    assert_eq!(names, ["{a_on_table, b_on_table}", "{a_in_gripper, b_on_table}", "{a_on_b, b_on_table}"]);
    let pots: Vec<f32> = rm.states.iter().map(|s| s.potential).collect();
    assert_eq!(pots, [0.7 * 0.7, 0.7, (0.7 - 1.0) / 0.7]);
}

#[test]
fn fixed_order_kitting_gives_the_seven_state_chain_with_makespan_six() {
    let rm = RewardMachine::from_demonstrations(
        TaskKind::Kitting,
        PAPER_GAMMA,
        &demos(TaskKind::Kitting, OracleOrder::Fixed, 20),
    );
    assert_eq!(rm.len(), 7);
    assert!(is_chain(&rm));
    assert_eq!(rm.makespan(), Some(6));
    let dists: Vec<Option<u32>> = rm.states.iter().map(|s| s.dist).collect();
    assert_eq!(dists, (0..7).rev().map(Some).collect::<Vec<_>>());
}

/// Figure 1: for every subset `S` of blocks already in their plates, the
/// gripper is empty or holds one of the others: `Σ_k C(3,k)·(1 + 3 − k)`
/// = 4 + 9 + 6 + 1 = 20 states; each pick and each place is an edge: 24.
#[test]
fn arbitrary_order_kitting_gives_the_figure_1_graph() {
    let rm = RewardMachine::from_demonstrations(
        TaskKind::Kitting,
        PAPER_GAMMA,
        &demos(TaskKind::Kitting, OracleOrder::Arbitrary, 100),
    );
    assert_eq!(rm.len(), 20);
    assert_eq!(rm.graph.edges.len(), 24);
    assert_eq!(rm.makespan(), Some(6));
    assert_eq!(rm.states.iter().filter(|s| s.goal).count(), 1);
    assert_eq!(rm.states.iter().filter(|s| s.initial).count(), 1);
    // Each state's distance is 6 − 2·(blocks placed) − (holding one).
    let props = TaskKind::Kitting.spec().propositions;
    for s in &rm.states {
        let names = s.features.names(props);
        let placed =
            ["red_in_plate1", "green_in_plate2", "blue_in_plate3"].iter().filter(|p| names.contains(p)).count();
        let holding = names.iter().filter(|n| n.ends_with("in_gripper")).count();
        assert_eq!(s.dist, Some((6 - 2 * placed - holding) as u32), "{names:?}");
    }
}

#[test]
fn a_state_off_the_demonstrated_graph_is_unseen_with_potential_zero() {
    let rm = RewardMachine::from_demonstrations(
        TaskKind::Kitting,
        PAPER_GAMMA,
        &demos(TaskKind::Kitting, OracleOrder::Fixed, 5),
    );
    let start = rm.state_of(rm.states[0].features);
    // Green picked first: never demonstrated in fixed order.
    let props = TaskKind::Kitting.spec().propositions;
    let idx = |n: &str| props.iter().position(|p| *p == n).expect("known proposition");
    let green_first = dqrm_shared::features::FeatureSet::EMPTY
        .with(idx("red_on_table"), true)
        .with(idx("green_in_gripper"), true)
        .with(idx("blue_on_table"), true);
    let unseen = rm.state_of(green_first);
    assert_eq!(unseen, RmState::Unseen);
    assert_eq!(rm.potential(unseen), 0.0);
    assert_eq!(rm.shaped_reward(start, unseen), -rm.potential(start));
    assert!(RewardScheme::Dqrm.one_hot(&rm, unseen).iter().all(|&x| x == 0.0));
    assert_eq!(RewardScheme::Dqrm.one_hot(&rm, start).len(), 7);
    assert!(RewardScheme::DqnRs.one_hot(&rm, start).is_empty());
}

#[test]
fn schemes_give_the_papers_rewards_within_the_networks_range() {
    let rm = RewardMachine::from_demonstrations(
        TaskKind::Stack,
        PAPER_GAMMA,
        &demos(TaskKind::Stack, OracleOrder::Fixed, 3),
    );
    let [u0, u1, goal] = [0, 1, 2].map(RmState::Known);
    assert_eq!(RewardScheme::Dqn.reward(&rm, u1, goal), 0.5);
    assert_eq!(RewardScheme::DqnAs.reward(&rm, u0, u1), 0.0);
    assert_eq!(RewardScheme::DqnRs.reward(&rm, u1, goal), 0.0);
    assert_eq!(RewardScheme::Dqrm.reward(&rm, u0, u1), 0.0);
    for scheme in RewardScheme::ALL {
        for u in [u0, u1, RmState::Unseen] {
            for next in [u0, u1, goal, RmState::Unseen] {
                let r = scheme.reward(&rm, u, next);
                assert!((-0.5..=0.5).contains(&r), "{scheme} {u:?}->{next:?}: {r}");
            }
        }
    }
    // A step back (place undone) is penalised under shaping only.
    assert!(RewardScheme::Dqrm.reward(&rm, u1, u0) < 0.0);
    assert_eq!(RewardScheme::Dqn.reward(&rm, u1, u0), 0.0);
}

#[test]
fn counterfactual_experience_covers_every_non_goal_state() {
    let rm = RewardMachine::from_demonstrations(
        TaskKind::Kitting,
        PAPER_GAMMA,
        &demos(TaskKind::Kitting, OracleOrder::Fixed, 3),
    );
    let next = rm.states[3].features;
    let exps = counterfactuals(&rm, RewardScheme::Dqrm, next);
    assert_eq!(exps.len(), 6);
    for e in &exps {
        assert_eq!(e.next, RmState::Known(3));
        assert_eq!(e.reward, RewardScheme::Dqrm.reward(&rm, e.state, e.next));
        assert!(!e.done);
    }
    // From u2 (dist 4) to u3 (dist 3) is on the optimal path: exactly 0.
    // From u0, u1 it would be a shortcut no single action makes (positive);
    // from u4, u5 a step back (negative).
    assert_eq!(exps[2].reward, 0.0);
    assert!(exps[..2].iter().all(|e| e.reward > 0.0));
    assert!(exps[3..].iter().all(|e| e.reward < 0.0));
    let to_goal = counterfactuals(&rm, RewardScheme::Dqn, rm.states[6].features);
    assert!(to_goal.iter().all(|e| e.done && e.reward == 0.5));
}
