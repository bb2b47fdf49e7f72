//! The description of a trained policy: what its networks read and the
//! reward machine that gives its RM state (the agent's and the page's
//! policy are this plus a network).

use crate::action::Action;
use crate::env::{Env, EnvConfig, PlaceAnchor};
use crate::net::{encode_state, Heatmaps, InputSpec};
use crate::rm::{RewardMachine, RewardScheme, RmState};
use crate::task::TaskKind;
use crate::world::BlockColour;

/// What a trained policy is, apart from its weights: the task, the reward
/// scheme (the paper's variant), the input its networks read, the reward
/// machine that tells it its RM state, whether invalid primitives are
/// masked, and the place primitive it was trained with. Stored in every
/// checkpoint's description; the trainer's agent and the browser's policy
/// are this plus a network.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicySpec {
    pub task: TaskKind,
    pub scheme: RewardScheme,
    pub input: InputSpec,
    pub rm: RewardMachine,
    /// Greedy and random actions only pick with an empty gripper and only
    /// place while holding.
    pub mask_invalid: bool,
    /// What its place actions' pixels put there (the paper: the cup).
    pub place: PlaceAnchor,
}

/// A description whose parts do not fit together.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum PolicyError {
    #[error("the reward machine is for {rm}, the policy for {task}")]
    Task { task: TaskKind, rm: TaskKind },
    #[error("the network reads {expected} RM states but the reward machine has {found}")]
    RmStates { expected: usize, found: usize },
}

impl PolicySpec {
    /// Checks that the reward machine is the task's and has as many states
    /// as the network reads.
    pub fn new(
        task: TaskKind,
        scheme: RewardScheme,
        input: InputSpec,
        rm: RewardMachine,
        mask_invalid: bool,
    ) -> Result<Self, PolicyError> {
        if rm.task != task {
            return Err(PolicyError::Task { task, rm: rm.task });
        }
        if input.rm_states != 0 && input.rm_states != rm.len() {
            return Err(PolicyError::RmStates { expected: input.rm_states, found: rm.len() });
        }
        Ok(Self { task, scheme, input, rm, mask_invalid, place: PlaceAnchor::Cup })
    }

    /// The same policy, trained with places anchored by `place`.
    #[must_use]
    pub fn with_place(self, place: PlaceAnchor) -> Self {
        Self { place, ..self }
    }

    /// The scenes this policy acts in: its task, camera and place primitive,
    /// with the paper's horizon and physics.
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig::paper(self.task).with_resolution(self.input.resolution).with_place(self.place)
    }

    /// The RM state of the environment's current abstract state.
    pub fn rm_state(&self, env: &Env) -> RmState {
        self.rm.state_of(env.features())
    }

    /// The scheme's reward for moving from RM state `u` to `next`.
    pub fn reward(&self, u: RmState, next: RmState) -> f32 {
        self.scheme.reward(&self.rm, u, next)
    }

    /// The network input of an observation in RM state `u`.
    pub fn input(&self, rgb: &[u8], held: Option<BlockColour>, u: RmState) -> Vec<f32> {
        encode_state(&self.input, self.scheme, &self.rm, rgb, held, u)
    }

    /// The network input of `env`'s current state.
    pub fn observe(&self, env: &Env) -> Vec<f32> {
        self.input(&env.frame().rgb, env.held_colour(), self.rm_state(env))
    }

    /// The greedy action in `heatmaps` of a state of `env`, and its Q.
    pub fn greedy(&self, heatmaps: &Heatmaps, env: &Env) -> (Action, f32) {
        heatmaps.greedy_masked(self.mask_invalid, env.world().held().is_some())
    }

    /// Why the policy cannot act in `config`'s scenes, if it cannot.
    pub fn mismatch(&self, config: &EnvConfig) -> Option<String> {
        let (task, res, place) = (self.task, self.input.resolution, self.place);
        if config.task != task || config.resolution != res {
            return Some(format!(
                "the policy was trained on {task} at {res}; the scene is {} at {}",
                config.task, config.resolution
            ));
        }
        (config.place != place).then(|| {
            format!(
                "the policy was trained placing with the {place} over the pixel; the scene places with the {}",
                config.place
            )
        })
    }
}
