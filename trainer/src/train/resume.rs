//! What a checkpoint holds beyond the networks and Adam, so that a resumed
//! run continues bit for bit as the uninterrupted one would have: the
//! position of the exploration RNG, the target network, and the
//! exploration episodes whose transitions are still in the buffer. Those
//! are stored as seeds and actions and replayed in the world on resume
//! (the world is deterministic; frames are cheap to render again and large
//! to store).

use std::collections::VecDeque;

use anyhow::{bail, Context, Result};
use dqrm_shared::action::Action;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::rm::shaping::counterfactuals;
use dqrm_shared::rm::RmState;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use burn::prelude::*;
use dqrm_shared::net::{checkpoint, PickPlaceNet};

use super::agent::Agent;
use super::buffer::{ReplayBuffer, Transition};
use super::run::Progress;
use crate::rundir::RunDir;

/// The `format` field of a checkpoint's loop state.
pub const LOOP_STATE_FORMAT: &str = "dqrm-loop-state";
/// The current version; readers accept every version up to it.
pub const LOOP_STATE_VERSION: u32 = 1;

/// One exploration episode as far as it went: enough to replay it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggedEpisode {
    pub seed: u64,
    pub actions: Vec<Action>,
    /// Transitions it pushed (more than its steps with counterfactuals).
    pub pushed: u64,
}

/// The recent exploration episodes: the fewest whose transitions cover
/// the buffer's capacity.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ExploreLog {
    episodes: VecDeque<LoggedEpisode>,
}

impl ExploreLog {
    /// Records a finished (or cut-off) episode and forgets episodes whose
    /// transitions have all left a buffer of `capacity`.
    pub fn record(&mut self, episode: LoggedEpisode, capacity: usize) {
        self.episodes.push_back(episode);
        while self.episodes.len() > 1 && self.episodes.iter().skip(1).map(|e| e.pushed).sum::<u64>() >= capacity as u64
        {
            self.episodes.pop_front();
        }
    }
}

/// The RNG's exact position.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RngState {
    /// The 32-byte seed, in hex.
    seed: String,
    stream: u64,
    /// A `u128`, in decimal (JSON numbers are not that wide).
    word_pos: String,
}

/// `training-state.json` of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopState {
    format: String,
    version: u32,
    rng: RngState,
    /// Transitions pushed into the exploration buffer so far.
    explore_pushed: u64,
    log: ExploreLog,
}

impl LoopState {
    pub fn capture(rng: &ChaCha8Rng, explore: &ReplayBuffer, log: &ExploreLog) -> Self {
        let seed: String = rng.get_seed().iter().map(|b| format!("{b:02x}")).collect();
        let rng = RngState { seed, stream: rng.get_stream(), word_pos: rng.get_word_pos().to_string() };
        let format = LOOP_STATE_FORMAT.to_string();
        Self { format, version: LOOP_STATE_VERSION, rng, explore_pushed: explore.pushed(), log: log.clone() }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a loop state should always serialise")
    }

    pub fn from_json(text: &str) -> Result<Self> {
        let state: Self = serde_json::from_str(text).context("not a loop state")?;
        if state.format != LOOP_STATE_FORMAT {
            bail!("format {:?} is not {LOOP_STATE_FORMAT:?}", state.format);
        }
        if state.version == 0 || state.version > LOOP_STATE_VERSION {
            bail!("loop state version {} is newer than this trainer reads ({LOOP_STATE_VERSION})", state.version);
        }
        Ok(state)
    }

    /// The RNG where it stood.
    pub fn rng(&self) -> Result<ChaCha8Rng> {
        use rand::SeedableRng;
        let hex = &self.rng.seed;
        let mut seed = [0u8; 32];
        if hex.len() != 64 {
            bail!("the RNG seed is not 64 hex digits");
        }
        for (i, b) in seed.iter_mut().enumerate() {
            *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).context("the RNG seed is not hex")?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.rng.stream);
        rng.set_word_pos(self.rng.word_pos.parse().context("the RNG position is not a number")?);
        Ok(rng)
    }

    /// The exploration buffer and log where they stood, by replaying the
    /// logged episodes in the world.
    pub fn explore_buffer(
        &self,
        agent: &Agent,
        env_config: EnvConfig,
        capacity: usize,
        counterfactual: bool,
    ) -> Result<(ReplayBuffer, ExploreLog)> {
        let mut env = Env::new(env_config, self.log.episodes.front().map_or(0, |e| e.seed));
        let mut recent = vec![];
        for logged in &self.log.episodes {
            env.reset(logged.seed);
            let mut u = agent.rm_state(&env);
            let before = recent.len();
            for &action in &logged.actions {
                let (transitions, next) = explore_transitions(agent, &mut env, u, action, counterfactual)?;
                recent.extend(transitions);
                u = next;
            }
            if (recent.len() - before) as u64 != logged.pushed {
                bail!("replaying exploration episode seed {} gave other transitions than recorded", logged.seed);
            }
        }
        if (recent.len() as u64) < self.explore_pushed.min(capacity as u64) {
            bail!("the logged episodes do not refill the exploration buffer");
        }
        Ok((ReplayBuffer::from_recent(capacity, self.explore_pushed, recent), self.log.clone()))
    }
}

