//! One batch update of the paper's DQN: Huber loss on the chosen pixel's Q
//! against `r + γ·max(pick, place heatmaps of s')`, 0 beyond a goal; Adam.
//! With `double_q` the max is Double DQN's: the online network's argmax,
//! valued by the target network.

use burn::nn::loss::{HuberLossConfig, Reduction};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use dqrm_shared::env::Primitive;
use dqrm_shared::net::PickPlaceNet;

use dqrm_kernels::warm;

use crate::device::is_flex;

/// A batch, already encoded: inputs are `[B, C, H, W]` row-major floats.
pub struct Batch {
    pub states: Vec<f32>,
    pub next_states: Vec<f32>,
    pub primitives: Vec<Primitive>,
    /// Row-major pixel index of each chosen action.
    pub pixels: Vec<usize>,
    pub rewards: Vec<f32>,
    pub dones: Vec<bool>,
    /// Whether the gripper holds a block in each next state (what masking
    /// invalid primitives in the targets needs).
    pub next_holding: Vec<bool>,
    /// The first `demos` samples are demonstrations (what the margin loss
    /// needs).
    pub demos: usize,
    /// `[C, H, W]`.
    pub shape: [usize; 3],
}

impl Batch {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
}

/// `y_i = r_i + γ·(1 − done_i)·max_next_i`: the TD targets.
pub fn td_targets(rewards: &[f32], dones: &[bool], max_next: &[f32], gamma: f32) -> Vec<f32> {
    rewards.iter().zip(dones).zip(max_next).map(|((&r, &d), &m)| if d { r } else { r + gamma * m }).collect()
}

/// What one update measured.
#[derive(Clone, Copy, Debug)]
pub struct StepStats {
    pub loss: f32,
    pub mean_q: f32,
    pub mean_target: f32,
}

/// Settings of the update.
#[derive(Clone, Copy, Debug)]
pub struct StepConfig {
    pub gamma: f32,
    pub lr: f64,
    pub huber_delta: f32,
    /// The targets' max only over the primitive valid in the next state
    /// (`TrainConfig::mask_invalid`, which also masks the acting policy).
    pub mask_invalid: bool,
    /// `TrainConfig::demo_margin`: 0 adds no margin loss.
    pub demo_margin: f32,
    /// `TrainConfig::demo_margin_radius` in pixels of the heatmap.
    pub demo_margin_radius_px: f32,
    /// `TrainConfig::double_q`: with a target network, the next state's
    /// pixel is the online network's argmax, its value the target's.
    pub double_q: bool,
}

/// The max over both heatmaps of each next state (with `mask_invalid`, over
/// the heatmap of the primitive valid there: pick with an empty gripper,
/// place while holding), without gradients, from `target` (the online
/// network when there is no target network).
pub fn max_next_q(target: &PickPlaceNet, batch: &Batch, mask_invalid: bool, device: &Device) -> Vec<f32> {
    let next = input_tensor(batch.next_states.clone(), batch.len(), batch.shape, device);
    let (pick, place) = target.forward(next);
    let b = batch.len() as i32;
    let row_max = |q: Tensor<3>| q.reshape([b, -1]).max_dim(1).into_data().try_into_vec::<f32>().expect("f32 Q values");
    let (pick, place) = (row_max(pick), row_max(place));
    (0..batch.len())
        .map(|i| match (mask_invalid, batch.next_holding[i]) {
            (false, _) => pick[i].max(place[i]),
            (true, false) => pick[i],
            (true, true) => place[i],
        })
        .collect()
}

/// Both heatmaps of every next state, row-major `[n, H·W]` each, without
/// gradients.
fn next_maps(net: &PickPlaceNet, batch: &Batch, device: &Device) -> (Vec<f32>, Vec<f32>) {
    let next = input_tensor(batch.next_states.clone(), batch.len(), batch.shape, device);
    let (pick, place) = net.forward(next);
    let values = |q: Tensor<3>| q.into_data().try_into_vec::<f32>().expect("f32 Q values");
    (values(pick), values(place))
}

