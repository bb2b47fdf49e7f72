//! The episode file format, owned here: one JSON object per episode, one
//! episode per line (JSON Lines). Demonstrations are episodes that reached
//! the goal. A record holds the task, seed, resolution and actions — enough
//! to replay it exactly — and per step the features, the outcome and, for
//! agents, the chosen action's Q value, reward and RM state.

use serde::{Deserialize, Serialize};

use crate::action::Action;
use crate::camera::{Resolution, ResolutionError};
use crate::env::{Env, EnvConfig, PlaceAnchor, Step};
use crate::features::FeatureSet;
use crate::policy::Policy;
use crate::seeds::MAX_SEED;
use crate::task::{OracleOrder, TaskKind};
use crate::world::{Outcome, PhysicsConfig};

/// The `format` field of every episode record.
pub const EPISODE_FORMAT: &str = "dqrm-episode";
/// The current version; readers accept every version up to it. Version 2
/// added `place`; a record is written as version 1 unless it places by the
/// block, so that every other file reads in older builds as before and an
/// older build refuses a block one with the version message.
pub const EPISODE_VERSION: u32 = 2;

/// The version a record of an episode placing by `place` is written as.
fn episode_version(place: PlaceAnchor) -> u32 {
    if place.is_cup() {
        1
    } else {
        EPISODE_VERSION
    }
}

/// Who produced an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Source {
    Oracle { order: OracleOrder },
    Agent { variant: String, checkpoint: String },
    Human,
}

/// One step of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeStep {
    pub action: Action,
    /// Features after the step.
    pub features: FeatureSet,
    pub outcome: Outcome,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_value: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rm_state: Option<u32>,
}

impl EpisodeStep {
    /// The record of `action` and what the world did, without an agent's
    /// Q value, reward or RM state.
    pub fn of(action: Action, step: Step) -> Self {
        Self::observed(action, step.features, step.info.outcome)
    }

    /// The same from the parts of a step ([`Env::step_blind`]'s).
    ///
    /// [`Env::step_blind`]: crate::env::Env::step_blind
    pub fn observed(action: Action, features: FeatureSet, outcome: Outcome) -> Self {
        Self { action, features, outcome, q_value: None, reward: None, rm_state: None }
    }
}

/// One episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Episode {
    pub format: String,
    pub version: u32,
    pub task: TaskKind,
    pub seed: u64,
    pub resolution: Resolution,
    pub horizon: u32,
    /// What a place's pixel put there; written only when it is not the
    /// paper's cup (so such files are errors to builds before it, and every
    /// other file reads as before).
    #[serde(default, skip_serializing_if = "PlaceAnchor::is_cup")]
    pub place: PlaceAnchor,
    /// Names of the feature bits, so a reader can check they still mean
    /// what they meant when the file was written.
    pub propositions: Vec<String>,
    pub source: Source,
    pub initial_features: FeatureSet,
    pub steps: Vec<EpisodeStep>,
    /// The last state is a goal state.
    pub success: bool,
    /// [`crate::world::World::state_hash`] after the last step, in hex.
    pub final_state_hash: String,
}

/// Errors reading episode files.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EpisodeError {
    #[error("line {line}: not a valid episode record: {message}")]
    Parse { line: usize, message: String },
    #[error("line {line}: format {found:?} is not {EPISODE_FORMAT:?}")]
    Format { line: usize, found: String },
    #[error("line {line}: version {found} is newer than this build reads ({EPISODE_VERSION}); update DQRM Lab")]
    Version { line: usize, found: u32 },
    #[error(
        "line {line}: propositions differ from today's {task} task: the file was written by an incompatible build"
    )]
    Propositions { line: usize, task: TaskKind },
    #[error("line {line}: {message}")]
    Invalid { line: usize, message: String },
}

impl Episode {
    /// An empty record for an episode about to start in `env`.
    pub fn start(env: &Env, source: Source) -> Self {
        let config = env.config();
        Self {
            format: EPISODE_FORMAT.to_string(),
            version: episode_version(config.place),
            task: config.task,
            seed: env.seed(),
            resolution: config.resolution,
            horizon: config.horizon,
            place: config.place,
            propositions: env.spec().propositions.iter().map(|s| s.to_string()).collect(),
            source,
            initial_features: env.features(),
            steps: vec![],
            success: env.is_goal(),
            final_state_hash: format_hash(env.state_hash()),
        }
    }

    /// Appends a step taken in `env`.
    pub fn push(&mut self, env: &Env, step: EpisodeStep) {
        self.steps.push(step);
        self.success = env.is_goal();
        self.final_state_hash = format_hash(env.state_hash());
    }

    /// The environment settings this episode ran with.
    pub fn env_config(&self, physics: PhysicsConfig) -> EnvConfig {
        EnvConfig { task: self.task, resolution: self.resolution, horizon: self.horizon, physics, place: self.place }
    }

    /// The abstract states `σ0 … σn` of the episode, for reward machines.
    pub fn abstract_demo(&self) -> crate::rm::AbstractDemo {
        std::iter::once(self.initial_features).chain(self.steps.iter().map(|s| s.features)).collect()
    }

