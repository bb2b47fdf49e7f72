//! The learned agent: a policy description (`PolicySpec`: input, reward
//! scheme, RM, masking) plus its two Q networks. It implements the same
//! `Policy` as the oracles.

use std::sync::Arc;

use anyhow::{Context, Result};
use burn::prelude::*;
use dqrm_shared::action::{Action, Primitive};
use dqrm_shared::env::{Env, Observation, Step};
use dqrm_shared::features::FeatureSet;
use dqrm_shared::net::classifier::{Classifier, ClassifierConfig};
use dqrm_shared::net::{Heatmaps, PickPlaceNet};
use dqrm_shared::policy::{Policy, PolicySpec};
use dqrm_shared::rm::RmState;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::buffer::Transition;
use crate::rundir::CheckpointDir;

/// A greedy agent over a (non-autodiff) network.
pub struct Agent {
    pub spec: PolicySpec,
    pub net: PickPlaceNet,
    pub device: Device,
    /// Where its abstract states come from: a classifier of the camera
    /// image (`--labels learned`), or, when `None`, the simulator's
    /// propositions (the paper).
    pub labels: Option<Arc<LearnedLabels>>,
}

/// A trained abstract-state classifier as the agent's labelling function.
pub struct LearnedLabels {
    pub config: ClassifierConfig,
    pub net: Classifier,
}

impl Agent {
    /// The policy of a checkpoint folder, on `device`.
    pub fn load(checkpoint: &CheckpointDir, device: Device) -> Result<Self> {
        let meta = checkpoint.read_meta()?;
        let spec = checkpoint.policy(&meta)?;
        let weights = checkpoint.read_weights()?;
        let net = meta.load(&weights, &device).with_context(|| format!("loading {}", checkpoint.dir.display()))?;
        Ok(Self { spec, net, device, labels: None })
    }

    /// The abstract state of `env`'s current scene, as the agent tells it.
    pub fn features(&self, env: &Env) -> FeatureSet {
        match &self.labels {
            None => env.features(),
            Some(l) => l.net.label(&l.config, &env.frame().rgb, env.held_colour(), &self.device),
        }
    }

    /// The RM state of `env`'s current scene, as the agent tells it.
    pub fn rm_state(&self, env: &Env) -> RmState {
        self.spec.rm.state_of(self.features(env))
    }

    /// Whether the agent's episode ends in RM state `u`: with learned labels
    /// the robot stops where its classifier says the goal holds, and that
    /// transition is terminal (the simulator's goal ends it either way).
    pub fn stops_at(&self, u: RmState) -> bool {
        self.labels.is_some() && self.spec.rm.is_goal(u)
    }

    /// The transition of `step`, taken with `action` from `obs` in RM state
    /// `u` into RM state `next`: the scheme's reward, terminal at the
    /// simulator's end or where the agent stops ([`Self::stops_at`]).
    pub fn transition(&self, obs: Observation, u: RmState, action: Action, step: Step, next: RmState) -> Transition {
        let reward = self.spec.reward(u, next);
        let mut transition = Transition::of_step(obs, u, action, reward, step, next);
        transition.terminal |= self.stops_at(next);
        transition
    }

    pub fn heatmaps(&self, env: &Env) -> Heatmaps {
        self.heatmaps_in(env, self.rm_state(env))
    }

    /// The heatmaps of `env`'s scene in RM state `u`, already known (one
    /// classifier pass less with learned labels).
    pub fn heatmaps_in(&self, env: &Env, u: RmState) -> Heatmaps {
        let input = self.spec.input(&env.frame().rgb, env.held_colour(), u);
        self.net.heatmaps(&self.spec.input, input, &self.device)
    }

    /// The greedy action and its Q.
    pub fn greedy(&self, env: &Env) -> (Action, f32) {
        self.greedy_in(env, self.rm_state(env))
    }

    /// [`Self::greedy`] in RM state `u`, already known.
    pub fn greedy_in(&self, env: &Env, u: RmState) -> (Action, f32) {
        self.spec.greedy(&self.heatmaps_in(env, u), env)
    }

    /// ε-greedy in RM state `u`: a uniform random primitive
    /// ([`random_action`]) with probability `epsilon`, else greedy. Returns
    /// the action and, if greedy, its Q.
    pub fn explore(&self, env: &Env, u: RmState, epsilon: f32, rng: &mut ChaCha8Rng) -> (Action, Option<f32>) {
        if rng.random::<f32>() < epsilon {
            (random_action(env, self.spec.mask_invalid, rng), None)
        } else {
            let (a, q) = self.greedy_in(env, u);
            (a, Some(q))
        }
    }
}

/// A uniformly drawn primitive at a uniformly drawn pixel; with
/// `mask_invalid`, the valid primitive (pick with an empty gripper, place
/// while holding).
pub fn random_action(env: &Env, mask_invalid: bool, rng: &mut ChaCha8Rng) -> Action {
    let res = env.config().resolution;
    let primitive = if mask_invalid {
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
    Action { primitive, u: rng.random_range(0..res.width), v: rng.random_range(0..res.height) }
}

impl Policy for Agent {
    fn act(&mut self, env: &Env) -> Action {
        self.greedy(env).0
    }
}
