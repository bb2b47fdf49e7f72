//! The one place where rapier's glam-based math meets plain arrays (the
//! arm and camera use nalgebra; they take arrays or scalars from here).

use rapier3d::math::{Rotation, Vector};

/// rapier vector → array.
pub fn vector_to_array(v: Vector) -> [f32; 3] {
    [v.x, v.y, v.z]
}

/// The columns of a rotation: `axes[i]` is local axis `i` in world space.
pub fn rotation_axes(r: Rotation) -> [[f32; 3]; 3] {
    [vector_to_array(r * Vector::X), vector_to_array(r * Vector::Y), vector_to_array(r * Vector::Z)]
}

/// Quaternion as `[x, y, z, w]`.
pub fn rotation_to_array(r: Rotation) -> [f32; 4] {
    [r.x, r.y, r.z, r.w]
}
