//! The simulated world: rapier rigid bodies for the table, the blocks and the
//! kitting container, a kinematic UR5 with a suction cup, and the pick and
//! place primitives at world points. (Just over 400 lines: the primitives,
//! the settling and the snapshot share the private rapier sets and the
//! hold, so they stay in one file.)
//!
//! A held block is taken out of the simulation (disabled) and rides with the
//! tool; the tool parks behind the workspace between primitives, so the
//! camera never sees a held block (the paper tells the network which block
//! is held through an extra channel instead). Placing releases the block
//! just above the first surface its footprint meets and lets rapier settle
//! the scene for at most a fixed simulated time.

use nalgebra::Vector3;
use rapier3d::parry::query::ShapeCastOptions;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::arm::{self, ArmError, Joints, Trajectory};
use crate::convert::{rotation_axes, rotation_to_array, vector_to_array};
use crate::hash::StateHasher;
use crate::render::RenderBox;
use crate::scene::*;

/// Colour (identity) of a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BlockColour {
    Red,
    Green,
    Blue,
}

impl BlockColour {
    pub const ALL: [Self; 3] = [Self::Red, Self::Green, Self::Blue];

    pub fn rgb(self) -> Rgb {
        match self {
            Self::Red => [0.90, 0.20, 0.20],
            Self::Green => [0.20, 0.80, 0.30],
            Self::Blue => [0.20, 0.30, 0.90],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Red => "red",
            Self::Green => "green",
            Self::Blue => "blue",
        }
    }
}

/// Settings of the simulation, with the defaults every run uses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Physics step, seconds (PyBullet's 240 Hz in the paper's setup).
    pub dt: f32,
    /// Most simulated seconds a place may settle for.
    pub max_settle_time: f32,
    /// The scene has settled when every block moves slower than this (m/s
    /// and rad/s).
    pub settle_velocity: f32,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self { dt: 1.0 / 240.0, max_settle_time: 2.0, settle_velocity: 1e-3 }
    }
}

/// What is on the table besides the blocks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    pub container: bool,
}

/// One block of the world.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Block {
    body: RigidBodyHandle,
    colour: BlockColour,
    lost: bool,
}

/// The suction's hold: which block, and its pose relative to the cup.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Held {
    block: usize,
    offset: Pose,
}

/// A block as the feature detectors and renderers see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockState {
    pub colour: BlockColour,
    pub centre: [f32; 3],
    /// Quaternion `[x, y, z, w]`.
    pub rotation: [f32; 4],
    /// `axes[i]`: local axis `i` in world space.
    pub axes: [[f32; 3]; 3],
    pub held: bool,
    pub lost: bool,
}

impl BlockState {
    /// Whether a face of the cube lies flat (some local axis is vertical).
    pub fn is_flat(&self) -> bool {
        self.axes.iter().any(|a| a[2].abs() > 0.99)
    }
}

/// What a primitive did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// The suction attached block `block`.
    Picked { block: usize },
    /// A pick on empty table, the container, or a lost block: nothing held.
    PickedNothing,
    /// A pick while already holding a block: nothing changes.
    AlreadyHolding,
    /// The held block was released and the scene settled; `lost` lists the
    /// blocks that fell off the table, `settle_steps` the physics steps.
    Placed { block: usize, lost: Vec<usize>, settle_steps: u32 },
    /// A place with nothing held: nothing changes.
    NothingHeld,
    /// The arm cannot reach the target: nothing changes.
    Unreachable { error: ArmError },
}

/// Errors of snapshots.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    #[error("corrupt or incompatible world snapshot: {0}")]
    Decode(String),
}

/// The world.
#[derive(Serialize, Deserialize)]
pub struct World {
    physics: PhysicsWorld,
    config: PhysicsConfig,
    layout: Layout,
    blocks: Vec<Block>,
    held: Option<Held>,
    sim_steps: u64,
    #[serde(skip, default = "arm::home")]
    home: Joints,
}

/// Rays start above everything.
const RAY_TOP: f32 = 1.0;

