//! An episode as an image strip: one row per state, the camera image and
//! the pick and place heatmaps side by side, each scaled up, as RGBA for
//! the page to encode as PNG.

use dqrm_shared::camera::Resolution;

use crate::heat;

/// Pixels between tiles.
const GAP: usize = 4;
const GAP_RGBA: [u8; 4] = [255, 255, 255, 255];

/// One state of the strip: its camera image and, when a policy was loaded,
/// both heatmaps.
pub struct StripRow {
    pub rgb: Vec<u8>,
    pub heat: Option<(Vec<f32>, Vec<f32>)>,
}

/// A picture `width × height` in RGBA.
pub struct Picture {
    pub width: usize,
    pub height: usize,
    pub rgba: Vec<u8>,
}

impl Picture {
    fn blank(width: usize, height: usize) -> Self {
        Self { width, height, rgba: GAP_RGBA.repeat(width * height) }
    }

    /// Draws `tile` (at `res`, RGBA) scaled by `scale` with its top-left
    /// corner at `(x, y)`.
    fn blit(&mut self, tile: &[u8], res: Resolution, scale: usize, x: usize, y: usize) {
        let (w, h) = (res.width as usize, res.height as usize);
        for ty in 0..h * scale {
            for tx in 0..w * scale {
                let src = 4 * ((ty / scale) * w + tx / scale);
                let dst = 4 * ((y + ty) * self.width + x + tx);
                self.rgba[dst..dst + 4].copy_from_slice(&tile[src..src + 4]);
            }
        }
    }
}

/// The strip of `rows` at `res`, each tile scaled by `scale`; heatmaps share
/// one colour scale over the whole episode.
pub fn compose(rows: &[StripRow], res: Resolution, scale: usize) -> Picture {
    let (tw, th) = (res.width as usize * scale, res.height as usize * scale);
    let tiles = if rows.iter().any(|r| r.heat.is_some()) { 3 } else { 1 };
    let mut pic = Picture::blank(tiles * tw + (tiles + 1) * GAP, rows.len() * (th + GAP) + GAP);
    let all: Vec<f32> =
        rows.iter().filter_map(|r| r.heat.as_ref()).flat_map(|(p, l)| p.iter().chain(l)).copied().collect();
    let r = heat::range(&all);
    for (i, row) in rows.iter().enumerate() {
        let y = GAP + i * (th + GAP);
        pic.blit(&heat::rgba(&row.rgb), res, scale, GAP, y);
        if let Some((pick, place)) = &row.heat {
            for (k, values) in [pick, place].into_iter().enumerate() {
                let tile = heat::overlay(values, &row.rgb, res, (r.min, r.max), 0.75);
                pic.blit(&tile, res, scale, GAP + (k + 1) * (tw + GAP), y);
            }
        }
    }
    pic
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_and_tiles_land_where_they_should() {
        let res = Resolution::new(16, 8).expect("valid");
        let n = res.pixels();
        let rows = vec![
            StripRow { rgb: vec![10; 3 * n], heat: Some((vec![0.0; n], vec![1.0; n])) },
            StripRow { rgb: vec![20; 3 * n], heat: None },
        ];
        let pic = compose(&rows, res, 2);
        assert_eq!((pic.width, pic.height), (3 * 32 + 4 * GAP, 2 * (16 + GAP) + GAP));
        let at = |x: usize, y: usize| &pic.rgba[4 * (y * pic.width + x)..4 * (y * pic.width + x) + 4];
        assert_eq!(at(GAP, GAP), [10, 10, 10, 255]);
        assert_eq!(at(GAP, GAP + 16 + GAP), [20, 20, 20, 255]);
        assert_eq!(at(0, 0), GAP_RGBA);
        // The place heatmap holds the episode's maximum: the brightest colour.
        let place = at(GAP + 2 * (32 + GAP), GAP);
        let top = heat::viridis(1.0);
        assert!(
            (0..3).all(|k| (i32::from(place[k]) - (0.75 * f32::from(top[k]) + 0.25 * 10.0).round() as i32).abs() <= 1)
        );
    }
}