    pub fn actions(&self) -> impl Iterator<Item = Action> + '_ {
        self.steps.iter().map(|s| s.action)
    }

    /// One JSON line (no newline).
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).expect("an episode should always serialise")
    }

    /// Checks the header and values of a parsed record.
    fn validate(self, line: usize) -> Result<Self, EpisodeError> {
        if self.format != EPISODE_FORMAT {
            return Err(EpisodeError::Format { line, found: self.format });
        }
        if self.version > EPISODE_VERSION || self.version == 0 {
            return Err(EpisodeError::Version { line, found: self.version });
        }
        let spec = self.task.spec();
        if self.propositions.iter().map(String::as_str).ne(spec.propositions.iter().copied()) {
            return Err(EpisodeError::Propositions { line, task: self.task });
        }
        let actions: Vec<Action> = self.actions().collect();
        check_bounds(self.seed, self.resolution, self.horizon, &actions)
            .map_err(|e| EpisodeError::Invalid { line, message: e.to_string() })?;
        Ok(self)
    }
}

/// A seed, resolution, horizon or action out of range: the checks that an
/// episode file and a person's demonstration share, with one message each.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum BoundsError {
    #[error("{0}")]
    Resolution(#[from] ResolutionError),
    #[error("seed {0} is above 2^53 - 1")]
    SeedTooLarge(u64),
    #[error("{actions} actions exceed the horizon of {horizon} steps")]
    TooManyActions { actions: usize, horizon: u32 },
    #[error("action {step}: pixel ({u}, {v}) is outside the {resolution} image")]
    OutOfImage { step: usize, u: u32, v: u32, resolution: Resolution },
}

/// Checks that `seed` is exact in JavaScript, `resolution` is valid, the
/// actions fit the horizon and each is inside the image (`step` counts
/// from 1).
pub fn check_bounds(seed: u64, resolution: Resolution, horizon: u32, actions: &[Action]) -> Result<(), BoundsError> {
    resolution.validate()?;
    if seed > MAX_SEED {
        return Err(BoundsError::SeedTooLarge(seed));
    }
    if actions.len() > horizon as usize {
        return Err(BoundsError::TooManyActions { actions: actions.len(), horizon });
    }
    match actions.iter().position(|a| !resolution.contains(a.u, a.v)) {
        Some(i) => Err(BoundsError::OutOfImage { step: i + 1, u: actions[i].u, v: actions[i].v, resolution }),
        None => Ok(()),
    }
}

/// The hash as it appears in files (16 hex digits).
pub fn format_hash(h: u64) -> String {
    format!("{h:016x}")
}

/// Parses one episode record.
pub fn parse_episode(json: &str) -> Result<Episode, EpisodeError> {
    parse_line(json, 1)
}

fn parse_line(json: &str, line: usize) -> Result<Episode, EpisodeError> {
    let episode: Episode =
        serde_json::from_str(json).map_err(|e| EpisodeError::Parse { line, message: e.to_string() })?;
    episode.validate(line)
}

/// Parses a JSON Lines file of episodes; blank lines are skipped.
pub fn parse_jsonl(text: &str) -> Result<Vec<Episode>, EpisodeError> {
    text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).map(|(i, l)| parse_line(l, i + 1)).collect()
}

/// Episodes as JSON Lines text.
pub fn to_jsonl<'a>(episodes: impl IntoIterator<Item = &'a Episode>) -> String {
    episodes.into_iter().map(|e| e.to_json_line() + "\n").collect()
}

/// Runs `policy` from `seed` until the episode ends and records it.
pub fn rollout(env: &mut Env, policy: &mut dyn Policy, seed: u64, source: Source) -> Episode {
    env.reset(seed);
    let mut episode = Episode::start(env, source);
    while !env.is_done() {
        let action = policy.act(env);
        let step = match env.step(action) {
            Ok(step) => step,
            // A policy that proposes an impossible action ends its episode.
            Err(_) => break,
        };
        episode.push(env, EpisodeStep::of(action, step));
    }
    episode
}

/// How a replay diverged from its record.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    #[error("step {step}: {message}")]
    Action { step: usize, message: String },
    #[error("initial features differ: recorded {recorded:?}, replayed {replayed:?}")]
    InitialFeatures { recorded: FeatureSet, replayed: FeatureSet },
    #[error("step {step}: features differ: recorded {recorded:?}, replayed {replayed:?}")]
    Features { step: usize, recorded: FeatureSet, replayed: FeatureSet },
    #[error("final state hash differs: recorded {recorded}, replayed {replayed}")]
    Hash { recorded: String, replayed: String },
}

/// Replays `episode` from its seed and checks every step's features and the
/// final state hash; returns the environment in its final state.
pub fn replay(episode: &Episode, physics: PhysicsConfig) -> Result<Env, ReplayError> {
    let mut env = Env::new(episode.env_config(physics), episode.seed);
    if env.features() != episode.initial_features {
        return Err(ReplayError::InitialFeatures { recorded: episode.initial_features, replayed: env.features() });
    }
    for (i, s) in episode.steps.iter().enumerate() {
        let step = env.step(s.action).map_err(|e| ReplayError::Action { step: i, message: e.to_string() })?;
        if step.features != s.features {
            return Err(ReplayError::Features { step: i, recorded: s.features, replayed: step.features });
        }
    }
    let replayed = format_hash(env.state_hash());
    if replayed != episode.final_state_hash {
        return Err(ReplayError::Hash { recorded: episode.final_state_hash.clone(), replayed });
    }
    Ok(env)
}
