//! The 3D view's orbit camera: yaw and pitch around a target, zoom by
//! distance, and the presets (top-down as the agent sees it, front, follow
//! the gripper). Matrices are column-major with depth in `[0, 1]`, as wgpu
//! wants them.

use nalgebra::{Matrix4, Point3, Vector3};

/// The centre of the workspace, where the presets look.
const WORKSPACE_CENTRE: [f32; 3] = [0.5, 0.0, 0.0];
const NEAR: f32 = 0.02;
const FAR: f32 = 10.0;
const FOV_Y: f32 = 0.8;
const MIN_DISTANCE: f32 = 0.15;
const MAX_DISTANCE: f32 = 5.0;
/// Just short of straight down, so "right" stays defined.
const MAX_PITCH: f32 = std::f32::consts::FRAC_PI_2 - 1e-4;

/// Where the camera looks from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// Straight down, oriented like the agent's camera image.
    Top,
    /// From in front of the table, facing the robot.
    Front,
    /// Orbiting the tool tip as it moves.
    Follow,
}

impl Preset {
    pub const ALL: [Self; 3] = [Self::Top, Self::Front, Self::Follow];

    pub fn name(self) -> &'static str {
        match self {
            Self::Top => "top",
            Self::Front => "front",
            Self::Follow => "follow",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

/// An orbit camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target: Vector3<f32>,
    /// Around `z`, radians; 0 looks from `+x` towards the robot.
    pub yaw: f32,
    /// Above the table plane, radians.
    pub pitch: f32,
    pub distance: f32,
    /// Whether the target follows the tool tip.
    pub follow: bool,
}

impl OrbitCamera {
    pub fn preset(preset: Preset) -> Self {
        let target = Vector3::from(WORKSPACE_CENTRE);
        match preset {
            Preset::Top => Self { target, yaw: 0.0, pitch: MAX_PITCH, distance: 0.75, follow: false },
            Preset::Front => {
                let target = Vector3::new(0.3, 0.0, 0.15);
                Self { target, yaw: 0.35, pitch: 0.42, distance: 1.25, follow: false }
            }
            Preset::Follow => Self { target, yaw: 0.6, pitch: 0.5, distance: 0.6, follow: true },
        }
    }

    /// Drags by `(dx, dy)` radians.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx;
        self.pitch = (self.pitch + dy).clamp(0.05, MAX_PITCH);
    }

    /// Zooms by `factor` (> 1 moves away).
    pub fn zoom(&mut self, factor: f32) {
        self.distance = (self.distance * factor).clamp(MIN_DISTANCE, MAX_DISTANCE);
    }

    pub fn eye(&self) -> Vector3<f32> {
        let (cp, sp) = (self.pitch.cos(), self.pitch.sin());
        self.target + self.distance * Vector3::new(cp * self.yaw.cos(), cp * self.yaw.sin(), sp)
    }

    /// Screen right, horizontal; with `forward` it fixes "up" even when
    /// looking straight down.
    fn right(&self) -> Vector3<f32> {
        Vector3::new(-self.yaw.sin(), self.yaw.cos(), 0.0)
    }

    pub fn view(&self) -> Matrix4<f32> {
        let eye = self.eye();
        let forward = (self.target - eye).normalize();
        let up = self.right().cross(&forward);
        Matrix4::look_at_rh(&Point3::from(eye), &Point3::from(self.target), &up)
    }

    /// Projection × view for a viewport of `aspect` = width / height.
    pub fn view_proj(&self, aspect: f32) -> Matrix4<f32> {
        perspective(aspect, FOV_Y, NEAR, FAR) * self.view()
    }
}

/// A right-handed perspective projection onto depth `[0, 1]`.
pub fn perspective(aspect: f32, fov_y: f32, near: f32, far: f32) -> Matrix4<f32> {
    let f = 1.0 / (fov_y / 2.0).tan();
    #[rustfmt::skip]
    let m = Matrix4::new(
        f / aspect, 0.0, 0.0, 0.0,
        0.0, f, 0.0, 0.0,
        0.0, 0.0, far / (near - far), near * far / (near - far),
        0.0, 0.0, -1.0, 0.0,
    );
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    fn project(m: &Matrix4<f32>, p: [f32; 3]) -> Vector3<f32> {
        let c = m * Vector4::new(p[0], p[1], p[2], 1.0);
        c.xyz() / c.w
    }

    #[test]
    fn the_top_preset_sees_the_workspace_like_the_agents_camera() {
        let m = OrbitCamera::preset(Preset::Top).view_proj(2.0);
        let centre = project(&m, WORKSPACE_CENTRE);
        assert!(centre.x.abs() < 1e-3 && centre.y.abs() < 1e-3, "{centre:?}");
        // Image right is world +y, image down is world +x.
        assert!(project(&m, [0.5, 0.2, 0.0]).x > 0.1);
        assert!(project(&m, [0.6, 0.0, 0.0]).y < -0.1);
        assert!((0.0..1.0).contains(&centre.z));
    }

    #[test]
    fn orbit_and_zoom_stay_in_range() {
        let mut c = OrbitCamera::preset(Preset::Front);
        c.orbit(0.0, 10.0);
        assert!(c.pitch <= MAX_PITCH);
        c.zoom(1e6);
        assert_eq!(c.distance, MAX_DISTANCE);
        c.zoom(1e-6);
        assert_eq!(c.distance, MIN_DISTANCE);
        assert!(((c.eye() - c.target).norm() - MIN_DISTANCE).abs() < 1e-5);
    }

    #[test]
    fn nearer_points_get_smaller_depth() {
        let m = OrbitCamera::preset(Preset::Front).view_proj(1.5);
        let near = project(&m, [0.6, 0.0, 0.0]).z;
        let far = project(&m, [0.2, 0.0, 0.0]).z;
        assert!(near < far && near > 0.0 && far < 1.0, "{near} {far}");
    }
}
