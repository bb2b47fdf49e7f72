//! Reward machines built from demonstrations (sections 3–5 of the paper),
//! as pure values and pure functions: no simulator inside.
//!
//! `⟨U, u0, Σ, δ, ρ⟩`: `U` are the abstract states of the planning graph,
//! `u0 = F(s0)`, `δ(u, s) = F(s)`, `ρ` the goal indicator. Shaping adds
//! `γ·Pot(u') − Pot(u)` with `Pot(u) = γ^dist(u)` and, in goal states,
//! `Pot = c` where `1 + γc = γ`, so that optimal Q values are 0.
//!
//! **Abstract states never demonstrated** (the paper is silent): they are
//! [`RmState::Unseen`], with `dist = ∞` and so `Pot = γ^∞ = 0`. Entering one
//! from `u` costs `−Pot(u)`; leaving one for `u'` earns `γ·Pot(u')`. The
//! shaping stays potential-based (optimal policies are preserved), stepping
//! off the demonstrated graph is discouraged, and the agent's RM-state input
//! is all zeros there.

pub mod format;
pub mod graph;
pub mod shaping;

use crate::features::FeatureSet;
use crate::task::TaskKind;
pub use graph::{AbstractDemo, PlanningGraph};
pub use shaping::{Experience, RewardScheme, REWARD_SCALE};

/// The paper's discount factor.
pub const PAPER_GAMMA: f32 = 0.7;

/// A state of the reward machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RmState {
    /// Node `i` of the planning graph.
    Known(u32),
    /// An abstract state that no demonstration visited.
    Unseen,
}

impl RmState {
    /// The node of the planning graph, `None` for an unseen state.
    pub fn index(self) -> Option<u32> {
        match self {
            Self::Known(i) => Some(i),
            Self::Unseen => None,
        }
    }
}

/// One state of the machine, with everything derived from the graph.
#[derive(Clone, Debug, PartialEq)]
pub struct StateInfo {
    pub features: FeatureSet,
    /// `dist(u)` to the nearest goal; `None` if no goal is reachable.
    pub dist: Option<u32>,
    /// `Pot(u)`: `γ^dist`, `c` for goals, 0 if no goal is reachable.
    pub potential: f32,
    pub goal: bool,
    pub initial: bool,
}

/// A reward machine.
#[derive(Clone, Debug, PartialEq)]
pub struct RewardMachine {
    pub task: TaskKind,
    pub gamma: f32,
    pub graph: PlanningGraph,
    pub states: Vec<StateInfo>,
    /// How many demonstrations it was built from.
    pub demonstrations: usize,
}

impl RewardMachine {
    /// Builds the machine from the abstract demonstrations of `task`.
    pub fn from_demonstrations(task: TaskKind, gamma: f32, demos: &[AbstractDemo]) -> Self {
        let graph = PlanningGraph::from_demonstrations(demos, task.spec().is_goal);
        Self::from_graph(task, gamma, graph, demos.len())
    }

    /// Equips a planning graph with potentials.
    pub fn from_graph(task: TaskKind, gamma: f32, graph: PlanningGraph, demonstrations: usize) -> Self {
        let dist = graph.distances();
        let states = (0..graph.nodes.len())
            .map(|i| {
                let goal = graph.goals.contains(&i);
                StateInfo {
                    features: graph.nodes[i],
                    dist: dist[i],
                    potential: potential(gamma, dist[i], goal),
                    goal,
                    initial: graph.initial.contains(&i),
                }
            })
            .collect();
        Self { task, gamma, graph, states, demonstrations }
    }

    /// Number of known states `N` (the agent's one-hot channels).
    pub fn len(&self) -> usize {
        self.states.len()
    }

    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// `δ(u, s) = F(s)`: the state of an abstract state (independent of `u`).
    pub fn state_of(&self, features: FeatureSet) -> RmState {
        self.graph.node_of(features).map_or(RmState::Unseen, |i| RmState::Known(i as u32))
    }

    /// The goal constant `c`, with `1 + γc = γ`.
    pub fn goal_constant(&self) -> f32 {
        goal_constant(self.gamma)
    }

    pub fn info(&self, u: RmState) -> Option<&StateInfo> {
        match u {
            RmState::Known(i) => self.states.get(i as usize),
            RmState::Unseen => None,
        }
    }

    /// `Pot(u)`.
    pub fn potential(&self, u: RmState) -> f32 {
        self.info(u).map_or(0.0, |s| s.potential)
    }

    /// `ρ_u(s, a, s')`: 1 on reaching a goal state, else 0.
    pub fn is_goal(&self, u: RmState) -> bool {
        self.info(u).is_some_and(|s| s.goal)
    }

    /// `ρ'_u = ρ_u + γ·Pot(u') − Pot(u)`, computed so that optimal steps give
    /// exactly 0: on reaching a goal, `ρ + γc` is `γ` by the choice of `c`.
    pub fn shaped_reward(&self, u: RmState, next: RmState) -> f32 {
        let next_term = if self.is_goal(next) { self.gamma } else { self.gamma * self.potential(next) };
        next_term - self.potential(u)
    }

    /// The unshaped reward `ρ`: 1 on reaching a goal, else 0.
    pub fn goal_reward(&self, next: RmState) -> f32 {
        if self.is_goal(next) {
            1.0
        } else {
            0.0
        }
    }

    /// `dist(u)` of the initial states (the makespan of the task).
    pub fn makespan(&self) -> Option<u32> {
        self.states.iter().filter(|s| s.initial).filter_map(|s| s.dist).max()
    }
}

/// `c` with `1 + γc = γ`.
pub fn goal_constant(gamma: f32) -> f32 {
    (gamma - 1.0) / gamma
}

/// `γ^d` by repeated multiplication, so that `γ·γ^(d−1)` is exactly `γ^d`.
pub fn gamma_pow(gamma: f32, d: u32) -> f32 {
    (0..d).fold(1.0, |p, _| gamma * p)
}

fn potential(gamma: f32, dist: Option<u32>, goal: bool) -> f32 {
    match (goal, dist) {
        (true, _) => goal_constant(gamma),
        (false, Some(d)) => gamma_pow(gamma, d),
        (false, None) => 0.0,
    }
}
