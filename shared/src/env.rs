//! The Gymnasium-like environment: `reset(seed)` and `step(action)` over a
//! task's world, with actions at camera pixels.

use std::sync::OnceLock;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use crate::action::{Action, Primitive};
use crate::arm::Trajectory;
use crate::camera::Resolution;
use crate::features::FeatureSet;
use crate::render::{Frame, Renderer};
use crate::scene::FLOOR_RGB;
use crate::task::{TaskKind, TaskSpec};
use crate::world::{static_boxes, BlockColour, Outcome, PhysicsConfig, SnapshotError, World};

/// The paper's episode horizon.
pub const PAPER_HORIZON: u32 = 8;

/// What a place action's pixel says goes there. The suction cup keeps a
/// block at the offset where it took hold, and the camera does not see the
/// held block (docs/RESULTS.md, "Why kitting fails at 320×160").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlaceAnchor {
    /// The cup goes over the pixel, and the block with it wherever on it
    /// the cup took hold (the paper's primitive).
    #[default]
    Cup,
    /// The held block's centre goes over the pixel: the cup comes down
    /// shifted by where on the block it took hold. The world uses the exact
    /// offset; a robot would estimate it from its own pick (the pick pixel
    /// against the block it saw there in the depth image).
    Block,
}

impl PlaceAnchor {
    pub const ALL: [Self; 2] = [Self::Cup, Self::Block];

    pub fn name(self) -> &'static str {
        match self {
            Self::Cup => "cup",
            Self::Block => "block",
        }
    }

    /// The paper's primitive (for `skip_serializing_if`: files that use it
    /// stay as earlier versions wrote them).
    pub fn is_cup(&self) -> bool {
        *self == Self::Cup
    }
}

impl std::fmt::Display for PlaceAnchor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PlaceAnchor {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| format!("unknown place anchor {s:?}; known: cup (the paper), block"))
    }
}

/// Settings of an environment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub task: TaskKind,
    pub resolution: Resolution,
    /// Steps after which an episode is cut off (the paper: 8).
    pub horizon: u32,
    #[serde(default)]
    pub physics: PhysicsConfig,
    /// What a place's pixel puts there (the paper: the cup).
    #[serde(default, skip_serializing_if = "PlaceAnchor::is_cup")]
    pub place: PlaceAnchor,
}

impl EnvConfig {
    /// The paper's settings for `task`.
    pub fn paper(task: TaskKind) -> Self {
        Self {
            task,
            resolution: Resolution::PAPER,
            horizon: PAPER_HORIZON,
            physics: PhysicsConfig::default(),
            place: PlaceAnchor::Cup,
        }
    }

    #[must_use]
    pub fn with_resolution(self, resolution: Resolution) -> Self {
        Self { resolution, ..self }
    }

    #[must_use]
    pub fn with_place(self, place: PlaceAnchor) -> Self {
        Self { place, ..self }
    }
}

/// What the agent sees: the RGB-D frame and the colour of the held block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub frame: Frame,
    pub held: Option<BlockColour>,
}

/// Details of one step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Steps taken in this episode, this one included.
    pub t: u32,
    pub outcome: Outcome,
    /// The new state is a goal state.
    pub goal: bool,
    /// The horizon was reached without the goal.
    pub truncated: bool,
    /// A block fell off the table: the goal can no longer be reached.
    pub block_lost: bool,
    /// The arm's joint trajectory for this primitive (empty when the
    /// primitive did not move the arm).
    pub trajectory: Trajectory,
}

/// The result of a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub observation: Observation,
    pub features: FeatureSet,
    /// The episode is over (goal, horizon, or a lost block).
    pub done: bool,
    pub info: StepInfo,
}

/// An action the environment cannot take; nothing changes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ActionError {
    #[error("pixel ({u}, {v}) is outside the {resolution} image")]
    OutOfImage { u: u32, v: u32, resolution: Resolution },
    #[error("the episode is over; call reset first")]
    EpisodeOver,
}

/// The environment.
pub struct Env {
    config: EnvConfig,
    spec: &'static TaskSpec,
    renderer: Renderer,
    world: World,
    seed: u64,
    t: u32,
    /// Rendered when first read after a change: a replay that reads no
    /// images (`step_blind`) renders none.
    frame: OnceLock<Frame>,
    features: FeatureSet,
    done: bool,
}

impl Env {
    /// An environment, reset to `seed`.
    pub fn new(config: EnvConfig, seed: u64) -> Self {
        let spec = config.task.spec();
        let renderer = Renderer::new(config.resolution, &static_boxes(spec.layout), FLOOR_RGB);
        let world = spawn_world(spec, config.physics, seed);
        let features = (spec.features)(&world);
        Self { config, spec, renderer, world, seed, t: 0, frame: OnceLock::new(), features, done: false }
    }