/// Double DQN's bootstrap value of each next state (van Hasselt et al.
/// 2016): the pixel the `online` network rates highest, over the heatmaps
/// [`max_next_q`] would take its max over, valued by `target`. The max of
/// one network over some 20,000 pixels is biased upwards by its own noise;
/// choosing with one network and valuing with another is not.
pub fn double_next_q(
    online: &PickPlaceNet,
    target: &PickPlaceNet,
    batch: &Batch,
    mask_invalid: bool,
    device: &Device,
) -> Vec<f32> {
    let ((online_pick, online_place), (target_pick, target_place)) =
        (next_maps(online, batch, device), next_maps(target, batch, device));
    let hw = online_pick.len() / batch.len().max(1);
    fn row(m: &[f32], i: usize, hw: usize) -> &[f32] {
        &m[i * hw..(i + 1) * hw]
    }
    (0..batch.len())
        .map(|i| {
            let pick = (row(&online_pick, i, hw), row(&target_pick, i, hw));
            let place = (row(&online_place, i, hw), row(&target_place, i, hw));
            let valid = match (mask_invalid, batch.next_holding[i]) {
                (false, _) => vec![pick, place],
                (true, false) => vec![pick],
                (true, true) => vec![place],
            };
            // The online network's max (the first of equal ones), valued by the target.
            let mut best = (f32::NEG_INFINITY, f32::NEG_INFINITY);
            for (chooser, valuer) in valid {
                for (&q, &v) in chooser.iter().zip(valuer) {
                    if q > best.0 {
                        best = (q, v);
                    }
                }
            }
            best.1
        })
        .collect()
}

/// One Adam step on `net` (on an autodiff device); returns the updated
/// network and the loss. On the CPU backend the pool's workers are kept
/// awake through it ([`warm`]), as they run its kernels; on a GPU they
/// would only spin, taking cores from the driver (on Mesa's software
/// Vulkan, from the GPU itself).
pub fn train_step(
    net: PickPlaceNet,
    target: Option<&PickPlaceNet>,
    optimizer: &mut ModuleOptimizer,
    batch: &Batch,
    config: StepConfig,
) -> (PickPlaceNet, StepStats) {
    let device = net.pick.devices()[0].clone();
    if is_flex(&device) {
        warm(|| update(net, target, optimizer, batch, config, device))
    } else {
        update(net, target, optimizer, batch, config, device)
    }
}

fn update(
    net: PickPlaceNet,
    target: Option<&PickPlaceNet>,
    optimizer: &mut ModuleOptimizer,
    batch: &Batch,
    config: StepConfig,
    device: Device,
) -> (PickPlaceNet, StepStats) {
    // Targets, no gradients.
    let plain = device.clone().without_autodiff();
    let max_next = match (target, config.double_q) {
        (Some(t), true) => double_next_q(&net.valid(), t, batch, config.mask_invalid, &plain),
        (Some(t), false) => max_next_q(t, batch, config.mask_invalid, &plain),
        (None, _) => max_next_q(&net.valid(), batch, config.mask_invalid, &plain),
    };
    let targets = td_targets(&batch.rewards, &batch.dones, &max_next, config.gamma);

    // Q of the chosen pixel, each sample through the network of its primitive.
    let mut q_parts = vec![];
    let mut margin_parts = vec![];
    let mut y = vec![];
    for (primitive, fcn) in [(Primitive::Pick, &net.pick), (Primitive::Place, &net.place)] {
        let idx: Vec<usize> = (0..batch.len()).filter(|&i| batch.primitives[i] == primitive).collect();
        if idx.is_empty() {
            continue;
        }
        let per = batch.shape.iter().product::<usize>();
        let states: Vec<f32> = idx.iter().flat_map(|&i| batch.states[i * per..(i + 1) * per].iter().copied()).collect();
        let x = input_tensor(states, idx.len(), batch.shape, &device);
        let q_map = fcn.forward(x).reshape([idx.len() as i32, -1]);
        let pixels: Vec<usize> = idx.iter().map(|&i| batch.pixels[i]).collect();
        let demo_rows: Vec<usize> = (0..idx.len()).filter(|&k| idx[k] < batch.demos).collect();
        if config.demo_margin > 0.0 && !demo_rows.is_empty() {
            let demo_pixels: Vec<usize> = demo_rows.iter().map(|&k| pixels[k]).collect();
            let rows = Tensor::<1, Int>::from_data(
                TensorData::new(demo_rows.iter().map(|&k| k as i64).collect::<Vec<_>>(), [demo_rows.len()]),
                &device,
            );
            let exempt = Exempt { width: batch.shape[2], radius_px: config.demo_margin_radius_px };
            margin_parts.push(margin_loss(q_map.clone().select(0, rows), &demo_pixels, config.demo_margin, exempt));
        }
        q_parts.push(chosen_q(q_map, &pixels));
        y.extend(idx.iter().map(|&i| targets[i]));
    }
    let q = Tensor::cat(q_parts, 0);
    let y = Tensor::<1>::from_data(TensorData::new(y.clone(), [y.len()]), &device);
    let mut loss = huber(q.clone(), y.clone(), config.huber_delta);
    if !margin_parts.is_empty() {
        loss = loss + Tensor::cat(margin_parts, 0).mean();
    }
    let stats = StepStats {
        loss: loss.clone().into_scalar::<f32>(),
        mean_q: q.clone().mean().into_scalar::<f32>(),
        mean_target: y.mean().into_scalar::<f32>(),
    };
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    (optimizer.step(config.lr, net, grads), stats)
}

