//! Every hyper-parameter of a training run: one documented, defaulted field
//! each, printed at the start of a run and saved with it (`config.json`).

use std::path::PathBuf;

use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{PlaceAnchor, PAPER_HORIZON};
use dqrm_shared::net::NetPreset;
use dqrm_shared::rm::{RewardScheme, PAPER_GAMMA};
use dqrm_shared::task::{OracleOrder, TaskKind};
use serde::{Deserialize, Serialize};

/// Where a training run's abstract states come from ([`TrainConfig::labels`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Labels {
    /// The simulator's propositions (the paper).
    #[default]
    Simulator,
    /// A trained abstract-state classifier's.
    Learned,
}

/// The device a command computes on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum DeviceKind {
    /// The pure-Rust CPU backend (burn's Flex) with this project's kernels.
    #[default]
    #[serde(alias = "cpu")]
    #[value(alias = "cpu")]
    Flex,
    /// A GPU through burn's wgpu backend (a trainer built with `--features gpu`).
    #[serde(alias = "gpu")]
    #[value(alias = "gpu")]
    Wgpu,
}

/// How ε-greedy explores ([`TrainConfig::epsilon`],
/// [`TrainConfig::explore_occupied`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exploration {
    /// The probability of a random action.
    pub epsilon: f32,
    /// The share of random actions whose pixel is drawn among the occupied ones.
    pub occupied: f32,
}

/// `--help` headings: the parts of a config.
const TASK: &str = "Task and demonstrations";
const NET: &str = "Network";
const EXPLORE: &str = "Acting and exploration";
const OPTIM: &str = "Optimisation";
const LOSS: &str = "Loss and targets";
const EVAL: &str = "Evaluation and checkpoints";
const DEVICE: &str = "Device";

/// A training run's configuration, in parts (the `--help` headings). The
/// defaults here are the trainer's built-in ones, under every recipe: what
/// a `config.json` that lacks a field means. A run starts from a recipe
/// (`recipes/`), which sets most of them. `config.json` writes every part's
/// fields side by side, as before the parts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct TrainConfig {
    /// The recipe the run started from (name and version).
    #[arg(skip)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recipe: Option<crate::recipe::RecipeId>,
    #[command(flatten)]
    #[serde(flatten)]
    pub setup: SetupConfig,
    #[command(flatten)]
    #[serde(flatten)]
    pub net: NetConfig,
    #[command(flatten)]
    #[serde(flatten)]
    pub explore: ExploreConfig,
    #[command(flatten)]
    #[serde(flatten)]
    pub optim: OptimConfig,
    #[command(flatten)]
    #[serde(flatten)]
    pub loss: LossConfig,
    #[command(flatten)]
    #[serde(flatten)]
    pub eval: EvalConfig,
    /// Device: flex (CPU) or wgpu (GPU, a trainer built with --features gpu).
    #[arg(long, value_enum, default_value_t = DeviceKind::Flex, help_heading = DEVICE)]
    #[serde(default)]
    pub device: DeviceKind,
}

/// The task, the agent, the seed and the demonstrations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = TASK)]
pub struct SetupConfig {
    /// Task: stack or kitting.
    #[arg(long, default_value = "stack")]
    pub task: TaskKind,
    /// Agent: dqn, dqn-as, dqn-rs or dqrm (the paper's four).
    #[arg(long, default_value = "dqrm")]
    pub variant: RewardScheme,
    /// Seed of everything: network init, exploration, scenes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Oracle demonstrations to generate (unused with --demos-from).
    #[arg(long, default_value_t = 10)]
    pub demos: usize,
    /// Demonstration files (JSON Lines), or folders of them such as the lab
    /// server's demos/, instead of the oracle's; the RM is built from them.
    /// Without --resolution the run trains at their camera.
    #[arg(long, num_args = 1..)]
    #[serde(default)]
    pub demos_from: Vec<PathBuf>,
    /// How many of the demonstrations (the first ones) fill the
    /// demonstration buffer (default: all); the RM is built from all of them.
    #[arg(long)]
    #[serde(default)]
    pub buffer_demos: Option<usize>,
    /// Block order of the oracle's demonstrations: fixed or arbitrary.
    #[arg(long, default_value = "fixed", value_parser = parse_order)]
    pub demo_order: OracleOrder,
    /// Where abstract states come from: the simulator's propositions or a
    /// learned classifier (--classifier).
    #[arg(long, value_enum, default_value_t = Labels::Simulator)]
    #[serde(default)]
    pub labels: Labels,
    /// The classifier folder `--labels learned` reads (made by `trainer classify`).
    #[arg(long)]
    #[serde(default)]
    pub classifier: Option<PathBuf>,
    /// What a place's pixel puts there: `cup` (the suction cup) or `block`
    /// (the held block's centre).
    #[arg(long, default_value_t = PlaceAnchor::Cup)]
    #[serde(default)]
    pub place: PlaceAnchor,
    /// Episode horizon in actions.
    #[arg(long, default_value_t = PAPER_HORIZON)]
    pub horizon: u32,
}

