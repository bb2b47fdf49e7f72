//! Greedy evaluation on held-out test seeds, recorded as episodes.

use std::ops::Range;

use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{Episode, EpisodeStep, Source};
use dqrm_shared::seeds::test_seed;
use serde::Serialize;

use super::agent::Agent;

/// One evaluation data point.
#[derive(Clone, Debug, Serialize)]
pub struct EvalResult {
    pub success_rate: f64,
    /// Mean sum of the variant's rewards.
    pub mean_return: f64,
    /// Mean steps of the successful episodes (`None` if none succeeded).
    pub steps_to_goal: Option<f64>,
    pub episodes: u64,
}

/// Runs one greedy episode on each test seed of `seeds` (indices into the
/// held-out test seeds); returns the result and the episodes, each step with
/// its action's Q, reward and RM state.
pub fn evaluate(agent: &Agent, config: EnvConfig, seeds: Range<u64>, checkpoint: &str) -> (EvalResult, Vec<Episode>) {
    let n = seeds.end.saturating_sub(seeds.start);
    let mut env = Env::new(config, test_seed(seeds.start));
    let mut episodes = Vec::with_capacity(n as usize);
    let (mut successes, mut total_return, mut goal_steps) = (0u64, 0.0f64, 0u64);
    for i in seeds {
        env.reset(test_seed(i));
        let source = Source::Agent { variant: agent.spec.scheme.name().into(), checkpoint: checkpoint.into() };
        let mut episode = Episode::start(&env, source);
        let mut u = agent.rm_state(&env);
        while !env.is_done() && !agent.stops_at(u) {
            let (action, q) = agent.greedy_in(&env, u);
            let Ok(step) = env.step(action) else { break };
            let next = agent.rm_state(&env);
            let reward = agent.spec.reward(u, next);
            total_return += f64::from(reward);
            let rm_state = u.index();
            let record =
                EpisodeStep { q_value: Some(q), reward: Some(reward), rm_state, ..EpisodeStep::of(action, step) };
            episode.push(&env, record);
            u = next;
        }
        if episode.success {
            successes += 1;
            goal_steps += episode.steps.len() as u64;
        }
        episodes.push(episode);
    }
    let result = EvalResult {
        success_rate: successes as f64 / n as f64,
        mean_return: total_return / n as f64,
        steps_to_goal: (successes > 0).then(|| goal_steps as f64 / successes as f64),
        episodes: n,
    };
    (result, episodes)
}
