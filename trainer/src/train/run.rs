//! The training loop of the paper, top to bottom in [`train`].

use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::prelude::*;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::Episode;
use dqrm_shared::net::checkpoint;
use dqrm_shared::net::{InputSpec, PickPlaceNet};
use dqrm_shared::rm::shaping::counterfactuals;
use dqrm_shared::rm::RewardMachine;
use dqrm_shared::seeds::train_seed;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use super::agent::Agent;
use super::buffer::{sample_even, ReplayBuffer, Transition};
use super::config::TrainConfig;
use super::eval::{evaluate, EvalResult};
use super::rundir::{checkpoint_name, read_checkpoint, RunDir, CONFIG_FILE, OPTIMIZER_FILE, RM_FILE};
use super::step::{train_step, Batch, StepConfig};
use crate::progress::bar;

/// Exploration episodes use training seeds from here on (demonstrations
/// start at 0), so the two never share a scene.
const EXPLORE_SEED_START: u64 = 500_000;

/// Where a run stands; saved in every checkpoint.
#[derive(Clone, Copy, Debug, Default)]
pub struct Progress {
    pub batch_steps: u64,
    pub episodes: u64,
    pub env_steps: u64,
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct Summary {
    pub final_eval: EvalResult,
    pub progress: Progress,
    pub wall_s: f64,
}

/// Trains `config` in `run` (new, or resumed from its latest checkpoint).
pub fn train(config: &TrainConfig, run: &RunDir, resume: bool) -> Result<Summary> {
    config.validate().map_err(anyhow::Error::msg)?;
    let started = Instant::now();
    let res = config.resolution();
    let env_config = EnvConfig { horizon: config.horizon, ..EnvConfig::paper(config.task).with_resolution(res) };

    // Demonstrations and the reward machine built from them.
    let demos = load_demos(config, env_config)?;
    let abstract_demos: Vec<_> = demos.iter().map(Episode::abstract_demo).collect();
    let rm = RewardMachine::from_demonstrations(config.task, config.gamma, &abstract_demos);
    run.write_json(RM_FILE, &rm.to_json())?;
    run.write_json(CONFIG_FILE, &serde_json::to_string_pretty(config)?)?;
    eprintln!("reward machine: {} states, {} edges, makespan {:?}", rm.len(), rm.graph.edges.len(), rm.makespan());

    // The networks, the optimizer, and where the run stands.
    let device = select_device(&config.device)?;
    let train_device = device.clone().autodiff();
    train_device.seed(config.seed);
    let spec = InputSpec {
        resolution: res,
        held_channel: config.held_channel(),
        rm_states: if config.variant.sees_rm_state() { rm.len() } else { 0 },
    };
    let net_config = config.fcn(spec.channels());
    let mut net = PickPlaceNet::new(&net_config, &train_device);
    let mut optimizer = crate::train::adam::optimizer();
    let mut progress = Progress::default();
    if resume {
        (net, optimizer, progress) = load_latest(run, &train_device, optimizer)?;
        run.rewind_metrics(progress.batch_steps, progress.episodes)?;
        eprintln!("resuming at batch step {} (episode {})", progress.batch_steps, progress.episodes);
    }
    let mut target = (config.target_update_every > 0).then(|| net.valid());

    // Replay buffers: the demonstrations' transitions, and exploration.
    let mut agent = Agent {
        net: net.valid(),
        spec,
        rm,
        scheme: config.variant,
        mask_invalid: config.mask_invalid,
        device: device.clone(),
    };
    let mut demo_buffer = ReplayBuffer::new(config.demo_buffer);
    for t in demos.iter().flat_map(|d| demo_transitions(&agent, env_config, d)) {
        demo_buffer.push(t);
    }
    let mut explore_buffer = ReplayBuffer::new(config.explore_buffer);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ progress.episodes.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let step_config = StepConfig { gamma: config.gamma, lr: config.lr, huber_delta: config.huber_delta };
    let mut env = Env::new(env_config, train_seed(EXPLORE_SEED_START));
    let pb = bar(config.batch_steps, "train");
    pb.set_position(progress.batch_steps);
    let mut last_eval = None;
    let mut loss_ema = None::<f32>;

    while progress.batch_steps < config.batch_steps {
        // One exploration episode, ε-greedy, with a batch update every
        // `train_every` environment steps.
        env.reset(train_seed(EXPLORE_SEED_START + progress.episodes));
        let mut u = agent.rm_state(&env);
        let (mut ep_return, mut ep_len) = (0.0f32, 0u32);
        while !env.is_done() && progress.batch_steps < config.batch_steps {
            let obs = env.observation();
            let (action, _) = agent.explore(&env, config.epsilon, &mut rng);
            let step = env.step(action).context("exploration proposes only in-image actions")?;
            let features = step.features;
            let next = agent.rm.state_of(features);
            let reward = agent.scheme.reward(&agent.rm, u, next);
            let transition = Transition::of_step(obs, u, action, reward, step, next);
            if config.counterfactual {
                for e in counterfactuals(&agent.rm, agent.scheme, features).into_iter().filter(|e| e.state != u) {
                    explore_buffer.push(Transition { rm_state: e.state, reward: e.reward, ..transition.clone() });
                }
            }
            explore_buffer.push(transition);
            (ep_return, ep_len, u) = (ep_return + reward, ep_len + 1, next);
            progress.env_steps += 1;

            if progress.env_steps % config.train_every == 0 {
                let batch =
                    encode_batch(&agent, &sample_even(&demo_buffer, &explore_buffer, config.batch_size, &mut rng));
                let stats;
                (net, stats) = train_step(net, target.as_ref(), &mut optimizer, &batch, step_config);
                progress.batch_steps += 1;
                agent.net = net.valid();
                if config.target_update_every > 0 && progress.batch_steps % config.target_update_every == 0 {
                    target = Some(net.valid());
                }
                let ema = loss_ema.map_or(stats.loss, |e| 0.9 * e + 0.1 * stats.loss);
                loss_ema = Some(ema);
                let wall = started.elapsed().as_secs_f64();
                run.append_metrics(&json!({
                    "batch_step": progress.batch_steps, "episode": progress.episodes, "env_steps": progress.env_steps,
                    "wall_s": wall, "losses/td": stats.loss, "losses/mean_q": stats.mean_q,
                    "losses/mean_target": stats.mean_target, "perf/env_steps_per_s": progress.env_steps as f64 / wall,
                }))?;
                pb.set_position(progress.batch_steps);
                pb.set_message(progress_message(&progress, last_eval.as_ref(), ema, wall));
            }
        }
        progress.episodes += 1;
        run.append_metrics(&json!({
            "batch_step": progress.batch_steps, "episode": progress.episodes, "env_steps": progress.env_steps,
            "wall_s": started.elapsed().as_secs_f64(), "charts/episode_return": ep_return,
            "charts/episode_length": ep_len, "charts/episode_success": env.is_goal(),
        }))?;

        // Evaluation on held-out seeds, and checkpoints.
        let finished = progress.batch_steps >= config.batch_steps;
        if progress.episodes % config.eval_every == 0 || finished {
            last_eval = Some(eval_and_log(&agent, env_config, config, run, &progress, started)?);
        }
        if progress.episodes % config.checkpoint_every == 0 || finished {
            save(run, config, &net, &optimizer, &agent, &progress)?;
        }
    }
    pb.finish_and_clear();
    let final_eval = match last_eval {
        Some(e) => e,
        None => eval_and_log(&agent, env_config, config, run, &progress, started)?,
    };
    super::plots::write_plots(run).context("writing plots")?;
    Ok(Summary { final_eval, progress, wall_s: started.elapsed().as_secs_f64() })
}

fn progress_message(p: &Progress, eval: Option<&EvalResult>, loss: f32, wall: f64) -> String {
    let success = eval.map_or("-".to_string(), |e| format!("{:.0}%", 100.0 * e.success_rate));
    format!("ep {} success {success} loss {loss:.4} {:.1} env steps/s", p.episodes, p.env_steps as f64 / wall)
}

fn eval_and_log(
    agent: &Agent,
    env_config: EnvConfig,
    config: &TrainConfig,
    run: &RunDir,
    p: &Progress,
    started: Instant,
) -> Result<EvalResult> {
    let name = checkpoint_name(p.batch_steps);
    let (result, episodes) = evaluate(agent, env_config, 0..config.eval_episodes, &name);
    run.write_episodes(&format!("eval-{name}.jsonl"), &episodes)?;
    run.append_metrics(&json!({
        "batch_step": p.batch_steps, "episode": p.episodes, "env_steps": p.env_steps,
        "wall_s": started.elapsed().as_secs_f64(), "charts/success_rate": result.success_rate,
        "charts/mean_return": result.mean_return, "charts/steps_to_goal": result.steps_to_goal,
    }))?;
    Ok(result)
}

fn save(
    run: &RunDir,
    config: &TrainConfig,
    net: &PickPlaceNet,
    optimizer: &burn::optim::ModuleOptimizer,
    agent: &Agent,
    p: &Progress,
) -> Result<()> {
    let net_config = config.fcn(agent.spec.channels());
    let (mut meta, weights) =
        checkpoint::save(&net.valid(), config.task, config.variant, agent.spec, net_config, p.batch_steps, p.episodes);
    meta.env_steps = p.env_steps;
    meta.rm_file = Some(RM_FILE.to_string());
    let optimizer_bytes = optimizer.to_record().into_bytes().context("encoding the optimizer state")?;
    run.save_checkpoint(&meta, &weights, &optimizer_bytes, config)?;
    Ok(())
}

/// The latest checkpoint of `run`: weights, optimizer state and progress.
fn load_latest(
    run: &RunDir,
    device: &Device,
    optimizer: burn::optim::ModuleOptimizer,
) -> Result<(PickPlaceNet, burn::optim::ModuleOptimizer, Progress)> {
    let Some(dir) = run.latest()? else { bail!("{} has no checkpoint to resume from", run.root.display()) };
    let (meta, weights) = read_checkpoint(&dir)?;
    let loaded = meta.load(&weights, device).with_context(|| format!("loading {}", dir.display()))?;
    let opt_bytes = std::fs::read(dir.join(OPTIMIZER_FILE))
        .with_context(|| format!("reading {}", dir.join(OPTIMIZER_FILE).display()))?;
    let record = burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(opt_bytes))
        .map_err(|e| anyhow::anyhow!("corrupt optimizer state in {}: {e}", dir.display()))?;
    let progress = Progress { batch_steps: meta.batch_steps, episodes: meta.episodes, env_steps: meta.env_steps };
    Ok((loaded, optimizer.load_record(record), progress))
}

