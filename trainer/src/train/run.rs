//! The training loop of the paper, top to bottom in [`train`].

use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::prelude::*;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::Episode;
use dqrm_shared::metrics::{At, EpisodeMetrics, EvalMetrics, Event, MetricRecord, TrainMetrics};
use dqrm_shared::net::checkpoint;
use dqrm_shared::net::PolicySpec;
use dqrm_shared::net::{InputSpec, PickPlaceNet};
use dqrm_shared::rm::RewardMachine;
use dqrm_shared::seeds::explore_seed;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::agent::Agent;
use super::average::blend;
use super::buffer::{demo_share, sample_even, ReplayBuffer, Transition};
use super::eval::{evaluate, EvalResult};
use super::labels::load_labels;
use super::resume::{explore_transitions, load_latest, ExploreLog, LoggedEpisode, LoopState};
use super::step::{train_step, Batch, StepConfig};
use crate::config::TrainConfig;
use crate::progress::bar;
use crate::rundir::{checkpoint_name, CheckpointFiles, RunDir, RunResult};

/// Where a run stands; saved in every checkpoint.
#[derive(Clone, Copy, Debug, Default)]
pub struct Progress {
    pub batch_steps: u64,
    pub episodes: u64,
    pub env_steps: u64,
}

impl Progress {
    /// The metric record of `event`, now.
    fn record(&self, started: Instant, event: Event) -> MetricRecord {
        let at = At {
            batch_step: self.batch_steps,
            episode: self.episodes,
            env_steps: self.env_steps,
            wall_s: started.elapsed().as_secs_f64(),
        };
        MetricRecord { at, event }
    }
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
    // First (`RunDir::create` wrote it already; a sweep cell's fresh folder
    // and a resumed run get it here): a lab lists the run while its
    // demonstrations are still being made.
    run.write_config(config)?;
    let started = Instant::now();
    let res = config.resolution();
    let env_config = EnvConfig {
        horizon: config.setup.horizon,
        ..EnvConfig::paper(config.setup.task).with_resolution(res).with_place(config.setup.place)
    };

    // Demonstrations and the reward machine built from them.
    let demos = load_demos(config, env_config)?;
    let abstract_demos: Vec<_> = demos.iter().map(Episode::abstract_demo).collect();
    let rm = RewardMachine::from_demonstrations(config.setup.task, config.loss.gamma, &abstract_demos);
    run.write_rm(&rm.to_json())?;
    eprintln!("reward machine: {} states, {} edges, makespan {:?}", rm.len(), rm.graph.edges.len(), rm.makespan());

    // The networks, the optimizer, and where the run stands.
    let device = crate::device::select(config.device)?;
    let train_device = device.clone().autodiff();
    train_device.seed(config.setup.seed);
    let input = InputSpec {
        resolution: res,
        held_channel: config.held_channel(),
        rm_states: if config.setup.variant.sees_rm_state() { rm.len() } else { 0 },
    };
    let spec = PolicySpec::new(config.setup.task, config.setup.variant, input, rm, config.explore.mask_invalid)?
        .with_place(config.setup.place);
    let net_config = config.fcn(input.channels());
    let mut net = fixed_bias(PickPlaceNet::new(&net_config, &train_device), config.loss.initial_q);
    let mut optimizer = crate::train::adam::optimizer();
    let mut target = (config.loss.target_update_every > 0).then(|| net.valid());
    let mut average = (config.loss.policy_average > 0.0).then(|| net.valid());
    let labels = load_labels(config, &device)?;
    let mut agent = Agent { spec, net: net.valid(), device: device.clone(), labels };

