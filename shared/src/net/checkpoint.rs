//! The checkpoint format, owned here: a JSON description (what the weights
//! are for and how to rebuild the network) beside the burn weights as a
//! burnpack record. The trainer writes them; the server serves them; the
//! browser loads them into the same network.

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};

use super::{FcnConfig, InputSpec, PickPlaceNet};
use crate::episode::format_hash;
use crate::hash::StateHasher;
use crate::rm::RewardScheme;
use crate::task::TaskKind;

/// The `format` field of every checkpoint description.
pub const CHECKPOINT_FORMAT: &str = "dqrm-checkpoint";
/// The current version; readers accept every version up to it.
pub const CHECKPOINT_VERSION: u32 = 1;
/// File names inside a checkpoint folder.
pub const META_FILE: &str = "checkpoint.json";
pub const WEIGHTS_FILE: &str = "model.bpk";

/// What a checkpoint holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    pub format: String,
    pub version: u32,
    pub task: TaskKind,
    pub scheme: RewardScheme,
    pub input: InputSpec,
    /// Each of the two networks.
    pub net: FcnConfig,
    pub batch_steps: u64,
    pub episodes: u64,
    #[serde(default)]
    pub env_steps: u64,
    /// The reward machine the network was trained with, relative to the
    /// run folder (the agent needs it to know its RM state).
    #[serde(default)]
    pub rm_file: Option<String>,
    /// Size and FNV-1a hash of the weights file, to catch corruption.
    pub weights_len: u64,
    pub weights_hash: String,
}

/// Errors loading a checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("not a valid checkpoint description: {0}")]
    Parse(String),
    #[error("format {0:?} is not {CHECKPOINT_FORMAT:?}")]
    Format(String),
    #[error("checkpoint version {0} is newer than this build reads ({CHECKPOINT_VERSION}); update DQRM Lab")]
    Version(u32),
    #[error("the description says {expected} input channels but the network has {found}")]
    Channels { expected: usize, found: usize },
    #[error("weights are corrupt: {0}")]
    Corrupt(String),
    #[error("weights do not fit this network ({0}); the checkpoint was made by an incompatible build")]
    Incompatible(String),
}

/// FNV-1a of bytes, as in the description.
pub fn weights_hash(bytes: &[u8]) -> String {
    let mut h = StateHasher::default();
    h.bytes(bytes);
    format_hash(h.finish())
}

/// The description and weight bytes of `net`.
pub fn save(
    net: &PickPlaceNet,
    task: TaskKind,
    scheme: RewardScheme,
    input: InputSpec,
    net_config: FcnConfig,
    batch_steps: u64,
    episodes: u64,
) -> (CheckpointMeta, Vec<u8>) {
    let bytes = net.clone().into_record().into_bytes().expect("a network's record should always encode").to_vec();
    let meta = CheckpointMeta {
        format: CHECKPOINT_FORMAT.into(),
        version: CHECKPOINT_VERSION,
        task,
        scheme,
        input,
        net: net_config,
        batch_steps,
        episodes,
        env_steps: 0,
        rm_file: None,
        weights_len: bytes.len() as u64,
        weights_hash: weights_hash(&bytes),
    };
    (meta, bytes)
}

impl CheckpointMeta {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a checkpoint description should always serialise")
    }

    pub fn from_json(json: &str) -> Result<Self, CheckpointError> {
        let meta: Self = serde_json::from_str(json).map_err(|e| CheckpointError::Parse(e.to_string()))?;
        if meta.format != CHECKPOINT_FORMAT {
            return Err(CheckpointError::Format(meta.format));
        }
        if meta.version == 0 || meta.version > CHECKPOINT_VERSION {
            return Err(CheckpointError::Version(meta.version));
        }
        if meta.net.in_channels != meta.input.channels() {
            return Err(CheckpointError::Channels { expected: meta.input.channels(), found: meta.net.in_channels });
        }
        meta.input.resolution.validate().map_err(|e| CheckpointError::Parse(e.to_string()))?;
        Ok(meta)
    }

    /// The network with these weights, on `device`.
    pub fn load(&self, weights: &[u8], device: &Device) -> Result<PickPlaceNet, CheckpointError> {
        if weights.len() as u64 != self.weights_len || weights_hash(weights) != self.weights_hash {
            return Err(CheckpointError::Corrupt(format!(
                "{} bytes with hash {}, expected {} bytes with hash {}",
                weights.len(),
                weights_hash(weights),
                self.weights_len,
                self.weights_hash
            )));
        }
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(weights.to_vec()))
            .map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
        PickPlaceNet::new(&self.net, device)
            .try_load_record(record)
            .map_err(|e| CheckpointError::Incompatible(e.to_string()))
    }
}
