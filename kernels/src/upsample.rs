//! Bilinear ×2 upsampling of channels-last data with half-pixel centres
//! (the decoder's), and its gradient: two passes along one axis each, the
//! rows (or images) of the output spread over the cores.

use crate::threads::{for_each_chunk, zeroed};

/// Bilinear ×2 upsampling with half-pixel centres (PyTorch's
/// `align_corners=False`, burn's `interpolate`): `[b, h, w, c]` →
/// `[b, 2h, 2w, c]`.
pub fn upsample2(x: &[f32], [b, h, w, c]: [usize; 4]) -> Vec<f32> {
    assert_eq!(x.len(), b * h * w * c, "input of upsample2");
    let wide = upsample_axis(x, b * h, w, c);
    upsample_axis(&wide, b, h, 2 * w * c)
}

/// The gradient of [`upsample2`] with respect to its input, given the
/// output's gradient (`[b, 2h, 2w, c]`) and the input's shape.
pub fn upsample2_grad(grad: &[f32], [b, h, w, c]: [usize; 4]) -> Vec<f32> {
    assert_eq!(grad.len(), b * 4 * h * w * c, "output gradient of upsample2");
    let tall = upsample_axis_grad(grad, b, h, 2 * w * c);
    upsample_axis_grad(&tall, b * h, w, c)
}

/// Bilinear ×2 along the middle axis of `[outer, n, inner]`.
fn upsample_axis(x: &[f32], outer: usize, n: usize, inner: usize) -> Vec<f32> {
    assert_eq!(x.len(), outer * n * inner, "upsample_axis");
    let mut out = zeroed(2 * x.len());
    if out.is_empty() {
        return out;
    }
    for_each_chunk(&mut out, 2 * n * inner, |o, dst| {
        let src = &x[o * n * inner..][..n * inner];
        for i in 0..n {
            let (prev, next) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let (at, before, after) =
                (&src[i * inner..][..inner], &src[prev * inner..][..inner], &src[next * inner..][..inner]);
            let (even, odd) = dst[2 * i * inner..][..2 * inner].split_at_mut(inner);
            for e in 0..inner {
                even[e] = 0.75 * at[e] + 0.25 * before[e];
                odd[e] = 0.75 * at[e] + 0.25 * after[e];
            }
        }
    });
    out
}

/// The adjoint of [`upsample_axis`]: `[outer, 2n, inner]` → `[outer, n, inner]`.
fn upsample_axis_grad(g: &[f32], outer: usize, n: usize, inner: usize) -> Vec<f32> {
    assert_eq!(g.len(), outer * 2 * n * inner, "upsample_axis_grad");
    let mut out = zeroed(g.len() / 2);
    if out.is_empty() {
        return out;
    }
    for_each_chunk(&mut out, n * inner, |o, dst| {
        let src = &g[o * 2 * n * inner..][..2 * n * inner];
        for i in 0..n {
            let (prev, next) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let (even, odd) = src[2 * i * inner..][..2 * inner].split_at(inner);
            for e in 0..inner {
                dst[i * inner + e] += 0.75 * (even[e] + odd[e]);
                dst[prev * inner + e] += 0.25 * even[e];
                dst[next * inner + e] += 0.25 * odd[e];
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::noise;

    fn dot(a: &[f32], b: &[f32]) -> f64 {
        a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
    }

    #[test]
    fn upsample_doubles_with_half_pixel_centres() {
        // One row 0, 4, 8 → 0, 1, 3, 5, 7, 8 (ends clamp), two rows alike.
        let x = [0.0, 4.0, 8.0, 0.0, 4.0, 8.0];
        let up = upsample2(&x, [1, 2, 3, 1]);
        let row = [0.0, 1.0, 3.0, 5.0, 7.0, 8.0];
        assert_eq!(up, [row, row, row, row].concat());
    }

    #[test]
    fn upsample_gradient_is_the_adjoint() {
        let shape = [2, 3, 4, 5];
        let n: usize = shape.iter().product();
        let g = noise(4 * n, 7);
        let gx = upsample2_grad(&g, shape);
        for i in 0..n {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            let want = dot(&upsample2(&e, shape), &g) as f32;
            assert!((gx[i] - want).abs() < 1e-5, "[{i}]: {} vs {want}", gx[i]);
        }
    }
}