/// The demonstrations: from files (checked to be at the training
/// resolution and task) or from the oracle.
fn load_demos(config: &TrainConfig, env_config: EnvConfig) -> Result<Vec<Episode>> {
    if config.demos_from.is_empty() {
        return crate::cmd::demos::generate(env_config, config.demo_order, config.demos as u64, 0);
    }
    let mut out = vec![];
    for path in &config.demos_from {
        for e in crate::files::read_episodes(path)? {
            if e.task != config.task {
                bail!("{} holds a {} demonstration; this run trains {}", path.display(), e.task, config.task);
            }
            if e.resolution != env_config.resolution {
                bail!(
                    "{} was recorded at {}, the run trains at {}: regenerate it with --res {} or train with --resolution {}",
                    path.display(), e.resolution, env_config.resolution, env_config.resolution, e.resolution
                );
            }
            if e.success {
                out.push(e);
            }
        }
    }
    if out.is_empty() {
        bail!("no successful demonstrations in {:?}", config.demos_from);
    }
    Ok(out)
}

/// The transitions of a demonstration, replayed in the world.
fn demo_transitions(agent: &Agent, env_config: EnvConfig, demo: &Episode) -> Vec<Transition> {
    let mut env = Env::new(env_config, demo.seed);
    let mut out = vec![];
    let mut u = agent.rm_state(&env);
    for action in demo.actions() {
        let obs = env.observation();
        let Ok(step) = env.step(action) else { break };
        let next = agent.rm.state_of(step.features);
        let reward = agent.scheme.reward(&agent.rm, u, next);
        out.push(Transition::of_step(obs, u, action, reward, step, next));
        u = next;
    }
    out
}

