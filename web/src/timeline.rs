//! A seed and the actions taken from it, with the world after every step:
//! what the page shows, steps through and edits. Replaying an episode and
//! authoring a demonstration are both timelines; a replay's cursor moves
//! over recorded steps, a demonstration's actions are cut at the cursor
//! when the person acts again (like undo in an editor).

use dqrm_shared::action::{Action, Primitive};
use dqrm_shared::env::{ActionError, Env, EnvConfig, EnvSnapshot, StepInfo};
use dqrm_shared::episode::{format_hash, Episode, EpisodeStep, ReplayError, Source};
use dqrm_shared::world::SnapshotError;

/// One step taken: what the world did, and, for an agent's episode, what
/// the file recorded (Q value, reward, RM state).
#[derive(Clone, Debug, PartialEq)]
pub struct TimelineStep {
    pub record: EpisodeStep,
    pub info: StepInfo,
}

/// Errors of a timeline.
#[derive(Debug, thiserror::Error)]
pub enum TimelineError {
    #[error(transparent)]
    Action(#[from] ActionError),
    #[error(transparent)]
    Replay(#[from] ReplayError),
    #[error("restoring the world failed: {0}")]
    Snapshot(#[from] SnapshotError),
}

/// The seed, the steps, and the environment at the cursor.
pub struct Timeline {
    seed: u64,
    config: EnvConfig,
    steps: Vec<TimelineStep>,
    /// `snapshots[k]` is the state after `k` steps.
    snapshots: Vec<EnvSnapshot>,
    cursor: usize,
    env: Env,
}

impl Timeline {
    /// A fresh scene from `seed`.
    pub fn new(config: EnvConfig, seed: u64) -> Self {
        let env = Env::new(config, seed);
        Self { seed, config, steps: vec![], snapshots: vec![env.snapshot()], cursor: 0, env }
    }

    /// A recorded episode, replayed step by step; the cursor at the start.
    /// The world must arrive at the recorded final state.
    pub fn from_episode(episode: &Episode) -> Result<Self, TimelineError> {
        let mut timeline = Self::new(episode.env_config(Default::default()), episode.seed);
        let replayed = timeline.env.features();
        if replayed != episode.initial_features {
            return Err(ReplayError::InitialFeatures { recorded: episode.initial_features, replayed }.into());
        }
        for (step, recorded) in episode.steps.iter().enumerate() {
            let taken = timeline.env.step(recorded.action);
            let taken = taken.map_err(|e| ReplayError::Action { step, message: e.to_string() })?;
            if taken.features != recorded.features {
                return Err(
                    ReplayError::Features { step, recorded: recorded.features, replayed: taken.features }.into()
                );
            }
            timeline.push(TimelineStep { record: recorded.clone(), info: taken.info });
        }
        let replayed = timeline.state_hash();
        if replayed != episode.final_state_hash {
            return Err(ReplayError::Hash { recorded: episode.final_state_hash.clone(), replayed }.into());
        }
        timeline.seek(0)?;
        Ok(timeline)
    }

    /// Takes `action` at the cursor; later steps are dropped first.
    pub fn act(&mut self, action: Action) -> Result<&TimelineStep, TimelineError> {
        self.truncate();
        let step = self.env.step(action)?;
        let info = step.info.clone();
        self.push(TimelineStep { record: EpisodeStep::of(action, step), info });
        Ok(self.steps.last().expect("a step was just pushed"))
    }

    /// A person's click at pixel `(u, v)`: a place while holding a block,
    /// else a pick.
    pub fn click(&mut self, u: u32, v: u32) -> Result<&TimelineStep, TimelineError> {
        self.act(self.click_action(u, v))
    }

    /// What a click at `(u, v)` does here.
    pub fn click_action(&self, u: u32, v: u32) -> Action {
        let primitive = if self.holding() { Primitive::Place } else { Primitive::Pick };
        Action { primitive, u, v }
    }

    /// Takes back the step before the cursor (and any after it).
    pub fn undo(&mut self) -> Result<bool, TimelineError> {
        if self.cursor == 0 {
            return Ok(false);
        }
        self.seek(self.cursor - 1)?;
        self.truncate();
        Ok(true)
    }

    /// Moves the cursor to after `k` steps (clamped to the last).
    pub fn seek(&mut self, k: usize) -> Result<(), TimelineError> {
        let k = k.min(self.steps.len());
        if k != self.cursor {
            self.env = Env::restore(&self.snapshots[k])?;
            self.cursor = k;
        }
        Ok(())
    }

    fn truncate(&mut self) {
        self.steps.truncate(self.cursor);
        self.snapshots.truncate(self.cursor + 1);
    }

    fn push(&mut self, step: TimelineStep) {
        self.steps.push(step);
        self.snapshots.push(self.env.snapshot());
        self.cursor = self.steps.len();
    }

    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The environment after `k` steps (for drawing the state a step left).
    pub fn env_at(&self, k: usize) -> Result<Env, TimelineError> {
        Ok(Env::restore(&self.snapshots[k.min(self.steps.len())])?)
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn config(&self) -> EnvConfig {
        self.config
    }

    pub fn cursor(&self) -> usize {
        self.cursor
    }

    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    pub fn steps(&self) -> &[TimelineStep] {
        &self.steps
    }

    /// The actions up to the cursor.
    pub fn actions(&self) -> Vec<Action> {
        self.steps[..self.cursor].iter().map(|s| s.record.action).collect()
    }

    pub fn holding(&self) -> bool {
        self.env.world().held().is_some()
    }

    pub fn state_hash(&self) -> String {
        format_hash(self.env.state_hash())
    }

    /// The steps up to the cursor as an episode record.
    pub fn episode(&self, source: Source) -> Result<Episode, TimelineError> {
        let start = self.env_at(0)?;
        let mut episode = Episode::start(&start, source);
        episode.steps = self.steps[..self.cursor].iter().map(|s| s.record.clone()).collect();
        episode.success = self.env.is_goal();
        episode.final_state_hash = self.state_hash();
        Ok(episode)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use dqrm_shared::camera::Resolution;
    use dqrm_shared::episode::rollout;
    use dqrm_shared::task::{OracleOrder, TaskKind};

    /// The fixed-order oracle's stacking episode from `seed` at 64×32.
    pub(crate) fn oracle_episode(seed: u64) -> Episode {
        oracle_episode_at(seed, Resolution::SMALL)
    }

    /// The oracle's stacking episode from `seed` at `resolution`.
    pub(crate) fn oracle_episode_at(seed: u64, resolution: Resolution) -> Episode {
        oracle_episode_in(EnvConfig::paper(TaskKind::Stack).with_resolution(resolution), seed)
    }

    /// A stacking oracle's episode in the scenes of `config`.
    pub(crate) fn oracle_episode_in(config: EnvConfig, seed: u64) -> Episode {
        let mut env = Env::new(config, seed);
        let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Stack, OracleOrder::Fixed, seed);
        rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Fixed })
    }

    #[test]
    fn clicks_along_the_oracle_reach_its_final_state_bit_for_bit() {
        let episode = oracle_episode(1);
        assert!(episode.success);
        let mut timeline = Timeline::new(episode.env_config(Default::default()), 1);
        for a in episode.actions() {
            let step = timeline.click(a.u, a.v).expect("a valid click");
            assert_eq!(step.record.action, a, "the click chose the oracle's primitive");
        }
        assert_eq!(timeline.state_hash(), episode.final_state_hash);
        assert!(timeline.env().is_goal());
        let recorded = timeline.episode(Source::Human).expect("episode");
        assert_eq!(recorded.actions().collect::<Vec<_>>(), episode.actions().collect::<Vec<_>>());
        assert!(recorded.success);
    }

    #[test]
    fn undo_returns_to_the_earlier_state_and_acting_again_drops_the_rest() {
        let episode = oracle_episode(2);
        let actions: Vec<_> = episode.actions().collect();
        let mut timeline = Timeline::new(episode.env_config(Default::default()), 2);
        let start = timeline.state_hash();
        timeline.act(actions[0]).expect("step");
        let after_one = timeline.state_hash();
        timeline.act(actions[1]).expect("step");
        assert!(timeline.undo().expect("undo"));
        assert_eq!(timeline.state_hash(), after_one);
        assert_eq!(timeline.len(), 1);
        assert!(timeline.undo().expect("undo"));
        assert_eq!(timeline.state_hash(), start);
        assert!(!timeline.undo().expect("nothing to undo"));
        timeline.act(actions[0]).expect("step");
        assert_eq!(timeline.state_hash(), after_one, "the same action from the same state, the same bits");
    }

    #[test]
    fn a_replay_seeks_to_every_recorded_state() {
        let episode = oracle_episode(3);
        let mut timeline = Timeline::from_episode(&episode).expect("replays");
        assert_eq!(timeline.cursor(), 0);
        timeline.seek(usize::MAX).expect("seek");
        assert_eq!(timeline.cursor(), episode.steps.len());
        assert_eq!(timeline.state_hash(), episode.final_state_hash);
        timeline.seek(1).expect("seek");
        assert_eq!(timeline.steps()[0].record, episode.steps[0]);
    }

    #[test]
    fn an_episode_whose_final_state_differs_is_refused() {
        let mut episode = oracle_episode(4);
        episode.final_state_hash = "0000000000000000".into();
        assert!(matches!(Timeline::from_episode(&episode), Err(TimelineError::Replay(_))));
    }

    #[test]
    fn a_click_outside_the_image_changes_nothing() {
        let config = EnvConfig::paper(TaskKind::Stack).with_resolution(Resolution::SMALL);
        let mut timeline = Timeline::new(config, 5);
        let before = timeline.state_hash();
        assert!(matches!(timeline.click(64, 0), Err(TimelineError::Action(ActionError::OutOfImage { .. }))));
        assert_eq!(timeline.state_hash(), before);
        assert!(timeline.is_empty());
    }
}