    /// Starts a new episode from `seed`: the same seed always gives the
    /// same scene.
    pub fn reset(&mut self, seed: u64) -> Observation {
        self.world = spawn_world(self.spec, self.config.physics, seed);
        self.seed = seed;
        self.t = 0;
        self.done = false;
        self.refresh();
        self.observation()
    }

    /// Runs `action`; an out-of-image pixel or a step after the end is an
    /// error and changes nothing.
    pub fn step(&mut self, action: Action) -> Result<Step, ActionError> {
        let (features, info) = self.step_blind(action)?;
        Ok(Step { observation: self.observation(), features, done: self.done, info })
    }

    /// [`step`](Self::step) without the observation: the same world, bit
    /// for bit, but no camera frame is rendered unless one is read later.
    /// For replays that need only features and outcomes.
    pub fn step_blind(&mut self, action: Action) -> Result<(FeatureSet, StepInfo), ActionError> {
        let res = self.config.resolution;
        if self.done {
            return Err(ActionError::EpisodeOver);
        }
        if !res.contains(action.u, action.v) {
            return Err(ActionError::OutOfImage { u: action.u, v: action.v, resolution: res });
        }
        let xy = res.world_xy_from_pixel(action.u, action.v);
        let z = match self.frame.get() {
            Some(frame) => frame.height_at(action.u, action.v),
            None => self.renderer.height_at(&self.world.block_boxes(), action.u, action.v),
        };
        let (outcome, trajectory) = match action.primitive {
            Primitive::Pick => self.world.pick(xy.x, xy.y, z),
            Primitive::Place => {
                let [x, y] = match self.config.place {
                    PlaceAnchor::Cup => [xy.x, xy.y],
                    PlaceAnchor::Block => self.world.cup_over_held_centre([xy.x, xy.y]),
                };
                self.world.place(x, y, z)
            }
        };
        self.t += 1;
        self.refresh();
        let goal = (self.spec.is_goal)(self.features);
        let block_lost = self.world.blocks().iter().any(|b| b.lost);
        let truncated = !goal && self.t >= self.config.horizon;
        self.done = goal || truncated || block_lost;
        let info = StepInfo { t: self.t, outcome, goal, truncated, block_lost, trajectory };
        Ok((self.features, info))
    }

    fn refresh(&mut self) {
        self.frame = OnceLock::new();
        self.features = (self.spec.features)(&self.world);
    }

    pub fn observation(&self) -> Observation {
        Observation { frame: self.frame().clone(), held: self.held_colour() }
    }

    /// The colour of the held block, without copying the frame.
    pub fn held_colour(&self) -> Option<BlockColour> {
        self.world.held().map(|i| self.world.block(i).colour)
    }

    /// The current frame, without copying.
    pub fn frame(&self) -> &Frame {
        self.frame.get_or_init(|| self.renderer.render(&self.world.block_boxes()))
    }

    pub fn features(&self) -> FeatureSet {
        self.features
    }

    pub fn is_goal(&self) -> bool {
        (self.spec.is_goal)(self.features)
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    pub fn t(&self) -> u32 {
        self.t
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    pub fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    /// The world, for oracles, feature detectors and viewers (not agents).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Hash of the exact world state (see [`World::state_hash`]).
    pub fn state_hash(&self) -> u64 {
        self.world.state_hash()
    }
}

impl std::fmt::Debug for Env {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Env")
            .field("task", &self.config.task)
            .field("seed", &self.seed)
            .field("t", &self.t)
            .field("features", &self.features.describe(self.spec.propositions))
            .field("done", &self.done)
            .finish()
    }
}

/// A copy of an environment's whole state, to restore later (undo, tests).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSnapshot {
    pub config: EnvConfig,
    pub seed: u64,
    pub t: u32,
    pub done: bool,
    /// [`World::snapshot`] bytes.
    pub world: Vec<u8>,
}

impl Env {
    /// The whole state, rapier's included.
    pub fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot { config: self.config, seed: self.seed, t: self.t, done: self.done, world: self.world.snapshot() }
    }

    /// The environment a snapshot was taken of; stepping it continues
    /// exactly as the original would have.
    pub fn restore(snapshot: &EnvSnapshot) -> Result<Self, SnapshotError> {
        let mut env = Self::new(snapshot.config, snapshot.seed);
        env.world = World::restore(&snapshot.world)?;
        env.t = snapshot.t;
        env.done = snapshot.done;
        env.refresh();
        Ok(env)
    }
}

fn spawn_world(spec: &TaskSpec, physics: PhysicsConfig, seed: u64) -> World {
    let mut world = World::new(spec.layout, physics);
    (spec.spawn)(&mut world, &mut ChaCha8Rng::seed_from_u64(seed));
    world.settle();
    world
}