impl World {
    /// An empty table (and container, if the layout has one).
    pub fn new(layout: Layout, config: PhysicsConfig) -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = config.dt;
        physics.integration_parameters.length_unit = 0.1;
        let ground = physics.insert_body(RigidBodyBuilder::fixed());
        for b in static_boxes(layout) {
            let [x, y, z] = b.centre;
            let [hx, hy, hz] = b.half;
            let c = ColliderBuilder::cuboid(hx, hy, hz).translation(Vector::new(x, y, z)).friction(FRICTION);
            physics.insert_collider(c, Some(ground));
        }
        Self { physics, config, layout, blocks: vec![], held: None, sim_steps: 0, home: arm::home() }
    }

    /// Adds a block with its centre at `centre`, turned `yaw` radians about
    /// `z`; call [`World::settle`] once all are added.
    pub fn add_block(&mut self, colour: BlockColour, centre: [f32; 3], yaw: f32) -> usize {
        let index = self.blocks.len();
        let rotation = Rotation::from_rotation_z(yaw);
        let [x, y, z] = centre;
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(Vector::new(x, y, z), rotation))
            .user_data(index as u128 + 1);
        let collider = ColliderBuilder::cuboid(BLOCK_HALF, BLOCK_HALF, BLOCK_HALF).mass(BLOCK_MASS).friction(FRICTION);
        let (body, _) = self.physics.insert(body, collider);
        self.blocks.push(Block { body, colour, lost: false });
        index
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    pub fn config(&self) -> PhysicsConfig {
        self.config
    }

    /// Physics steps simulated since the world was made.
    pub fn sim_steps(&self) -> u64 {
        self.sim_steps
    }

    /// The joints of the arm's home pose.
    pub fn home_joints(&self) -> Joints {
        self.home
    }

    /// Index of the held block.
    pub fn held(&self) -> Option<usize> {
        self.held.as_ref().map(|h| h.block)
    }

    pub fn num_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// The state of block `i`.
    pub fn block(&self, i: usize) -> BlockState {
        let b = &self.blocks[i];
        let body = &self.physics.bodies[b.body];
        let pose = body.position();
        BlockState {
            colour: b.colour,
            centre: vector_to_array(pose.translation),
            rotation: rotation_to_array(pose.rotation),
            axes: rotation_axes(pose.rotation),
            held: self.held() == Some(i),
            lost: b.lost,
        }
    }

    /// All blocks, in the order they were added.
    pub fn blocks(&self) -> Vec<BlockState> {
        (0..self.blocks.len()).map(|i| self.block(i)).collect()
    }

    /// The boxes the camera sees that move: blocks on the table.
    pub fn block_boxes(&self) -> Vec<RenderBox> {
        self.blocks()
            .into_iter()
            .filter(|b| !b.held && !b.lost)
            .map(|b| RenderBox { centre: b.centre, axes: b.axes, half: [BLOCK_HALF; 3], rgb: b.colour.rgb() })
            .collect()
    }

    /// Picks at `(x, y)` with the cup descending to height `z`: attaches the
    /// top-most block under that point, if any.
    pub fn pick(&mut self, x: f32, y: f32, z: f32) -> (Outcome, Trajectory) {
        if self.held.is_some() {
            return (Outcome::AlreadyHolding, Trajectory::default());
        }
        let ray = Ray::new(Vector::new(x, y, RAY_TOP), Vector::new(0.0, 0.0, -1.0));
        let hit = self.physics.cast_ray(&ray, 2.0 * RAY_TOP, true, QueryFilter::default());
        let block = hit.and_then(|(collider, _)| self.block_of_collider(collider));
        let target = Vector3::new(f64::from(x), f64::from(y), f64::from(z));
        let trajectory = match arm::plan_primitive(&self.home, target, false, block.is_some()) {
            Ok(t) => t,
            Err(error) => return (Outcome::Unreachable { error }, Trajectory::default()),
        };
        let Some((block, toi)) = block.zip(hit.map(|h| h.1)) else {
            return (Outcome::PickedNothing, trajectory);
        };
        let cup = Pose::from_translation(Vector::new(x, y, RAY_TOP - toi));
        let body = &mut self.physics.bodies[self.blocks[block].body];
        let offset = cup.inverse() * *body.position();
        body.set_enabled(false);
        self.held = Some(Held { block, offset });
        (Outcome::Picked { block }, trajectory)
    }

    /// Where the cup must be for the held block's centre to lie over
    /// `point` (the point itself when nothing is held).
    pub fn cup_over_held_centre(&self, point: [f32; 2]) -> [f32; 2] {
        let shift = self.held.as_ref().map_or(Vector::ZERO, |h| h.offset.translation);
        [point[0] - shift.x, point[1] - shift.y]
    }

    /// Places the held block with the cup above `(x, y)`, descending towards
    /// height `z` plus the block's extent below the cup, and stopping earlier
    /// at the first contact; then releases it and settles the scene.
    pub fn place(&mut self, x: f32, y: f32, z: f32) -> (Outcome, Trajectory) {
        let Some(held) = self.held.clone() else {
            return (Outcome::NothingHeld, Trajectory::default());
        };
        let handle = self.blocks[held.block].body;
        let below = self.extent_below_cup(&held);
        let start = Pose::from_translation(Vector::new(x, y, z + below + HOVER_HEIGHT)) * held.offset;
        let shape = Cuboid::new(Vector::splat(BLOCK_HALF));
        let options = ShapeCastOptions::with_max_time_of_impact(2.0 * HOVER_HEIGHT);
        let filter = QueryFilter::default().exclude_rigid_body(handle);
        let drop = self
            .physics
            .cast_shape(&start, Vector::new(0.0, 0.0, -1.0), &shape, options, filter)
            .map_or(HOVER_HEIGHT, |(_, hit)| hit.time_of_impact.min(HOVER_HEIGHT));
        let cup_z = z + below + HOVER_HEIGHT - drop;
        let target = Vector3::new(f64::from(x), f64::from(y), f64::from(cup_z));
        let trajectory = match arm::plan_primitive(&self.home, target, true, false) {
            Ok(t) => t,
            Err(error) => return (Outcome::Unreachable { error }, Trajectory::default()),
        };
        let release = Pose::from_translation(Vector::new(x, y, cup_z + RELEASE_CLEARANCE)) * held.offset;
        let body = &mut self.physics.bodies[handle];
        body.set_enabled(true);
        body.set_position(release, true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
        self.held = None;
        let (settle_steps, lost) = self.settle();
        (Outcome::Placed { block: held.block, lost, settle_steps }, trajectory)
    }

    /// Steps until every block is at rest or the settle budget is spent,
    /// puts the blocks to sleep and takes those that fell off the table out
    /// of the simulation; returns the steps taken and the newly lost blocks.
    pub fn settle(&mut self) -> (u32, Vec<usize>) {
        let max_steps = (self.config.max_settle_time / self.config.dt).ceil() as u32;
        let mut steps = 0;
        while steps < max_steps {
            self.physics.step();
            self.sim_steps += 1;
            steps += 1;
            if steps >= 2 && self.at_rest() {
                break;
            }
        }
        for b in &self.blocks {
            let body = &mut self.physics.bodies[b.body];
            if body.is_enabled() && !body.is_sleeping() {
                body.sleep();
            }
        }
        (steps, self.mark_lost())
    }

    fn at_rest(&self) -> bool {
        let tol = self.config.settle_velocity;
        self.blocks.iter().all(|b| {
            let body = &self.physics.bodies[b.body];
            !body.is_enabled() || (body.linvel().length() < tol && body.angvel().length() < tol)
        })
    }

    /// Disables blocks that fell off the table; returns the newly lost.
    fn mark_lost(&mut self) -> Vec<usize> {
        let mut lost = vec![];
        for (i, b) in self.blocks.iter_mut().enumerate() {
            let body = &mut self.physics.bodies[b.body];
            if !b.lost && body.translation().z < FALLEN_Z {
                b.lost = true;
                body.set_enabled(false);
                lost.push(i);
            }
        }
        lost
    }

    /// How far the held block reaches below the cup.
    fn extent_below_cup(&self, held: &Held) -> f32 {
        let axes = rotation_axes(held.offset.rotation);
        let t = held.offset.translation.z;
        let reach: f32 = (0..3).map(|i| (axes[i][2] * BLOCK_HALF).abs()).sum();
        reach - t
    }

    fn block_of_collider(&self, collider: ColliderHandle) -> Option<usize> {
        let parent = self.physics.colliders.get(collider)?.parent()?;
        let index = self.physics.bodies.get(parent)?.user_data.checked_sub(1)? as usize;
        (index < self.blocks.len() && !self.blocks[index].lost).then_some(index)
    }

    /// Hash of the exact bits of the state: every block's pose and velocity,
    /// its flags, the hold, and the step count.
    pub fn state_hash(&self) -> u64 {
        let mut h = StateHasher::default();
        h.u64(self.sim_steps);
        for b in &self.blocks {
            let body = &self.physics.bodies[b.body];
            let pose = body.position();
            h.f32s(&vector_to_array(pose.translation));
            h.f32s(&rotation_to_array(pose.rotation));
            h.f32s(&vector_to_array(body.linvel()));
            h.f32s(&vector_to_array(body.angvel()));
            h.u64(u64::from(b.lost) | u64::from(body.is_enabled()) << 1 | u64::from(body.is_sleeping()) << 2);
        }
        match &self.held {
            None => h.u64(u64::MAX),
            Some(held) => {
                h.u64(held.block as u64);
                h.f32s(&vector_to_array(held.offset.translation));
                h.f32s(&rotation_to_array(held.offset.rotation));
            }
        }
        h.finish()
    }

    /// The whole state (rapier's included) as bytes.
    pub fn snapshot(&self) -> Vec<u8> {
        bincode::serialize(self).expect("a world should always serialise")
    }

    /// A world from [`World::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self, SnapshotError> {
        bincode::deserialize(bytes).map_err(|e| SnapshotError::Decode(e.to_string()))
    }
}

