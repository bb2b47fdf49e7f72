//! The fully convolutional encoder–decoder residual network of the paper's
//! appendix (after Zeng et al., Ravens' `ResNet43_8s`): one Q value per
//! pixel. `base 64, blocks 2` is exactly ResNet43_8s; the layer list matches
//! `../shared/peers/torch_fcn_step.py` layer for layer.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation;
use serde::{Deserialize, Serialize};

use super::input::RGB_CHANNELS;
use super::nhwc;
use dqrm_kernels::Activation;

/// Shape of one fully convolutional Q network. Checkpoints hold it as
/// JSON; a field added later reads from older files at its default (what
/// every network was before the field existed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnConfig {
    /// Input channels: RGB, the held-block channel, the RM one-hot.
    pub in_channels: usize,
    /// Base width `c`: stages have `c, 2c, 4c, 8c` channels.
    #[serde(default = "default_base")]
    pub base: usize,
    /// Residual blocks per stage (2 in ResNet43_8s).
    #[serde(default = "one")]
    pub blocks: usize,
    /// U-Net style skips: the decoder adds the encoder's features of the
    /// same resolution after each ×2 upsampling (no extra weights; the
    /// channel counts already match). ResNet43_8s has none; without them
    /// the full-resolution detail (where a 5-pixel block is) must survive a
    /// stride-8 bottleneck, which a small network learns too slowly.
    #[serde(default)]
    pub skips: bool,
    /// Pixels per side that one position of the network's grid covers (1,
    /// 2 or 4; ResNet43_8s: 1). At `s > 1` each `s × s` patch of the input
    /// is folded into channels (space-to-depth) and embedded by a 1×1
    /// stem; the head gives `s²` values per position, unfolded back
    /// (depth-to-space), so the heatmaps keep every pixel of the input.
    /// The body then runs on `s²` times fewer positions: how the CPU
    /// presets see the paper's 320×160 camera (docs/RESULTS.md).
    #[serde(default = "one")]
    pub stride: usize,
    /// Units of the first layer (default: `base`). At stride `s` that
    /// layer embeds a whole `s × s` patch of every input channel, the RM
    /// one-hot included; with 8 units, all 8 were measured dead in some RM
    /// states of a kitting run at 320×160 (`trainer dormant`,
    /// docs/RESULTS.md), and a dead first layer draws the same heatmap
    /// whatever the camera sees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stem: Option<usize>,
    /// Leaky ReLUs with this slope below zero in place of every ReLU
    /// (default: none, the paper's ReLUs). A kitting network at 320×160
    /// starts with a quarter of its units dead in each RM state: the RM
    /// one-hot and the held-block channel are the same at every pixel, so
    /// a unit they push below zero is below zero across the table, passes
    /// no gradient, and never comes back (`trainer dormant`,
    /// docs/RESULTS.md). A leaky unit always passes `slope` of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leaky_relu: Option<f32>,
    /// The last `context` input channels are the same at every pixel (the
    /// held-block channel and the RM one-hot, [`super::InputSpec`]); with
    /// `context > 0` every stage also reads them, as a learned bias on its
    /// input (zero at the start, so a fresh network is the one without).
    /// Default 0: the paper's network, which reads them in its first layer
    /// alone. At stride 4 that is 8 units for a whole 4 × 4 patch, and a
    /// kitting network at 320×160 drew the same pick map in two RM states
    /// whose right picks differ (docs/RESULTS.md, "Conditioning every
    /// stage on the RM state").
    #[serde(default, skip_serializing_if = "is_zero")]
    pub context: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn default_base() -> usize {
    16
}

fn one() -> usize {
    1
}

impl FcnConfig {
    /// `in_channels` inputs, every other field at its default (base 16,
    /// 1 block, no skips, stride 1).
    pub fn new(in_channels: usize) -> Self {
        Self {
            in_channels,
            base: default_base(),
            blocks: 1,
            skips: false,
            stride: 1,
            stem: None,
            leaky_relu: None,
            context: 0,
        }
    }

    pub fn with_base(self, base: usize) -> Self {
        Self { base, ..self }
    }

    pub fn with_blocks(self, blocks: usize) -> Self {
        Self { blocks, ..self }
    }

    pub fn with_skips(self, skips: bool) -> Self {
        Self { skips, ..self }
    }

    pub fn with_stride(self, stride: usize) -> Self {
        Self { stride, ..self }
    }

    pub fn with_stem(self, stem: Option<usize>) -> Self {
        Self { stem, ..self }
    }

