//! Feature detectors on hand-built scenes, invalid actions, blocks off the
//! table.

use dqrm_shared::env::{Action, ActionError, Env, EnvConfig};
use dqrm_shared::scene::{plate_centre, BLOCK_HALF, PLATE_TOP_Z, TABLE_MARGIN, WORKSPACE_Y};
use dqrm_shared::task::TaskKind;
use dqrm_shared::world::{BlockColour, Outcome, PhysicsConfig, World};

fn world(task: TaskKind) -> World {
    World::new(task.spec().layout, PhysicsConfig::default())
}

fn names(task: TaskKind, w: &World) -> Vec<&'static str> {
    let spec = task.spec();
    (spec.features)(w).names(spec.propositions)
}

fn kitting_world(red: [f32; 3], green: [f32; 3], blue: [f32; 3]) -> World {
    let mut w = world(TaskKind::Kitting);
    w.add_block(BlockColour::Red, red, 0.3);
    w.add_block(BlockColour::Green, green, -0.2);
    w.add_block(BlockColour::Blue, blue, 1.0);
    w.settle();
    w
}

const IN_PLATE_Z: f32 = PLATE_TOP_Z + BLOCK_HALF + 0.001;

fn on_plate(i: usize) -> [f32; 3] {
    let (x, y) = plate_centre(i);
    [x, y, IN_PLATE_Z]
}

#[test]
fn kitting_blocks_on_the_table() {
    let w = kitting_world([0.42, -0.2, BLOCK_HALF], [0.5, -0.1, BLOCK_HALF], [0.58, 0.0, BLOCK_HALF]);
    assert_eq!(names(TaskKind::Kitting, &w), ["red_on_table", "green_on_table", "blue_on_table"]);
}

#[test]
fn kitting_goal_scene_is_the_goal_and_differs_from_a_swap() {
    let spec = TaskKind::Kitting.spec();
    let goal = kitting_world(on_plate(0), on_plate(1), on_plate(2));
    assert_eq!(names(TaskKind::Kitting, &goal), ["red_in_plate1", "green_in_plate2", "blue_in_plate3"]);
    assert!((spec.is_goal)((spec.features)(&goal)));
    // Red and green swapped: every block in a plate, but not the goal.
    let swapped = kitting_world(on_plate(1), on_plate(0), on_plate(2));
    assert_eq!(names(TaskKind::Kitting, &swapped), ["red_in_plate2", "green_in_plate1", "blue_in_plate3"]);
    assert!(!(spec.is_goal)((spec.features)(&swapped)));
}

#[test]
fn kitting_block_on_another_block_is_neither_on_table_nor_in_a_plate() {
    let w = kitting_world([0.45, -0.1, BLOCK_HALF], [0.45, -0.1, 3.0 * BLOCK_HALF + 0.001], [0.55, -0.2, BLOCK_HALF]);
    assert_eq!(names(TaskKind::Kitting, &w), ["red_on_table", "blue_on_table"]);
}

#[test]
fn kitting_held_block_is_in_the_gripper_only() {
    let mut w = kitting_world([0.45, -0.1, BLOCK_HALF], [0.5, -0.2, BLOCK_HALF], on_plate(2));
    let (outcome, trajectory) = w.pick(0.5, -0.2, 2.0 * BLOCK_HALF);
    assert_eq!(outcome, Outcome::Picked { block: 1 });
    assert!(!trajectory.waypoints.is_empty());
    assert_eq!(names(TaskKind::Kitting, &w), ["red_on_table", "green_in_gripper", "blue_in_plate3"]);
}

