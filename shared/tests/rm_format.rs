//! Reward machine files: round trips, files written by version 1, clear
//! errors for malformed or inconsistent files, and the DOT and reference
//! text views.

use dqrm_shared::rm::format::RmFileError;
use dqrm_shared::rm::{RewardMachine, RmState};
use dqrm_shared::task::TaskKind;

const STACK_V1: &str = include_str!("fixtures/rm-stack-v1.json");
const KITTING_V1: &str = include_str!("fixtures/rm-kitting-v1.json");

#[test]
fn version_1_files_load_with_the_papers_structure() {
    let stack = RewardMachine::from_json(STACK_V1).expect("stack v1 loads");
    assert_eq!((stack.task, stack.len(), stack.graph.edges.len(), stack.makespan()), (TaskKind::Stack, 3, 2, Some(2)));
    let kitting = RewardMachine::from_json(KITTING_V1).expect("kitting v1 loads");
    assert_eq!((kitting.len(), kitting.graph.edges.len(), kitting.makespan()), (20, 24, Some(6)));
    assert_eq!(kitting.demonstrations, 100);
}

#[test]
fn json_round_trip_is_exact() {
    for text in [STACK_V1, KITTING_V1] {
        let rm = RewardMachine::from_json(text).expect("loads");
        let again = RewardMachine::from_json(&rm.to_json()).expect("own output loads");
        assert_eq!(again, rm);
        assert_eq!(again.to_json(), rm.to_json());
    }
}

#[test]
fn malformed_and_inconsistent_files_give_clear_errors() {
    let cases: Vec<(String, &str)> = vec![
        (STACK_V1[..STACK_V1.len() / 2].to_string(), "not a valid reward machine file"),
        ("[]".to_string(), "not a valid reward machine file"),
        (STACK_V1.replace("dqrm-reward-machine", "something"), "is not \"dqrm-reward-machine\""),
        (STACK_V1.replace("\"version\": 1", "\"version\": 7"), "newer than this build"),
        (STACK_V1.replace("a_in_gripper\",\n    \"a_on_b", "a_in_gripper\",\n    \"a_under_b"), "propositions differ"),
        (STACK_V1.replace("\"gamma\": 0.7", "\"gamma\": 1.5"), "gamma 1.5"),
        (STACK_V1.replace("\"dist\": 2", "\"dist\": 5"), "recorded dist Some(5)"),
        (STACK_V1.replace("\"id\": 1", "\"id\": 4"), "ids must be"),
        (STACK_V1.replace("\"edges\": [", "\"edges\": [\n    [0, 9],"), "beyond"),
        (STACK_V1.replace("\"edges\": [", "\"edges\": [\n    [0, 1],"), "listed twice"),
        (STACK_V1.replace("\"demonstrations\"", "\"extra\": 0, \"demonstrations\""), "unknown field"),
    ];
    for (text, expected) in cases {
        let err = RewardMachine::from_json(&text).expect_err(expected);
        assert!(err.to_string().contains(expected), "{err} should mention {expected:?}");
    }
    assert!(matches!(RewardMachine::from_json("{"), Err(RmFileError::Parse(_))));
}

#[test]
fn dot_marks_goals_initial_and_current_states() {
    let rm = RewardMachine::from_json(STACK_V1).expect("loads");
    let dot = rm.to_dot(Some(RmState::Known(1)));
    assert!(dot.starts_with("digraph rm_stack {"));
    assert!(dot.contains("u2 [label=\"u2\\na_on_b\\nb_on_table\\ndist 0, Pot -0.4286\", peripheries=2]"));
    assert!(dot.contains("u0 [label=\"u0\\na_on_table\\nb_on_table\\ndist 2, Pot 0.4900\", style=bold]"));
    assert!(dot.contains("fillcolor=\"#ffe08a\""));
    assert_eq!(dot.matches(" -> ").count(), 2);
}

#[test]
fn reference_text_lists_each_transition_once() {
    let rm = RewardMachine::from_json(STACK_V1).expect("loads");
    let text = rm.to_reference_text();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with("0 # initial state"));
    assert!(lines[0].contains("a=a_on_table"));
    assert_eq!(lines[1], "[2] # terminal state");
    // Two demonstrated edges and a self-loop for each of the 2 non-goal states.
    assert_eq!(
        &lines[2..],
        [
            "(0,0,'a&!b&!c&d&!e&!f',ConstantRewardFunction(-0.14699998))",
            "(0,1,'!a&b&!c&d&!e&!f',ConstantRewardFunction(0))",
            "(1,1,'!a&b&!c&d&!e&!f',ConstantRewardFunction(-0.21000001))",
            "(1,2,'!a&!b&c&d&!e&!f',ConstantRewardFunction(0))",
        ]
    );
}
