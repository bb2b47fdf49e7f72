//! Test helpers shared by the kernels' unit tests: deterministic noise,
//! the convolution and its gradients by their definitions (in `f64`), and
//! a tolerance check.

use crate::ConvShape;

/// `n` values in `[-0.5, 0.5)`, a different run for each `seed`.
pub(crate) fn noise(n: usize, seed: usize) -> Vec<f32> {
    (0..n).map(|i| (((i + seed) * 2654435761) % 1997) as f32 / 1997.0 - 0.5).collect()
}

/// The definition, one multiply–add at a time.
pub(crate) fn naive_conv(x: &[f32], w: &[f32], bias: &[f32], s: ConvShape) -> Vec<f32> {
    let (oh, ow) = s.out_hw();
    let mut out = vec![0.0; s.output_len()];
    for b in 0..s.batch {
        for oy in 0..oh {
            for ox in 0..ow {
                for co in 0..s.cout {
                    let mut acc = bias[co] as f64;
                    for ky in 0..s.k {
                        for kx in 0..s.k {
                            let iy = (oy * s.stride + ky) as isize - s.pad() as isize;
                            let ix = (ox * s.stride + kx) as isize - s.pad() as isize;
                            if iy < 0 || ix < 0 || iy >= s.h as isize || ix >= s.w as isize {
                                continue;
                            }
                            for ci in 0..s.cin {
                                let xi = ((b * s.h + iy as usize) * s.w + ix as usize) * s.cin + ci;
                                let wi = ((co * s.cin + ci) * s.k + ky) * s.k + kx;
                                acc += x[xi] as f64 * w[wi] as f64;
                            }
                        }
                    }
                    out[((b * oh + oy) * ow + ox) * s.cout + co] = acc as f32;
                }
            }
        }
    }
    out
}

/// The gradients by their definition: every multiply–add of the
/// convolution sends `g · w` back to its input and `g · x` to its weight.
pub(crate) fn naive_grads(x: &[f32], w: &[f32], g: &[f32], s: ConvShape) -> (Vec<f32>, Vec<f32>) {
    let (oh, ow) = s.out_hw();
    let (mut gx, mut gw) = (vec![0.0f64; x.len()], vec![0.0f64; w.len()]);
    for b in 0..s.batch {
        for oy in 0..oh {
            for ox in 0..ow {
                for (ky, kx) in (0..s.k).flat_map(|ky| (0..s.k).map(move |kx| (ky, kx))) {
                    let iy = (oy * s.stride + ky) as isize - s.pad() as isize;
                    let ix = (ox * s.stride + kx) as isize - s.pad() as isize;
                    if iy < 0 || ix < 0 || iy >= s.h as isize || ix >= s.w as isize {
                        continue;
                    }
                    for ci in 0..s.cin {
                        for co in 0..s.cout {
                            let xi = ((b * s.h + iy as usize) * s.w + ix as usize) * s.cin + ci;
                            let wi = ((co * s.cin + ci) * s.k + ky) * s.k + kx;
                            let gv = g[((b * oh + oy) * ow + ox) * s.cout + co] as f64;
                            gx[xi] += gv * w[wi] as f64;
                            gw[wi] += gv * x[xi] as f64;
                        }
                    }
                }
            }
        }
    }
    (gx.into_iter().map(|v| v as f32).collect(), gw.into_iter().map(|v| v as f32).collect())
}

/// `got` equals `want` to a relative `1e-4`.
pub(crate) fn assert_close(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= 1e-4 * (1.0 + w.abs()), "{what}[{i}]: {g} vs {w}");
    }
}