/// The pick and place networks and the camera they read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = NET)]
pub struct NetConfig {
    /// Camera and network resolution: WxH (2:1) or paper (320x160), half
    /// (160x80), small (64x32); without --recipe it picks the recipe.
    #[arg(long)]
    pub resolution: Option<Resolution>,
    /// Network preset: cpu (base 8, 1 block per stage) or paper (ResNet43_8s).
    #[arg(long, default_value = "cpu")]
    pub preset: NetPreset,
    /// Base width of the networks (default: the preset's).
    #[arg(long)]
    #[serde(default)]
    pub base: Option<usize>,
    /// Residual blocks per stage (default: the preset's).
    #[arg(long)]
    #[serde(default)]
    pub blocks: Option<usize>,
    /// U-Net skips, true or false (default: the preset's).
    #[arg(long)]
    #[serde(default)]
    pub skips: Option<bool>,
    /// Pixels per side of one grid position: 1, 2 or 4 (default: the
    /// preset's at the resolution). Patches fold into channels and the
    /// heatmaps unfold back to every pixel.
    #[arg(long)]
    #[serde(default)]
    pub stride: Option<usize>,
    /// Units of the first layer (default: the base width).
    #[arg(long)]
    #[serde(default)]
    pub stem: Option<usize>,
    /// Leaky ReLUs with this slope below zero, e.g. 0.1 (default: ReLUs).
    #[arg(long, value_name = "SLOPE")]
    #[serde(default)]
    pub leaky_relu: Option<f32>,
    /// Every stage also reads the held-block channel and the RM one-hot, as
    /// a learned bias (default: the first layer alone reads them).
    #[arg(long)]
    #[serde(default)]
    pub stage_context: bool,
}

/// How the agent acts while it trains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = EXPLORE)]
pub struct ExploreConfig {
    /// ε of ε-greedy exploration: a random action is a uniformly drawn
    /// primitive at a random pixel.
    #[arg(long, default_value_t = 0.3)]
    pub epsilon: f32,
    /// The share of random pixels drawn where the heightmap shows something
    /// above the table, the rest uniformly over the image.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub explore_occupied: f32,
    /// Mask invalid primitives (pick while holding, place with nothing
    /// held) in acting and in the targets' max, true or false.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub mask_invalid: bool,
}

/// Adam, its schedule, the batches and the buffers they come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = OPTIM)]
pub struct OptimConfig {
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Batch updates over which the learning rate rises linearly from
    /// lr / warmup to lr; 0 starts at lr.
    #[arg(long, default_value_t = 10)]
    #[serde(default)]
    pub lr_warmup: u64,
    /// The learning rate at the last batch update, falling linearly to it
    /// after the warm-up (default: lr to the end).
    #[arg(long, value_name = "LR")]
    #[serde(default)]
    pub lr_final: Option<f64>,
    /// Batch size, half from each buffer.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// One batch update every this many exploration steps.
    #[arg(long, default_value_t = 8)]
    pub train_every: u64,
    /// Capacity of the demonstration buffer.
    #[arg(long, default_value_t = 1000)]
    pub demo_buffer: usize,
    /// Capacity of the exploration buffer.
    #[arg(long, default_value_t = 1000)]
    pub explore_buffer: usize,
    /// Training budget in batch updates.
    #[arg(long, default_value_t = 300)]
    pub batch_steps: u64,
}

/// The TD targets and the loss on them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = LOSS)]
pub struct LossConfig {
    /// Discount γ of targets and potentials.
    #[arg(long, default_value_t = PAPER_GAMMA)]
    pub gamma: f32,
    /// δ of the Huber loss.
    #[arg(long, default_value_t = 1.0)]
    pub huber_delta: f32,
    /// Every pixel's Q in a fresh network: the output bias, held fixed when
    /// not 0 (its weights start at zero).
    #[arg(long, default_value_t = -0.1, allow_negative_numbers = true)]
    #[serde(default)]
    pub initial_q: f32,
    /// Copy the online network into a target network every this many batch
    /// updates; 0 computes targets with the online network.
    #[arg(long, default_value_t = 0)]
    pub target_update_every: u64,
    /// Double DQN: the target's next pixel is the online network's argmax,
    /// valued by the target network (needs --target-update-every).
    #[arg(long, default_value_t = false)]
    #[serde(default)]
    pub double_q: bool,
    /// Large-margin loss on demonstrations (DQfD): the demonstrated pixel
    /// must beat every other pixel of its heatmap by this; 0 adds nothing.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub demo_margin: f32,
    /// Pixels within this distance (metres on the table) of a demonstrated
    /// one are exempt from the margin; 0 exempts that pixel alone.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub demo_margin_radius: f32,
    /// The policy evaluated and saved is an exponential moving average of
    /// the online network's weights with this decay; 0 is the online network.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub policy_average: f32,
    /// Counterfactual experience: store each transition for every RM state (CRM).
    #[arg(long, default_value_t = false)]
    pub counterfactual: bool,
}

