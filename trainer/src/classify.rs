//! Training and testing the abstract-state classifier
//! (`dqrm_shared::net::classifier`): images of oracle episodes, some with
//! random actions mixed in so that blocks also end on rims, in wrong
//! plates and back on the table, each labelled with the simulator's
//! propositions; split 80/20 by episode seed; a sigmoid cross-entropy per
//! proposition, Adam.

use anyhow::Result;
use burn::optim::GradientsParams;
use burn::prelude::*;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::features::FeatureSet;
use dqrm_shared::net::classifier::{Classifier, ClassifierConfig};
use dqrm_shared::seeds::classify_seed;
use dqrm_shared::task::OracleOrder;
use dqrm_shared::world::BlockColour;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::progress::bar;
use crate::train::agent::random_action;

/// One labelled image.
pub struct Sample {
    pub rgb: Vec<u8>,
    pub held: Option<BlockColour>,
    pub features: FeatureSet,
    /// Index of its episode (what the split goes by).
    pub episode: u64,
}

/// Every fifth episode is held out: the 80/20 split, by seed.
pub fn is_test_episode(episode: u64) -> bool {
    episode % 5 == 4
}

/// The images of `episodes` episodes of the task's oracle on the
/// classifier's seeds: even episodes follow the oracle (arbitrary order),
/// odd ones take a random valid action instead with probability `epsilon`.
/// Every state is kept, the last included.
pub fn collect(config: EnvConfig, episodes: u64, epsilon: f32, seed: u64) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut env = Env::new(config, classify_seed(0));
    let mut out = vec![];
    let pb = bar(episodes, "episodes");
    for i in 0..episodes {
        let seed = classify_seed(i);
        env.reset(seed);
        let mut oracle = dqrm_shared::oracle::oracle(config.task, OracleOrder::Arbitrary, seed);
        let eps = if i % 2 == 0 { 0.0 } else { epsilon };
        let sample = |env: &Env| Sample {
            rgb: env.frame().rgb.clone(),
            held: env.held_colour(),
            features: env.features(),
            episode: i,
        };
        loop {
            out.push(sample(&env));
            if env.is_done() {
                break;
            }
            let random = rng.random::<f32>() < eps;
            let action = if random { random_action(&env, true, 0.0, &mut rng) } else { oracle.act(&env) };
            // A random place can drop a block out of the camera's view,
            // where the oracle has nothing to aim at: the episode ends.
            if env.step(action).is_err() || (random && !blocks_in_view(&env)) {
                out.push(sample(&env));
                break;
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    out
}

fn blocks_in_view(env: &Env) -> bool {
    let res = env.config().resolution;
    env.world().blocks().iter().all(|b| res.pixel_from_world(b.centre[0], b.centre[1]).is_some())
}

/// The network input and the 0/1 targets of `samples`.
fn encode(config: &ClassifierConfig, samples: &[&Sample], device: &Device) -> (Tensor<4>, Tensor<2>) {
    let input = config.input();
    let (res, p) = (input.resolution, config.propositions());
    let mut x = Vec::with_capacity(samples.len() * input.len());
    let mut y = Vec::with_capacity(samples.len() * p);
    for s in samples {
        input.encode_rgb(&s.rgb, s.held, &[], &mut x);
        y.extend((0..p).map(|i| if s.features.get(i) { 1.0f32 } else { 0.0 }));
    }
    let shape = [samples.len(), input.channels(), res.height as usize, res.width as usize];
    let x = Tensor::from_data(TensorData::new(x, shape), device);
    (x, Tensor::from_data(TensorData::new(y, [samples.len(), p]), device))
}

/// Mean sigmoid cross-entropy of `logits` against 0/1 `targets`, in the
/// stable form `max(l, 0) − l·y + ln(1 + e^−|l|)`.
pub fn bce_with_logits(logits: Tensor<2>, targets: Tensor<2>) -> Tensor<1> {
    let softplus = logits.clone().abs().neg().exp().add_scalar(1.0).log();
    (logits.clone().clamp_min(0.0) - logits * targets + softplus).mean()
}

/// Settings of a classifier's training.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Fit {
    pub batch_steps: u64,
    pub batch_size: usize,
    pub lr: f64,
    pub seed: u64,
    /// Calls the probe every this many updates and after the last (0: only
    /// after the last).
    pub probe_every: u64,
}

/// Trains a fresh classifier of `config` on `train`, batches drawn
/// uniformly with replacement. `probe` sees the network after every
/// `fit.probe_every` updates and after the last one, with the update count
/// and the mean training loss since its previous call; it draws nothing
/// from the training's random numbers, so it leaves the result unchanged.
pub fn fit(
    config: &ClassifierConfig,
    train: &[&Sample],
    fit: Fit,
    device: &Device,
    mut probe: impl FnMut(u64, f64, &Classifier),
) -> Result<Classifier> {
    anyhow::ensure!(!train.is_empty(), "no training images: collect more episodes");
    anyhow::ensure!(fit.batch_steps > 0, "a classifier needs at least one update (--batch-steps)");
    let device = device.clone().autodiff();
    device.seed(fit.seed);
    let mut net = config.init(&device);
    let mut optimizer = crate::train::adam::optimizer();
    let mut rng = ChaCha8Rng::seed_from_u64(fit.seed ^ 0x5eed);
    let pb = bar(fit.batch_steps, "classifier");
    let (mut loss_sum, mut losses) = (0.0, 0u64);
    for step in 1..=fit.batch_steps {
        let batch: Vec<&Sample> = (0..fit.batch_size).map(|_| train[rng.random_range(0..train.len())]).collect();
        let (x, y) = encode(config, &batch, &device);
        let loss = bce_with_logits(net.logits(x), y);
        let value = loss.clone().into_scalar::<f32>();
        pb.set_message(format!("loss {value:.4}"));
        (loss_sum, losses) = (loss_sum + f64::from(value), losses + 1);
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optimizer.step(fit.lr, net, grads);
        pb.inc(1);
        if step == fit.batch_steps || (fit.probe_every > 0 && step % fit.probe_every == 0) {
            probe(step, loss_sum / losses as f64, &net.valid());
            (loss_sum, losses) = (0.0, 0);
        }
    }
    pb.finish_and_clear();
    Ok(net.valid())
}

/// The predicted abstract state of each sample, in batches.
pub fn predict(
    classifier: &Classifier,
    config: &ClassifierConfig,
    samples: &[&Sample],
    device: &Device,
) -> Vec<FeatureSet> {
    let input = config.input();
    samples
        .chunks(64)
        .flat_map(|chunk| {
            let mut x = Vec::with_capacity(chunk.len() * input.len());
            for s in chunk {
                input.encode_rgb(&s.rgb, s.held, &[], &mut x);
            }
            classifier.predict(&input, x, device)
        })
        .collect()
}
