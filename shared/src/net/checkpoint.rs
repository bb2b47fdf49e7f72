//! The checkpoint format, owned here: a JSON description (what the weights
//! are for and how to rebuild the network) beside the burn weights as a
//! burnpack record. The trainer writes them; the server serves them; the
//! browser loads them into the same network.

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};

use super::{FcnConfig, InputSpec, PickPlaceNet, PolicySpec};
use crate::env::PlaceAnchor;
use crate::episode::format_hash;
use crate::hash::StateHasher;
use crate::rm::format::RmFile;
use crate::rm::{RewardMachine, RewardScheme};
use crate::task::TaskKind;

/// The `format` field of every checkpoint description.
pub const CHECKPOINT_FORMAT: &str = "dqrm-checkpoint";
/// The current version; readers accept every version up to it. Version 2
/// holds the whole policy description (the RM and `mask_invalid`); a
/// version 1 description found its RM in an `rm.json` beside it or in its
/// run folder, and `mask_invalid` in the run's config. Version 3 added
/// `place`, and is written only when the policy places by the block (an
/// older build refuses it with the version message; every other
/// description is written as version 2, as before). Version 4 is written
/// only for networks whose stages read the context channels
/// (`FcnConfig::context`): an older build would drop the field and then
/// refuse the weights' extra tensors; the version message says why.
pub const CHECKPOINT_VERSION: u32 = 4;
pub use crate::run_files::{META_FILE, WEIGHTS_FILE};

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
    /// The reward machine the network was trained with (version 2 on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rm: Option<RmFile>,
    /// Whether invalid primitives were masked (version 2 on; `false`
    /// before, unless the run's config says otherwise).
    #[serde(default)]
    pub mask_invalid: bool,
    /// The place primitive it was trained with; written only when it is
    /// not the paper's cup (read as the cup from every earlier file).
    #[serde(default, skip_serializing_if = "PlaceAnchor::is_cup")]
    pub place: PlaceAnchor,
    /// Version 1 only: the RM's file name relative to the run folder
    /// (read, never written).
    #[serde(default, skip_serializing)]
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
    #[error("a version 1 checkpoint needs the rm.json beside it or in its run folder")]
    NoRm,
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

/// The weights of a network as a burnpack record (a checkpoint's
/// `model.bpk`, a classifier's `classifier.bpk`).
pub fn weights_bytes<M: Module>(net: &M) -> Vec<u8> {
    net.clone().into_record().into_bytes().expect("a network's record should always encode").to_vec()
}

/// A network of `config` with the weights of [`weights_bytes`] (unchecked
/// against a description: [`CheckpointMeta::load`] checks first).
pub fn load_weights(config: &FcnConfig, weights: &[u8], device: &Device) -> Result<PickPlaceNet, CheckpointError> {
    load_record(PickPlaceNet::new(config, device), weights)
}

/// `fresh` with the weights of [`weights_bytes`].
pub(super) fn load_record<M: Module>(fresh: M, weights: &[u8]) -> Result<M, CheckpointError> {
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(weights.to_vec()))
        .map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
    fresh.try_load_record(record).map_err(|e| CheckpointError::Incompatible(e.to_string()))
}

/// Checks weight bytes against the size and hash a description gives.
pub(super) fn check_weights(weights: &[u8], len: u64, hash: &str) -> Result<(), CheckpointError> {
    if weights.len() as u64 != len || weights_hash(weights) != hash {
        return Err(CheckpointError::Corrupt(format!(
            "{} bytes with hash {}, expected {len} bytes with hash {hash}",
            weights.len(),
            weights_hash(weights),
        )));
    }
    Ok(())
}

/// The description and weight bytes of `net`, a network of `policy`
/// built by `net_config`, after `batch_steps` updates and `episodes`.
pub fn save(
    net: &PickPlaceNet,
    policy: &PolicySpec,
    net_config: FcnConfig,
    batch_steps: u64,
    episodes: u64,
    env_steps: u64,
) -> (CheckpointMeta, Vec<u8>) {
    let bytes = weights_bytes(net);
    let meta = CheckpointMeta {
        format: CHECKPOINT_FORMAT.into(),
        version: written_version(policy, &net_config),
        task: policy.task,
        scheme: policy.scheme,
        input: policy.input,
        net: net_config,
        batch_steps,
        episodes,
        env_steps,
        rm: Some(policy.rm.to_file()),
        mask_invalid: policy.mask_invalid,
        place: policy.place,
        rm_file: None,
        weights_len: bytes.len() as u64,
        weights_hash: weights_hash(&bytes),
    };
    (meta, bytes)
}

/// The oldest version that holds what this policy and network use, so
/// that older builds still read every checkpoint they can.
fn written_version(policy: &PolicySpec, net: &FcnConfig) -> u32 {
    if net.context > 0 {
        4
    } else if !policy.place.is_cup() {
        3
    } else {
        2
    }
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
        let res = meta.input.resolution;
        res.validate().map_err(|e| CheckpointError::Parse(e.to_string()))?;
        // The network's own check (stride, sides, context channels), so a
        // hostile description is an error here, not a panic in the forward pass.
        meta.net.check_input(res.width, res.height).map_err(CheckpointError::Parse)?;
        Ok(meta)
    }

    /// Whether the description holds the whole policy (version 2 on); a
    /// version 1 reader also needs [`Self::policy`]'s `older` parts.
    pub fn is_complete(&self) -> bool {
        self.rm.is_some()
    }

    /// The policy this checkpoint describes. A version 1 description holds
    /// neither the RM nor `mask_invalid`: `older` gives the ones its folder
    /// or run had (ignored by later versions).
    pub fn policy(&self, older: Option<(RewardMachine, bool)>) -> Result<PolicySpec, CheckpointError> {
        let (rm, mask_invalid) = match (&self.rm, older) {
            (Some(file), _) => (
                RewardMachine::from_file(file.clone()).map_err(|e| CheckpointError::Parse(e.to_string()))?,
                self.mask_invalid,
            ),
            (None, Some(older)) => older,
            (None, None) => return Err(CheckpointError::NoRm),
        };
        PolicySpec::new(self.task, self.scheme, self.input, rm, mask_invalid)
            .map(|p| p.with_place(self.place))
            .map_err(|e| CheckpointError::Parse(e.to_string()))
    }

    /// The network with these weights, on `device`.
    pub fn load(&self, weights: &[u8], device: &Device) -> Result<PickPlaceNet, CheckpointError> {
        check_weights(weights, self.weights_len, &self.weights_hash)?;
        load_weights(&self.net, weights, device)
    }
}
