//! The UR5 arm: Denavit–Hartenberg kinematics, a damped-least-squares
//! inverse kinematics, and the joint-space trajectories of the primitives.
//!
//! The arm is kinematic (it is not simulated by rapier): each primitive asks
//! it for a trajectory, and a target it cannot reach makes the primitive fail
//! before the world changes. Trigonometry goes through `libm`, so
//! trajectories are the same bits natively and in wasm.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix4, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::scene::HOVER_HEIGHT;

/// UR5 standard DH parameters (Universal Robots): `d`, `a`, `alpha`.
const DH_D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
const DH_A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
const DH_ALPHA: [f64; 6] =
    [std::f64::consts::FRAC_PI_2, 0.0, 0.0, std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0];
/// Length of the suction tool along the flange's `z`.
pub const TOOL_LENGTH: f64 = 0.10;
/// Joint limits: ±2π, except the elbow at ±π.
const JOINT_LIMIT: [f64; 6] = [
    2.0 * std::f64::consts::PI,
    2.0 * std::f64::consts::PI,
    std::f64::consts::PI,
    2.0 * std::f64::consts::PI,
    2.0 * std::f64::consts::PI,
    2.0 * std::f64::consts::PI,
];
/// Where the tool waits between primitives: behind the workspace, out of the
/// camera's view (so a held block is not in the image).
pub const HOME_POINT: [f64; 3] = [0.25, 0.0, 0.35];
/// The seed of the first IK solve: elbow up, wrist down.
const SEED: [f64; 6] = [PI, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0];
/// Speed of the tool along straight segments, m/s (Ravens' 0.5 m/s pace);
/// trajectories are timed with it.
pub const TOOL_SPEED: f64 = 0.5;
/// Cartesian samples per vertical (approach/retreat) segment.
const LINEAR_SAMPLES: usize = 4;

const IK_MAX_ITERS: usize = 100;
const IK_POS_TOL: f64 = 1e-4;
const IK_ROT_TOL: f64 = 1e-3;
const IK_DAMPING: f64 = 0.05;

/// Joint angles in radians, base to wrist 3.
pub type Joints = [f64; 6];

/// The pose of every DH frame (0 = base … 6 = flange) for joints `q`.
fn frames(q: &Joints) -> [Matrix4<f64>; 7] {
    let mut out = [Matrix4::identity(); 7];
    for i in 0..6 {
        let (st, ct) = (libm::sin(q[i]), libm::cos(q[i]));
        let (sa, ca) = (libm::sin(DH_ALPHA[i]), libm::cos(DH_ALPHA[i]));
        #[rustfmt::skip]
        let t = Matrix4::new(
            ct, -st * ca,  st * sa, DH_A[i] * ct,
            st,  ct * ca, -ct * sa, DH_A[i] * st,
            0.0,      sa,       ca, DH_D[i],
            0.0,     0.0,      0.0, 1.0,
        );
        out[i + 1] = out[i] * t;
    }
    out
}

/// Tool-tip position and tool axis (`z` of the flange) for joints `q`.
pub fn forward(q: &Joints) -> (Vector3<f64>, Vector3<f64>) {
    let f = frames(q)[6];
    let axis = Vector3::new(f[(0, 2)], f[(1, 2)], f[(2, 2)]);
    let flange = Vector3::new(f[(0, 3)], f[(1, 3)], f[(2, 3)]);
    (flange + axis * TOOL_LENGTH, axis)
}

/// The origins of the DH frames (base … flange) and the tool tip, for
/// drawing the arm: consecutive points are joined by links.
pub fn joint_points(q: &Joints) -> [Vector3<f64>; 8] {
    let f = frames(q);
    let mut out = [Vector3::zeros(); 8];
    for (p, m) in out.iter_mut().zip(&f) {
        *p = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    }
    out[7] = forward(q).0;
    out
}

/// Errors of the arm.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
pub enum ArmError {
    #[error("the UR5 cannot reach ({x:.3}, {y:.3}, {z:.3}) with the tool pointing down")]
    Unreachable { x: f64, y: f64, z: f64 },
}

/// Joints that put the tool tip at `target` pointing straight down, by
/// damped least squares from `seed`.
pub fn inverse(target: Vector3<f64>, seed: &Joints) -> Result<Joints, ArmError> {
    let down = Vector3::new(0.0, 0.0, -1.0);
    let mut q = *seed;
    for _ in 0..IK_MAX_ITERS {
        let fr = frames(&q);
        let (tip, axis) = forward(&q);
        let e_pos = target - tip;
        let e_rot = axis.cross(&down);
        if e_pos.norm() < IK_POS_TOL && e_rot.norm() < IK_ROT_TOL && axis.dot(&down) > 0.0 {
            return within_limits(q).ok_or_else(|| unreachable(target));
        }
        let mut jac = Matrix6::zeros();
        for i in 0..6 {
            let z = Vector3::new(fr[i][(0, 2)], fr[i][(1, 2)], fr[i][(2, 2)]);
            let o = Vector3::new(fr[i][(0, 3)], fr[i][(1, 3)], fr[i][(2, 3)]);
            let jv = z.cross(&(tip - o));
            for r in 0..3 {
                jac[(r, i)] = jv[r];
                jac[(r + 3, i)] = z[r];
            }
        }
        let e = Vector6::new(e_pos.x, e_pos.y, e_pos.z, e_rot.x, e_rot.y, e_rot.z);
        let jjt = jac * jac.transpose() + Matrix6::identity() * (IK_DAMPING * IK_DAMPING);
        let Some(y) = jjt.lu().solve(&e) else { break };
        let dq = jac.transpose() * y;
        for i in 0..6 {
            q[i] += dq[i];
        }
    }
    Err(unreachable(target))
}