    pub fn with_leaky_relu(self, leaky_relu: Option<f32>) -> Self {
        Self { leaky_relu, ..self }
    }

    pub fn with_context(self, context: usize) -> Self {
        Self { context, ..self }
    }

    /// The activation after each hidden convolution.
    pub fn activation(&self) -> Activation {
        Activation::relu_with_slope(self.leaky_relu.unwrap_or(0.0))
    }

    /// The inputs that are the same at every pixel (all but RGB): what
    /// [`Self::context`] may read.
    pub fn constant_channels(&self) -> usize {
        self.in_channels.saturating_sub(RGB_CHANNELS)
    }

    /// Units of the first layer.
    pub fn stem_width(&self) -> usize {
        self.stem.unwrap_or(self.base)
    }

    /// This config with each given setting in place of its own (a command
    /// line's `--base`, `--blocks`, `--skips`, `--stride` over a preset).
    pub fn overridden(
        self,
        base: Option<usize>,
        blocks: Option<usize>,
        skips: Option<bool>,
        stride: Option<usize>,
    ) -> Self {
        Self {
            base: base.unwrap_or(self.base),
            blocks: blocks.unwrap_or(self.blocks),
            skips: skips.unwrap_or(self.skips),
            stride: stride.unwrap_or(self.stride),
            ..self
        }
    }

    /// Whether this network takes `w × h` images: a stride of 1, 2 or 4,
    /// and both sides multiples of 8 × the stride (the encoder halves
    /// three times after the fold); what to change if not.
    pub fn check_input(&self, w: u32, h: u32) -> Result<(), String> {
        if !matches!(self.stride, 1 | 2 | 4) {
            return Err(format!("stride {}: the network takes 1, 2 or 4 (--stride)", self.stride));
        }
        let constant = self.constant_channels();
        if self.context > constant {
            return Err(format!("{} context channels of {constant} constant inputs (RGB are not)", self.context));
        }
        let cell = 8 * self.stride as u32;
        if !(w.is_multiple_of(cell) && h.is_multiple_of(cell)) {
            return Err(format!("{w}x{h} is not divisible by 8 × the stride {} (--stride, --resolution)", self.stride));
        }
        Ok(())
    }
}

/// A bottleneck residual block: 1×1 → ReLU → 3×3 → ReLU → 1×1, plus a 1×1
/// projection shortcut in the first block of a stage, then ReLU (none in the
/// head).
#[derive(Module, Debug)]
pub struct Block {
    c1: Conv2d,
    c2: Conv2d,
    c3: Conv2d,
    shortcut: Option<Conv2d>,
    relu_out: bool,
}

impl Block {
    fn new(cin: usize, mid: usize, cout: usize, stride: usize, project: bool, relu_out: bool, device: &Device) -> Self {
        Self {
            c1: conv(cin, mid, 1, stride, RELU_GAIN, device),
            c2: conv(mid, mid, 3, 1, RELU_GAIN, device),
            c3: conv(mid, cout, 1, 1, BRANCH_GAIN, device),
            shortcut: project.then(|| conv(cin, cout, 1, stride, BRANCH_GAIN, device)),
            relu_out,
        }
    }

    /// `x`: `[batch, cin, h, w]` (`layout` NCHW) or `[batch, h, w, cin]`
    /// (NHWC).
    /// `act` is the network's ReLU ([`FcnConfig::activation`]); `observe`
    /// sees the output of each: `c1`, `c2` and, with `relu_out`, `out`.
    fn forward(
        &self,
        x: Tensor<4>,
        layout: ChannelOrder,
        act: Activation,
        observe: &mut dyn FnMut(&'static str, &Tensor<4>),
    ) -> Tensor<4> {
        let y = layout.conv(&self.c1, x.clone(), None, act);
        observe("c1", &y);
        let y = layout.conv(&self.c2, y, None, act);
        observe("c2", &y);
        let skip = match &self.shortcut {
            Some(conv) => layout.conv(conv, x, None, Activation::Linear),
            None => x,
        };
        let out = if self.relu_out { act } else { Activation::Linear };
        let y = layout.conv(&self.c3, y, Some(skip), out);
        if self.relu_out {
            observe("out", &y);
        }
        y
    }
}

/// A ReLU layer of the network: its stage (`stem`, `encoder`,
/// `bottleneck`, `up1`, `up2`, `head`), the block in the stage, and the
/// layer in the block (`c1`, `c2`, or the block's `out`put).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerId {
    pub stage: &'static str,
    pub block: usize,
    pub layer: &'static str,
}

