//! Adam, as burn's `Adam` computes it and with burn's state (so checkpoints
//! are the same files), but on the CPU in one pass per parameter spread over
//! every core (the arithmetic: `dqrm_kernels::adam`). Burn's Flex backend
//! runs each of Adam's dozen element-wise operations as its own
//! single-threaded pass over the parameter: for the paper preset's
//! 2 × 9.8 M parameters that was 0.11–0.14 s of each train step. Other
//! devices (a GPU) keep burn's `Adam` itself.

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Backend, Dispatch, Flex};
use burn::optim::{Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::prelude::*;
use dqrm_kernels::adam::{Hyper, Step};
use dqrm_kernels::burn::values;

use crate::device::is_flex;

/// Burn's `AdamConfig` defaults, named once here.
const BETA_1: f32 = 0.9;
const BETA_2: f32 = 0.999;
const EPSILON: f32 = 1e-5;
const HYPER: Hyper = Hyper { beta_1: BETA_1, beta_2: BETA_2, epsilon: EPSILON };

/// The optimizer of every training run (no weight decay, no clipping).
pub fn optimizer() -> ModuleOptimizer {
    let config = AdamConfig::new().with_beta_1(BETA_1).with_beta_2(BETA_2).with_epsilon(EPSILON);
    ModuleOptimizer::from(FusedAdam { burn: config.build() })
}

#[derive(Clone)]
struct FusedAdam {
    /// For devices other than Flex.
    burn: Adam,
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<AdamState<D>>,
    ) -> (Tensor<D>, Option<AdamState<D>>) {
        if !is_flex(&tensor.device()) {
            return self.burn.step(lr, tensor, grad, state);
        }
        // Adam's moments start at zero; burn's first step skips the zero
        // terms, which gives the same parameters (the moments can differ
        // only in the sign of a zero).
        let (time, m1, m2) = match state {
            Some(s) => (s.momentum.time + 1, s.momentum.moment_1, s.momentum.moment_2),
            None => (1, tensor.zeros_like(), tensor.zeros_like()),
        };
        let k = HYPER.step(time, lr as f32);
        let [param, grad, m1, m2] = [tensor, grad, m1, m2].map(Tensor::into_dispatch);
        let (p, m1, m2) = <Dispatch as AdamBackend>::adam_step(param, grad, m1, m2, k.lr, k.combined, k.epsilon);
        let [p, m1, m2] = [p, m1, m2].map(Tensor::<D>::from_dispatch);
        (p, Some(AdamState::new(AdaptiveMomentumState::new(time, m1, m2))))
    }

    fn to_device<const D: usize>(mut state: AdamState<D>, device: &Device) -> AdamState<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

/// The fused step as a burn backend extension over Flex.
#[backend_extension(Flex)]
trait AdamBackend: Backend {
    /// One step: the new `(param, moment_1, moment_2)`.
    #[allow(clippy::too_many_arguments)]
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        lr: f32,
        combined: f32,
        epsilon: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

impl AdamBackend for Flex {
    fn adam_step(
        p: FlexTensor,
        g: FlexTensor,
        m1: FlexTensor,
        m2: FlexTensor,
        lr: f32,
        combined: f32,
        epsilon: f32,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        // In place: the parameter and its moments are this step's alone (a
        // shared buffer is copied first). Writing fresh output vectors
        // instead made the step 0.10 s rather than 0.03–0.04 s.
        let [mut p, mut m1, mut m2] = [p, m1, m2].map(contiguous);
        let g = values(&g);
        let k = Step { lr, combined, epsilon };
        HYPER.update(k, p.storage_mut::<f32>(), m1.storage_mut::<f32>(), m2.storage_mut::<f32>(), &g);
        (p, m1, m2)
    }
}

/// `t` with its values contiguous from the start of its storage.
fn contiguous(t: FlexTensor) -> FlexTensor {
    if t.as_slice::<f32>().is_some_and(|s| s.len() == t.storage::<f32>().len()) {
        t
    } else {
        t.to_contiguous()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::conv::{Conv2d, Conv2dConfig};
    use burn::optim::GradientsParams;

    fn grads(conv: &Conv2d, seed: usize) -> GradientsParams {
        let device = conv.weight.device();
        let x: Vec<f32> = (0..2 * 3 * 5 * 5).map(|i| (((i + seed) * 2654435761) % 997) as f32 / 997.0 - 0.5).collect();
        let x = Tensor::<4>::from_data(TensorData::new(x, [2, 3, 5, 5]), &device);
        let loss = conv.forward(x).powi_scalar(2).mean();
        GradientsParams::from_grads(loss.backward(), conv)
    }

    /// The weights' bit patterns (so that `-0.0` and `0.0` differ).
    fn weights(conv: &Conv2d) -> Vec<u32> {
        conv.weight.val().into_data().try_to_vec::<f32>().expect("f32").iter().map(|v| v.to_bits()).collect()
    }

    /// Three steps of the fused optimizer and of burn's own, from the same
    /// start: the same bits.
    #[test]
    fn steps_equal_burns_adam_bit_for_bit() {
        let device = Device::flex().autodiff();
        let start = Conv2dConfig::new([3, 4], [3, 3]).init(&device);
        let (mut a, mut b) = (start.clone(), start);
        let (mut fused, mut burn) = (optimizer(), AdamConfig::new().init());
        for step in 0..3 {
            a = fused.step(1e-3, a.clone(), grads(&a, step));
            b = burn.step(1e-3, b.clone(), grads(&b, step));
            assert_eq!(weights(&a), weights(&b), "step {step}");
        }
    }

    /// A state saved by burn's Adam (earlier checkpoints) loads and goes on
    /// as burn's would.
    #[test]
    fn continues_from_burns_saved_state() {
        let device = Device::flex().autodiff();
        let mut net = Conv2dConfig::new([3, 4], [3, 3]).init(&device);
        let mut burn = AdamConfig::new().init();
        for step in 0..2 {
            net = burn.step(1e-3, net.clone(), grads(&net, step));
        }
        let bytes = burn.to_record().into_bytes().expect("encode");
        let record = burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes.to_vec()))
            .expect("decode");
        let mut fused = optimizer().load_record(record);
        let a = fused.step(1e-3, net.clone(), grads(&net, 2));
        let b = burn.step(1e-3, net.clone(), grads(&net, 2));
        assert_eq!(weights(&a), weights(&b));
    }
}