/// When the run evaluates and saves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = EVAL)]
pub struct EvalConfig {
    /// Evaluate every this many episodes (and at the end).
    #[arg(long, default_value_t = 25)]
    pub eval_every: u64,
    /// Greedy evaluation episodes per data point, on held-out test seeds.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: u64,
    /// Save a checkpoint every this many episodes (and at the end).
    #[arg(long, default_value_t = 50)]
    pub checkpoint_every: u64,
}

impl TrainConfig {
    /// This config changed by `f` (tests: a field or two off the defaults).
    #[cfg(test)]
    pub fn with(mut self, f: impl FnOnce(&mut Self)) -> Self {
        f(&mut self);
        self
    }

    /// The learning rate of batch update `step` (0-based): rising linearly
    /// to [`Self::lr`] over [`Self::lr_warmup`] updates, then [`Self::lr`],
    /// or with [`Self::lr_final`] falling linearly to it at the last of
    /// [`Self::batch_steps`].
    pub fn lr_at(&self, step: u64) -> f64 {
        if step < self.optim.lr_warmup {
            return self.optim.lr * (step + 1) as f64 / self.optim.lr_warmup as f64;
        }
        let Some(last) = self.optim.lr_final else { return self.optim.lr };
        let span = self.optim.batch_steps.saturating_sub(self.optim.lr_warmup + 1).max(1);
        let done = ((step - self.optim.lr_warmup) as f64 / span as f64).min(1.0);
        self.optim.lr + (last - self.optim.lr) * done
    }

    /// Every field at its command-line default, for `task`: what a
    /// `config.json` written before a field existed means by its absence.
    pub fn defaults(task: TaskKind) -> Self {
        #[derive(clap::Parser)]
        struct Defaults {
            #[command(flatten)]
            config: TrainConfig,
        }
        let task = task.to_string();
        <Defaults as clap::Parser>::try_parse_from(["trainer", "--task", task.as_str()])
            .expect("every field of TrainConfig should have a default but the task")
            .config
    }

    /// How ε-greedy explores.
    pub fn exploration(&self) -> Exploration {
        Exploration { epsilon: self.explore.epsilon, occupied: self.explore.explore_occupied }
    }

    pub fn resolution(&self) -> Resolution {
        self.net.resolution.unwrap_or(self.net.preset.resolution())
    }

    /// The network of each heatmap for `in_channels` inputs.
    pub fn fcn(&self, in_channels: usize) -> dqrm_shared::net::FcnConfig {
        let fcn = self.net.preset.fcn(in_channels, self.resolution());
        let fcn = fcn.overridden(self.net.base, self.net.blocks, self.net.skips, self.net.stride);
        let context = if self.net.stage_context { fcn.constant_channels() } else { 0 };
        fcn.with_stem(self.net.stem).with_leaky_relu(self.net.leaky_relu).with_context(context)
    }

    /// The paper gives DQN the held-block channel in kitting only.
    pub fn held_channel(&self) -> bool {
        self.setup.task == TaskKind::Kitting
    }

