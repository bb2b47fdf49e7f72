//! The CPU RGB-D renderer of the top-down orthographic camera.
//!
//! Every object of the scene is an oriented box. For each pixel whose centre
//! lies in a box's footprint, a vertical ray from above is intersected with
//! the box (slab test in the box frame); the highest hit wins the height and
//! the colour, shaded by the `z` of the face normal. Static boxes (table,
//! container, plates) are rendered once into a background that each frame
//! copies. Only `+ − × ÷` on `f32`: the same bits natively and in wasm.

use serde::{Deserialize, Serialize};

use crate::camera::Resolution;
use crate::scene::Rgb;

/// The rays start at this height; nothing in the scene is taller.
const RAY_TOP_Z: f32 = 1.0;
/// Brightness of a vertical face; a face facing up is at 1.
const AMBIENT: f32 = 0.55;

/// An oriented box to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderBox {
    pub centre: [f32; 3],
    /// `axes[i]` is the box's local axis `i` in world coordinates (unit).
    pub axes: [[f32; 3]; 3],
    pub half: [f32; 3],
    pub rgb: Rgb,
}

impl RenderBox {
    /// An axis-aligned box.
    pub fn aligned(centre: [f32; 3], half: [f32; 3], rgb: Rgb) -> Self {
        let axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        Self { centre, axes, half, rgb }
    }

    /// World-space `(x_min, x_max, y_min, y_max)` of the box's footprint.
    fn footprint(&self) -> (f32, f32, f32, f32) {
        let mut ext = [0.0f32; 2];
        for (k, e) in ext.iter_mut().enumerate() {
            *e = (0..3).map(|i| (self.axes[i][k] * self.half[i]).abs()).sum();
        }
        let [cx, cy, _] = self.centre;
        (cx - ext[0], cx + ext[0], cy - ext[1], cy + ext[1])
    }

    /// Height of the first hit of the downward ray at `(x, y)` and the `z`
    /// of the normal of the face it enters through.
    fn hit(&self, x: f32, y: f32) -> Option<(f32, f32)> {
        let rel = [x - self.centre[0], y - self.centre[1], RAY_TOP_Z - self.centre[2]];
        let mut t_near = f32::NEG_INFINITY;
        let mut t_far = f32::INFINITY;
        let mut normal_z = 1.0;
        for i in 0..3 {
            let a = self.axes[i];
            let origin = a[0] * rel[0] + a[1] * rel[1] + a[2] * rel[2];
            let dir = -a[2];
            let h = self.half[i];
            if dir.abs() < 1e-9 {
                if origin.abs() > h {
                    return None;
                }
                continue;
            }
            let t1 = (-h - origin) / dir;
            let t2 = (h - origin) / dir;
            let (tn, tf) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
            if tn > t_near {
                t_near = tn;
                // Entered through the face whose outward normal opposes `dir`.
                normal_z = if dir > 0.0 { -a[2] } else { a[2] };
            }
            t_far = t_far.min(tf);
        }
        (t_near <= t_far && t_near >= 0.0).then_some((RAY_TOP_Z - t_near, normal_z))
    }
}

/// One RGB-D frame: `rgb` is row-major `H×W×3` bytes, `depth` row-major
/// `H×W` heights in metres above the table (the paper's depth camera turned
/// into a heightmap).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub resolution: Resolution,
    pub rgb: Vec<u8>,
    pub depth: Vec<f32>,
}

impl Frame {
    /// Height at pixel `(u, v)`; the caller checks bounds.
    pub fn height_at(&self, u: u32, v: u32) -> f32 {
        self.depth[self.resolution.index(u, v)]
    }

