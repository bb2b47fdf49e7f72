//! The one place where rapier's glam-based math meets nalgebra and plain
//! arrays.

use nalgebra::{Point3, Vector3};
use rapier3d::math::{Rotation, Vector};

/// rapier vector → nalgebra (f64, for the arm).
pub fn vector_to_na64(v: Vector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// nalgebra point → rapier vector.
pub fn point_to_rapier(p: Point3<f32>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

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