/// The Q of the chosen pixel of each row of `q_map` (`[n, H·W]` → `[n]`):
/// the only values the loss sees.
pub fn chosen_q(q_map: Tensor<2>, pixels: &[usize]) -> Tensor<1> {
    let device = q_map.device();
    let idx: Vec<i64> = pixels.iter().map(|&p| p as i64).collect();
    let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [pixels.len(), 1]), &device);
    q_map.gather(1, idx).reshape([pixels.len()])
}

/// The pixels the margin loss leaves out around a demonstrated one: those
/// whose centre is within `radius_px` of its centre, on heatmap rows of
/// `width` ([`TrainConfig::demo_margin_radius`]).
///
/// [`TrainConfig::demo_margin_radius`]: crate::config::TrainConfig::demo_margin_radius
#[derive(Clone, Copy, Debug)]
pub struct Exempt {
    pub width: usize,
    pub radius_px: f32,
}

impl Exempt {
    /// The pixels of a `len`-pixel heatmap other than `p` within the radius.
    fn around(self, p: usize, len: usize) -> impl Iterator<Item = usize> {
        let (w, r) = (self.width as i64, self.radius_px.max(0.0));
        let (u, v, reach) = ((p as i64) % w, (p as i64) / w, r.floor() as i64);
        let h = len as i64 / w;
        (-reach..=reach).flat_map(move |dv| (-reach..=reach).map(move |du| (du, dv))).filter_map(move |(du, dv)| {
            let (x, y) = (u + du, v + dv);
            let inside = (du, dv) != (0, 0) && (0..w).contains(&x) && (0..h).contains(&y);
            (inside && ((du * du + dv * dv) as f32) <= r * r).then_some((y * w + x) as usize)
        })
    }
}

/// Added to an exempt pixel's Q so that it never wins the margin loss's max.
const NEVER_MAX: f32 = -1e9;

/// DQfD's large-margin loss of demonstrations, per row of `q_map` (`[n,
/// H·W]`, one heatmap each): `max_j (Q_j + margin·[j ≠ a]) − Q_a`, with `a`
/// the demonstrated pixel and `j` over the pixels not `exempt` around it.
/// 0 once `a` beats every such pixel by `margin`.
pub fn margin_loss(q_map: Tensor<2>, pixels: &[usize], margin: f32, exempt: Exempt) -> Tensor<1> {
    let [n, hw] = q_map.dims();
    let mut margins = vec![margin; n * hw];
    for (row, &p) in pixels.iter().enumerate() {
        margins[row * hw + p] = 0.0;
        for j in exempt.around(p, hw) {
            margins[row * hw + j] = NEVER_MAX;
        }
    }
    let margins = Tensor::<2>::from_data(TensorData::new(margins, [n, hw]), &q_map.device());
    let best = (q_map.clone() + margins).max_dim(1).reshape([n]);
    best - chosen_q(q_map, pixels)
}

