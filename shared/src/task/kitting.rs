//! `kitting`: red, green and blue blocks at random poses left of a
//! container with three plates; plate 1, at the end nearest the blocks, has
//! a slightly different colour. Goal: red in plate 1, green in plate 2 (the
//! middle), blue in plate 3.

use rand_chacha::ChaCha8Rng;

use super::{rests_in_plate, rests_on_table, sample_positions, TaskKind, TaskSpec};
use crate::features::FeatureSet;
use crate::scene::{plate_centre, BLOCK_HALF, CONTAINER_CENTRE, CONTAINER_INNER, CONTAINER_WALL_T, WORKSPACE_Y};
use crate::world::{BlockColour, Layout, World};

/// For each block (red, green, blue): on the table, in the gripper, in
/// plate 1, 2, 3 — the paper's 15 propositions.
pub const PROPOSITIONS: [&str; 15] = [
    "red_on_table",
    "red_in_gripper",
    "red_in_plate1",
    "red_in_plate2",
    "red_in_plate3",
    "green_on_table",
    "green_in_gripper",
    "green_in_plate1",
    "green_in_plate2",
    "green_in_plate3",
    "blue_on_table",
    "blue_in_gripper",
    "blue_in_plate1",
    "blue_in_plate2",
    "blue_in_plate3",
];

/// Which plate (0-based) each colour belongs in: the goal, as data.
pub const GOAL: [(BlockColour, usize); 3] = [(BlockColour::Red, 0), (BlockColour::Green, 1), (BlockColour::Blue, 2)];

const PER_BLOCK: usize = 5;

pub const SPEC: TaskSpec = TaskSpec {
    kind: TaskKind::Kitting,
    name: "kitting",
    summary: "put red, green and blue blocks in their plates of the container",
    propositions: &PROPOSITIONS,
    layout: Layout { container: true },
    spawn,
    features,
    is_goal,
};

/// Blocks are spawned in the part of the workspace left of the container.
fn spawn(world: &mut World, rng: &mut ChaCha8Rng) {
    let container_left = CONTAINER_CENTRE.1 - CONTAINER_INNER.1 / 2.0 - CONTAINER_WALL_T;
    let positions = sample_positions(rng, 3, (WORKSPACE_Y.0, container_left));
    for (colour, (x, y, yaw)) in BlockColour::ALL.into_iter().zip(positions) {
        world.add_block(colour, [x, y, BLOCK_HALF], yaw);
    }
}

fn features(world: &World) -> FeatureSet {
    let blocks = world.blocks();
    let mut f = FeatureSet::EMPTY;
    for (i, b) in blocks.iter().enumerate() {
        let base = PER_BLOCK * i;
        f = f.with(base, rests_on_table(b)).with(base + 1, b.held);
        for plate in 0..3 {
            f = f.with(base + 2 + plate, rests_in_plate(b, plate_centre(plate)));
        }
    }
    f
}

fn is_goal(f: FeatureSet) -> bool {
    GOAL.iter().all(|&(colour, plate)| f.get(PER_BLOCK * colour_index(colour) + 2 + plate))
}

fn colour_index(c: BlockColour) -> usize {
    BlockColour::ALL.iter().position(|&x| x == c).expect("every colour is in ALL")
}
