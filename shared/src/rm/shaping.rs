//! The four reward schemes of the paper's appendix, and counterfactual
//! experience over RM states.

use serde::{Deserialize, Serialize};

use super::{RewardMachine, RmState};
use crate::features::FeatureSet;

/// All rewards are multiplied by this, so that Q values stay in the
/// network's `[−0.5, 0.5]` (the paper's +0.5 goal reward for DQN; shaped
/// rewards lie in `(−1, 0]` before scaling).
pub const REWARD_SCALE: f32 = 0.5;

/// The paper's four agents.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardScheme {
    /// +0.5 on reaching the goal, else 0; sees RGB (and the held block).
    Dqn,
    /// DQN's rewards; also sees the RM state as one-hot channels.
    #[serde(alias = "dqn-as")]
    DqnAs,
    /// Shaped rewards; sees what DQN sees.
    #[serde(alias = "dqn-rs")]
    DqnRs,
    /// Shaped rewards and the RM state: DQN(AS) + DQN(RS).
    Dqrm,
}

impl RewardScheme {
    pub const ALL: [Self; 4] = [Self::Dqn, Self::DqnAs, Self::DqnRs, Self::Dqrm];

    /// Whether rewards are shaped by the RM's potentials.
    pub fn shaped(self) -> bool {
        matches!(self, Self::DqnRs | Self::Dqrm)
    }

    /// Whether the agent sees the RM state (N one-hot input channels).
    pub fn sees_rm_state(self) -> bool {
        matches!(self, Self::DqnAs | Self::Dqrm)
    }

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Dqn => "dqn",
            Self::DqnAs => "dqn-as",
            Self::DqnRs => "dqn-rs",
            Self::Dqrm => "dqrm",
        }
    }

    /// The paper's label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Dqn => "DQN",
            Self::DqnAs => "DQN(AS)",
            Self::DqnRs => "DQN(RS)",
            Self::Dqrm => "DQRM",
        }
    }

    /// The reward of the transition `u → u'`, scaled by [`REWARD_SCALE`].
    pub fn reward(self, rm: &RewardMachine, u: RmState, next: RmState) -> f32 {
        let r = if self.shaped() { rm.shaped_reward(u, next) } else { rm.goal_reward(next) };
        REWARD_SCALE * r
    }

    /// The RM-state input of the network: `N` values, 1 at the current
    /// state; all zeros for an unseen state or for schemes that do not see
    /// the RM state.
    pub fn one_hot(self, rm: &RewardMachine, u: RmState) -> Vec<f32> {
        let mut v = vec![0.0; if self.sees_rm_state() { rm.len() } else { 0 }];
        if let (true, RmState::Known(i)) = (self.sees_rm_state(), u) {
            v[i as usize] = 1.0;
        }
        v
    }
}

impl std::fmt::Display for RewardScheme {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RewardScheme {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.to_ascii_lowercase().replace(['(', '_'], "-").replace(')', "");
        Self::ALL
            .into_iter()
            .find(|v| v.name() == norm)
            .ok_or_else(|| format!("unknown variant {s:?}; use dqn, dqn-as, dqn-rs or dqrm"))
    }
}

/// The RM part of one experience tuple `((s, u), a, (s', u'), r)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Experience {
    pub state: RmState,
    pub next: RmState,
    pub reward: f32,
    /// `u'` is a goal: the episode ends and the target is `r` alone.
    pub done: bool,
}

/// Counterfactual experience (QRM/CRM "broadcast"): from one environment
/// transition into abstract state `next_features`, the experience as seen
/// from every known RM state `u`. Since `δ(u, s') = F(s')`, `u'` is the same
/// for all `u`; only the reward differs.
pub fn counterfactuals(rm: &RewardMachine, scheme: RewardScheme, next_features: FeatureSet) -> Vec<Experience> {
    let next = rm.state_of(next_features);
    let done = rm.is_goal(next);
    (0..rm.len() as u32)
        .map(RmState::Known)
        .filter(|&u| !rm.is_goal(u))
        .map(|u| Experience { state: u, next, reward: scheme.reward(rm, u, next), done })
        .collect()
}
