//! An agent's action: a primitive (pick or place) at a camera pixel. Its
//! own module, so the networks, the API and the episode format name it
//! without depending on the environment.

use serde::{Deserialize, Serialize};

/// Which primitive an action runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Primitive {
    Pick,
    Place,
}

/// A primitive at pixel `(u, v)` (column, row) of the top-down camera; the
/// height comes from the depth image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Action {
    pub primitive: Primitive,
    pub u: u32,
    pub v: u32,
}

impl Action {
    pub fn pick(u: u32, v: u32) -> Self {
        Self { primitive: Primitive::Pick, u, v }
    }

    pub fn place(u: u32, v: u32) -> Self {
        Self { primitive: Primitive::Place, u, v }
    }
}
