//! What the 3D view draws: the table, container and plates, the blocks, and
//! the UR5 along a primitive's joint trajectory, as oriented boxes in world
//! coordinates (metres, `z` up, the arm's base at the origin). Plain data,
//! so the renderer only uploads it.

use dqrm_shared::arm::{self, Joints, Trajectory};
use dqrm_shared::env::Env;
use dqrm_shared::render::RenderBox;
use dqrm_shared::scene::{Rgb, BLOCK_HALF, FLOOR_RGB, TABLE_THICKNESS};
use dqrm_shared::world::{static_boxes, BlockState};
use nalgebra::{Unit, UnitQuaternion, Vector3};

/// Link colours: the UR5's light grey, the suction cup dark, lit green while
/// it holds.
const LINK_RGB: Rgb = [0.78, 0.80, 0.84];
const CUP_RGB: Rgb = [0.15, 0.15, 0.17];
const CUP_ON_RGB: Rgb = [0.20, 0.65, 0.30];
/// Link thickness, metres.
const LINK_HALF: f32 = 0.025;
/// The base pedestal under the arm.
const BASE_HALF: [f32; 3] = [0.06, 0.06, 0.045];
/// The floor the table and the arm stand on (the agent's camera sees only
/// the table): its top is the table slab's underside.
const FLOOR: RenderBox = RenderBox {
    centre: [0.3, 0.0, -TABLE_THICKNESS - 0.01],
    axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    half: [1.5, 1.5, 0.01],
    rgb: FLOOR_RGB,
};

/// The arm's pose and whether the suction holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPose {
    pub q: [f32; 6],
    pub suction: bool,
}

impl ArmPose {
    /// The home pose, with the suction as the world has it.
    pub fn home(env: &Env) -> Self {
        Self { q: env.world().home_joints().map(|a| a as f32), suction: env.world().held().is_some() }
    }
}

/// A primitive's trajectory sampled at time `t` (seconds from its start):
/// joints interpolated linearly between waypoints, the suction as at the
/// last waypoint passed. `None` for an empty trajectory.
pub fn pose_at(trajectory: &Trajectory, t: f32) -> Option<ArmPose> {
    let w = &trajectory.waypoints;
    let first = w.first()?;
    if t <= first.t {
        return Some(ArmPose { q: first.q, suction: first.suction });
    }
    for pair in w.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        if t < b.t {
            let s = (t - a.t) / (b.t - a.t).max(1e-6);
            let q = std::array::from_fn(|i| a.q[i] + s * (b.q[i] - a.q[i]));
            return Some(ArmPose { q, suction: a.suction });
        }
    }
    let last = w.last()?;
    Some(ArmPose { q: last.q, suction: last.suction })
}

/// How long a trajectory takes, seconds.
pub fn duration(trajectory: &Trajectory) -> f32 {
    trajectory.waypoints.last().map_or(0.0, |w| w.t)
}

/// A box from `a` to `b` (a link), `half` thick.
fn link(a: Vector3<f64>, b: Vector3<f64>, half: f32, rgb: Rgb) -> Option<RenderBox> {
    let d = (b - a).cast::<f32>();
    let len = d.norm();
    if len < 1e-4 {
        return None;
    }
    let z = Unit::new_normalize(d);
    let rot = UnitQuaternion::rotation_between_axis(&Vector3::z_axis(), &z).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI)
        // d is -z
    });
    let m = rot.to_rotation_matrix();
    let axes = std::array::from_fn(|i| {
        let c = m.matrix().column(i);
        [c[0], c[1], c[2]]
    });
    let c = ((a + b) * 0.5).cast::<f32>();
    Some(RenderBox { centre: [c.x, c.y, c.z], axes, half: [half, half, len / 2.0], rgb })
}

/// The arm's boxes at `pose`: pedestal, links between the DH frames, the
/// suction tool.
pub fn arm_boxes(pose: ArmPose) -> Vec<RenderBox> {
    let q: Joints = pose.q.map(f64::from);
    let points = arm::joint_points(&q);
    let mut boxes = vec![RenderBox::aligned([0.0, 0.0, BASE_HALF[2]], BASE_HALF, CUP_RGB)];
    for pair in points[..7].windows(2) {
        boxes.extend(link(pair[0], pair[1], LINK_HALF, LINK_RGB));
    }
    let cup = if pose.suction { CUP_ON_RGB } else { CUP_RGB };
    boxes.extend(link(points[6], points[7], LINK_HALF * 0.5, cup));
    boxes
}

/// A held block hangs under the tool tip.
fn held_box(block: &BlockState, pose: ArmPose) -> RenderBox {
    let tip = arm::forward(&pose.q.map(f64::from)).0.cast::<f32>();
    RenderBox {
        centre: [tip.x, tip.y, tip.z - BLOCK_HALF],
        axes: block.axes,
        half: [BLOCK_HALF; 3],
        rgb: block.colour.rgb(),
    }
}

