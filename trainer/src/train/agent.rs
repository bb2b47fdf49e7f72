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
use dqrm_shared::net::PolicySpec;
use dqrm_shared::net::{Heatmaps, PickPlaceNet};
use dqrm_shared::policy::Policy;
use dqrm_shared::render::Frame;
use dqrm_shared::rm::RmState;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::buffer::Transition;
use crate::config::Exploration;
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

    /// ε-greedy in RM state `u`: a random primitive ([`random_action`])
    /// with probability `explore.epsilon`, else greedy. Returns the action
    /// and, if greedy, its Q.
    pub fn explore(&self, env: &Env, u: RmState, explore: Exploration, rng: &mut ChaCha8Rng) -> (Action, Option<f32>) {
        if rng.random::<f32>() < explore.epsilon {
            (random_action(env, self.spec.mask_invalid, explore.occupied, rng), None)
        } else {
            let (a, q) = self.greedy_in(env, u);
            (a, Some(q))
        }
    }
}

/// A pixel is occupied where the heightmap is above this, metres: the
/// blocks (4 cm), the kitting container (its floor is 4 mm thick) and its
/// plates; the table is at 0.
pub const OCCUPIED_HEIGHT: f32 = 0.002;

/// A uniformly drawn primitive at a random pixel; with `mask_invalid`, the
/// valid primitive (pick with an empty gripper, place while holding). The
/// pixel is drawn among the occupied ones ([`occupied_pixel`]) with
/// probability `occupied`, else uniformly over the image; at 0 the draws
/// are the same as before `occupied` existed.
pub fn random_action(env: &Env, mask_invalid: bool, occupied: f32, rng: &mut ChaCha8Rng) -> Action {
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
    let on_something = occupied > 0.0 && rng.random::<f32>() < occupied;
    let pixel = if on_something { occupied_pixel(env.frame(), rng) } else { None };
    let (u, v) = pixel.unwrap_or_else(|| (rng.random_range(0..res.width), rng.random_range(0..res.height)));
    Action { primitive, u, v }
}

/// A pixel drawn uniformly among those whose height is above
/// [`OCCUPIED_HEIGHT`] (the depth camera sees something there), or `None`
/// if there is none.
pub fn occupied_pixel(frame: &Frame, rng: &mut ChaCha8Rng) -> Option<(u32, u32)> {
    let is_occupied = |h: &f32| *h > OCCUPIED_HEIGHT;
    let count = frame.depth.iter().filter(|h| is_occupied(h)).count();
    if count == 0 {
        return None;
    }
    let k = rng.random_range(0..count);
    let (i, _) = frame.depth.iter().enumerate().filter(|(_, h)| is_occupied(h)).nth(k)?;
    let width = frame.resolution.width as usize;
    Some(((i % width) as u32, (i / width) as u32))
}

impl Policy for Agent {
    fn act(&mut self, env: &Env) -> Action {
        self.greedy(env).0
    }
}

#[cfg(test)]
mod tests {
    use dqrm_shared::camera::Resolution;
    use dqrm_shared::env::EnvConfig;
    use dqrm_shared::scene::BLOCK_HALF;
    use dqrm_shared::task::TaskKind;
    use rand::SeedableRng;

    use super::*;

    fn env(task: TaskKind) -> Env {
        Env::new(EnvConfig::paper(task).with_resolution(Resolution::HALF), 3)
    }

    #[test]
    fn occupied_exploration_picks_on_what_the_depth_camera_sees() {
        // Stacking: only the blocks stand on the table, so every pick drawn
        // on an occupied pixel lands on a block's top.
        let stack = env(TaskKind::Stack);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..200 {
            let a = random_action(&stack, true, 1.0, &mut rng);
            assert_eq!(a.primitive, Primitive::Pick);
            assert!(stack.frame().height_at(a.u, a.v) > 1.5 * BLOCK_HALF, "{a:?} is not on a block");
        }
        // Kitting: the container and its plates count as well; a block
        // (4 cm) is still far likelier than under uniform draws.
        let kitting = env(TaskKind::Kitting);
        let on_block = |occupied: f32, rng: &mut ChaCha8Rng| {
            let hits = (0..2000)
                .map(|_| random_action(&kitting, true, occupied, rng))
                .filter(|a| kitting.frame().height_at(a.u, a.v) > 1.5 * BLOCK_HALF)
                .count();
            hits as f64 / 2000.0
        };
        let (uniform, occupied) = (on_block(0.0, &mut rng), on_block(1.0, &mut rng));
        assert!(uniform < 0.06 && occupied > 0.15, "block hits: uniform {uniform}, occupied {occupied}");
    }

    #[test]
    fn no_occupied_share_draws_what_uniform_exploration_drew() {
        // At 0 the random stream is the one runs made before the field
        // existed: the primitive's coin (unmasked) then u, then v.
        let env = env(TaskKind::Kitting);
        let (mut a, mut b) = (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
        for _ in 0..50 {
            let got = random_action(&env, false, 0.0, &mut a);
            let primitive = if b.random::<bool>() { Primitive::Pick } else { Primitive::Place };
            let (u, v) = (b.random_range(0..160), b.random_range(0..80));
            assert_eq!(got, Action { primitive, u, v });
        }
    }

    #[test]
    fn an_empty_heightmap_has_no_occupied_pixel() {
        let res = Resolution { width: 4, height: 2 };
        let mut frame = Frame { resolution: res, rgb: vec![0; 24], depth: vec![0.0; 8] };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(occupied_pixel(&frame, &mut rng), None);
        frame.depth[6] = 0.04;
        assert_eq!(occupied_pixel(&frame, &mut rng), Some((2, 1)));
    }
}