    // Replay buffers: the demonstrations' transitions, and exploration.
    let mut demo_buffer = ReplayBuffer::new(config.optim.demo_buffer);
    let in_buffer = &demos[..config.setup.buffer_demos.unwrap_or(demos.len()).min(demos.len())];
    eprintln!("demonstration buffer: {} of the {} demonstrations", in_buffer.len(), demos.len());
    for t in in_buffer.iter().flat_map(|d| demo_transitions(&agent, env_config, d)) {
        demo_buffer.push(t);
    }
    let mut explore_buffer = ReplayBuffer::new(config.optim.explore_buffer);
    let mut explore_log = ExploreLog::default();
    let mut rng = ChaCha8Rng::seed_from_u64(config.setup.seed);
    let mut progress = Progress::default();
    if resume {
        let r = load_latest(run, &train_device, optimizer, &net_config, average.is_some())?;
        (net, optimizer, progress) = (fixed_bias(r.net, config.loss.initial_q), r.optimizer, r.progress);
        agent.net = net.valid();
        average = r.average.map(|a| a.valid());
        // A checkpoint without target weights (an older trainer) starts the
        // target network from the loaded one, as resumes did before.
        target = target.map(|_| r.target.map_or_else(|| net.valid(), |t| t.valid()));
        match r.loop_state {
            Some(state) => {
                rng = state.rng()?;
                let replayed =
                    state.explore_buffer(&agent, env_config, config.optim.explore_buffer, config.loss.counterfactual);
                (explore_buffer, explore_log) = replayed.context("refilling the exploration buffer")?;
            }
            None => {
                eprintln!("the checkpoint is from a trainer before exact resumes: the run goes on, not bit for bit");
                rng = ChaCha8Rng::seed_from_u64(
                    config.setup.seed ^ progress.episodes.wrapping_mul(0x9e37_79b9_7f4a_7c15),
                );
            }
        }
        run.rewind_metrics(progress.batch_steps, progress.episodes)?;
        eprintln!("resuming at batch step {} (episode {})", progress.batch_steps, progress.episodes);
    }
    let step_config = StepConfig {
        gamma: config.loss.gamma,
        lr: config.optim.lr,
        huber_delta: config.loss.huber_delta,
        mask_invalid: config.explore.mask_invalid,
        demo_margin: config.loss.demo_margin,
        demo_margin_radius_px: config.loss.demo_margin_radius / config.resolution().pixel_size(),
        double_q: config.loss.double_q,
    };
    let mut env = Env::new(env_config, explore_seed(0));
    let pb = bar(config.optim.batch_steps, "train");
    pb.set_position(progress.batch_steps);
    let mut last_eval = None;
    let mut loss_ema = None::<f32>;