/// Encodes sampled transitions into a batch.
fn encode_batch(agent: &Agent, sample: &[&Transition]) -> Batch {
    let res = agent.spec.resolution;
    let mut states = Vec::with_capacity(sample.len() * agent.spec.len());
    let mut next_states = Vec::with_capacity(sample.len() * agent.spec.len());
    for t in sample {
        states.extend(agent.input(&t.rgb, t.held, t.rm_state));
        next_states.extend(agent.input(&t.next_rgb, t.next_held, t.next_rm_state));
    }
    Batch {
        states,
        next_states,
        primitives: sample.iter().map(|t| t.action.primitive).collect(),
        pixels: sample.iter().map(|t| res.index(t.action.u, t.action.v)).collect(),
        rewards: sample.iter().map(|t| t.reward).collect(),
        dones: sample.iter().map(|t| t.terminal).collect(),
        shape: [agent.spec.channels(), res.height as usize, res.width as usize],
    }
}

/// The device named on the command line.
pub fn select_device(name: &str) -> Result<Device> {
    match name {
        "flex" | "cpu" => Ok(Device::flex()),
        #[cfg(feature = "gpu")]
        "wgpu" | "gpu" => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "gpu"))]
        "wgpu" | "gpu" => bail!("this trainer was built without GPU support; rebuild with `cargo build --release -p dqrm-trainer --features gpu`"),
        other => bail!("unknown device {other:?}; use flex or wgpu"),
    }
}
