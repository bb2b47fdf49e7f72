//! The evaluated policy as an exponential moving average of the online
//! network's weights (`TrainConfig::policy_average`; weight averaging in
//! deep RL: Nikishin et al. 2018, "Improving Stability in Deep
//! Reinforcement Learning with Weight Averaging").

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use dqrm_shared::net::PickPlaceNet;

/// `decay · average + (1 − decay) · online`, parameter by parameter (both
/// networks of the same configuration, visited in the same order).
pub fn blend(average: PickPlaceNet, online: &PickPlaceNet, decay: f32) -> PickPlaceNet {
    let mut collect = Collect(vec![]);
    online.visit(&mut collect);
    let mut mix = Mix { online: collect.0.into_iter(), decay };
    let out = average.map(&mut mix);
    assert!(mix.online.next().is_none(), "the averaged and the online networks have the same parameters");
    out
}

/// Every float parameter, flattened, in visiting order.
struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

struct Mix {
    online: std::vec::IntoIter<Tensor<1>>,
    decay: f32,
}

impl ModuleMapper for Mix {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let online = self.online.next().expect("the online network has this parameter");
        let decay = self.decay;
        param.map(|avg| {
            let online = online.reshape(avg.shape());
            avg.mul_scalar(decay).add(online.mul_scalar(1.0 - decay))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dqrm_shared::net::{FcnConfig, NetPreset};

    fn weights(net: &PickPlaceNet) -> Vec<f32> {
        let mut c = Collect(vec![]);
        net.visit(&mut c);
        c.0.into_iter().flat_map(|t| t.into_data().try_into_vec::<f32>().expect("f32")).collect()
    }

    fn net(seed: u64) -> PickPlaceNet {
        let device = Device::flex();
        device.seed(seed);
        let config: FcnConfig = NetPreset::Cpu.fcn(4, NetPreset::Cpu.resolution());
        PickPlaceNet::new(&config, &device)
    }

    #[test]
    fn blending_mixes_every_weight_by_the_decay() {
        let (a, b) = (net(1), net(2));
        let (wa, wb) = (weights(&a), weights(&b));
        let mixed = weights(&blend(a, &b, 0.75));
        assert_eq!(mixed.len(), wa.len());
        assert!(wa.iter().zip(&wb).any(|(x, y)| x != y), "two seeds give two networks");
        for ((m, x), y) in mixed.iter().zip(&wa).zip(&wb) {
            assert!((m - (0.75 * x + 0.25 * y)).abs() <= 1e-6 * (1.0 + x.abs() + y.abs()), "{m} vs {x}, {y}");
        }
    }

    #[test]
    fn a_decay_of_zero_is_the_online_network() {
        let (a, b) = (net(3), net(4));
        assert_eq!(weights(&blend(a, &b, 0.0)), weights(&b));
    }
}
