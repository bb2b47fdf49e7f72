//! Network inputs, built the same way by the trainer and the browser: RGB
//! in `[0, 1]`, optionally the held-block channel, then the RM state's
//! one-hot channels, channel-major (`C × H × W`).

use serde::{Deserialize, Serialize};

use crate::camera::Resolution;
use crate::render::Frame;
use crate::world::BlockColour;

/// The image's channels, first in every input; the rest (the held-block
/// channel, the RM one-hot) are the same at every pixel.
pub const RGB_CHANNELS: usize = 3;

/// Which channels a network reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSpec {
    pub resolution: Resolution,
    /// The paper's kitting input: one constant channel telling the held
    /// block's colour (its 255 for "none" is 1.0 here).
    pub held_channel: bool,
    /// `N` one-hot RM-state channels (0 for DQN and DQN(RS)).
    pub rm_states: usize,
}

impl InputSpec {
    pub fn channels(&self) -> usize {
        RGB_CHANNELS + usize::from(self.held_channel) + self.rm_states
    }

    /// Floats per observation.
    pub fn len(&self) -> usize {
        self.channels() * self.resolution.pixels()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends the input of one observation to `out`. `rm_one_hot` has
    /// `rm_states` values (see `RewardScheme::one_hot`).
    pub fn encode(&self, frame: &Frame, held: Option<BlockColour>, rm_one_hot: &[f32], out: &mut Vec<f32>) {
        assert_eq!(frame.resolution, self.resolution, "frame resolution should match the network's");
        self.encode_rgb(&frame.rgb, held, rm_one_hot, out);
    }

    /// [`InputSpec::encode`] from the frame's RGB bytes alone.
    pub fn encode_rgb(&self, rgb: &[u8], held: Option<BlockColour>, rm_one_hot: &[f32], out: &mut Vec<f32>) {
        let n = self.resolution.pixels();
        assert_eq!(rgb.len(), 3 * n, "RGB size should match the network's resolution");
        assert_eq!(rm_one_hot.len(), self.rm_states, "one-hot length should match the RM");
        out.reserve(self.len());
        for c in 0..3 {
            out.extend(rgb[c..].iter().step_by(3).map(|&b| f32::from(b) / 255.0));
        }
        if self.held_channel {
            out.extend(std::iter::repeat_n(held_value(held), n));
        }
        for &v in rm_one_hot {
            out.extend(std::iter::repeat_n(v, n));
        }
    }
}

/// The held-block channel's value.
pub fn held_value(held: Option<BlockColour>) -> f32 {
    match held {
        None => 1.0,
        Some(BlockColour::Red) => 0.25,
        Some(BlockColour::Green) => 0.5,
        Some(BlockColour::Blue) => 0.75,
    }
}