fn within_limits(q: Joints) -> Option<Joints> {
    q.iter().zip(JOINT_LIMIT).all(|(a, l)| a.abs() <= l).then_some(q)
}

fn unreachable(t: Vector3<f64>) -> ArmError {
    ArmError::Unreachable { x: t.x, y: t.y, z: t.z }
}

/// One point of a joint-space trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Seconds from the start of the primitive.
    pub t: f32,
    /// Joint angles, radians.
    pub q: [f32; 6],
    /// Whether the suction holds a block from this point on.
    pub suction: bool,
}

/// The joint-space trajectory of one primitive, for the browser to animate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub waypoints: Vec<Waypoint>,
}

/// The joints of the home pose.
pub fn home() -> Joints {
    // The seed is chosen so that this converges; a test guards it.
    inverse(Vector3::from(HOME_POINT), &SEED).expect("home pose should be reachable")
}

/// Plans home → above `target` → `target` → above → home, the suction
/// switching to `suction_after` at the target. Fails if any sample on the
/// way is out of reach.
pub fn plan_primitive(
    home_q: &Joints,
    target: Vector3<f64>,
    suction_before: bool,
    suction_after: bool,
) -> Result<Trajectory, ArmError> {
    let above = target + Vector3::new(0.0, 0.0, f64::from(HOVER_HEIGHT));
    let home_tip = Vector3::from(HOME_POINT);
    let mut waypoints = Vec::with_capacity(2 * LINEAR_SAMPLES + 3);
    let mut t = 0.0;
    let mut q = *home_q;
    let mut push = |q: &Joints, t: f64, suction: bool| {
        waypoints.push(Waypoint { t: t as f32, q: q.map(|a| a as f32), suction });
    };
    push(&q, t, suction_before);
    // Transit (a joint move) to above the target.
    q = inverse(above, &q)?;
    t += (above - home_tip).norm() / TOOL_SPEED;
    push(&q, t, suction_before);
    // Straight down and back up, sampled so the browser follows a line.
    let step = f64::from(HOVER_HEIGHT) / LINEAR_SAMPLES as f64 / TOOL_SPEED;
    for k in 1..=LINEAR_SAMPLES {
        let p = above.lerp(&target, k as f64 / LINEAR_SAMPLES as f64);
        q = inverse(p, &q)?;
        t += step;
        let at_target = k == LINEAR_SAMPLES;
        push(&q, t, if at_target { suction_after } else { suction_before });
    }
    for k in 1..=LINEAR_SAMPLES {
        let p = target.lerp(&above, k as f64 / LINEAR_SAMPLES as f64);
        q = inverse(p, &q)?;
        t += step;
        push(&q, t, suction_after);
    }
    t += (home_tip - above).norm() / TOOL_SPEED;
    push(home_q, t, suction_after);
    Ok(Trajectory { waypoints })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{WORKSPACE_X, WORKSPACE_Y};

    #[test]
    fn forward_of_zero_joints_matches_the_ur5_dh_table() {
        // At q = 0 the UR5 lies stretched along -x: flange at
        // (a2 + a3, -(d4 + d6 ... )) as the DH chain gives.
        let f = frames(&[0.0; 6])[6];
        let x = DH_A[1] + DH_A[2];
        let y = -(DH_D[3] + DH_D[5]);
        let z = DH_D[0] - DH_D[4];
        assert!((f[(0, 3)] - x).abs() < 1e-12, "{}", f[(0, 3)]);
        assert!((f[(1, 3)] - y).abs() < 1e-12, "{}", f[(1, 3)]);
        assert!((f[(2, 3)] - z).abs() < 1e-12, "{}", f[(2, 3)]);
    }

    #[test]
    fn ik_reaches_the_workspace_corners_at_table_and_hover_height() {
        let h = home();
        for x in [WORKSPACE_X.0, WORKSPACE_X.1] {
            for y in [WORKSPACE_Y.0, WORKSPACE_Y.1] {
                for z in [0.0, 0.04, f64::from(HOVER_HEIGHT) + 0.08] {
                    let t = Vector3::new(f64::from(x), f64::from(y), z);
                    let q = inverse(t, &h).expect("workspace should be reachable");
                    let (tip, axis) = forward(&q);
                    assert!((tip - t).norm() < 2e-4, "{t:?} -> {tip:?}");
                    assert!(axis.z < -0.999, "{axis:?}");
                }
            }
        }
    }

    #[test]
    fn ik_rejects_a_point_beyond_reach() {
        let far = Vector3::new(1.5, 0.0, 0.0);
        assert!(matches!(inverse(far, &home()), Err(ArmError::Unreachable { .. })));
    }

    #[test]
    fn primitive_trajectory_starts_and_ends_home_and_touches_the_target() {
        let h = home();
        let target = Vector3::new(0.5, 0.1, 0.04);
        let tr = plan_primitive(&h, target, false, true).expect("reachable");
        let first = &tr.waypoints[0];
        let last = tr.waypoints.last().expect("non-empty");
        assert_eq!(first.q, last.q);
        assert!(!first.suction && last.suction);
        let touch = &tr.waypoints[1 + LINEAR_SAMPLES];
        let (tip, _) = forward(&touch.q.map(f64::from));
        assert!((tip - target).norm() < 1e-3, "{tip:?}");
        assert!(tr.waypoints.windows(2).all(|w| w[0].t < w[1].t));
    }
}
