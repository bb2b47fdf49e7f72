//! The pick and place Q networks (burn), their inputs, heatmaps and greedy
//! actions, and the checkpoint format. The browser loads the same
//! definitions and weights.

pub mod activity;
pub mod checkpoint;
pub mod classifier;
pub mod fcn;
pub mod input;
pub mod policy_spec;

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::action::{Action, Primitive};
use crate::camera::Resolution;
use crate::rm::{RewardMachine, RewardScheme, RmState};
use crate::world::BlockColour;
/// The channels-last CPU path: the burn extension of the `dqrm-kernels`
/// crate.
pub use dqrm_kernels::burn as nhwc;
pub use fcn::{Fcn, FcnConfig};
pub use input::InputSpec;
pub use policy_spec::{PolicyError, PolicySpec};

/// Network sizes, chosen per machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NetPreset {
    /// The paper: ResNet43_8s (base 64, 2 blocks per stage) at 320×160, for a GPU.
    Paper,
    /// The CPU preset, chosen by measurement (docs/RESULTS.md): base 8,
    /// 1 block per stage, with U-Net skips (see [`FcnConfig::skips`]), at
    /// 64×32 by default; at a larger camera its grid is kept near 64–80
    /// positions wide by [`FcnConfig::stride`] ([`NetPreset::stride`]).
    Cpu,
}

impl NetPreset {
    pub fn resolution(self) -> Resolution {
        match self {
            Self::Paper => Resolution::PAPER,
            Self::Cpu => Resolution::SMALL,
        }
    }

    /// `(base, blocks)`.
    pub fn size(self) -> (usize, usize) {
        match self {
            Self::Paper => (64, 2),
            Self::Cpu => (8, 1),
        }
    }

    /// The network's stride at `res`: the paper's 1; the CPU preset's
    /// smallest of 1, 2, 4 that makes the grid at most 80 positions wide
    /// (1 at 64×32, 2 at 160×80, 4 at 320×160), else the largest, among
    /// those that divide the image.
    pub fn stride(self, res: Resolution) -> usize {
        match self {
            Self::Paper => 1,
            Self::Cpu => {
                let fits = |&s: &usize| FcnConfig::new(1).with_stride(s).check_input(res.width, res.height).is_ok();
                let valid: Vec<usize> = [1, 2, 4].into_iter().filter(fits).collect();
                let narrow = valid.iter().find(|&&s| res.width as usize / s <= 80);
                narrow.or(valid.last()).copied().unwrap_or(1)
            }
        }
    }

    /// The network of one heatmap for `in_channels` inputs at `res`.
    pub fn fcn(self, in_channels: usize, res: Resolution) -> FcnConfig {
        let (base, blocks) = self.size();
        FcnConfig::new(in_channels)
            .with_base(base)
            .with_blocks(blocks)
            .with_skips(self == Self::Cpu)
            .with_stride(self.stride(res))
    }
}

impl std::str::FromStr for NetPreset {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Self::Paper),
            "cpu" => Ok(Self::Cpu),
            _ => Err(format!("unknown preset {s:?}; use paper or cpu")),
        }
    }
}

/// The network input of an observation (RGB bytes, held block) in RM state
/// `u`, as a policy trained with `scheme` and `rm` sees it: the one encoding
/// the trainer and the browser share.
pub fn encode_state(
    spec: &InputSpec,
    scheme: RewardScheme,
    rm: &RewardMachine,
    rgb: &[u8],
    held: Option<BlockColour>,
    u: RmState,
) -> Vec<f32> {
    let mut x = Vec::with_capacity(spec.len());
    spec.encode_rgb(rgb, held, &scheme.one_hot(rm, u), &mut x);
    x
}

/// The two networks: one pick heatmap, one place heatmap.
#[derive(Module, Debug)]
pub struct PickPlaceNet {
    pub pick: Fcn,
    pub place: Fcn,
}

impl PickPlaceNet {
    pub fn new(config: &FcnConfig, device: &Device) -> Self {
        Self { pick: config.init(device), place: config.init(device) }
    }

    /// Both heatmaps with their output bias fixed at `q`
    /// ([`Fcn::with_fixed_output_bias`]).
    pub fn with_fixed_output_bias(self, q: f32) -> Self {
        Self { pick: self.pick.with_fixed_output_bias(q), place: self.place.with_fixed_output_bias(q) }
    }