/// Where the channels are. The network computes the same function either
/// way; [`Fcn::forward`] picks by device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChannelOrder {
    /// `[batch, channels, h, w]` through burn's `conv2d` and [`upsample2`]
    /// (any device, e.g. a GPU).
    Nchw,
    /// `[batch, h, w, channels]` through the direct CPU kernels of
    /// [`super::nhwc`] (Flex).
    Nhwc,
}

impl ChannelOrder {
    /// `conv`, plus `residual`, then `act` (one pass on the CPU path).
    fn conv(self, conv: &Conv2d, x: Tensor<4>, residual: Option<Tensor<4>>, act: Activation) -> Tensor<4> {
        match self {
            Self::Nchw => {
                let y = conv.forward(x);
                let y = match residual {
                    Some(r) => y + r,
                    None => y,
                };
                match act {
                    Activation::Linear => y,
                    Activation::Relu => activation::relu(y),
                    Activation::Leaky(slope) => activation::leaky_relu(y, f64::from(slope)),
                }
            }
            Self::Nhwc => nhwc::conv(conv, x, residual, act),
        }
    }

    fn upsample2(self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Self::Nchw => upsample2(x),
            Self::Nhwc => nhwc::upsample2(x),
        }
    }

    /// `[batch, channels]` as a `[batch, channels, 1, 1]` (NCHW) or
    /// `[batch, 1, 1, channels]` (NHWC) tensor, to add to every position.
    fn per_position(self, v: Tensor<2>) -> Tensor<4> {
        let [b, c] = v.dims();
        match self {
            Self::Nchw => v.reshape([b, c, 1, 1]),
            Self::Nhwc => v.reshape([b, 1, 1, c]),
        }
    }

    /// The layout of the layers on `device`: channels-last on Flex.
    pub fn of(device: &Device) -> Self {
        if nhwc::runs_on(device) {
            Self::Nhwc
        } else {
            Self::Nchw
        }
    }

    /// A network input, `[batch, C, H, W]`, in this layout, each `s × s`
    /// patch folded into channels, ordered (row in the patch, column in the
    /// patch, input channel) in both layouts, so one set of weights means
    /// the same on either path. One reordering copy at most.
    pub fn prepare(self, x: Tensor<4>, s: usize) -> Tensor<4> {
        let [b, c, h, w] = x.dims();
        match (self, s) {
            (Self::Nchw, 1) => x,
            (Self::Nhwc, 1) => x.permute([0, 2, 3, 1]),
            (Self::Nchw, _) => {
                x.reshape([b, c, h / s, s, w / s, s]).permute([0, 3, 5, 1, 2, 4]).reshape([b, s * s * c, h / s, w / s])
            }
            (Self::Nhwc, _) => {
                x.reshape([b, c, h / s, s, w / s, s]).permute([0, 2, 4, 3, 5, 1]).reshape([b, h / s, w / s, s * s * c])
            }
        }
    }

    /// The head's `s²` values of each position unfolded into its `s × s`
    /// patch (the inverse of [`Self::prepare`] for one channel):
    /// `[batch, 1, H, W]` (NCHW) or `[batch, H, W, 1]` (NHWC).
    fn depth_to_space(self, x: Tensor<4>, s: usize) -> Tensor<4> {
        if s == 1 {
            return x;
        }
        match self {
            Self::Nchw => {
                let [b, _, h, w] = x.dims();
                x.reshape([b, s, s, h, w]).permute([0, 3, 1, 4, 2]).reshape([b, 1, h * s, w * s])
            }
            Self::Nhwc => {
                let [b, h, w, _] = x.dims();
                x.reshape([b, h, w, s, s]).permute([0, 1, 3, 2, 4]).reshape([b, h * s, w * s, 1])
            }
        }
    }
}

/// He initialisation for convolutions followed by a ReLU: keeps the signal's
/// variance through depth. (burn's and PyTorch's default, gain 1/√3, shrinks
/// it by about 3× a layer: through this network's ~25 layers the input is
/// lost and the heatmaps come out flat, which no amount of training fixes.)
const RELU_GAIN: f64 = std::f64::consts::SQRT_2;
/// The two paths that a block adds (branch and shortcut) each at half the
/// variance, so a block preserves it.
const BRANCH_GAIN: f64 = std::f64::consts::FRAC_1_SQRT_2;

