//! Every constant of the physical scene, defined once.
//!
//! Frame: metres, `z` up, the UR5 base at the origin. The workspace is the
//! rectangle the top-down camera sees: image rows run along `+x`, image
//! columns along `+y` (as in Ravens), so the 2:1 image (320×160 in the paper)
//! covers 0.5 m of `y` by 0.25 m of `x`.

/// Workspace bounds along `x` (image rows), metres.
pub const WORKSPACE_X: (f32, f32) = (0.375, 0.625);
/// Workspace bounds along `y` (image columns), metres.
pub const WORKSPACE_Y: (f32, f32) = (-0.25, 0.25);

/// Half the edge of every cube block (4 cm cubes).
pub const BLOCK_HALF: f32 = 0.02;
/// Mass of one block, kg.
pub const BLOCK_MASS: f32 = 0.1;
/// Friction coefficient of blocks, table and container.
pub const FRICTION: f32 = 0.5;

/// The table's top is the plane `z = 0`; it extends this far beyond the
/// workspace on every side, so a block pushed past the edge falls off.
pub const TABLE_MARGIN: f32 = 0.03;
/// Thickness of the table slab below `z = 0`.
pub const TABLE_THICKNESS: f32 = 0.02;
/// A block whose centre is below this height has fallen off the table.
pub const FALLEN_Z: f32 = -0.02;

/// Kitting container centre `(x, y)`.
pub const CONTAINER_CENTRE: (f32, f32) = (0.5, 0.15);
/// Inner size of the container `(x, y)`.
pub const CONTAINER_INNER: (f32, f32) = (0.08, 0.195);
/// Wall thickness, wall height and floor thickness of the container.
pub const CONTAINER_WALL_T: f32 = 0.005;
pub const CONTAINER_WALL_H: f32 = 0.02;
pub const CONTAINER_FLOOR_T: f32 = 0.004;
/// Plates: square, half edge, thickness, and spacing along `y`.
pub const PLATE_HALF: f32 = 0.0275;
pub const PLATE_T: f32 = 0.003;
pub const PLATE_SPACING: f32 = 0.065;
/// Height of a plate's top surface above the table.
pub const PLATE_TOP_Z: f32 = CONTAINER_FLOOR_T + PLATE_T;

/// Blocks are spawned at least this far from the workspace edge and from
/// each other (centre to centre).
pub const SPAWN_EDGE_MARGIN: f32 = 0.035;
pub const SPAWN_MIN_SEPARATION: f32 = 0.08;

/// Height of the gripper's approach and retreat waypoints above the target.
pub const HOVER_HEIGHT: f32 = 0.15;
/// Clearance left under a block when the suction releases it.
pub const RELEASE_CLEARANCE: f32 = 0.002;

/// Linear RGB colours in `[0, 1]`.
pub type Rgb = [f32; 3];
pub const TABLE_RGB: Rgb = [0.30, 0.30, 0.32];
pub const FLOOR_RGB: Rgb = [0.12, 0.12, 0.12];
pub const CONTAINER_RGB: Rgb = [0.60, 0.60, 0.60];
/// The distinct plate (plate 1) and the two others.
pub const PLATE_DISTINCT_RGB: Rgb = [0.95, 0.85, 0.30];
pub const PLATE_RGB: Rgb = [0.85, 0.75, 0.30];

/// Centre `(x, y)` of plate `i` (0 = the distinct plate at the end nearest
/// the blocks, 1 = the middle plate, 2 = the far plate).
pub fn plate_centre(i: usize) -> (f32, f32) {
    let (cx, cy) = CONTAINER_CENTRE;
    (cx, cy + (i as f32 - 1.0) * PLATE_SPACING)
}
