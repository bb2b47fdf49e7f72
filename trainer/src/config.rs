//! Every hyper-parameter of a training run: one documented, defaulted field
//! each, printed at the start of a run and saved with it (`config.json`).

use std::path::PathBuf;

use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{PlaceAnchor, PAPER_HORIZON};
use dqrm_shared::net::NetPreset;
use dqrm_shared::rm::{RewardScheme, PAPER_GAMMA};
use dqrm_shared::task::{OracleOrder, TaskKind};
use serde::{Deserialize, Serialize};

use crate::train::agent::Exploration;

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

/// A training run's configuration. Where the paper is silent the choice is
/// stated on the field.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Task: stack or kitting.
    #[arg(long)]
    pub task: TaskKind,
    /// Agent: dqn, dqn-as, dqn-rs or dqrm (the paper's four).
    #[arg(long, default_value = "dqrm")]
    pub variant: RewardScheme,
    /// Seed of everything: network init, exploration, scenes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Oracle demonstrations to generate (ignored with --demos-from).
    #[arg(long, default_value_t = 10)]
    pub demos: usize,
    /// Demonstration files (JSON Lines) to use instead of the oracle's, or
    /// folders of them (e.g. the lab server's demos/, read when the run
    /// starts); they must be at the training resolution. The RM is built
    /// from them too.
    #[arg(long, num_args = 1..)]
    #[serde(default)]
    pub demos_from: Vec<PathBuf>,
    /// How many of the demonstrations (the first ones) fill the
    /// demonstration buffer (default: all). The RM is built from all of
    /// them either way, so 0 trains without demonstrations on the RM they
    /// make: the paper's demonstrations figure varies this (0, 10, 100).
    #[arg(long)]
    #[serde(default)]
    pub buffer_demos: Option<usize>,
    /// Block order of the oracle's demonstrations (the paper: fixed).
    #[arg(long, default_value = "fixed", value_parser = parse_order)]
    pub demo_order: OracleOrder,
    /// Network preset: cpu (base 8, 1 block, 64×32) or paper (ResNet43_8s, 320×160).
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
    /// U-Net skips in the networks, true or false (default: the preset's).
    #[arg(long)]
    #[serde(default)]
    pub skips: Option<bool>,
    /// Pixels per side of one position of the networks' grid: 1, 2 or 4
    /// (default: the preset's at the resolution; the CPU preset's is 1 at
    /// 64×32, 2 at 160×80 and 4 at 320×160, the paper's always 1). Patches
    /// are folded into channels and the heatmaps unfolded back, so they
    /// keep every pixel.
    #[arg(long)]
    #[serde(default)]
    pub stride: Option<usize>,
    /// Units of the networks' first layer (default: the base width). At
    /// stride 4 that layer embeds each 4×4 patch of every channel, the RM
    /// one-hot included; with the CPU preset's 8, a kitting run at 320×160
    /// had all 8 dead in two of its RM states (`trainer dormant`).
    #[arg(long)]
    #[serde(default)]
    pub stem: Option<usize>,
    /// Leaky ReLUs with this slope below zero in every network, e.g. 0.1
    /// (default: the paper's ReLUs). A kitting network at 320×160 starts
    /// with a quarter of its units dead in each RM state, and the dead
    /// ones never come back (`trainer dormant`, docs/RESULTS.md).
    #[arg(long, value_name = "SLOPE")]
    #[serde(default)]
    pub leaky_relu: Option<f32>,
    /// Every stage of the networks also reads the held-block channel and
    /// the RM one-hot, as a learned bias on its input (default: off, the
    /// paper's network, which reads them in its first layer alone). At
    /// 320×160 a kitting network drew the same pick map in two RM states
    /// whose right picks differ (docs/RESULTS.md).
    #[arg(long)]
    #[serde(default)]
    pub stage_context: bool,
    /// Camera and network resolution (default: the preset's).
    #[arg(long)]
    pub resolution: Option<Resolution>,
    /// What a place's pixel puts there: `cup` (the paper) or `block`, the
    /// held block's centre (the cup comes down shifted by where on the
    /// block it took hold). The camera never sees a held block, so with
    /// `cup` an off-centre grasp moves every place after it by an offset
    /// the networks cannot see (docs/RESULTS.md, "Why kitting fails at
    /// 320×160").
    #[arg(long, default_value_t = PlaceAnchor::Cup)]
    #[serde(default)]
    pub place: PlaceAnchor,
    /// Episode horizon (the paper: 8).
    #[arg(long, default_value_t = PAPER_HORIZON)]
    pub horizon: u32,
    /// ε of ε-greedy exploration (the paper: 0.3). A random action is a
    /// uniformly drawn primitive at a uniformly drawn pixel.
    #[arg(long, default_value_t = 0.3)]
    pub epsilon: f32,
    /// The share of ε's random actions whose pixel is drawn among the
    /// pixels where the heightmap shows something above the table (the
    /// blocks, the kitting container and its plates: what a real robot's
    /// depth camera shows too), the rest uniformly over the image. 0
    /// (default; the paper) draws every random pixel uniformly. A block
    /// covers about 1.3% of the pixels, so once a greedy pick misses,
    /// uniform exploration almost never picks one, and the exploration
    /// buffer fills with picks of nothing (docs/RESULTS.md, "Kitting at
    /// 160×80").
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub explore_occupied: f32,
    /// Discount γ of targets and potentials (the paper: 0.7).
    #[arg(long, default_value_t = PAPER_GAMMA)]
    pub gamma: f32,
    /// Adam learning rate. The paper's 1e-5 is for ResNet43 at 320×160;
    /// the CPU preset's default was chosen by measurement (docs/RESULTS.md,
    /// "Learning that holds": 3e-3 until 2026-12-17, then 1e-3 with a
    /// warm-up, which held its success on more seeds).
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Batch updates over which the learning rate rises linearly from
    /// `lr / warmup` to `lr`; 0 (the paper, and this trainer before
    /// 2026-12-17) starts at `lr`. Adam's first steps move every weight by
    /// about `lr` whatever the gradient's size.
    #[arg(long, default_value_t = 10)]
    #[serde(default)]
    pub lr_warmup: u64,
    /// The learning rate at the last batch update: after the warm-up it
    /// falls linearly from `lr` to this over the rest of `--batch-steps`
    /// (CleanRL's `anneal_lr`, to a floor), e.g. 1e-4. None (default; the
    /// paper) keeps `lr` to the end. The schedule is a function of the
    /// batch step and the budget, so a resumed run follows it on; a resume
    /// with a longer `--batch-steps` stretches what is left of it.
    #[arg(long, value_name = "LR")]
    #[serde(default)]
    pub lr_final: Option<f64>,
    /// Batch size (the paper: 64), half from each buffer.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// One batch update every this many exploration steps (the paper: 8).
    #[arg(long, default_value_t = 8)]
    pub train_every: u64,
    /// Capacity of the demonstration buffer (the paper: 1000).
    #[arg(long, default_value_t = 1000)]
    pub demo_buffer: usize,
    /// Capacity of the exploration buffer (the paper: 1000).
    #[arg(long, default_value_t = 1000)]
    pub explore_buffer: usize,
    /// Training budget in batch updates (counted, never wall clock).
    #[arg(long, default_value_t = 300)]
    pub batch_steps: u64,
    /// Evaluate every this many episodes (and at the end).
    #[arg(long, default_value_t = 25)]
    pub eval_every: u64,
    /// Greedy evaluation episodes per data point, on held-out test seeds.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: u64,
    /// Save a checkpoint every this many episodes (and at the end).
    #[arg(long, default_value_t = 50)]
    pub checkpoint_every: u64,
    /// Copy the online network into a target network every this many batch
    /// updates; 0 (default; the paper is silent) computes targets with the
    /// online network.
    #[arg(long, default_value_t = 0)]
    pub target_update_every: u64,
    /// Q of every pixel in a fresh network: the output layer's bias (its
    /// weights start at zero), which, when not 0, stays fixed there (not
    /// trained). The paper is silent; before 2026-12-17 it was 0 and
    /// trained. Under the shaping Q* = 0 for optimal actions, so at 0 every
    /// untried pixel ties with the optimum and a greedy policy that had
    /// learned drifts onto untried pixels (image edges, empty table); below
    /// 0 only what training raised wins (docs/RESULTS.md, "Learning that
    /// holds").
    #[arg(long, default_value_t = -0.1, allow_negative_numbers = true)]
    #[serde(default)]
    pub initial_q: f32,
    /// δ of the Huber loss.
    #[arg(long, default_value_t = 1.0)]
    pub huber_delta: f32,
    /// Large-margin loss on demonstrations (DQfD, Hester et al. 2018): for
    /// each demonstration in a batch, `max over the pixels of its
    /// primitive's heatmap of (Q + margin, 0 at the demonstrated pixel) −
    /// Q(demonstrated pixel)` is added to the loss, so the demonstrated
    /// pixel must beat every other one by `margin`. 0 (default; the paper)
    /// adds nothing. Kitting's failures come from picks a few pixels off the
    /// block's centre (docs/RESULTS.md).
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub demo_margin: f32,
    /// With `--demo-margin`: pixels within this distance (metres on the
    /// table, between pixel centres) of the demonstrated one are exempt
    /// from the margin, as the same pick or place. 0 (default) exempts the
    /// demonstrated pixel alone: DQfD's loss. Below one pixel (7.8 mm at
    /// 64×32) it changes nothing. At 320×160 a pixel is 1.6 mm, and no
    /// smooth heatmap puts its neighbour `margin` below it: the kitting
    /// runs' loss stayed at the margin for 1,000 batch steps while the
    /// 64×32 runs' fell 50-fold (docs/RESULTS.md).
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub demo_margin_radius: f32,
    /// Weight averaging of the policy (Nikishin et al. 2018): the policy
    /// that is evaluated and saved in checkpoints is an exponential moving
    /// average of the online network's weights, `average ← decay·average +
    /// (1 − decay)·online` after every batch update, while exploration and
    /// the TD targets use the online network. 0 (default; the paper)
    /// evaluates and saves the online network itself. The online network is
    /// saved beside it (`online.bpk`) for resumes.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub policy_average: f32,
    /// Double DQN (van Hasselt et al. 2016): the TD target's next pixel is
    /// the online network's argmax, valued by the target network, instead
    /// of the target network's own max over some 20,000 pixels, which its
    /// noise biases upwards. Needs a target network
    /// (`--target-update-every`). Off by default (the paper).
    #[arg(long, default_value_t = false)]
    #[serde(default)]
    pub double_q: bool,
    /// Counterfactual experience: store each transition for every RM state
    /// (QRM/CRM); off by default, an ablation.
    #[arg(long, default_value_t = false)]
    pub counterfactual: bool,
    /// Mask invalid primitives (pick while holding, place with nothing held)
    /// in greedy and random actions and in the TD targets' max, true or
    /// false. The paper does not (false); a suction gripper knows whether it
    /// holds something, and unmasked policies that had learned fell into
    /// loops of invalid primitives (docs/RESULTS.md, "Learning that holds").
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub mask_invalid: bool,
    /// Where the agent's abstract states (its RM state and the rewards of
    /// the shaping) come from: `simulator` (the paper: the simulator's
    /// propositions) or `learned` (a classifier of the camera image and the
    /// held-block sensor, `--classifier`, made by `trainer classify`). The
    /// RM is built from the demonstrations' recorded labels, and success
    /// and episode ends are the simulator's, either way.
    #[arg(long, value_enum, default_value_t = Labels::Simulator)]
    #[serde(default)]
    pub labels: Labels,
    /// The classifier folder `--labels learned` reads.
    #[arg(long)]
    #[serde(default)]
    pub classifier: Option<PathBuf>,
    /// Device: flex (pure-Rust CPU) or wgpu (GPU, needs `--features gpu`).
    #[arg(long, default_value = "flex")]
    pub device: String,
}

