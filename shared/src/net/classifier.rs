//! The abstract-state classifier: a learned labelling function. The
//! paper reads the propositions from the simulator and shows that they are
//! easy to tell from the image (its section 6, a ResNet on an 80/20 split);
//! a robot has no simulator to ask. This network is a small convolutional
//! encoder of the pick/place network's widths (`c, 2c, 4c, 8c`, then `8c`
//! at each further halving), each stage a 3×3 convolution of stride 2 and
//! one of stride 1, down to a grid of about 8×4 whose features are
//! flattened (which plate a block is in is a matter of where), then one
//! linear layer with a logit per proposition: a proposition holds where its
//! logit is above 0. (The pick/place network's own encoder, trained as
//! this classifier, mean-pooled or flattened, never told a stacked block
//! from two on the table in 300–1,500 updates; why, its 1×1 convolutions
//! of stride 2 or its initialisation, is not measured.) Its input is the
//! camera's RGB and the held-block channel (the suction gripper's own
//! sensor: a held block is lifted out of the picture). The format (a JSON description beside burnpack weights) is
//! owned here, as the checkpoint's is in `net::checkpoint`.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use serde::{Deserialize, Serialize};

use super::checkpoint::{check_weights, load_record, weights_bytes, weights_hash, CheckpointError};
use super::InputSpec;
use crate::camera::Resolution;
use crate::features::FeatureSet;
use crate::task::TaskKind;
use crate::world::BlockColour;

/// The `format` field of a classifier's description.
pub const CLASSIFIER_FORMAT: &str = "dqrm-classifier";
pub const CLASSIFIER_VERSION: u32 = 1;
/// File names inside a classifier's folder.
pub const CLASSIFIER_META_FILE: &str = "classifier.json";
pub const CLASSIFIER_WEIGHTS_FILE: &str = "classifier.bpk";

/// What a classifier is: its task (whose propositions it tells), its
/// camera and its encoder's size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierConfig {
    pub task: TaskKind,
    pub resolution: Resolution,
    /// Width of the first stage (`c`).
    pub base: usize,
    /// Stages, each halving the grid: 3 at 64×32, one more per doubling.
    pub stages: usize,
}

impl ClassifierConfig {
    /// At least 3 stages, and more while another halving keeps the grid at
    /// least 8 × 4 (8×4 at 64×32, 10×5 at 160×80 and 320×160).
    pub fn new(task: TaskKind, resolution: Resolution, base: usize) -> Self {
        let mut stages = 3;
        while resolution.width >> (stages + 1) >= 8 && resolution.height >> (stages + 1) >= 4 {
            stages += 1;
        }
        Self { task, resolution, base, stages }
    }

    /// RGB and the held-block channel, no RM state.
    pub fn input(&self) -> InputSpec {
        InputSpec { resolution: self.resolution, held_channel: true, rm_states: 0 }
    }

    pub fn propositions(&self) -> usize {
        self.task.spec().propositions.len()
    }

    /// Checks that every stage halves whole pixels.
    pub fn check(&self) -> Result<(), String> {
        let cell = 1u32 << self.stages;
        let res = self.resolution;
        if self.base == 0 || !res.width.is_multiple_of(cell) || !res.height.is_multiple_of(cell) {
            return Err(format!(
                "a classifier of {} stages needs both sides of {res} multiples of {cell}",
                self.stages
            ));
        }
        Ok(())
    }

    fn width(&self, stage: usize) -> usize {
        self.base << stage.min(3)
    }

    pub fn init(&self, device: &Device) -> Classifier {
        let conv = |cin: usize, cout: usize, stride: usize| {
            Conv2dConfig::new([cin, cout], [3, 3])
                .with_stride([stride, stride])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                // He's initialisation for ReLU: burn's default (gain 1/√3)
                // shrinks the signal at every layer, and a 25-pixel block
                // vanished before the output.
                .with_initializer(Initializer::KaimingNormal { gain: std::f64::consts::SQRT_2, fan_out_only: false })
                .init(device)
        };
        let mut convs = vec![conv(self.input().channels(), self.base, 1)];
        for stage in 1..=self.stages {
            convs.push(conv(self.width(stage - 1), self.width(stage), 2));
            convs.push(conv(self.width(stage), self.width(stage), 1));
        }
        let cells = (self.resolution.width >> self.stages) * (self.resolution.height >> self.stages);
        let features = self.width(self.stages) * cells as usize;
        Classifier { convs, out: LinearConfig::new(features, self.propositions()).init(device) }
    }
}

#[derive(Module, Debug)]
pub struct Classifier {
    convs: Vec<Conv2d>,
    out: Linear,
}

impl Classifier {
    /// `[batch, C, H, W]` → one logit per proposition, `[batch, P]`.
    pub fn logits(&self, x: Tensor<4>) -> Tensor<2> {
        let x = self.convs.iter().fold(x, |x, c| relu(c.forward(x)));
        let [b, c, h, w] = x.dims();
        self.out.forward(x.reshape([b, c * h * w]))
    }

    /// The abstract state of each of `inputs` (row-major `[n, C, H, W]`
    /// floats of `input`): the propositions whose logit is above 0.
    pub fn predict(&self, input: &InputSpec, inputs: Vec<f32>, device: &Device) -> Vec<FeatureSet> {
        let n = inputs.len() / input.len();
        let res = input.resolution;
        let shape = [n, input.channels(), res.height as usize, res.width as usize];
        let x = Tensor::<4>::from_data(TensorData::new(inputs, shape), device);
        let logits = self.logits(x);
        let p = logits.dims()[1];
        let values = logits.into_data().try_into_vec::<f32>().expect("f32 logits");
        values.chunks(p).map(|row| FeatureSet::from_bools(row.iter().map(|&l| l > 0.0))).collect()
    }