    /// RGB at pixel `(u, v)`.
    pub fn rgb_at(&self, u: u32, v: u32) -> [u8; 3] {
        let i = 3 * self.resolution.index(u, v);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Renders frames at one resolution over a cached static background.
#[derive(Clone, Debug)]
pub struct Renderer {
    background: Frame,
}

impl Renderer {
    /// Renders the static boxes once; `floor` is the colour outside them.
    pub fn new(resolution: Resolution, static_boxes: &[RenderBox], floor: Rgb) -> Self {
        let n = resolution.pixels();
        let mut background = Frame {
            resolution,
            rgb: [to_u8(floor[0]), to_u8(floor[1]), to_u8(floor[2])].repeat(n),
            depth: vec![f32::NEG_INFINITY; n],
        };
        for b in static_boxes {
            draw_box(&mut background, b);
        }
        for d in &mut background.depth {
            if *d == f32::NEG_INFINITY {
                *d = 0.0;
            }
        }
        Self { background }
    }

    pub fn resolution(&self) -> Resolution {
        self.background.resolution
    }

    /// The background with `boxes` drawn over it.
    pub fn render(&self, boxes: &[RenderBox]) -> Frame {
        let mut frame = self.background.clone();
        for b in boxes {
            draw_box(&mut frame, b);
        }
        frame
    }

    /// The height that `render(boxes)` gives pixel `(u, v)`, bit for bit,
    /// without rendering the frame (a replay that reads no images); the
    /// caller checks bounds.
    pub fn height_at(&self, boxes: &[RenderBox], u: u32, v: u32) -> f32 {
        let res = self.resolution();
        let mut height = self.background.height_at(u, v);
        for b in boxes {
            let (ua, ub, va, vb) = pixel_span(res, b);
            if !(ua..ub).contains(&u) || !(va..vb).contains(&v) {
                continue;
            }
            let p = res.world_xy_from_pixel(u, v);
            if let Some((z, _)) = b.hit(p.x, p.y).filter(|(z, _)| *z > height) {
                height = z;
            }
        }
        height
    }
}

/// The pixels `[ua, ub) × [va, vb)` whose centres (k + ½) can lie inside
/// the footprint of `b`.
fn pixel_span(res: Resolution, b: &RenderBox) -> (u32, u32, u32, u32) {
    let (x0, x1, y0, y1) = b.footprint();
    let (u0, v0) = res.pixel_coords(x0, y0);
    let (u1, v1) = res.pixel_coords(x1, y1);
    let range = |lo: f32, hi: f32, n: u32| -> (u32, u32) {
        let a = (lo - 0.5).ceil().max(0.0);
        let b = ((hi - 0.5).floor() + 1.0).clamp(0.0, n as f32);
        (a.min(n as f32) as u32, b as u32)
    };
    let (ua, ub) = range(u0, u1, res.width);
    let (va, vb) = range(v0, v1, res.height);
    (ua, ub, va, vb)
}

fn draw_box(frame: &mut Frame, b: &RenderBox) {
    let res = frame.resolution;
    let (ua, ub, va, vb) = pixel_span(res, b);
    for v in va..vb {
        for u in ua..ub {
            let p = res.world_xy_from_pixel(u, v);
            let Some((z, normal_z)) = b.hit(p.x, p.y) else { continue };
            let i = res.index(u, v);
            if z > frame.depth[i] {
                frame.depth[i] = z;
                let shade = AMBIENT + (1.0 - AMBIENT) * normal_z.abs();
                for k in 0..3 {
                    frame.rgb[3 * i + k] = to_u8(b.rgb[k] * shade);
                }
            }
        }
    }
}

fn to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligned_box_has_its_top_height_and_full_colour_inside_and_nothing_outside() {
        let res = Resolution::PAPER;
        let r = Renderer::new(res, &[], [0.0, 0.0, 0.0]);
        let b = RenderBox::aligned([0.5, 0.0, 0.02], [0.02, 0.02, 0.02], [1.0, 0.0, 0.0]);
        let f = r.render(&[b]);
        let (u, v) = res.pixel_from_world(0.5, 0.0).expect("centre is in view");
        assert!((f.height_at(u, v) - 0.04).abs() < 1e-6);
        assert_eq!(f.rgb_at(u, v), [255, 0, 0]);
        let (u, v) = res.pixel_from_world(0.5, 0.05).expect("in view");
        assert_eq!(f.height_at(u, v), 0.0);
        assert_eq!(f.rgb_at(u, v), [0, 0, 0]);
        // 4 cm at 1.5625 mm per pixel: 25.6 pixels wide, so 25 or 26 columns.
        let (_, vc) = res.pixel_from_world(0.5, 0.0).expect("in view");
        let cols = (0..res.width).filter(|&u| f.height_at(u, vc) > 0.0).count();
        assert!((25..=26).contains(&cols), "{cols}");
    }

    #[test]
    fn tilted_box_shows_a_side_face_darker_than_its_top() {
        let res = Resolution::PAPER;
        let r = Renderer::new(res, &[], [0.0, 0.0, 0.0]);
        // Rotated 45° about x: two faces seen from above at 1/√2 each.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let axes = [[1.0, 0.0, 0.0], [0.0, s, s], [0.0, -s, s]];
        let b = RenderBox { centre: [0.5, 0.0, 0.03], axes, half: [0.02; 3], rgb: [1.0; 3] };
        let f = r.render(&[b]);
        let (u, v) = res.pixel_from_world(0.5, 0.0).expect("in view");
        // The ridge is at the centre, √2·2 cm above it.
        assert!((f.height_at(u, v) - (0.03 + 0.02 * std::f32::consts::SQRT_2)).abs() < 2e-3);
        let shade = to_u8(AMBIENT + (1.0 - AMBIENT) * s);
        assert_eq!(f.rgb_at(u + 3, v), [shade; 3]);
    }

    #[test]
    fn one_pixel_heights_equal_the_rendered_frame_bit_for_bit() {
        let res = Resolution::SMALL;
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let table = RenderBox::aligned([0.5, 0.0, -0.01], [0.3, 0.6, 0.01], [0.5; 3]);
        let tilted = RenderBox {
            centre: [0.45, 0.1, 0.03],
            axes: [[1.0, 0.0, 0.0], [0.0, s, s], [0.0, -s, s]],
            half: [0.02; 3],
            rgb: [1.0; 3],
        };
        let stacked = [
            RenderBox::aligned([0.5, 0.0, 0.02], [0.05, 0.05, 0.02], [0.0, 1.0, 0.0]),
            RenderBox::aligned([0.5, 0.0, 0.06], [0.02, 0.02, 0.02], [0.0, 0.0, 1.0]),
            tilted,
        ];
        let r = Renderer::new(res, &[table], [0.0; 3]);
        let f = r.render(&stacked);
        for v in 0..res.height {
            for u in 0..res.width {
                assert_eq!(r.height_at(&stacked, u, v).to_bits(), f.height_at(u, v).to_bits(), "pixel ({u}, {v})");
            }
        }
        assert!((0..res.width).any(|u| f.height_at(u, 16) > 0.05), "the scene has tall pixels to compare");
    }

    #[test]
    fn higher_box_occludes_lower_one() {
        let res = Resolution::SMALL;
        let low = RenderBox::aligned([0.5, 0.0, 0.02], [0.05, 0.05, 0.02], [0.0, 1.0, 0.0]);
        let high = RenderBox::aligned([0.5, 0.0, 0.06], [0.02, 0.02, 0.02], [0.0, 0.0, 1.0]);
        let r = Renderer::new(res, &[low], [0.0; 3]);
        let f = r.render(&[high]);
        let (u, v) = res.pixel_from_world(0.5, 0.0).expect("in view");
        assert_eq!(f.rgb_at(u, v), [0, 0, 255]);
        assert!((f.height_at(u, v) - 0.08).abs() < 1e-6);
        let (u, v) = res.pixel_from_world(0.5, 0.04).expect("in view");
        assert_eq!(f.rgb_at(u, v), [0, 255, 0]);
    }
}