#[test]
fn stack_features_are_canonical_whichever_block_is_on_top() {
    let spec = TaskKind::Stack.spec();
    let build = |first_on_top: bool| {
        let mut w = world(TaskKind::Stack);
        let low = [0.5, 0.0, BLOCK_HALF];
        let high = [0.5, 0.003, 3.0 * BLOCK_HALF + 0.001];
        let (a, b) = if first_on_top { (high, low) } else { (low, high) };
        w.add_block(BlockColour::Red, a, 0.1);
        w.add_block(BlockColour::Red, b, 0.4);
        w.settle();
        w
    };
    for first_on_top in [true, false] {
        let w = build(first_on_top);
        assert_eq!(names(TaskKind::Stack, &w), ["a_on_b", "b_on_table"]);
        assert!((spec.is_goal)((spec.features)(&w)));
    }
    let mut apart = world(TaskKind::Stack);
    apart.add_block(BlockColour::Red, [0.45, -0.1, BLOCK_HALF], 0.0);
    apart.add_block(BlockColour::Red, [0.55, 0.1, BLOCK_HALF], 0.0);
    apart.settle();
    assert_eq!(names(TaskKind::Stack, &apart), ["a_on_table", "b_on_table"]);
    assert!(!(spec.is_goal)((spec.features)(&apart)));
    // Holding the second block is the same abstract state as holding the first.
    let mut held_second = apart;
    assert_eq!(held_second.pick(0.55, 0.1, 0.04).0, Outcome::Picked { block: 1 });
    assert_eq!(names(TaskKind::Stack, &held_second), ["a_in_gripper", "b_on_table"]);
}

#[test]
fn a_block_beyond_the_table_edge_falls_and_is_lost() {
    let mut w = world(TaskKind::Stack);
    w.add_block(BlockColour::Red, [0.5, 0.0, BLOCK_HALF], 0.0);
    let over_void = WORKSPACE_Y.1 + TABLE_MARGIN + BLOCK_HALF + 0.01;
    w.add_block(BlockColour::Red, [0.5, over_void, BLOCK_HALF], 0.0);
    let (_, lost) = w.settle();
    assert_eq!(lost, vec![1]);
    assert!(w.block(1).lost && !w.block(0).lost);
    assert_eq!(w.block_boxes().len(), 1, "a lost block is not drawn");
    assert_eq!(names(TaskKind::Stack, &w), ["a_on_table"]);
    // A lost block cannot be picked.
    let (outcome, _) = w.pick(0.5, over_void.min(WORKSPACE_Y.1), 0.0);
    assert_eq!(outcome, Outcome::PickedNothing);
}

#[test]
fn invalid_and_empty_actions_are_well_defined_outcomes() {
    let mut env = Env::new(EnvConfig::paper(TaskKind::Kitting), 5);
    let before = env.state_hash();
    let features = env.features();
    let err = env.step(Action::pick(320, 0)).expect_err("u = 320 is outside 320x160");
    assert!(matches!(err, ActionError::OutOfImage { u: 320, v: 0, .. }), "{err}");
    assert_eq!(env.state_hash(), before, "an invalid action changes nothing");
    assert_eq!(env.t(), 0);

    // Place with nothing held, pick on the empty corner of the table.
    let s = env.step(Action::place(10, 10)).expect("valid pixel");
    assert_eq!(s.info.outcome, Outcome::NothingHeld);
    assert_eq!(s.features, features);
    let s = env.step(Action::pick(0, 0)).expect("valid pixel");
    assert_eq!(s.info.outcome, Outcome::PickedNothing);
    assert_eq!(s.features, features);
    // Pick a plate of the container: nothing.
    let res = env.config().resolution;
    let (x, y) = plate_centre(1);
    let (u, v) = res.pixel_from_world(x, y).expect("in view");
    assert_eq!(env.step(Action::pick(u, v)).expect("valid").info.outcome, Outcome::PickedNothing);

    // Pick the red block, then pick again while holding.
    let red = env.world().block(0);
    let (u, v) = res.pixel_from_world(red.centre[0], red.centre[1]).expect("in view");
    let s = env.step(Action::pick(u, v)).expect("valid");
    assert_eq!(s.info.outcome, Outcome::Picked { block: 0 });
    assert_eq!(s.observation.held, Some(BlockColour::Red));
    let s = env.step(Action::pick(u, v)).expect("valid");
    assert_eq!(s.info.outcome, Outcome::AlreadyHolding);
    assert_eq!(env.t(), 5);
    for _ in 0..3 {
        env.step(Action::pick(0, 0)).expect("valid");
    }
    assert!(env.is_done() && env.t() == 8, "the horizon ends the episode");
    assert_eq!(env.step(Action::pick(0, 0)).expect_err("over"), ActionError::EpisodeOver);
}