impl TrainConfig {
    /// The learning rate of batch update `step` (0-based): rising linearly
    /// to [`Self::lr`] over [`Self::lr_warmup`] updates, then [`Self::lr`],
    /// or with [`Self::lr_final`] falling linearly to it at the last of
    /// [`Self::batch_steps`].
    pub fn lr_at(&self, step: u64) -> f64 {
        if step < self.lr_warmup {
            return self.lr * (step + 1) as f64 / self.lr_warmup as f64;
        }
        let Some(last) = self.lr_final else { return self.lr };
        let span = self.batch_steps.saturating_sub(self.lr_warmup + 1).max(1);
        let done = ((step - self.lr_warmup) as f64 / span as f64).min(1.0);
        self.lr + (last - self.lr) * done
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
        Exploration { epsilon: self.epsilon, occupied: self.explore_occupied }
    }

    pub fn resolution(&self) -> Resolution {
        self.resolution.unwrap_or(self.preset.resolution())
    }

    /// The network of each heatmap for `in_channels` inputs.
    pub fn fcn(&self, in_channels: usize) -> dqrm_shared::net::FcnConfig {
        let fcn = self.preset.fcn(in_channels, self.resolution());
        let fcn = fcn.overridden(self.base, self.blocks, self.skips, self.stride);
        let context = if self.stage_context { fcn.constant_channels() } else { 0 };
        fcn.with_stem(self.stem).with_leaky_relu(self.leaky_relu).with_context(context)
    }