fn conv(cin: usize, cout: usize, k: usize, stride: usize, gain: f64, device: &Device) -> Conv2d {
    conv_init(cin, cout, k, stride, Initializer::KaimingNormal { gain, fan_out_only: false }, device)
}

fn conv_init(cin: usize, cout: usize, k: usize, stride: usize, init: Initializer, device: &Device) -> Conv2d {
    Conv2dConfig::new([cin, cout], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
        .with_initializer(init)
        .with_bias(true)
        .init(device)
}

/// The head's last block with its two output convolutions (branch and
/// shortcut) initialised to zero, so a fresh network says Q = 0 at every
/// pixel. Under the paper's shaping Q* = 0 for every optimal action, so the
/// first TD targets `r + γ·max Q(s')` are already the true ones; a random
/// output layer instead starts with spatial noise whose max over thousands
/// of pixels inflates every target, while the reward gaps the network has
/// to learn are ≈0.07 (docs/RESULTS.md). Gradients still reach the body from
/// the first update on (the zeroed layer's own gradient is not zero).
fn zero_output(mut head: Vec<Block>, device: &Device) -> Vec<Block> {
    let last = head.last_mut().expect("a stage has at least one block");
    let zero = |c: &Conv2d| {
        let [cout, cin, k, _] = c.weight.dims();
        conv_init(cin, cout, k, 1, Initializer::Zeros, device)
    };
    last.c3 = zero(&last.c3);
    if let Some(s) = &last.shortcut {
        last.shortcut = Some(zero(s));
    }
    head
}

fn stage(
    cin: usize,
    cout: usize,
    stride: usize,
    blocks: usize,
    mid: Option<usize>,
    relu_out: bool,
    device: &Device,
) -> Vec<Block> {
    let mid = mid.unwrap_or(cout);
    let mut out = vec![Block::new(cin, mid, cout, stride, true, relu_out, device)];
    out.extend((1..blocks).map(|_| Block::new(cout, mid, cout, 1, false, relu_out, device)));
    out
}

/// The network. `forward` maps `[batch, in_channels, H, W]` to
/// `[batch, H, W]` Q values; `H` and `W` must be multiples of 8.
#[derive(Module, Debug)]
pub struct Fcn {
    stem: Conv2d,
    encoder: Vec<Block>,
    bottleneck: Vec<Block>,
    up1: Vec<Block>,
    up2: Vec<Block>,
    head: Vec<Block>,
    /// One bias map a stage ([`FcnConfig::context`]): the context
    /// channels to the stage's input channels, in stage order (encoder ×4,
    /// bottleneck, up1, up2, head). Empty without context, so every
    /// earlier checkpoint loads as it was.
    context: Vec<Linear>,
    skips: bool,
    stride: usize,
    /// [`FcnConfig::leaky_relu`]'s slope, 0 for ReLUs (a setting, not a
    /// weight: checkpoints are unchanged).
    leak: f32,
}

impl FcnConfig {
    pub fn init(&self, device: &Device) -> Fcn {
        let (c, n, s) = (self.base, self.blocks, self.stride);
        assert!(matches!(s, 1 | 2 | 4), "stride {s}: the network takes 1, 2 or 4");
        let w = self.stem_width();
        let stem = match s {
            1 => conv(self.in_channels, w, 3, 1, RELU_GAIN, device),
            _ => conv(self.in_channels * s * s, w, 1, 1, RELU_GAIN, device),
        };
        let mut encoder = stage(w, c, 1, n, None, true, device);
        encoder.extend(stage(c, 2 * c, 2, n, None, true, device));
        encoder.extend(stage(2 * c, 4 * c, 2, n, None, true, device));
        encoder.extend(stage(4 * c, 8 * c, 2, n, None, true, device));
        let widths = [w, c, 2 * c, 4 * c, 8 * c, 4 * c, 2 * c, c];
        let context = match self.context {
            0 => vec![],
            k => widths
                .map(|cin| LinearConfig::new(k, cin).with_bias(false).with_initializer(Initializer::Zeros).init(device))
                .into(),
        };
        Fcn {
            stem,
            encoder,
            context,
            bottleneck: stage(8 * c, 4 * c, 1, n, None, true, device),
            up1: stage(4 * c, 2 * c, 1, n, None, true, device),
            up2: stage(2 * c, c, 1, n, None, true, device),
            head: zero_output(stage(c, s * s, 1, n, Some(self.head_mid()), false, device), device),
            skips: self.skips,
            stride: s,
            leak: self.leaky_relu.unwrap_or(0.0),
        }
    }

    /// The head's inner width: ResNet43_8s' `c / 4` (at least 4), and at
    /// least one per output value of a position.
    fn head_mid(&self) -> usize {
        (self.base / 4).max(4).max(self.stride * self.stride)
    }

    /// Multiply–accumulates of one forward pass of one image of `h × w`.
    pub fn macs(&self, h: usize, w: usize) -> u64 {
        let (c, n, i) = (self.base as u64, self.blocks as u64, self.in_channels as u64);
        let st = self.stride as u64;
        let px = |s: u64| (h as u64 / (s * st)) * (w as u64 / (s * st));
        // One block: 1×1 (cin→mid, at the output resolution), 3×3, 1×1, and
        // the projection in the first block.
        let block = |cin: u64, mid: u64, cout: u64, p: u64, project: bool| {
            p * (cin * mid + 9 * mid * mid + mid * cout + if project { cin * cout } else { 0 })
        };
        let stage = |cin: u64, cout: u64, p: u64, mid: u64| {
            block(cin, mid, cout, p, true) + (n - 1) * block(cout, mid, cout, p, false)
        };
        let head_mid = self.head_mid() as u64;
        let w = self.stem_width() as u64;
        let stem = if st == 1 { 9 * i * w } else { st * st * i * w };
        px(1) * stem
            + stage(w, c, px(1), c)
            + stage(c, 2 * c, px(2), 2 * c)
            + stage(2 * c, 4 * c, px(4), 4 * c)
            + stage(4 * c, 8 * c, px(8), 8 * c)
            + stage(8 * c, 4 * c, px(8), 4 * c)
            + stage(4 * c, 2 * c, px(4), 2 * c)
            + stage(2 * c, c, px(2), c)
            + stage(c, st * st, px(1), head_mid)
            + self.context as u64 * (w + 22 * c)
    }
}

impl Fcn {
    /// The same weights with another slope (tests compare the two).
    #[cfg(test)]
    pub(crate) fn with_leak(self, leak: f32) -> Self {
        Self { leak, ..self }
    }

    /// The same weights without the bias maps (tests compare the two).
    #[cfg(test)]
    pub(crate) fn without_context(self) -> Self {
        Self { context: vec![], ..self }
    }

    /// This network with the output convolution's bias fixed at `q`: set to
    /// it and not trained (its weights start at zero, so a fresh network
    /// says `q` at every pixel, and `q` stays the level every pixel sits at
    /// until training raises or lowers it). Applied again to a loaded
    /// network, it leaves the values as they are and freezes the bias
    /// again. Checkpoints are unchanged.
    pub fn with_fixed_output_bias(mut self, q: f32) -> Self {
        let last = self.head.last_mut().expect("a stage has at least one block");
        if let Some(bias) = last.c3.bias.take() {
            last.c3.bias = Some(bias.map(|b| b.zeros_like().add_scalar(q)).set_require_grad(false));
        }
        self
    }

    /// `x`: `[batch, in_channels, H, W]` → Q values `[batch, H, W]`. On the
    /// CPU (Flex) the layers run channels-last ([`ChannelOrder::Nhwc`]), elsewhere
    /// channels-first.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<3> {
        let layout = ChannelOrder::of(&x.device());
        self.forward_in(x, layout)
    }

    /// [`Self::forward`] in the given layout (tests compare the two).
    pub fn forward_in(&self, x: Tensor<4>, layout: ChannelOrder) -> Tensor<3> {
        self.forward_prepared(self.prepare(x, layout), layout)
    }

    /// The patch size this network folds its input by ([`FcnConfig::stride`]).
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Its [`FcnConfig::context`]: the input channels every stage reads.
    pub fn context_channels(&self) -> usize {
        self.context.first().map_or(0, |l| l.weight.dims()[0])
    }

    /// `x` (`[batch, in_channels, H, W]`) in `layout`, folded by the
    /// stride, with its context channels read at the first pixel (they are
    /// the same at every pixel). Two networks of the same stride and
    /// context share one.
    pub(super) fn prepare(&self, x: Tensor<4>, layout: ChannelOrder) -> Prepared {
        let k = self.context_channels();
        let context = (k > 0).then(|| {
            let [b, c, _, _] = x.dims();
            x.clone().narrow(1, c - k, k).narrow(2, 0, 1).narrow(3, 0, 1).reshape([b, k])
        });
        Prepared { x: layout.prepare(x, self.stride), context }
    }

    /// [`Self::forward_in`] of an input already [`Self::prepare`]d.
    pub(super) fn forward_prepared(&self, x: Prepared, layout: ChannelOrder) -> Tensor<3> {
        self.forward_observed(x, layout, &mut |_, _| {})
    }

    /// [`Self::forward_prepared`], showing `observe` the output of every
    /// ReLU layer, in order ([`super::activity`]).
    pub(super) fn forward_observed(
        &self,
        input: Prepared,
        layout: ChannelOrder,
        observe: &mut dyn FnMut(LayerId, &Tensor<4>),
    ) -> Tensor<3> {
        let act = Activation::relu_with_slope(self.leak);
        // Stage `k`'s input plus its context bias.
        let context = input.context;
        let bias = |k: usize, x: Tensor<4>| match (&context, self.context.get(k)) {
            (Some(v), Some(map)) => x + layout.per_position(map.forward(v.clone())),
            _ => x,
        };
        let mut x = layout.conv(&self.stem, input.x, None, act);
        observe(LayerId { stage: "stem", block: 0, layer: "out" }, &x);
        let mut block = |stage: &'static str, i: usize, b: &Block, x: Tensor<4>| {
            b.forward(x, layout, act, &mut |layer, y| observe(LayerId { stage, block: i, layer }, y))
        };
        // The encoder's output at full, 1/2 and 1/4 resolution, for the skips.
        let n = self.encoder.len() / 4;
        let mut skips = vec![];
        for (i, b) in self.encoder.iter().enumerate() {
            if i % n == 0 {
                x = bias(i / n, x);
            }
            x = block("encoder", i, b, x);
            if self.skips && (i + 1) % n == 0 && i + 1 < self.encoder.len() {
                skips.push(x.clone());
            }
        }
        x = bias(4, x);
        for (i, b) in self.bottleneck.iter().enumerate() {
            x = block("bottleneck", i, b, x);
        }
        for (k, (name, stage)) in [("up1", &self.up1), ("up2", &self.up2), ("head", &self.head)].into_iter().enumerate()
        {
            x = layout.upsample2(x);
            if let Some(skip) = skips.pop() {
                x = x + skip;
            }
            x = bias(5 + k, x);
            for (i, b) in stage.iter().enumerate() {
                x = block(name, i, b, x);
            }
        }
        // One output channel: both layouts flatten to `[batch, H, W]`.
        let x = layout.depth_to_space(x, self.stride);
        let [batch, d1, d2, d3] = x.dims();
        let (h, w) = match layout {
            ChannelOrder::Nchw => (d2, d3),
            ChannelOrder::Nhwc => (d1, d2),
        };
        x.reshape([batch, h, w])
    }
}

