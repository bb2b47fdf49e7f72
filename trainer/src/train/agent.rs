//! The learned agent: a policy description (`PolicySpec`: input, reward
//! scheme, RM, masking) plus its two Q networks. It implements the same
//! `Policy` as the oracles.

use anyhow::{Context, Result};
use burn::prelude::*;
use dqrm_shared::action::{Action, Primitive};
use dqrm_shared::env::Env;
use dqrm_shared::net::{Heatmaps, PickPlaceNet};
use dqrm_shared::policy::{Policy, PolicySpec};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::rundir::CheckpointDir;

/// A greedy agent over a (non-autodiff) network.
pub struct Agent {
    pub spec: PolicySpec,
    pub net: PickPlaceNet,
    pub device: Device,
}

impl Agent {
    /// The policy of a checkpoint folder, on `device`.
    pub fn load(checkpoint: &CheckpointDir, device: Device) -> Result<Self> {
        let meta = checkpoint.read_meta()?;
        let spec = checkpoint.policy(&meta)?;
        let weights = checkpoint.read_weights()?;
        let net = meta.load(&weights, &device).with_context(|| format!("loading {}", checkpoint.dir.display()))?;
        Ok(Self { spec, net, device })
    }

    pub fn heatmaps(&self, env: &Env) -> Heatmaps {
        self.net.heatmaps(&self.spec.input, self.spec.observe(env), &self.device)
    }

    /// The greedy action and its Q.
    pub fn greedy(&self, env: &Env) -> (Action, f32) {
        self.spec.greedy(&self.heatmaps(env), env)
    }

    /// ε-greedy: a uniform random primitive at a uniform random pixel with
    /// probability `epsilon`, else greedy. Returns the action and, if greedy,
    /// its Q.
    pub fn explore(&self, env: &Env, epsilon: f32, rng: &mut ChaCha8Rng) -> (Action, Option<f32>) {
        if rng.random::<f32>() < epsilon {
            let res = env.config().resolution;
            let primitive = if self.spec.mask_invalid {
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
