//! Dormant units: how much of a network still reacts to its input. A ReLU
//! unit (a channel of a layer) whose output is 0 at every pixel of every
//! image gets no gradient and stays 0: the network has lost it. ReDo's
//! measure (Sokar et al. 2023, "The Dormant Neuron Phenomenon in Deep
//! Reinforcement Learning") scores unit `i` of a layer by its mean
//! activation over the inputs, divided by the mean over the layer's units;
//! a unit scoring at most `τ` is dormant (`τ = 0`: dead).

use burn::prelude::*;

use super::fcn::{ChannelOrder, Fcn, LayerId};

/// The mean output of each unit of one ReLU layer over a batch of images
/// and all their pixels.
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
    let x = layout.prepare(x, fcn.stride());
    fcn.forward_observed(x, layout, &mut |layer, y| {
        let c = y.dims()[channel_axis];
        let means = y.clone().swap_dims(channel_axis, 3).reshape([-1, c as i32]).mean_dim(0);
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
            let seen = fcn.forward_observed(layout.prepare(x, stride), layout, &mut |_, _| {});
            assert_eq!(seen.into_data().try_into_vec::<f32>().expect("f32"), plain);
        }
    }
}
