//! Dormant units: how much of a network still reacts to its input. A ReLU
//! unit (a channel of a layer) whose output is 0 at every pixel of every
//! image gets no gradient and stays 0: the network has lost it. ReDo's
//! measure (Sokar et al. 2023, "The Dormant Neuron Phenomenon in Deep
//! Reinforcement Learning") scores unit `i` of a layer by its mean
//! activation over the inputs, divided by the mean over the layer's units;
//! a unit scoring at most `τ` is dormant (`τ = 0`: dead). Units are scored
//! by their positive part, so in a network of leaky ReLUs
//! (`FcnConfig::leaky_relu`) a dead unit is one that is negative at every
//! pixel: it still gets the slope's share of the gradient, and can return.

use burn::prelude::*;

use super::fcn::{ChannelOrder, Fcn, LayerId};

/// The mean positive part of each unit's output of one ReLU layer over a
/// batch of images and all their pixels (for ReLUs, the mean output).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerActivity {
    pub layer: LayerId,
    pub unit_means: Vec<f32>,
}

impl LayerActivity {
    /// The units scoring at most `tau` (ReDo's score, above). Every unit of
    /// a layer that is 0 everywhere is dormant.
    pub fn dormant(&self, tau: f32) -> usize {
        let n = self.unit_means.len().max(1) as f32;
        let layer_mean = self.unit_means.iter().sum::<f32>() / n;
        if layer_mean <= 0.0 {
            return self.unit_means.len();
        }
        self.unit_means.iter().filter(|&&m| m / layer_mean <= tau).count()
    }
}

/// The activity of every ReLU layer of `fcn` over the images `x`
/// (`[batch, C, H, W]`, as [`Fcn::forward`] takes them), in forward order.
pub fn activity(fcn: &Fcn, x: Tensor<4>) -> Vec<LayerActivity> {
    let layout = ChannelOrder::of(&x.device());
    let channel_axis = match layout {
        ChannelOrder::Nchw => 1,
        ChannelOrder::Nhwc => 3,
    };
    let mut out = vec![];
    let x = fcn.prepare(x, layout);
    fcn.forward_observed(x, layout, &mut |layer, y| {
        let c = y.dims()[channel_axis];
        let positive = y.clone().clamp_min(0.0);
        let means = positive.swap_dims(channel_axis, 3).reshape([-1, c as i32]).mean_dim(0);
        let unit_means = means.into_data().try_into_vec::<f32>().expect("activations should be f32");
        out.push(LayerActivity { layer, unit_means });
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::fcn::FcnConfig;

    #[test]
    fn the_score_is_the_unit_mean_over_the_layer_mean() {
        let layer = LayerId { stage: "stem", block: 0, layer: "out" };
        let a = LayerActivity { layer, unit_means: vec![0.0, 0.1, 1.0, 2.9] };
        // Layer mean 1.0: scores 0, 0.1, 1, 2.9.
        assert_eq!((a.dormant(0.0), a.dormant(0.1), a.dormant(1.0), a.dormant(3.0)), (1, 2, 3, 4));
        let dead = LayerActivity { layer, unit_means: vec![0.0; 5] };
        assert_eq!(dead.dormant(0.0), 5);
    }

    #[test]
    fn leaky_units_are_scored_by_their_positive_part() {
        // The same weights with leaky ReLUs: the stem's positive part is
        // the ReLU net's output, so its means agree; every mean is >= 0.
        let device = Device::flex();
        let relu = FcnConfig::new(3).with_base(4).init(&device);
        let leaky = relu.clone().with_leak(0.1);
        let x = Tensor::<4>::random([2, 3, 16, 32], burn::tensor::Distribution::Uniform(0.0, 1.0), &device);
        let (r, l) = (activity(&relu, x.clone()), activity(&leaky, x));
        assert_eq!(r.len(), l.len());
        for (u, (a, b)) in r[0].unit_means.iter().zip(&l[0].unit_means).enumerate() {
            assert!((a - b).abs() <= 1e-6 * (1.0 + a.abs()), "stem unit {u}: {a} vs {b}");
        }
        assert!(l.iter().all(|a| a.unit_means.iter().all(|&m| m >= 0.0)), "positive parts");
        assert_ne!(r[1..], l[1..], "the leak reaches the later layers");
    }

    #[test]
    fn every_relu_layer_is_seen_once_with_its_units_and_the_means_are_the_outputs() {
        let device = Device::flex();
        for stride in [1, 2] {
            let config = FcnConfig::new(3).with_base(4).with_stride(stride);
            let fcn = config.init(&device);
            let x = Tensor::<4>::random([2, 3, 16, 32], burn::tensor::Distribution::Uniform(0.0, 1.0), &device);
            let got = activity(&fcn, x.clone());
            // Stem, then three ReLUs a block (c1, c2, out) in every stage's
            // one block but the head's last, which has no output ReLU.
            assert_eq!(got.len(), 1 + 3 * 8 - 1, "stride {stride}");
            assert_eq!(got[0].layer, LayerId { stage: "stem", block: 0, layer: "out" });
            assert_eq!(got[0].unit_means.len(), 4);
            assert_eq!(got.last().map(|a| (a.layer.stage, a.layer.layer)), Some(("head", "c2")));
            assert!(got.iter().all(|a| a.unit_means.iter().all(|&m| m >= 0.0)), "ReLU outputs");
            // Means over images: the batch's is the mean of its two halves'.
            let halves = [x.clone().narrow(0, 0, 1), x.clone().narrow(0, 1, 1)].map(|h| activity(&fcn, h));
            for (k, a) in got.iter().enumerate() {
                for (u, &m) in a.unit_means.iter().enumerate() {
                    let half_mean = (halves[0][k].unit_means[u] + halves[1][k].unit_means[u]) / 2.0;
                    assert!(
                        (m - half_mean).abs() <= 1e-5 * (1.0 + m.abs()),
                        "{:?} unit {u}: {m} vs {half_mean}",
                        a.layer
                    );
                }
            }
            // Observing changes nothing: the heatmap is the plain forward's.
            let plain = fcn.forward(x.clone()).into_data().try_into_vec::<f32>().expect("f32");
            let layout = ChannelOrder::of(&device);
            let seen = fcn.forward_observed(fcn.prepare(x, layout), layout, &mut |_, _| {});
            assert_eq!(seen.into_data().try_into_vec::<f32>().expect("f32"), plain);
        }
    }
}
