//! PNG output of camera frames.

use std::path::Path;

use anyhow::{Context, Result};
use dqrm_shared::colormap::viridis;
use dqrm_shared::render::Frame;

use crate::files::write_atomic;

/// Encodes 8-bit RGB pixels as PNG.
pub fn encode_rgb(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().context("encoding PNG")?;
    w.write_image_data(rgb).context("encoding PNG")?;
    w.finish().context("encoding PNG")?;
    Ok(out)
}

/// The depth (height) image as grey levels: black at the table, white at
/// `max_height` metres and above.
pub fn depth_to_grey_rgb(frame: &Frame, max_height: f32) -> Vec<u8> {
    frame
        .depth
        .iter()
        .flat_map(|&h| {
            let g = ((h / max_height).clamp(0.0, 1.0) * 255.0).round() as u8;
            [g, g, g]
        })
        .collect()
}

/// Writes the RGB view to `path`.
pub fn save_rgb(frame: &Frame, path: &Path) -> Result<()> {
    let r = frame.resolution;
    write_atomic(path, &encode_rgb(r.width, r.height, &frame.rgb)?)
}

/// Writes the depth view to `path`.
pub fn save_depth(frame: &Frame, path: &Path, max_height: f32) -> Result<()> {
    let r = frame.resolution;
    write_atomic(path, &encode_rgb(r.width, r.height, &depth_to_grey_rgb(frame, max_height))?)
}

/// Q values as colours of the viridis map, `lo` dark purple to `hi` yellow.
pub fn heat_rgb(values: &[f32], lo: f32, hi: f32) -> Vec<u8> {
    let span = (hi - lo).max(1e-12);
    values.iter().flat_map(|&v| viridis((v - lo) / span)).collect()
}