    /// The abstract state of one observation.
    pub fn label(
        &self,
        config: &ClassifierConfig,
        rgb: &[u8],
        held: Option<BlockColour>,
        device: &Device,
    ) -> FeatureSet {
        let input = config.input();
        let mut x = Vec::with_capacity(input.len());
        input.encode_rgb(rgb, held, &[], &mut x);
        self.predict(&input, x, device)[0]
    }
}

/// A classifier's description: what [`ClassifierConfig`] builds, how well
/// it did on its held-out seeds, and its weights' size and hash.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierMeta {
    pub format: String,
    pub version: u32,
    pub config: ClassifierConfig,
    /// The share of held-out images whose whole abstract state it got right.
    pub test_accuracy: f64,
    pub weights_len: u64,
    pub weights_hash: String,
}

impl ClassifierMeta {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a classifier description should always serialise")
    }

    /// Parses and checks a description.
    pub fn from_json(text: &str) -> Result<Self, CheckpointError> {
        let meta: Self = serde_json::from_str(text).map_err(|e| CheckpointError::Parse(e.to_string()))?;
        if meta.format != CLASSIFIER_FORMAT {
            return Err(CheckpointError::Format(meta.format));
        }
        if meta.version > CLASSIFIER_VERSION {
            return Err(CheckpointError::Version(meta.version));
        }
        Ok(meta)
    }

    /// The classifier of these weights, checked against the description.
    pub fn load(&self, weights: &[u8], device: &Device) -> Result<Classifier, CheckpointError> {
        check_weights(weights, self.weights_len, &self.weights_hash)?;
        load_record(self.config.init(device), weights)
    }
}

/// The description and weight bytes of `classifier`.
pub fn save(classifier: &Classifier, config: &ClassifierConfig, test_accuracy: f64) -> (ClassifierMeta, Vec<u8>) {
    let weights = weights_bytes(classifier);
    let meta = ClassifierMeta {
        format: CLASSIFIER_FORMAT.into(),
        version: CLASSIFIER_VERSION,
        config: config.clone(),
        test_accuracy,
        weights_len: weights.len() as u64,
        weights_hash: weights_hash(&weights),
    };
    (meta, weights)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::NetPreset;

    fn config(task: TaskKind) -> ClassifierConfig {
        ClassifierConfig::new(task, NetPreset::Cpu.resolution(), 4)
    }

    #[test]
    fn stages_bring_the_grid_down_to_about_8_by_4() {
        let stages = |w, h| ClassifierConfig::new(TaskKind::Stack, Resolution { width: w, height: h }, 8).stages;
        assert_eq!(stages(64, 32), 3);
        assert_eq!(stages(160, 80), 4);
        assert_eq!(stages(320, 160), 5);
        assert!(ClassifierConfig::new(TaskKind::Stack, Resolution { width: 68, height: 32 }, 8).check().is_err());
    }

    #[test]
    fn one_logit_per_proposition_for_any_batch() {
        let device = Device::flex();
        for (task, props) in [(TaskKind::Stack, 6), (TaskKind::Kitting, 15)] {
            let c = config(task);
            let input = c.input();
            assert_eq!(input.channels(), 4);
            let net = c.init(&device);
            let x = vec![0.5; 3 * input.len()];
            let res = input.resolution;
            let logits = net.logits(Tensor::from_data(
                TensorData::new(x.clone(), [3, 4, res.height as usize, res.width as usize]),
                &device,
            ));
            assert_eq!(logits.dims(), [3, props]);
            assert_eq!(net.predict(&input, x, &device).len(), 3);
        }
    }

    #[test]
    fn a_saved_classifier_loads_and_predicts_the_same() {
        let device = Device::flex();
        device.seed(5);
        let c = config(TaskKind::Kitting);
        let net = c.init(&device);
        let (meta, weights) = save(&net, &c, 0.5);
        let meta = ClassifierMeta::from_json(&meta.to_json()).expect("round trip");
        let loaded = meta.load(&weights, &device).expect("loads");
        let input = c.input();
        let x: Vec<f32> = (0..2 * input.len()).map(|i| (i % 7) as f32 / 7.0).collect();
        let (a, b) = (net.logits(tensor(&input, &x, &device)), loaded.logits(tensor(&input, &x, &device)));
        assert_eq!(
            a.into_data().try_into_vec::<f32>().expect("f32"),
            b.into_data().try_into_vec::<f32>().expect("f32")
        );
        let mut corrupt = weights.clone();
        corrupt[weights.len() / 2] ^= 1;
        assert!(matches!(meta.load(&corrupt, &device), Err(CheckpointError::Corrupt(_))));
        let other = ClassifierMeta { format: "dqrm-checkpoint".into(), ..meta };
        assert!(matches!(ClassifierMeta::from_json(&other.to_json()), Err(CheckpointError::Format(_))));
    }

    fn tensor(input: &InputSpec, x: &[f32], device: &Device) -> Tensor<4> {
        let res = input.resolution;
        let n = x.len() / input.len();
        Tensor::from_data(TensorData::new(x.to_vec(), [n, 4, res.height as usize, res.width as usize]), device)
    }
}