/// A network input ready for [`Fcn::forward_prepared`]: the image in the
/// layers' layout and the context channels ([`FcnConfig::context`]).
#[derive(Clone, Debug)]
pub(super) struct Prepared {
    x: Tensor<4>,
    context: Option<Tensor<2>>,
}

/// Bilinear ×2, half-pixel mapping (PyTorch's `align_corners=False`, burn's
/// `interpolate`), written in slices, sums and reshapes, whose gradients
/// every backend has: burn-cubecl 0.22 has no backward for `interpolate`'s
/// bilinear mode, so a GPU could run the network but not train it.
pub fn upsample2(x: Tensor<4>) -> Tensor<4> {
    upsample_axis(upsample_axis(x, 2), 3)
}

/// ×2 along `axis` (2: rows, 3: columns): output `2i` is `¾·x[i] + ¼·x[i−1]`
/// and `2i+1` is `¾·x[i] + ¼·x[i+1]`, the edges repeated (clamped).
fn upsample_axis(x: Tensor<4>, axis: usize) -> Tensor<4> {
    let dims = x.dims();
    let n = dims[axis];
    let (first, last) = (x.clone().narrow(axis, 0, 1), x.clone().narrow(axis, n - 1, 1));
    let (before, after) = if n == 1 {
        (first, last)
    } else {
        (
            Tensor::cat(vec![first, x.clone().narrow(axis, 0, n - 1)], axis),
            Tensor::cat(vec![x.clone().narrow(axis, 1, n - 1), last], axis),
        )
    };
    let even = x.clone().mul_scalar(0.75) + before.mul_scalar(0.25);
    let odd = x.mul_scalar(0.75) + after.mul_scalar(0.25);
    let mut out = dims;
    out[axis] = 2 * n;
    // `[.., n, 2, ..]` interleaves even and odd.
    Tensor::stack::<5>(vec![even, odd], axis + 1).reshape(out)
}
