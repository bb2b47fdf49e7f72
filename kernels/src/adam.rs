//! Adam's update (Kingma & Ba) as burn's `Adam` computes it, in burn's
//! order of operations, fused into one in-place pass over a parameter and
//! its two moments, spread over every core with the `parallel` feature.
//! Burn's Flex backend runs each of Adam's dozen element-wise operations as
//! its own single-threaded pass; the trainer's optimizer
//! (`trainer/src/train/adam.rs`) keeps burn's state and calls this on the
//! CPU. Every value is computed on its own, so the result does not depend
//! on the thread count.

use crate::threads::for_each_chunk_zipped;

/// Adam's hyperparameters (no weight decay).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hyper {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
}

/// The scalars of one step (see [`Hyper::step`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub lr: f32,
    /// `√(1 − β₂ᵗ) / (1 − β₁ᵗ)`.
    pub combined: f32,
    /// `ε · √(1 − β₂ᵗ)`.
    pub epsilon: f32,
}

/// Elements per task of the in-place pass.
const CHUNK: usize = 1 << 14;

impl Hyper {
    /// The scalars of step `time` (1 for the first) at learning rate `lr`,
    /// as burn computes them.
    pub fn step(self, time: usize, lr: f32) -> Step {
        let t = time as i32;
        let bias_correction2_sqrt = (1.0 - self.beta_2.powi(t)).sqrt();
        Step {
            lr,
            combined: bias_correction2_sqrt / (1.0 - self.beta_1.powi(t)),
            epsilon: self.epsilon * bias_correction2_sqrt,
        }
    }

    /// One step of `param` by its gradient `grad`, in place: the moments
    /// first (`moment_1`, `moment_2`: zeros before the first step), then
    /// the parameter from them. All four slices have the same length.
    pub fn update(self, k: Step, param: &mut [f32], moment_1: &mut [f32], moment_2: &mut [f32], grad: &[f32]) {
        let n = param.len();
        assert!(moment_1.len() == n && moment_2.len() == n && grad.len() == n, "adam: lengths");
        let (b1, b2) = (self.beta_1, self.beta_2);
        let (rest1, rest2) = (1.0 - b1, 1.0 - b2);
        for_each_chunk_zipped([param, moment_1, moment_2], grad, CHUNK, |p, m1, m2, g| {
            for (((p, m1), m2), &g) in p.iter_mut().zip(m1.iter_mut()).zip(m2.iter_mut()).zip(g) {
                *m1 = *m1 * b1 + g * rest1;
                *m2 = *m2 * b2 + (g * g) * rest2;
                *p = k.apply(*p, *m1, *m2);
            }
        });
    }
}

impl Step {
    /// Burn's update of one parameter from its new moments, in burn's order.
    #[inline(always)]
    fn apply(self, p: f32, m1: f32, m2: f32) -> f32 {
        p - ((m1 * self.combined) / (m2.sqrt() + self.epsilon)) * self.lr
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::noise;

    const HYPER: Hyper = Hyper { beta_1: 0.9, beta_2: 0.999, epsilon: 1e-5 };

    /// Three steps over more than one chunk equal Adam written out value by
    /// value (burn's operations, one at a time): the same bits.
    #[test]
    fn steps_equal_adam_value_by_value() {
        let n = 3 * CHUNK + 5;
        let mut p = noise(n, 1);
        let (mut m1, mut m2) = (vec![0.0; n], vec![0.0; n]);
        let (mut want_p, mut want_m1, mut want_m2) = (p.clone(), m1.clone(), m2.clone());
        for time in 1..=3 {
            let g = noise(n, 10 + time);
            let k = HYPER.step(time, 1e-3);
            HYPER.update(k, &mut p, &mut m1, &mut m2, &g);
            let t = time as i32;
            let correction2 = (1.0 - 0.999f32.powi(t)).sqrt();
            let combined = correction2 / (1.0 - 0.9f32.powi(t));
            for i in 0..n {
                want_m1[i] = want_m1[i] * 0.9 + g[i] * (1.0 - 0.9);
                want_m2[i] = want_m2[i] * 0.999 + (g[i] * g[i]) * (1.0 - 0.999);
                let step = (want_m1[i] * combined) / (want_m2[i].sqrt() + 1e-5 * correction2);
                want_p[i] -= step * 1e-3;
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&p), bits(&want_p), "param, step {time}");
            assert_eq!(bits(&m1), bits(&want_m1), "moment 1, step {time}");
            assert_eq!(bits(&m2), bits(&want_m2), "moment 2, step {time}");
        }
    }
}
