//! `stack`: two identical red blocks at random poses; the goal is one on
//! top of the other.
//!
//! The blocks are interchangeable, so the detectors name them in a
//! canonical order: block `a` is the one further along (on the other block,
//! else in the gripper, else on the table). Picking either block then leads
//! to the same abstract state, and the oracle's demonstrations give the
//! paper's 3-state chain whichever block they pick.

use rand_chacha::ChaCha8Rng;

use super::{rests_on, rests_on_table, sample_positions, TaskKind, TaskSpec};
use crate::features::FeatureSet;
use crate::scene::{BLOCK_HALF, WORKSPACE_Y};
use crate::world::{BlockColour, Layout, World};

pub const PROPOSITIONS: [&str; 6] = ["a_on_table", "a_in_gripper", "a_on_b", "b_on_table", "b_in_gripper", "b_on_a"];

pub const SPEC: TaskSpec = TaskSpec {
    kind: TaskKind::Stack,
    name: "stack",
    summary: "stack one of two red blocks on the other",
    propositions: &PROPOSITIONS,
    layout: Layout { container: false },
    spawn,
    features,
    is_goal,
};

fn spawn(world: &mut World, rng: &mut ChaCha8Rng) {
    for (x, y, yaw) in sample_positions(rng, 2, WORKSPACE_Y) {
        world.add_block(BlockColour::Red, [x, y, BLOCK_HALF], yaw);
    }
}

/// Per block: (on the other, in the gripper, on the table).
fn block_features(world: &World) -> [(bool, bool, bool); 2] {
    let b = world.blocks();
    let f = |i: usize| (rests_on(&b[i], &b[1 - i]), b[i].held, rests_on_table(&b[i]));
    [f(0), f(1)]
}

fn features(world: &World) -> FeatureSet {
    let mut per_block = block_features(world);
    // Canonical order: the block further along first.
    per_block.sort_by(|p, q| q.cmp(p));
    let [(a_on, a_held, a_table), (b_on, b_held, b_table)] = per_block;
    FeatureSet::from_bools([a_table, a_held, a_on, b_table, b_held, b_on])
}

/// The goal: a block on the other (`a_on_b`; by the canonical order
/// `b_on_a` cannot hold without it).
fn is_goal(f: FeatureSet) -> bool {
    f.get(2)
}
