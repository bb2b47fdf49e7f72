//! The tasks, registered in one table. Each task file builds its scene,
//! states its goal as typed data and detects its features (the paper's
//! atomic propositions); its oracle demonstrator is in `crate::oracle`.

pub mod kitting;
pub mod stack;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::features::FeatureSet;
use crate::scene::{BLOCK_HALF, PLATE_HALF, PLATE_TOP_Z, SPAWN_EDGE_MARGIN, SPAWN_MIN_SEPARATION, WORKSPACE_X};
use crate::world::{BlockState, Layout, World};

/// The task names, as they appear in files and on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    Stack,
    Kitting,
}

/// In which order an oracle handles the blocks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OracleOrder {
    /// Kitting: red, green, blue (the paper's demonstrations). Stacking:
    /// the first block onto the second.
    #[default]
    Fixed,
    /// A random order per episode, drawn from the episode's seed.
    Arbitrary,
}

/// Everything the rest of the code knows about a task.
pub struct TaskSpec {
    pub kind: TaskKind,
    pub name: &'static str,
    pub summary: &'static str,
    /// Proposition names; bit `i` of a [`FeatureSet`] is `propositions[i]`.
    pub propositions: &'static [&'static str],
    pub layout: Layout,
    /// Adds the task's blocks at random poses drawn from `rng`.
    pub spawn: fn(&mut World, &mut ChaCha8Rng),
    /// The feature detectors.
    pub features: fn(&World) -> FeatureSet,
    /// Whether an abstract state is a goal.
    pub is_goal: fn(FeatureSet) -> bool,
}

/// The registry: every task, once.
pub static TASKS: [TaskSpec; 2] = [stack::SPEC, kitting::SPEC];

impl TaskKind {
    pub const ALL: [Self; 2] = [Self::Stack, Self::Kitting];

    pub fn spec(self) -> &'static TaskSpec {
        TASKS.iter().find(|t| t.kind == self).expect("every task kind should be registered")
    }

    pub fn name(self) -> &'static str {
        self.spec().name
    }
}

impl std::fmt::Display for TaskKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TaskKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            let names: Vec<_> = Self::ALL.iter().map(|k| k.name()).collect();
            format!("unknown task {s:?}; known tasks: {}", names.join(", "))
        })
    }
}

/// How far a resting block's centre may be from its nominal height.
pub const REST_TOLERANCE: f32 = 0.0025;

/// Whether `b` rests flat on the table.
pub fn rests_on_table(b: &BlockState) -> bool {
    !b.held && !b.lost && b.is_flat() && (b.centre[2] - BLOCK_HALF).abs() < REST_TOLERANCE
}

/// Whether `b` rests flat on the plate centred at `(px, py)`, its centre
/// over the plate.
pub fn rests_in_plate(b: &BlockState, (px, py): (f32, f32)) -> bool {
    !b.held
        && !b.lost
        && b.is_flat()
        && (b.centre[0] - px).abs() < PLATE_HALF
        && (b.centre[1] - py).abs() < PLATE_HALF
        && (b.centre[2] - (PLATE_TOP_Z + BLOCK_HALF)).abs() < REST_TOLERANCE
}

/// Whether `top` rests flat on `bottom`, its centre over `bottom`'s top face.
pub fn rests_on(top: &BlockState, bottom: &BlockState) -> bool {
    let dx = top.centre[0] - bottom.centre[0];
    let dy = top.centre[1] - bottom.centre[1];
    !top.held
        && !bottom.held
        && !top.lost
        && top.is_flat()
        && bottom.is_flat()
        && dx * dx + dy * dy < BLOCK_HALF * BLOCK_HALF
        && (top.centre[2] - bottom.centre[2] - 2.0 * BLOCK_HALF).abs() < REST_TOLERANCE
}

/// `n` block positions `(x, y, yaw)` in the workspace with `y` in `y_range`,
/// at least [`SPAWN_MIN_SEPARATION`] apart, by rejection sampling.
pub fn sample_positions(rng: &mut ChaCha8Rng, n: usize, y_range: (f32, f32)) -> Vec<(f32, f32, f32)> {
    let m = SPAWN_EDGE_MARGIN;
    let mut out: Vec<(f32, f32, f32)> = Vec::with_capacity(n);
    while out.len() < n {
        let x = rng.random_range(WORKSPACE_X.0 + m..WORKSPACE_X.1 - m);
        let y = rng.random_range(y_range.0 + m..y_range.1 - m);
        let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
        let far = |&(ox, oy, _): &(f32, f32, f32)| {
            let (dx, dy) = (x - ox, y - oy);
            dx * dx + dy * dy >= SPAWN_MIN_SEPARATION * SPAWN_MIN_SEPARATION
        };
        if out.iter().all(far) {
            out.push((x, y, yaw));
        }
    }
    out
}