    /// `x`: `[batch, C, H, W]` → (pick, place) Q values, each `[batch, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> (Tensor<3>, Tensor<3>) {
        let layout = fcn::ChannelOrder::of(&x.device());
        let alike = |f: &Fcn| (f.stride(), f.context_channels());
        assert_eq!(alike(&self.pick), alike(&self.place), "both heatmaps' networks read their input alike");
        // One reordering of the input for both networks.
        let x = self.pick.prepare(x, layout);
        (self.pick.forward_prepared(x.clone(), layout), self.place.forward_prepared(x, layout))
    }

    /// Both heatmaps of one encoded observation.
    pub fn heatmaps(&self, spec: &InputSpec, input: Vec<f32>, device: &Device) -> Heatmaps {
        let res = spec.resolution;
        let shape = [1, spec.channels(), res.height as usize, res.width as usize];
        let x = Tensor::<4>::from_data(TensorData::new(input, shape), device);
        let (pick, place) = self.forward(x);
        Heatmaps { resolution: res, pick: to_vec(pick), place: to_vec(place) }
    }
}

fn to_vec(t: Tensor<3>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("Q values should be f32")
}

/// The pick and place Q heatmaps of one state, row-major `H × W`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Heatmaps {
    pub resolution: Resolution,
    pub pick: Vec<f32>,
    pub place: Vec<f32>,
}

impl Heatmaps {
    /// The greedy action: the argmax over both heatmaps (the primitive whose
    /// heatmap holds the highest Q), and its Q. Ties go to pick, then to the
    /// lowest pixel index.
    pub fn greedy(&self) -> (Action, f32) {
        self.greedy_among(true, true)
    }

