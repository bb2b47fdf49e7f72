//! Demonstrations authored by a person: a task, a seed and the actions,
//! replayed in the world to record a full episode, accepted only if every
//! action can be taken and the last one reaches the goal. Pure, so the
//! browser can check a demonstration before it uploads it; the server
//! checks again before storing it, under the name [`demo_id`] gives.

use crate::api::DemoUpload;
use crate::camera::Resolution;
use crate::env::{Env, EnvConfig};
use crate::episode::{check_bounds, format_hash, BoundsError, Episode, EpisodeStep, Source};
use crate::hash::StateHasher;
use crate::seeds::{is_test_seed, MAX_SEED, TEST_SEED_START};
use crate::world::PhysicsConfig;

/// The longest horizon a demonstration may ask for: twice the paper's 8,
/// which bounds the work of replaying one (at most this many primitives).
pub const MAX_DEMO_HORIZON: u32 = 16;

/// Why a demonstration was refused; each says what to change.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum DemoError {
    #[error("{0}")]
    Bounds(#[from] BoundsError),
    #[error("horizon {0} is out of range: use 1..={MAX_DEMO_HORIZON}")]
    Horizon(u32),
    #[error("resolution {0} is larger than the paper's 320x160 camera, the largest the lab replays")]
    Resolution(Resolution),
    #[error("seed {0} is a test seed (from {TEST_SEED_START} on); demonstrations use training seeds so evaluation stays held out")]
    TestSeed(u64),
    #[error("a demonstration needs at least one action")]
    NoActions,
    #[error("the goal was reached after action {step}; remove the {extra} action(s) after it")]
    AfterGoal { step: usize, extra: usize },
    #[error("action {step}: {message}")]
    Action { step: usize, message: String },
    #[error("action {step}: a block fell off the table, so the goal can no longer be reached")]
    BlockLost { step: usize },
    #[error("after {steps} action(s) the goal is not reached (the state is {state})")]
    GoalNotReached { steps: usize, state: String },
}

/// Checks the upload's values, then replays its actions from its seed and
/// returns the recorded episode (source: human).
pub fn record(upload: &DemoUpload, physics: PhysicsConfig) -> Result<Episode, DemoError> {
    check_values(upload)?;
    let config = EnvConfig {
        task: upload.task,
        resolution: upload.resolution,
        horizon: upload.horizon,
        physics,
        place: upload.place,
    };
    let mut env = Env::new(config, upload.seed);
    let mut episode = Episode::start(&env, Source::Human);
    for (i, &action) in upload.actions.iter().enumerate() {
        if env.is_goal() {
            return Err(DemoError::AfterGoal { step: i, extra: upload.actions.len() - i });
        }
        // Nobody reads the camera here: the replay renders no frames.
        let (features, info) =
            env.step_blind(action).map_err(|e| DemoError::Action { step: i + 1, message: e.to_string() })?;
        if info.block_lost {
            return Err(DemoError::BlockLost { step: i + 1 });
        }
        episode.push(&env, EpisodeStep::observed(action, features, info.outcome));
    }
    if !episode.success {
        let state = env.features().describe(env.spec().propositions);
        return Err(DemoError::GoalNotReached { steps: upload.actions.len(), state });
    }
    Ok(episode)
}

fn check_values(upload: &DemoUpload) -> Result<(), DemoError> {
    if !(1..=MAX_DEMO_HORIZON).contains(&upload.horizon) {
        return Err(DemoError::Horizon(upload.horizon));
    }
    if is_test_seed(upload.seed) && upload.seed <= MAX_SEED {
        return Err(DemoError::TestSeed(upload.seed));
    }
    if upload.actions.is_empty() {
        return Err(DemoError::NoActions);
    }
    check_bounds(upload.seed, upload.resolution, upload.horizon, &upload.actions)?;
    if upload.resolution.height > Resolution::PAPER.height {
        return Err(DemoError::Resolution(upload.resolution));
    }
    Ok(())
}

/// The id (and file stem) of a stored demonstration file:
/// `<task>-<seed>-<FNV-1a of its bytes>`. Content-addressed, so two
/// different demonstrations never share a name and an identical one
/// uploaded twice lands on the same file.
pub fn demo_id(episode: &Episode, file_bytes: &[u8]) -> String {
    let mut h = StateHasher::default();
    h.bytes(file_bytes);
    format!("{}-{}-{}", episode.task, episode.seed, format_hash(h.finish()))
}
