//! The learned agent: the two Q networks, the input it sees, and the reward
//! machine that tells it its RM state. It implements the same `Policy` as
//! the oracles.

use burn::prelude::*;
use dqrm_shared::env::{Action, Env, Primitive};
use dqrm_shared::net::{encode_state, Heatmaps, InputSpec, PickPlaceNet};
use dqrm_shared::policy::Policy;
use dqrm_shared::rm::{RewardMachine, RewardScheme, RmState};
use dqrm_shared::world::BlockColour;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A greedy agent over a (non-autodiff) network.
pub struct Agent {
    pub net: PickPlaceNet,
    pub spec: InputSpec,
    pub rm: RewardMachine,
    pub scheme: RewardScheme,
    pub mask_invalid: bool,
    pub device: Device,
}

impl Agent {
    /// The encoded input of an observation in RM state `u`.
    pub fn input(&self, rgb: &[u8], held: Option<BlockColour>, u: RmState) -> Vec<f32> {
        encode_state(&self.spec, self.scheme, &self.rm, rgb, held, u)
    }

    /// The RM state of the environment's current abstract state.
    pub fn rm_state(&self, env: &Env) -> RmState {
        self.rm.state_of(env.features())
    }

    pub fn heatmaps(&self, env: &Env) -> Heatmaps {
        let x = self.input(&env.frame().rgb, env.held_colour(), self.rm_state(env));
        self.net.heatmaps(&self.spec, x, &self.device)
    }

    /// The greedy action and its Q.
    pub fn greedy(&self, env: &Env) -> (Action, f32) {
        self.heatmaps(env).greedy_masked(self.mask_invalid, env.world().held().is_some())
    }

    /// ε-greedy: a uniform random primitive at a uniform random pixel with
    /// probability `epsilon`, else greedy. Returns the action and, if greedy,
    /// its Q.
    pub fn explore(&self, env: &Env, epsilon: f32, rng: &mut ChaCha8Rng) -> (Action, Option<f32>) {
        if rng.random::<f32>() < epsilon {
            let res = env.config().resolution;
            let primitive = if self.mask_invalid {
                if env.world().held().is_some() {
                    Primitive::Place
                } else {
                    Primitive::Pick
                }
            } else if rng.random::<bool>() {
                Primitive::Pick
            } else {
                Primitive::Place
            };
            let action = Action { primitive, u: rng.random_range(0..res.width), v: rng.random_range(0..res.height) };
            (action, None)
        } else {
            let (a, q) = self.greedy(env);
            (a, Some(q))
        }
    }
}

impl Policy for Agent {
    fn act(&mut self, env: &Env) -> Action {
        self.greedy(env).0
    }
}