    while progress.batch_steps < config.optim.batch_steps {
        // One exploration episode, ε-greedy, with a batch update every
        // `train_every` environment steps.
        let seed = explore_seed(progress.episodes);
        env.reset(seed);
        let mut logged = LoggedEpisode { seed, actions: vec![], pushed: 0 };
        let mut u = agent.rm_state(&env);
        let (mut ep_return, mut ep_len) = (0.0f32, 0u32);
        while !env.is_done() && !agent.stops_at(u) && progress.batch_steps < config.optim.batch_steps {
            let (action, _) = agent.explore(&env, u, config.exploration(), &mut rng);
            let (transitions, next) = explore_transitions(&agent, &mut env, u, action, config.loss.counterfactual)?;
            let reward = transitions.last().expect("the transition itself").reward;
            logged.actions.push(action);
            logged.pushed += transitions.len() as u64;
            transitions.into_iter().for_each(|t| explore_buffer.push(t));
            (ep_return, ep_len, u) = (ep_return + reward, ep_len + 1, next);
            progress.env_steps += 1;

            if progress.env_steps % config.optim.train_every == 0 {
                let sample = sample_even(&demo_buffer, &explore_buffer, config.optim.batch_size, &mut rng);
                let batch =
                    encode_batch(&agent, &sample, demo_share(&demo_buffer, &explore_buffer, config.optim.batch_size));
                let stats;
                let step_config = StepConfig { lr: config.lr_at(progress.batch_steps), ..step_config };
                (net, stats) = train_step(net, target.as_ref(), &mut optimizer, &batch, step_config);
                progress.batch_steps += 1;
                agent.net = net.valid();
                average = average.map(|a| blend(a, &agent.net, config.loss.policy_average));
                if config.loss.target_update_every > 0 && progress.batch_steps % config.loss.target_update_every == 0 {
                    target = Some(net.valid());
                }
                let ema = loss_ema.map_or(stats.loss, |e| 0.9 * e + 0.1 * stats.loss);
                loss_ema = Some(ema);
                let wall = started.elapsed().as_secs_f64();
                let event = Event::Train(TrainMetrics {
                    td_loss: stats.loss,
                    mean_q: stats.mean_q,
                    mean_target: stats.mean_target,
                    env_steps_per_s: progress.env_steps as f64 / wall,
                });
                run.append_metrics(&progress.record(started, event))?;
                pb.set_position(progress.batch_steps);
                pb.set_message(progress_message(&progress, last_eval.as_ref(), ema, wall));
            }
        }
        progress.episodes += 1;
        explore_log.record(logged, config.optim.explore_buffer);
        let event = Event::Episode(EpisodeMetrics {
            episode_return: ep_return,
            episode_length: ep_len,
            episode_success: env.is_goal(),
        });
        run.append_metrics(&progress.record(started, event))?;

        // Evaluation on held-out seeds, and checkpoints.
        let finished = progress.batch_steps >= config.optim.batch_steps;
        if progress.episodes % config.eval.eval_every == 0 || finished {
            last_eval =
                Some(eval_and_log(&policy(&agent, average.as_ref()), env_config, config, run, &progress, started)?);
        }
        if progress.episodes % config.eval.checkpoint_every == 0 || finished {
            let loop_state = LoopState::capture(&rng, &explore_buffer, &explore_log);
            let nets = Nets { online: &net, target: target.as_ref(), average: average.as_ref() };
            save(run, config, nets, &optimizer, &agent, &progress, &loop_state)?;
        }
    }
    pb.finish_and_clear();
    let final_eval = match last_eval.or(final_eval_logged(run, &progress, config.eval.eval_episodes)?) {
        Some(e) => e,
        None => eval_and_log(&policy(&agent, average.as_ref()), env_config, config, run, &progress, started)?,
    };
    crate::plots::write_plots(run).context("writing plots")?;
    let wall_s = started.elapsed().as_secs_f64();
    let p = &progress;
    run.write_result(&RunResult {
        batch_steps: p.batch_steps,
        episodes: p.episodes,
        env_steps: p.env_steps,
        success_rate: final_eval.success_rate,
        mean_return: final_eval.mean_return,
        wall_s,
    })?;
    Ok(Summary { final_eval, progress, wall_s })
}

/// `net` with its output bias fixed at `initial_q` (`TrainConfig::initial_q`);
/// at 0 the bias is trained, as before the field existed.
fn fixed_bias(net: PickPlaceNet, initial_q: f32) -> PickPlaceNet {
    if initial_q == 0.0 {
        return net;
    }
    net.with_fixed_output_bias(initial_q)
}

/// The evaluation already logged at `p` (a run resumed from its final
/// checkpoint evaluates nothing again).
fn final_eval_logged(run: &RunDir, p: &Progress, episodes: u64) -> Result<Option<EvalResult>> {
    let records = run.read_metrics()?;
    let at = |r: &&MetricRecord| r.at.batch_step == p.batch_steps && r.at.episode == p.episodes;
    Ok(records.iter().filter(at).find_map(MetricRecord::eval).map(|e| EvalResult {
        success_rate: e.success_rate,
        mean_return: e.mean_return,
        steps_to_goal: e.steps_to_goal,
        episodes,
    }))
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
    let (result, episodes) = evaluate(agent, env_config, 0..config.eval.eval_episodes, &name);
    run.write_episodes(&format!("eval-{name}.jsonl"), &episodes)?;
    let event = Event::Eval(EvalMetrics {
        success_rate: result.success_rate,
        mean_return: result.mean_return,
        steps_to_goal: result.steps_to_goal,
    });
    run.append_metrics(&p.record(started, event))?;
    Ok(result)
}

/// The networks a checkpoint keeps.
struct Nets<'a> {
    online: &'a PickPlaceNet,
    target: Option<&'a PickPlaceNet>,
    /// The policy's weight average, when the run keeps one.
    average: Option<&'a PickPlaceNet>,
}