/// The static boxes of a layout (table, container, plates), for rapier and
/// the renderer alike.
pub fn static_boxes(layout: Layout) -> Vec<RenderBox> {
    let (x0, x1) = WORKSPACE_X;
    let (y0, y1) = WORKSPACE_Y;
    let table_half = [(x1 - x0) / 2.0 + TABLE_MARGIN, (y1 - y0) / 2.0 + TABLE_MARGIN, TABLE_THICKNESS / 2.0];
    let mut boxes =
        vec![RenderBox::aligned([(x0 + x1) / 2.0, (y0 + y1) / 2.0, -TABLE_THICKNESS / 2.0], table_half, TABLE_RGB)];
    if layout.container {
        let (cx, cy) = CONTAINER_CENTRE;
        let hx = CONTAINER_INNER.0 / 2.0 + CONTAINER_WALL_T;
        let hy = CONTAINER_INNER.1 / 2.0 + CONTAINER_WALL_T;
        let (t, h) = (CONTAINER_WALL_T / 2.0, CONTAINER_WALL_H / 2.0);
        boxes.push(RenderBox::aligned(
            [cx, cy, CONTAINER_FLOOR_T / 2.0],
            [hx, hy, CONTAINER_FLOOR_T / 2.0],
            CONTAINER_RGB,
        ));
        for s in [-1.0, 1.0] {
            boxes.push(RenderBox::aligned([cx + s * (hx - t), cy, h], [t, hy, h], CONTAINER_RGB));
            boxes.push(RenderBox::aligned([cx, cy + s * (hy - t), h], [hx, t, h], CONTAINER_RGB));
        }
        for i in 0..3 {
            let (px, py) = plate_centre(i);
            let rgb = if i == 0 { PLATE_DISTINCT_RGB } else { PLATE_RGB };
            let z = CONTAINER_FLOOR_T + PLATE_T / 2.0;
            boxes.push(RenderBox::aligned([px, py, z], [PLATE_HALF, PLATE_HALF, PLATE_T / 2.0], rgb));
        }
    }
    boxes
}
