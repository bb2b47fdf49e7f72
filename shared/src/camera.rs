//! The top-down orthographic camera: resolutions and the pixel ↔ world
//! conversions, written once.
//!
//! Pixel `(u, v)` is column `u` (along world `+y`) and row `v` (along world
//! `+x`); its centre is at
//! `x = WORKSPACE_X.0 + (v + ½)·s`, `y = WORKSPACE_Y.0 + (u + ½)·s`,
//! where `s = (WORKSPACE_Y.1 − WORKSPACE_Y.0) / width` is the pixel size.
//! Because the workspace is 2:1, `height = width / 2` and pixels are square.

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::scene::{WORKSPACE_X, WORKSPACE_Y};

/// Image size in pixels. Always `width == 2 * height` (square pixels over
/// the 2:1 workspace).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resolution {
    pub width: u32,
    pub height: u32,
}

/// Errors of camera configuration.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ResolutionError {
    #[error("resolution {0}x{1} is not 2:1 (width must be twice the height)")]
    NotTwoToOne(u32, u32),
    #[error("resolution {0}x{1} is out of range (height must be 8..=1024)")]
    OutOfRange(u32, u32),
    #[error("cannot parse resolution {0:?}: expected WxH (e.g. 160x80) or a preset (paper, half, small)")]
    Parse(String),
}

impl Resolution {
    /// The paper's 320×160.
    pub const PAPER: Self = Self { width: 320, height: 160 };
    /// 160×80.
    pub const HALF: Self = Self { width: 160, height: 80 };
    /// 64×32, for fast CPU training.
    pub const SMALL: Self = Self { width: 64, height: 32 };
    /// What every command uses when none is given (`--resolution`).
    pub const DEFAULT: Self = Self::SMALL;

    /// Checks the 2:1 aspect and a sane size.
    pub fn new(width: u32, height: u32) -> Result<Self, ResolutionError> {
        if !(8..=1024).contains(&height) {
            return Err(ResolutionError::OutOfRange(width, height));
        }
        if width != 2 * height {
            return Err(ResolutionError::NotTwoToOne(width, height));
        }
        Ok(Self { width, height })
    }

    /// Validates a deserialised value (serde cannot run `new`).
    pub fn validate(self) -> Result<Self, ResolutionError> {
        Self::new(self.width, self.height)
    }

    /// Number of pixels.
    pub fn pixels(self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Edge of one pixel in metres.
    pub fn pixel_size(self) -> f32 {
        (WORKSPACE_Y.1 - WORKSPACE_Y.0) / self.width as f32
    }

    /// Row-major index of pixel `(u, v)`.
    pub fn index(self, u: u32, v: u32) -> usize {
        v as usize * self.width as usize + u as usize
    }

    /// Whether `(u, v)` lies in the image.
    pub fn contains(self, u: u32, v: u32) -> bool {
        u < self.width && v < self.height
    }

    /// World `(x, y)` of the centre of pixel `(u, v)`.
    pub fn world_xy_from_pixel(self, u: u32, v: u32) -> Point2<f32> {
        let s = self.pixel_size();
        Point2::new(WORKSPACE_X.0 + (v as f32 + 0.5) * s, WORKSPACE_Y.0 + (u as f32 + 0.5) * s)
    }

    /// World point of pixel `(u, v)` at height `z` (from the depth image).
    pub fn world_from_pixel(self, u: u32, v: u32, z: f32) -> Point3<f32> {
        let p = self.world_xy_from_pixel(u, v);
        Point3::new(p.x, p.y, z)
    }

    /// The pixel `(u, v)` whose footprint contains world `(x, y)`, or `None`
    /// outside the workspace.
    pub fn pixel_from_world(self, x: f32, y: f32) -> Option<(u32, u32)> {
        let s = self.pixel_size();
        let fu = ((y - WORKSPACE_Y.0) / s).floor();
        let fv = ((x - WORKSPACE_X.0) / s).floor();
        if fu < 0.0 || fv < 0.0 || fu >= self.width as f32 || fv >= self.height as f32 {
            return None;
        }
        Some((fu as u32, fv as u32))
    }

    /// Continuous pixel coordinates `(u, v)` of world `(x, y)` (pixel centres
    /// at `k + ½`), unbounded; the renderer uses it for footprints.
    pub fn pixel_coords(self, x: f32, y: f32) -> (f32, f32) {
        let s = self.pixel_size();
        ((y - WORKSPACE_Y.0) / s, (x - WORKSPACE_X.0) / s)
    }
}

impl Default for Resolution {
    fn default() -> Self {
        Self::PAPER
    }
}

impl std::fmt::Display for Resolution {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

impl std::str::FromStr for Resolution {
    type Err = ResolutionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "paper" => return Ok(Self::PAPER),
            "half" => return Ok(Self::HALF),
            "small" => return Ok(Self::SMALL),
            _ => {}
        }
        let parse = || -> Option<(u32, u32)> {
            let (w, h) = s.trim().split_once(['x', 'X'])?;
            Some((w.parse().ok()?, h.parse().ok()?))
        };
        let (w, h) = parse().ok_or_else(|| ResolutionError::Parse(s.to_string()))?;
        Self::new(w, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_world_round_trip_every_pixel_of_every_preset() {
        for res in [Resolution::PAPER, Resolution::HALF, Resolution::SMALL] {
            for v in 0..res.height {
                for u in 0..res.width {
                    let p = res.world_xy_from_pixel(u, v);
                    assert_eq!(res.pixel_from_world(p.x, p.y), Some((u, v)), "{res} ({u},{v})");
                }
            }
        }
    }

    #[test]
    fn corners_map_to_workspace_corners() {
        let res = Resolution::PAPER;
        let s = res.pixel_size();
        assert_eq!(s, 0.5 / 320.0);
        let p = res.world_xy_from_pixel(0, 0);
        assert!((p.x - (WORKSPACE_X.0 + s / 2.0)).abs() < 1e-7);
        assert!((p.y - (WORKSPACE_Y.0 + s / 2.0)).abs() < 1e-7);
        let q = res.world_xy_from_pixel(319, 159);
        assert!((q.x - (WORKSPACE_X.1 - s / 2.0)).abs() < 1e-6);
        assert!((q.y - (WORKSPACE_Y.1 - s / 2.0)).abs() < 1e-6);
        assert_eq!(res.pixel_from_world(WORKSPACE_X.0 - 1e-4, 0.0), None);
        assert_eq!(res.pixel_from_world(0.5, WORKSPACE_Y.1 + 1e-4), None);
    }

    #[test]
    fn parses_presets_and_rejects_bad_sizes() {
        assert_eq!("paper".parse(), Ok(Resolution::PAPER));
        assert_eq!("160x80".parse(), Ok(Resolution::HALF));
        assert_eq!("64X32".parse(), Ok(Resolution::SMALL));
        assert_eq!("100x80".parse::<Resolution>(), Err(ResolutionError::NotTwoToOne(100, 80)));
        assert!(matches!("abc".parse::<Resolution>(), Err(ResolutionError::Parse(_))));
        assert_eq!("8x4".parse::<Resolution>(), Err(ResolutionError::OutOfRange(8, 4)));
    }
}