    /// [`Heatmaps::greedy`] over the allowed primitives only (at least one).
    pub fn greedy_among(&self, allow_pick: bool, allow_place: bool) -> (Action, f32) {
        let best = |m: &[f32]| {
            m.iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (i, &q)| if q > b.1 { (i, q) } else { b })
        };
        let (pi, pq) = best(&self.pick);
        let (qi, qq) = best(&self.place);
        let pick_wins = allow_pick && (pq >= qq || !allow_place);
        let (primitive, i, q) = if pick_wins { (Primitive::Pick, pi, pq) } else { (Primitive::Place, qi, qq) };
        let w = self.resolution.width as usize;
        (Action { primitive, u: (i % w) as u32, v: (i / w) as u32 }, q)
    }

    /// The greedy action of a policy that, with `mask_invalid`, only picks
    /// with an empty gripper and only places while `holding` (the trainer's
    /// `--mask-invalid`); without it, [`Heatmaps::greedy`].
    pub fn greedy_masked(&self, mask_invalid: bool, holding: bool) -> (Action, f32) {
        if mask_invalid {
            self.greedy_among(!holding, holding)
        } else {
            self.greedy()
        }
    }

    /// The Q value of `action`.
    pub fn q(&self, action: Action) -> f32 {
        let i = self.resolution.index(action.u, action.v);
        match action.primitive {
            Primitive::Pick => self.pick[i],
            Primitive::Place => self.place[i],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_shapes_per_preset_and_input() {
        let device = Device::flex();
        let presets = [Resolution::SMALL, Resolution::HALF, Resolution::PAPER].map(|res| (NetPreset::Cpu, res));
        for (preset, res) in presets {
            for channels in [3, 4, 10, 26] {
                let net = PickPlaceNet::new(&preset.fcn(channels, res), &device);
                let (h, w) = (res.height as usize, res.width as usize);
                let (pick, place) = net.forward(Tensor::<4>::zeros([2, channels, h, w], &device));
                assert_eq!(pick.dims(), [2, h, w]);
                assert_eq!(place.dims(), [2, h, w]);
            }
        }
    }

    #[test]
    fn the_cpu_preset_keeps_its_grid_near_80_wide() {
        let stride = |w, h| NetPreset::Cpu.stride(Resolution::new(w, h).expect("2:1"));
        assert_eq!([stride(64, 32), stride(160, 80), stride(320, 160)], [1, 2, 4]);
        // 96×48 is not divisible by 8·4: stride 2 leaves a grid of 48.
        assert_eq!([stride(96, 48), stride(128, 64), stride(640, 320)], [2, 2, 4]);
        assert_eq!(NetPreset::Paper.stride(Resolution::PAPER), 1);
        let err = FcnConfig::new(6).with_stride(4).check_input(96, 48).expect_err("48 is not a multiple of 32");
        assert!(err.contains("not divisible by 8 × the stride 4"), "{err}");
        assert!(FcnConfig::new(6).with_stride(3).check_input(96, 48).expect_err("stride 3").contains("1, 2 or 4"));
        // At 320×160 the body runs at 80×40, 16× fewer positions; with the
        // wider stem and head, 213.6 MMACs per image become 22.8.
        let at = |s| NetPreset::Cpu.fcn(6, Resolution::PAPER).with_stride(s).macs(160, 320);
        assert_eq!([at(1), at(4)], [213_606_400, 22_835_200]);
        // Kitting DQRM's 11 inputs (RGB, the held block, 7 RM states).
        assert_eq!(NetPreset::Cpu.fcn(11, Resolution::PAPER).macs(160, 320), 24_883_200);
    }

    #[test]
    fn a_wider_stem_widens_the_first_layer_and_what_reads_it_only() {
        let device = Device::flex();
        let base = NetPreset::Cpu.fcn(6, Resolution::PAPER);
        assert_eq!(base.clone().with_stem(Some(base.base)).macs(160, 320), base.macs(160, 320));
        // 32 units at the 80×40 grid: the stem's 16·6 inputs each and the
        // first block's 1×1 convolution and projection reading them.
        let wide = base.clone().with_stem(Some(32));
        let grown = 80 * 40 * (16 * 6 * 24 + 24 * 8 + 24 * 8);
        assert_eq!(wide.macs(160, 320), base.macs(160, 320) + grown);
        let net = PickPlaceNet::new(&wide, &device);
        let (pick, _) = net.forward(Tensor::<4>::zeros([2, 6, 160, 320], &device));
        assert_eq!(pick.dims(), [2, 160, 320]);
        // A config without the field (every checkpoint before it) reads as the base width.
        let old: FcnConfig = serde_json::from_str(r#"{"in_channels": 6, "base": 8, "stride": 4}"#).expect("config");
        assert_eq!((old.stem, old.stem_width()), (None, 8));
        assert!(!serde_json::to_string(&old).expect("json").contains("stem"), "written as before");
    }

    #[test]
    fn leaky_relus_are_a_setting_that_older_configs_read_as_relus() {
        let old: FcnConfig = serde_json::from_str(r#"{"in_channels": 6, "base": 8, "stride": 4}"#).expect("config");
        assert_eq!((old.leaky_relu, old.activation()), (None, dqrm_kernels::Activation::Relu));
        assert!(!serde_json::to_string(&old).expect("json").contains("leaky"), "written as before");
        let leaky = old.with_leaky_relu(Some(0.1));
        assert_eq!(leaky.activation(), dqrm_kernels::Activation::Leaky(0.1));
        let json = serde_json::to_string(&leaky).expect("json");
        assert_eq!(serde_json::from_str::<FcnConfig>(&json).expect("read back"), leaky);
        // Both layouts compute it alike (tests/nhwc_layout.rs), and the
        // kernels' tests check its values and gradient.
    }

    #[test]
    fn context_biases_every_stage_and_starts_as_the_network_without() {
        let device = Device::flex();
        let base = NetPreset::Cpu.fcn(7, Resolution::PAPER).with_leaky_relu(Some(0.1));
        // An older config has no context and writes none.
        let old: FcnConfig = serde_json::from_str(r#"{"in_channels": 7, "base": 8, "stride": 4}"#).expect("config");
        assert_eq!(old.context, 0);
        assert!(!serde_json::to_string(&old).expect("json").contains("context"), "written as before");
        let with = base.clone().with_context(4);
        let json = serde_json::to_string(&with).expect("json");
        assert_eq!(serde_json::from_str::<FcnConfig>(&json).expect("read back"), with);
        // Eight stages, each reading the 4 channels into its input width:
        // 4 · (8 + 22 · 8) multiply-accumulates an image.
        assert_eq!(with.macs(160, 320), base.macs(160, 320) + 4 * (8 + 22 * 8));
        assert!(with.check_input(320, 160).is_ok());
        let err = with.clone().with_context(5).check_input(320, 160).expect_err("5 of 4 constant");
        assert!(err.contains("5 context channels of 4"), "{err}");
        // A fresh network with context is the network without: its bias
        // maps start at zero.
        let conditioned = PickPlaceNet::new(&with, &device);
        assert_eq!(conditioned.pick.context_channels(), 4);
        let plain = PickPlaceNet {
            pick: conditioned.pick.clone().without_context(),
            place: conditioned.place.clone().without_context(),
        };
        assert_eq!(plain.pick.context_channels(), 0);
        let x = Tensor::<4>::random([2, 7, 160, 320], burn::tensor::Distribution::Default, &device);
        // Every layer's activity, not Q (a fresh output layer is zero).
        let layers = |net: &PickPlaceNet| activity::activity(&net.pick, x.clone());
        assert_eq!(layers(&conditioned), layers(&plain), "zero bias maps: the network without");
        // Its weights hold 8 more tensors, which load back (the round trip
        // of trained values is tests/checkpoint.rs's).
        let bytes = checkpoint::weights_bytes(&conditioned);
        checkpoint::load_weights(&with, &bytes, &device).expect("loads");
        // Weights with and without bias maps do not load into each other.
        let into_plain = checkpoint::load_weights(&base, &bytes, &device).map(|_| ()).expect_err("unused tensors");
        assert!(into_plain.to_string().contains("pick.context.0.weight"), "{into_plain}");
        let into_conditioned = checkpoint::load_weights(&with, &checkpoint::weights_bytes(&plain), &device);
        let err = into_conditioned.map(|_| ()).expect_err("missing tensors").to_string();
        assert!(err.contains("Missing") && err.contains("incompatible build"), "{err}");
    }

    #[test]
    fn paper_preset_is_resnet43_at_320x160() {
        let device = Device::flex();
        let config = NetPreset::Paper.fcn(10, Resolution::PAPER);
        let fcn = config.init(&device);
        let res = NetPreset::Paper.resolution();
        let out = fcn.forward(Tensor::<4>::zeros([1, 10, res.height as usize, res.width as usize], &device));
        assert_eq!(out.dims(), [1, 160, 320]);
        // The peer's layer table (torch_fcn_step.py --print-arch): 57 convs,
        // 23185.82 MMACs per image for base 64, 2 blocks, 10 channels;
        // 31.33 for base 16 and 8.54 for the CPU preset (base 8) at 64×32
        // with 6 channels.
        assert_eq!((config.macs(160, 320) as f64 / 1e4).round() / 100.0, 23185.82);
        let base16 = FcnConfig::new(6).with_base(16).with_blocks(1);
        assert_eq!((base16.macs(32, 64) as f64 / 1e4).round() / 100.0, 31.33);
        assert_eq!((NetPreset::Cpu.fcn(6, Resolution::SMALL).macs(32, 64) as f64 / 1e4).round() / 100.0, 8.54);
    }

    #[test]
    fn a_fresh_network_says_q_is_zero_everywhere() {
        let device = Device::flex();
        for skips in [false, true] {
            let net = PickPlaceNet::new(&NetPreset::Cpu.fcn(5, Resolution::SMALL).with_skips(skips), &device);
            let x = Tensor::<4>::random([2, 5, 32, 64], burn::tensor::Distribution::Default, &device);
            let (pick, place) = net.forward(x);
            for q in [pick, place] {
                let v = q.into_data().try_into_vec::<f32>().expect("f32");
                assert!(v.iter().all(|&q| q == 0.0), "skips {skips}: a fresh Q map should be exactly 0");
            }
        }
    }

    #[test]
    fn a_fresh_network_can_start_at_any_q() {
        let device = Device::flex();
        let net = PickPlaceNet::new(&NetPreset::Cpu.fcn(5, Resolution::SMALL), &device).with_fixed_output_bias(-0.25);
        let x = Tensor::<4>::random([2, 5, 32, 64], burn::tensor::Distribution::Default, &device);
        let (pick, place) = net.forward(x);
        for q in [pick, place] {
            let v = q.into_data().try_into_vec::<f32>().expect("f32");
            assert!(v.iter().all(|&q| q == -0.25), "every pixel at the initial Q");
        }
    }

    #[test]
    fn greedy_takes_the_highest_q_of_either_heatmap() {
        let res = Resolution::new(16, 8).expect("2:1");
        let mut h = Heatmaps { resolution: res, pick: vec![0.0; 128], place: vec![0.0; 128] };
        h.place[res.index(5, 3)] = 0.3;
        h.pick[res.index(1, 1)] = 0.2;
        assert_eq!(h.greedy(), (Action::place(5, 3), 0.3));
        h.pick[res.index(2, 7)] = 0.3;
        assert_eq!(h.greedy(), (Action::pick(2, 7), 0.3), "ties go to pick");
        assert_eq!(h.q(Action::pick(1, 1)), 0.2);
    }
}