/// Takes `action` in `env` from RM state `u`: the transition, preceded by
/// its counterfactual copies for the other RM states (QRM/CRM) when
/// `counterfactual`, and the RM state reached.
pub fn explore_transitions(
    agent: &Agent,
    env: &mut Env,
    u: RmState,
    action: Action,
    counterfactual: bool,
) -> Result<(Vec<Transition>, RmState)> {
    let obs = env.observation();
    let step = env.step(action).context("exploration proposes only in-image actions")?;
    let features = agent.features(env);
    let next = agent.spec.rm.state_of(features);
    let transition = agent.transition(obs, u, action, step, next);
    let mut out = vec![];
    if counterfactual {
        for e in counterfactuals(&agent.spec.rm, agent.spec.scheme, features).into_iter().filter(|e| e.state != u) {
            out.push(Transition { rm_state: e.state, reward: e.reward, ..transition.clone() });
        }
    }
    out.push(transition);
    Ok((out, next))
}

/// A run's latest checkpoint, read back for a resume.
pub struct Resumed {
    pub net: PickPlaceNet,
    pub optimizer: burn::optim::ModuleOptimizer,
    pub progress: Progress,
    pub target: Option<PickPlaceNet>,
    /// The policy's weight average, when the run keeps one (`net` is then
    /// the online network).
    pub average: Option<PickPlaceNet>,
    pub loop_state: Option<LoopState>,
}

/// The latest checkpoint of `run`: weights, optimizer, progress, target
/// network, the policy's average (when `averaged`) and loop state.
pub fn load_latest(
    run: &RunDir,
    device: &Device,
    optimizer: burn::optim::ModuleOptimizer,
    net_config: &dqrm_shared::net::FcnConfig,
    averaged: bool,
) -> Result<Resumed> {
    let Some(checkpoint) = run.latest()? else { bail!("{} has no checkpoint to resume from", run.root.display()) };
    let dir = checkpoint.dir.display().to_string();
    let meta = checkpoint.read_meta()?;
    let weights = checkpoint.read_weights()?;
    let policy = meta.load(&weights, device).with_context(|| format!("loading {dir}"))?;
    let (net, average) = if averaged {
        let bytes = checkpoint.read_online()?.with_context(|| {
            format!("{dir} has no online network: it was saved by a run without --policy-average; resume it without")
        })?;
        (checkpoint::load_weights(net_config, &bytes, device).context("the online network")?, Some(policy))
    } else {
        (policy, None)
    };
    let opt_bytes = checkpoint.read_optimizer()?;
    let record = burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(opt_bytes))
        .map_err(|e| anyhow::anyhow!("corrupt optimizer state in {dir}: {e}"))?;
    let target = match checkpoint.read_target()? {
        Some(bytes) => Some(checkpoint::load_weights(net_config, &bytes, device).context("the target network")?),
        None => None,
    };
    let loop_state = match checkpoint.read_loop_state()? {
        Some(text) => Some(LoopState::from_json(&text).with_context(|| format!("the loop state in {dir}"))?),
        None => None,
    };
    let progress = Progress { batch_steps: meta.batch_steps, episodes: meta.episodes, env_steps: meta.env_steps };
    Ok(Resumed { net, optimizer: optimizer.load_record(record), progress, target, average, loop_state })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_rng_continues_where_it_stood() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let _: [u64; 5] = rng.random();
        let state = LoopState::capture(&rng, &ReplayBuffer::new(4), &ExploreLog::default());
        let mut restored = LoopState::from_json(&state.to_json()).expect("round trip").rng().expect("rng");
        assert_eq!(rng.random::<u64>(), restored.random::<u64>());
        assert!(LoopState::from_json(&state.to_json().replace("\"version\":1", "\"version\":7")).is_err());
    }

    #[test]
    fn the_log_keeps_the_fewest_episodes_that_cover_the_buffer() {
        let mut log = ExploreLog::default();
        let episode = |seed, pushed| LoggedEpisode { seed, actions: vec![], pushed };
        for (seed, pushed) in [(0, 8), (1, 8), (2, 3), (3, 8)] {
            log.record(episode(seed, pushed), 10);
        }
        // Episodes 2 and 3 pushed 11 >= 10 transitions: the older ones are
        // all out of the buffer.
        let seeds: Vec<u64> = log.episodes.iter().map(|e| e.seed).collect();
        assert_eq!(seeds, [2, 3]);
    }
}
