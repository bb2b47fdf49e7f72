//! Q heatmaps as pictures: the viridis colour map blended over the camera
//! image, with the range and the argmax to mark.

use dqrm_shared::camera::Resolution;
pub use dqrm_shared::colormap::viridis;

/// The range of a heatmap: min, max and where the max is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    pub min: f32,
    pub max: f32,
    pub argmax: usize,
}

pub fn range(values: &[f32]) -> Range {
    let mut r = Range { min: f32::INFINITY, max: f32::NEG_INFINITY, argmax: 0 };
    for (i, &q) in values.iter().enumerate() {
        r.min = r.min.min(q);
        if q > r.max {
            r.max = q;
            r.argmax = i;
        }
    }
    r
}

/// `values` (row-major at `res`) coloured over `rgb`, `alpha` of heat, as
/// RGBA bytes; the colour scale spans `scale` (shared by both heatmaps so
/// their colours compare).
pub fn overlay(values: &[f32], rgb: &[u8], res: Resolution, scale: (f32, f32), alpha: f32) -> Vec<u8> {
    let span = (scale.1 - scale.0).max(1e-12);
    let mut out = Vec::with_capacity(4 * res.pixels());
    for (i, &q) in values.iter().enumerate().take(res.pixels()) {
        let c = viridis((q - scale.0) / span);
        for k in 0..3 {
            let base = f32::from(rgb[3 * i + k]);
            out.push((alpha * f32::from(c[k]) + (1.0 - alpha) * base).round() as u8);
        }
        out.push(255);
    }
    out
}

/// The camera image as RGBA bytes.
pub fn rgba(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect()
}

/// A horizontal legend `width` pixels wide: viridis from the low to the
/// high end, RGBA, one row.
pub fn legend(width: usize) -> Vec<u8> {
    (0..width)
        .flat_map(|x| {
            let [r, g, b] = viridis(x as f32 / (width.max(2) - 1) as f32);
            [r, g, b, 255]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_finds_the_first_maximum() {
        let r = range(&[0.1, 0.5, -0.2, 0.5]);
        assert_eq!((r.min, r.max, r.argmax), (-0.2, 0.5, 1));
    }

    #[test]
    fn overlay_colours_each_pixel_by_its_value() {
        let res = Resolution::new(16, 8).expect("valid");
        let values: Vec<f32> = (0..res.pixels()).map(|i| i as f32).collect();
        let rgb = vec![0u8; 3 * res.pixels()];
        let img = overlay(&values, &rgb, res, (0.0, (res.pixels() - 1) as f32), 1.0);
        assert_eq!(img.len(), 4 * res.pixels());
        assert_eq!(img[..3], viridis(0.0));
        assert_eq!(img[img.len() - 4..img.len() - 1], viridis(1.0));
        let half = overlay(&values, &vec![200u8; 3 * res.pixels()], res, (0.0, 1.0), 0.0);
        assert!(half.chunks(4).all(|p| p == [200, 200, 200, 255]));
    }
}