/// Everything in `env` with the arm at `pose`: the static scene, the blocks
/// on the table, and a held block under the cup.
pub fn scene_boxes(env: &Env, pose: ArmPose) -> Vec<RenderBox> {
    let world = env.world();
    let mut boxes = vec![FLOOR];
    boxes.extend(static_boxes(world.layout()));
    boxes.extend(world.block_boxes());
    boxes.extend(world.blocks().iter().filter(|b| b.held).map(|b| held_box(b, pose)));
    boxes.extend(arm_boxes(pose));
    boxes
}

/// The boxes at time `t` of a step from `before` to `after` along
/// `trajectory`: while the suction is as it was, the blocks are where they
/// were; once it switches (a pick attaches, a place releases), they are
/// where the step left them.
pub fn step_boxes(before: &Env, after: &Env, trajectory: &Trajectory, t: f32) -> Vec<RenderBox> {
    let Some(pose) = pose_at(trajectory, t) else {
        return scene_boxes(after, ArmPose::home(after));
    };
    let was_holding = before.world().held().is_some();
    let env = if pose.suction == was_holding { before } else { after };
    scene_boxes(env, pose)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dqrm_shared::arm::Waypoint;
    use dqrm_shared::camera::Resolution;
    use dqrm_shared::env::EnvConfig;
    use dqrm_shared::task::{OracleOrder, TaskKind};

    fn trajectory() -> Trajectory {
        let w = |t: f32, a: f32, suction| Waypoint { t, q: [a; 6], suction };
        Trajectory { waypoints: vec![w(0.0, 0.0, false), w(1.0, 1.0, false), w(2.0, 0.0, true)] }
    }

    #[test]
    fn poses_interpolate_between_waypoints_and_hold_at_the_ends() {
        let tr = trajectory();
        assert_eq!(pose_at(&tr, -1.0).map(|p| p.q), Some([0.0; 6]));
        assert_eq!(pose_at(&tr, 0.5).map(|p| p.q), Some([0.5; 6]));
        assert_eq!(pose_at(&tr, 1.5).map(|p| (p.q, p.suction)), Some(([0.5; 6], false)));
        assert_eq!(pose_at(&tr, 9.0).map(|p| (p.q, p.suction)), Some(([0.0; 6], true)));
        assert_eq!(duration(&tr), 2.0);
        assert_eq!(pose_at(&Trajectory::default(), 0.0), None);
    }

    #[test]
    fn a_link_box_spans_its_two_points() {
        let (a, b) = (Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.1, 0.2, 0.0));
        let l = link(a, b, 0.01, LINK_RGB).expect("a real link");
        assert!((l.half[2] - 0.15).abs() < 1e-6);
        assert!((l.centre[2] - 0.15).abs() < 1e-6);
        let axis = Vector3::from(l.axes[2]);
        assert!((axis.z.abs() - 1.0).abs() < 1e-6, "{axis:?}");
        assert!(link(a, a, 0.01, LINK_RGB).is_none());
    }

    #[test]
    fn the_cup_of_a_pick_touches_the_picked_block_and_carries_it_away() {
        let config = EnvConfig::paper(TaskKind::Stack).with_resolution(Resolution::SMALL);
        let mut env = Env::new(config, 1);
        let before = Env::restore(&env.snapshot()).expect("restores");
        let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Stack, OracleOrder::Fixed, 1);
        let step = env.step(oracle.act(&env)).expect("step");
        let tr = &step.info.trajectory;
        let touch = tr.waypoints.iter().find(|w| w.suction).expect("the cup switches on at the block");
        let tip = arm::forward(&touch.q.map(f64::from)).0;
        let block = env.world().blocks().into_iter().find(|b| b.held).expect("held");
        let c = Vector3::from(block.centre).cast::<f64>();
        assert!((tip.xy() - c.xy()).norm() < 0.02, "tip {tip:?} over block {c:?}");
        let blocks = |boxes: &[RenderBox]| -> Vec<RenderBox> {
            boxes.iter().filter(|b| b.half == [BLOCK_HALF; 3]).copied().collect()
        };
        let lifted = |boxes: &[RenderBox]| blocks(boxes).iter().filter(|b| b.centre[2] > 0.2).count();
        // Before the cup switches on every block is on the table; at the
        // end one is carried up under the cup.
        let early = step_boxes(&before, &env, tr, 0.0);
        let late = step_boxes(&before, &env, tr, duration(tr));
        let n = env.world().num_blocks();
        assert_eq!((blocks(&early).len(), blocks(&late).len()), (n, n));
        assert_eq!((lifted(&early), lifted(&late)), (0, 1));
    }
}