/// Mean Huber loss.
pub fn huber(q: Tensor<1>, y: Tensor<1>, delta: f32) -> Tensor<1> {
    HuberLossConfig::new(delta).init().forward(q, y, Reduction::Mean)
}

/// `[n, C, H, W]` from row-major floats (taken, not copied: a batch at
/// 320×160 is tens of megabytes).
pub fn input_tensor(data: Vec<f32>, n: usize, [c, h, w]: [usize; 3], device: &Device) -> Tensor<4> {
    Tensor::<4>::from_data(TensorData::new(data, [n, c, h, w]), device)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The naive reference: the Bellman target written out case by case.
    fn naive_target(r: f32, done: bool, next_q: &[f32], gamma: f32) -> f32 {
        if done {
            return r;
        }
        let mut best = f32::NEG_INFINITY;
        for &q in next_q {
            if q > best {
                best = q;
            }
        }
        r + gamma * best
    }

    #[test]
    fn the_loss_touches_only_the_chosen_pixels() {
        let device = Device::flex().autodiff();
        let values: Vec<f32> = (0..3 * 12).map(|i| i as f32 / 36.0).collect();
        let q_map = Tensor::<2>::from_data(TensorData::new(values, [3, 12]), &device).require_grad();
        let pixels = [4, 0, 11];
        let y = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, -1.0, 0.5], [3]), &device);
        let loss = huber(chosen_q(q_map.clone(), &pixels), y, 1.0);
        let grads = loss.backward();
        let g = q_map.grad(&grads).expect("q_map requires grad").into_data().try_into_vec::<f32>().expect("f32");
        for row in 0..3 {
            for col in 0..12 {
                let v = g[row * 12 + col];
                assert_eq!(v != 0.0, col == pixels[row], "row {row} col {col}: grad {v}");
            }
        }
    }

    #[test]
    fn the_margin_loss_is_dqfds_and_vanishes_once_the_demonstration_wins_by_the_margin() {
        let device = Device::flex().autodiff();
        let rows = [[0.0f32, 0.3, -0.2, 0.1], [0.5, 0.0, 0.1, 0.2]];
        let q_map = Tensor::<2>::from_data(TensorData::new(rows.concat(), [2, 4]), &device).require_grad();
        let (pixels, margin) = ([1, 0], 0.25);
        let none = Exempt { width: 4, radius_px: 0.0 };
        let got = margin_loss(q_map.clone(), &pixels, margin, none).into_data().try_into_vec::<f32>().expect("f32");
        // Written out: max_j (Q_j + margin·[j ≠ a]) − Q_a.
        for (row, (&a, got)) in rows.iter().zip(pixels.iter().zip(&got)) {
            let best = (0..4).map(|j| row[j] + if j == a { 0.0 } else { margin }).fold(f32::NEG_INFINITY, f32::max);
            assert!((got - (best - row[a])).abs() < 1e-6, "{got} vs {}", best - row[a]);
        }
        // Row 1's demonstration (0.5) beats the others by 0.3 > 0.25: nothing to learn there.
        assert!(got[1].abs() < 1e-6);
        let grads = margin_loss(q_map.clone(), &pixels, margin, none).sum().backward();
        let g = q_map.grad(&grads).expect("grad").into_data().try_into_vec::<f32>().expect("f32");
        // Row 0: the demonstrated pixel up, the best rival (0.1 + 0.25 at column 3 ≥ 0.3 + 0) down.
        assert_eq!(&g[..4], &[0.0, -1.0, 0.0, 1.0]);
        assert!(g[4..].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn the_margin_leaves_out_the_pixels_within_the_radius_and_below_one_pixel_nothing() {
        let device = Device::flex().autodiff();
        // One 5 × 4 heatmap, the demonstration at (u 2, v 1): Q rises with
        // the distance from it, so the nearest pixels would be its rivals.
        let (w, h, a) = (5usize, 4usize, 7usize);
        let q: Vec<f32> =
            (0..w * h).map(|j| 0.01 * ((j % w) as f32 - 2.0).abs() + 0.02 * ((j / w) as f32 - 1.0).abs()).collect();
        let q_map = || Tensor::<2>::from_data(TensorData::new(q.clone(), [1, w * h]), &device);
        let loss = |radius_px: f32| {
            let exempt = Exempt { width: w, radius_px };
            margin_loss(q_map(), &[a], 0.25, exempt).into_data().try_into_vec::<f32>().expect("f32")[0]
        };
        // Written out: the max over the pixels farther than the radius (or the demonstration itself).
        let reference = |radius: f32| {
            let far = |j: usize| {
                let (du, dv) = ((j % w) as f32 - 2.0, (j / w) as f32 - 1.0);
                du * du + dv * dv > radius * radius
            };
            let best = (0..w * h).filter(|&j| far(j)).map(|j| q[j] + 0.25).fold(q[a], f32::max);
            best - q[a]
        };
        for radius in [0.0, 0.96, 1.0, 1.5, 2.2, 10.0] {
            assert!(
                (loss(radius) - reference(radius)).abs() < 1e-6,
                "radius {radius}: {} vs {}",
                loss(radius),
                reference(radius)
            );
        }
        // Below one pixel the loss is the unexempted one, bit for bit.
        assert_eq!(loss(0.96).to_bits(), loss(0.0).to_bits());
        // A radius over the whole map leaves nothing to beat.
        assert_eq!(loss(10.0), 0.0);
        // The exempt pixels get no gradient; the best one outside gets it all.
        let x = q_map().require_grad();
        let grads = margin_loss(x.clone(), &[a], 0.25, Exempt { width: w, radius_px: 1.5 }).sum().backward();
        let g = x.grad(&grads).expect("grad").into_data().try_into_vec::<f32>().expect("f32");
        let nonzero: Vec<usize> = (0..w * h).filter(|&j| g[j] != 0.0).collect();
        assert_eq!(nonzero.len(), 2, "{g:?}");
        assert_eq!(g[a], -1.0);
    }

    /// A network whose heatmaps are not all zero (a fresh one's are, by
    /// its zero-initialised heads): a few large Adam steps towards random
    /// targets at random pixels.
    fn trained_net(batch: &Batch) -> PickPlaceNet {
        let device = Device::flex().autodiff();
        let mut net = PickPlaceNet::new(&dqrm_shared::net::FcnConfig::new(4).with_base(4), &device);
        let mut optimizer = crate::train::adam::optimizer();
        let config = StepConfig {
            gamma: 0.7,
            lr: 0.05,
            huber_delta: 1.0,
            mask_invalid: false,
            demo_margin: 0.0,
            demo_margin_radius_px: 0.0,
            double_q: false,
        };
        let pixels = batch.shape[1] * batch.shape[2];
        for round in 0..4 {
            let pushed = Batch {
                states: batch.states.clone(),
                next_states: batch.states.clone(),
                primitives: (0..batch.len())
                    .map(|i| if (i + round) % 2 == 0 { Primitive::Pick } else { Primitive::Place })
                    .collect(),
                pixels: (0..batch.len()).map(|i| (i * 37 + round * 11) % pixels).collect(),
                rewards: (0..batch.len()).map(|i| if (i + round) % 3 == 0 { 1.0 } else { -1.0 }).collect(),
                dones: vec![true; batch.len()],
                next_holding: vec![false; batch.len()],
                demos: 0,
                shape: batch.shape,
            };
            net = train_step(net, None, &mut optimizer, &pushed, config).0;
        }
        net.valid()
    }

    #[test]
    fn td_targets_match_the_naive_reference() {
        let device = Device::flex();
        let shape = [4, 8, 16];
        let n = 5;
        let per: usize = shape.iter().product();
        let next_states: Vec<f32> = (0..n * per).map(|i| ((i * 7919) % 113) as f32 / 113.0).collect();
        let mut batch = next_state_batch(next_states.clone(), shape, vec![false, true, false, true, true]);
        batch.rewards = vec![0.5, -0.1, 0.0, 0.2, -0.3];
        batch.dones = vec![true, false, false, true, false];
        let net = trained_net(&batch);
        let max_next = max_next_q(&net, &batch, false, &device);
        // A wrong max (of one heatmap, a min, a mean) or γ must show.
        assert!(max_next.iter().all(|m| m.abs() > 1e-3), "the network's outputs are not zero: {max_next:?}");
        let targets = td_targets(&batch.rewards, &batch.dones, &max_next, 0.7);
        for i in 0..n {
            let x = input_tensor(next_states[i * per..(i + 1) * per].to_vec(), 1, shape, &device);
            let (p, q) = net.forward(x);
            let mut all = p.into_data().try_into_vec::<f32>().expect("f32");
            all.extend(q.into_data().try_into_vec::<f32>().expect("f32"));
            let expected = naive_target(batch.rewards[i], batch.dones[i], &all, 0.7);
            assert!((targets[i] - expected).abs() < 1e-5, "sample {i}: {} vs {expected}", targets[i]);
        }
        // Masked: the max of the one heatmap valid in each next state.
        let masked = max_next_q(&net, &batch, true, &device);
        for i in 0..n {
            let x = input_tensor(next_states[i * per..(i + 1) * per].to_vec(), 1, shape, &device);
            let (p, q) = net.forward(x);
            let valid = if batch.next_holding[i] { q } else { p };
            let want = valid.into_data().try_into_vec::<f32>().expect("f32").into_iter().fold(f32::MIN, f32::max);
            assert_eq!(masked[i], want, "sample {i}, holding {}", batch.next_holding[i]);
        }
        assert_ne!(masked, max_next, "the two heatmaps' maxima differ somewhere");
    }

    /// A batch of picks whose states are also the next states, rewards 0,
    /// nothing done: what the targets' tests look at.
    fn next_state_batch(states: Vec<f32>, shape: [usize; 3], next_holding: Vec<bool>) -> Batch {
        let n = next_holding.len();
        Batch {
            next_states: states.clone(),
            states,
            primitives: vec![Primitive::Pick; n],
            pixels: vec![0; n],
            rewards: vec![0.0; n],
            dones: vec![false; n],
            next_holding,
            demos: 0,
            shape,
        }
    }

    #[test]
    fn double_q_values_the_online_argmax_with_the_target_network() {
        let device = Device::flex();
        let shape = [4, 8, 16];
        let n = 4;
        let per: usize = shape.iter().product();
        let holding = vec![false, true, false, true];
        let states: Vec<f32> = (0..n * per).map(|i| ((i * 7919) % 113) as f32 / 113.0).collect();
        let batch = next_state_batch(states.clone(), shape, holding.clone());
        let online = trained_net(&batch);
        // Another network: the same pushes from other states.
        let other_states: Vec<f32> = (0..n * per).map(|i| ((i * 104_729) % 97) as f32 / 97.0).collect();
        let target = trained_net(&next_state_batch(other_states, shape, holding));
        for mask in [false, true] {
            let double = double_next_q(&online, &target, &batch, mask, &device);
            let target_max = max_next_q(&target, &batch, mask, &device);
            for i in 0..n {
                let x = input_tensor(states[i * per..(i + 1) * per].to_vec(), 1, shape, &device);
                let maps = |net: &PickPlaceNet| {
                    let (p, q) = net.forward(x.clone());
                    let (p, q) = (
                        p.into_data().try_into_vec::<f32>().expect("f32"),
                        q.into_data().try_into_vec::<f32>().expect("f32"),
                    );
                    match (mask, batch.next_holding[i]) {
                        (false, _) => [p, q].concat(),
                        (true, false) => p,
                        (true, true) => q,
                    }
                };
                let (chooser, valuer) = (maps(&online), maps(&target));
                let argmax = (0..chooser.len()).fold(0, |b, k| if chooser[k] > chooser[b] { k } else { b });
                assert_eq!(double[i], valuer[argmax], "sample {i}, mask {mask}");
                assert!(double[i] <= target_max[i], "never above the target network's own max");
            }
            assert_ne!(double, target_max, "the two networks disagree on some argmax (mask {mask})");
        }
    }
}
