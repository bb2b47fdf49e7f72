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

/// Panels of `w × h` RGB pixels laid out as rows (every row as long as the
/// first), `gap` white pixels between them, each pixel enlarged to a
/// `scale × scale` square: `(width, height, rgb)` of the whole image.
pub fn grid(rows: &[Vec<Vec<u8>>], (w, h): (usize, usize), gap: usize, scale: usize) -> (u32, u32, Vec<u8>) {
    let cols = rows.first().map_or(0, Vec::len);
    let (total_w, total_h) =
        (cols * w + cols.saturating_sub(1) * gap, rows.len() * h + rows.len().saturating_sub(1) * gap);
    let mut img = vec![255u8; total_w * total_h * 3];
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), cols, "every row of a grid has as many panels");
        for (c, panel) in row.iter().enumerate() {
            assert_eq!(panel.len(), w * h * 3, "a panel is w × h RGB pixels");
            for y in 0..h {
                let dst = ((r * (h + gap) + y) * total_w + c * (w + gap)) * 3;
                img[dst..dst + 3 * w].copy_from_slice(&panel[y * w * 3..(y + 1) * w * 3]);
            }
        }
    }
    let k = scale.max(1);
    let big: Vec<u8> = (0..total_h * k)
        .flat_map(|y| (0..total_w * k).map(move |x| (y / k) * total_w + x / k))
        .flat_map(|i| [img[3 * i], img[3 * i + 1], img[3 * i + 2]])
        .collect();
    ((total_w * k) as u32, (total_h * k) as u32, big)
}

/// The `(min, max)` of `values`.
pub fn range(values: &[f32]) -> (f32, f32) {
    values.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_places_each_panel_and_leaves_white_gaps() {
        let panel = |v: u8| vec![v; 6]; // 2 × 1 RGB pixels
        let (w, h, rgb) = grid(&[vec![panel(10), panel(20)], vec![panel(30), panel(40)]], (2, 1), 1, 1);
        assert_eq!((w, h), (5, 3));
        let px = |x: usize, y: usize| rgb[(y * 5 + x) * 3];
        assert_eq!([px(0, 0), px(1, 0), px(2, 0), px(3, 0), px(4, 0)], [10, 10, 255, 20, 20]);
        assert_eq!(px(0, 1), 255, "the gap between rows");
        assert_eq!([px(1, 2), px(3, 2)], [30, 40]);
        let (w2, h2, big) = grid(&[vec![panel(7)]], (2, 1), 1, 3);
        assert_eq!((w2, h2, big.len()), (6, 3, 6 * 3 * 3));
    }
}