    /// Checks values a user can get wrong, with what to do instead.
    pub fn validate(&self) -> Result<(), String> {
        let check = |ok: bool, msg: &str| if ok { Ok(()) } else { Err(msg.to_string()) };
        check((0.0..=1.0).contains(&self.explore.epsilon), "--epsilon must be in [0, 1]")?;
        check((0.0..=1.0).contains(&self.explore.explore_occupied), "--explore-occupied must be in [0, 1]")?;
        check(self.loss.gamma > 0.0 && self.loss.gamma <= 1.0, "--gamma must be in (0, 1]")?;
        check(self.loss.demo_margin >= 0.0 && self.loss.demo_margin.is_finite(), "--demo-margin must be 0 or more")?;
        check(
            self.loss.demo_margin_radius >= 0.0 && self.loss.demo_margin_radius.is_finite(),
            "--demo-margin-radius must be 0 or more (metres; e.g. 0.0075)",
        )?;
        check(
            (0.0..1.0).contains(&self.loss.policy_average),
            "--policy-average must be in [0, 1): 0 is off, 0.95 averages over about 20 batch updates",
        )?;
        check(
            !self.loss.double_q || self.loss.target_update_every > 0,
            "--double-q needs a target network to value the online network's choice: add --target-update-every N (e.g. 20)",
        )?;
        check(self.optim.lr > 0.0 && self.optim.lr.is_finite(), "--lr must be positive")?;
        check(
            self.optim.lr_final.is_none_or(|f| f > 0.0 && f.is_finite()),
            "--lr-final must be positive (the learning rate at the last batch update, e.g. 1e-4)",
        )?;
        check(self.optim.batch_size >= 2, "--batch-size must be at least 2")?;
        check(self.net.stem != Some(0), "--stem must be at least 1 (units of the first layer)")?;
        check(
            self.net.leaky_relu.is_none_or(|a| a > 0.0 && a < 1.0),
            "--leaky-relu must lie strictly between 0 and 1 (the slope below zero, e.g. 0.1)",
        )?;
        check(
            !self.net.stage_context || self.held_channel() || self.setup.variant.sees_rm_state(),
            "--stage-context reads the held-block channel and the RM one-hot, and this task and variant have neither: \
             drop it, or use --variant dqrm or dqn_as",
        )?;
        check(self.optim.train_every >= 1, "--train-every must be at least 1")?;
        check(self.optim.demo_buffer >= 1 && self.optim.explore_buffer >= 1, "buffer capacities must be at least 1")?;
        check(
            self.eval.eval_every >= 1 && self.eval.eval_episodes >= 1,
            "--eval-every and --eval-episodes must be at least 1",
        )?;
        check(self.eval.checkpoint_every >= 1, "--checkpoint-every must be at least 1")?;
        check(
            self.setup.demos >= 1 || !self.setup.demos_from.is_empty(),
            "an RM needs demonstrations: --demos 1 or more (--buffer-demos 0 keeps them out of the buffer)",
        )?;
        match (self.setup.labels, &self.setup.classifier) {
            (Labels::Learned, None) => {
                return Err("--labels learned needs --classifier DIR (made by `trainer classify`)".into())
            }
            (Labels::Simulator, Some(_)) => return Err("--classifier is read only with --labels learned".into()),
            _ => {}
        }
        let res = self.resolution();
        self.fcn(1).check_input(res.width, res.height)
    }
}

/// `--order fixed|arbitrary`.
pub fn parse_order(s: &str) -> Result<OracleOrder, String> {
    match s {
        "fixed" => Ok(OracleOrder::Fixed),
        "arbitrary" => Ok(OracleOrder::Arbitrary),
        _ => Err(format!("unknown order {s:?}; use fixed or arbitrary")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_context_needs_a_channel_that_is_the_same_at_every_pixel() {
        let with = |task, variant| {
            TrainConfig::defaults(task).with(|c| (c.net.stage_context, c.setup.variant) = (true, variant))
        };
        assert!(with(TaskKind::Stack, RewardScheme::Dqrm).validate().is_ok(), "the RM one-hot");
        assert!(with(TaskKind::Kitting, RewardScheme::DqnRs).validate().is_ok(), "the held-block channel");
        let err = with(TaskKind::Stack, RewardScheme::DqnRs).validate().expect_err("neither");
        assert!(err.contains("--stage-context") && err.contains("--variant dqrm"), "{err}");
        // The network reads them all: 1 + 7 in kitting DQRM (3 + 8 inputs).
        assert_eq!(with(TaskKind::Kitting, RewardScheme::Dqrm).fcn(11).context, 8);
        assert_eq!(TrainConfig::defaults(TaskKind::Kitting).fcn(11).context, 0, "off by default");
    }

    #[test]
    fn the_learning_rate_warms_up_then_holds_or_falls_to_its_floor() {
        let config = TrainConfig::defaults(TaskKind::Stack).with(|c| {
            (c.optim.lr, c.optim.lr_warmup, c.optim.batch_steps) = (1e-3, 10, 111);
        });
        let rates = |c: &TrainConfig| [0, 4, 9, 10, 60, 110, 500].map(|s| c.lr_at(s));
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(a, b)| (a - b).abs() < 1e-12);
        let held = rates(&config);
        assert!(close(&held, &[1e-4, 5e-4, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3]), "{held:?}");
        let annealed = rates(&config.clone().with(|c| c.optim.lr_final = Some(1e-4)));
        assert!(close(&annealed, &[1e-4, 5e-4, 1e-3, 1e-3, 5.5e-4, 1e-4, 1e-4]), "{annealed:?}");
        let no_warmup = config.clone().with(|c| (c.optim.lr_warmup, c.optim.lr_final) = (0, Some(1e-4)));
        assert!(close(&[no_warmup.lr_at(0), no_warmup.lr_at(110)], &[1e-3, 1e-4]));
        let bad = config.with(|c| c.optim.lr_final = Some(0.0));
        assert!(bad.validate().expect_err("a zero floor").contains("--lr-final"));
    }
}