/// The policy that is evaluated and saved: the agent, or its network's
/// weight average (`TrainConfig::policy_average`).
fn policy(agent: &Agent, average: Option<&PickPlaceNet>) -> Agent {
    let net = average.unwrap_or(&agent.net).clone();
    Agent { spec: agent.spec.clone(), net, device: agent.device.clone(), labels: agent.labels.clone() }
}

/// Saves a checkpoint: the policy's weights (the average when there is
/// one, with the online network beside it), the optimizer, the target
/// network and the loop state.
fn save(
    run: &RunDir,
    config: &TrainConfig,
    nets: Nets,
    optimizer: &burn::optim::ModuleOptimizer,
    agent: &Agent,
    p: &Progress,
    loop_state: &LoopState,
) -> Result<()> {
    let net_config = config.fcn(agent.spec.input.channels());
    let online = nets.online.valid();
    let policy = nets.average.unwrap_or(&online);
    let (meta, weights) = checkpoint::save(policy, &agent.spec, net_config, p.batch_steps, p.episodes, p.env_steps);
    let optimizer = optimizer.to_record().into_bytes().context("encoding the optimizer state")?.to_vec();
    let target = nets.target.map(checkpoint::weights_bytes);
    let online = nets.average.map(|_| checkpoint::weights_bytes(&online));
    let files = CheckpointFiles { meta, weights, optimizer, target, online, loop_state: loop_state.to_json() };
    run.save_checkpoint(&files, config)?;
    Ok(())
}

/// The demonstrations: from files (checked to be at the training
/// resolution and task) or from the oracle.
fn load_demos(config: &TrainConfig, env_config: EnvConfig) -> Result<Vec<Episode>> {
    if config.setup.demos_from.is_empty() {
        return crate::demos::generate(env_config, config.setup.demo_order, config.setup.demos as u64, 0);
    }
    let mut out = vec![];
    for path in &config.setup.demos_from {
        for e in crate::files::read_episodes(path)? {
            if e.task != config.setup.task {
                bail!("{} holds a {} demonstration; this run trains {}", path.display(), e.task, config.setup.task);
            }
            if e.resolution != env_config.resolution {
                bail!(
                    "{} was recorded at {}, the run trains at {}: regenerate it with --resolution {} or train with --resolution {}",
                    path.display(), e.resolution, env_config.resolution, env_config.resolution, e.resolution
                );
            }
            if e.place != env_config.place {
                bail!(
                    "{} was recorded placing with the {}, the run places with the {}: train with --place {}",
                    path.display(),
                    e.place,
                    env_config.place,
                    e.place
                );
            }
            if e.success {
                out.push(e);
            }
        }
    }
    if out.is_empty() {
        bail!("no successful demonstrations in {:?}", config.setup.demos_from);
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
        let next = agent.rm_state(&env);
        out.push(agent.transition(obs, u, action, step, next));
        if agent.stops_at(next) {
            break;
        }
        u = next;
    }
    out
}

/// Encodes sampled transitions into a batch, the first `demos` of them
/// demonstrations.
fn encode_batch(agent: &Agent, sample: &[&Transition], demos: usize) -> Batch {
    let (spec, input) = (&agent.spec, &agent.spec.input);
    let res = input.resolution;
    let mut states = Vec::with_capacity(sample.len() * input.len());
    let mut next_states = Vec::with_capacity(sample.len() * input.len());
    for t in sample {
        states.extend(spec.input(&t.rgb, t.held, t.rm_state));
        next_states.extend(spec.input(&t.next_rgb, t.next_held, t.next_rm_state));
    }
    Batch {
        states,
        next_states,
        primitives: sample.iter().map(|t| t.action.primitive).collect(),
        pixels: sample.iter().map(|t| res.index(t.action.u, t.action.v)).collect(),
        rewards: sample.iter().map(|t| t.reward).collect(),
        dones: sample.iter().map(|t| t.terminal).collect(),
        next_holding: sample.iter().map(|t| t.next_held.is_some()).collect(),
        demos,
        shape: [input.channels(), res.height as usize, res.width as usize],
    }
}