    /// The paper gives DQN the held-block channel in kitting only.
    pub fn held_channel(&self) -> bool {
        self.task == TaskKind::Kitting
    }

    /// Checks values a user can get wrong, with what to do instead.
    pub fn validate(&self) -> Result<(), String> {
        let check = |ok: bool, msg: &str| if ok { Ok(()) } else { Err(msg.to_string()) };
        check((0.0..=1.0).contains(&self.epsilon), "--epsilon must be in [0, 1]")?;
        check((0.0..=1.0).contains(&self.explore_occupied), "--explore-occupied must be in [0, 1]")?;
        check(self.gamma > 0.0 && self.gamma <= 1.0, "--gamma must be in (0, 1]")?;
        check(self.demo_margin >= 0.0 && self.demo_margin.is_finite(), "--demo-margin must be 0 or more")?;
        check(
            self.demo_margin_radius >= 0.0 && self.demo_margin_radius.is_finite(),
            "--demo-margin-radius must be 0 or more (metres; e.g. 0.0075)",
        )?;
        check(
            (0.0..1.0).contains(&self.policy_average),
            "--policy-average must be in [0, 1): 0 is off, 0.95 averages over about 20 batch updates",
        )?;
        check(
            !self.double_q || self.target_update_every > 0,
            "--double-q needs a target network to value the online network's choice: add --target-update-every N (e.g. 20)",
        )?;
        check(self.lr > 0.0 && self.lr.is_finite(), "--lr must be positive")?;
        check(
            self.lr_final.is_none_or(|f| f > 0.0 && f.is_finite()),
            "--lr-final must be positive (the learning rate at the last batch update, e.g. 1e-4)",
        )?;
        check(self.batch_size >= 2, "--batch-size must be at least 2")?;
        check(self.stem != Some(0), "--stem must be at least 1 (units of the first layer)")?;
        check(
            self.leaky_relu.is_none_or(|a| a > 0.0 && a < 1.0),
            "--leaky-relu must lie strictly between 0 and 1 (the slope below zero, e.g. 0.1)",
        )?;
        check(
            !self.stage_context || self.held_channel() || self.variant.sees_rm_state(),
            "--stage-context reads the held-block channel and the RM one-hot, and this task and variant have neither: \
             drop it, or use --variant dqrm or dqn_as",
        )?;
        check(self.train_every >= 1, "--train-every must be at least 1")?;
        check(self.demo_buffer >= 1 && self.explore_buffer >= 1, "buffer capacities must be at least 1")?;
        check(self.eval_every >= 1 && self.eval_episodes >= 1, "--eval-every and --eval-episodes must be at least 1")?;
        check(self.checkpoint_every >= 1, "--checkpoint-every must be at least 1")?;
        check(
            self.demos >= 1 || !self.demos_from.is_empty(),
            "an RM needs demonstrations: --demos 1 or more (--buffer-demos 0 keeps them out of the buffer)",
        )?;
        match (self.labels, &self.classifier) {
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
        let with = |task, variant| TrainConfig { stage_context: true, variant, ..TrainConfig::defaults(task) };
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
        let config =
            TrainConfig { lr: 1e-3, lr_warmup: 10, batch_steps: 111, ..TrainConfig::defaults(TaskKind::Stack) };
        let rates = |c: &TrainConfig| [0, 4, 9, 10, 60, 110, 500].map(|s| c.lr_at(s));
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(a, b)| (a - b).abs() < 1e-12);
        let held = rates(&config);
        assert!(close(&held, &[1e-4, 5e-4, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3]), "{held:?}");
        let annealed = rates(&TrainConfig { lr_final: Some(1e-4), ..config.clone() });
        assert!(close(&annealed, &[1e-4, 5e-4, 1e-3, 1e-3, 5.5e-4, 1e-4, 1e-4]), "{annealed:?}");
        let no_warmup = TrainConfig { lr_warmup: 0, lr_final: Some(1e-4), ..config.clone() };
        assert!(close(&[no_warmup.lr_at(0), no_warmup.lr_at(110)], &[1e-3, 1e-4]));
        let bad = TrainConfig { lr_final: Some(0.0), ..config };
        assert!(bad.validate().expect_err("a zero floor").contains("--lr-final"));
    }
}
