//! The lab's state, plain and testable natively: the timeline on screen
//! (a person's live scene or a replayed episode), the loaded policy and its
//! heatmaps for the current state, the person's demonstrations and the RM
//! built from them, the camera, and the arm's animation.

use dqrm_shared::api::DemoUpload;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Action, Env, EnvConfig};
use dqrm_shared::episode::{Episode, Source};
use dqrm_shared::net::checkpoint::CheckpointMeta;
use dqrm_shared::net::{encode_state, Heatmaps};
use dqrm_shared::render::RenderBox;
use dqrm_shared::rm::{RewardMachine, RmState, PAPER_GAMMA};
use dqrm_shared::task::TaskKind;

use crate::scene::{self, ArmPose};
use crate::share::SharedState;
use crate::timeline::{Timeline, TimelineError};
use crate::view::{OrbitCamera, Preset};

/// Playback speed of the arm: trajectories are timed at the tool's real
/// 0.5 m/s; the page plays them faster.
pub const PLAYBACK_SPEED: f32 = 3.0;

/// A trained policy loaded from a run's checkpoint.
pub struct Policy {
    pub run: String,
    pub checkpoint: String,
    pub meta: CheckpointMeta,
    pub rm: RewardMachine,
    pub mask_invalid: bool,
}

impl Policy {
    /// Why the policy cannot act in `config`'s scenes, if it cannot.
    pub fn mismatch(&self, config: EnvConfig) -> Option<String> {
        let (task, res) = (self.meta.task, self.meta.input.resolution);
        (config.task != task || config.resolution != res).then(|| {
            format!(
                "the checkpoint was trained on {task} at {res}; the scene is {} at {}",
                config.task, config.resolution
            )
        })
    }

    pub fn rm_state(&self, env: &Env) -> RmState {
        self.rm.state_of(env.features())
    }

    /// The network input for `env`'s current state.
    pub fn input(&self, env: &Env) -> Result<Vec<f32>, String> {
        if let Some(why) = self.mismatch(*env.config()) {
            return Err(why);
        }
        let (rgb, held) = (&env.frame().rgb, env.held_colour());
        Ok(encode_state(&self.meta.input, self.meta.scheme, &self.rm, rgb, held, self.rm_state(env)))
    }

    /// The greedy action in `heatmaps` of a state of `env`.
    pub fn greedy(&self, heatmaps: &Heatmaps, env: &Env) -> (Action, f32) {
        heatmaps.greedy_masked(self.mask_invalid, env.world().held().is_some())
    }
}

/// Where the timeline came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Mode {
    /// A scene the person acts in (by clicks or the greedy policy).
    Live,
    /// Episode `index` of `file` in `run`'s evaluation episodes (or `run`
    /// empty for the demonstrations folder).
    Replay { run: String, file: String, index: usize },
}

/// The heatmaps of one state.
#[derive(Clone, Debug, PartialEq)]
pub struct HeatState {
    /// The state they belong to ([`Timeline::state_hash`] and the RM state).
    pub key: String,
    pub heatmaps: Heatmaps,
    /// Inference time in the worker, milliseconds.
    pub ms: f64,
}

/// The arm moving through step `step` (from state `step - 1` to `step`).
pub struct Animation {
    pub step: usize,
    pub started_ms: f64,
    before: Env,
    after: Env,
}

/// The whole page's state.
pub struct App {
    pub timeline: Timeline,
    pub mode: Mode,
    pub policy: Option<Policy>,
    pub heat: Option<HeatState>,
    /// Demonstrations the person made (uploaded or not yet).
    pub demos: Vec<Episode>,
    pub camera: OrbitCamera,
    pub animation: Option<Animation>,
    pub playing: bool,
}

impl App {
    pub fn new(task: TaskKind, resolution: Resolution, seed: u64) -> Self {
        Self {
            timeline: Timeline::new(EnvConfig::paper(task).with_resolution(resolution), seed),
            mode: Mode::Live,
            policy: None,
            heat: None,
            demos: vec![],
            camera: OrbitCamera::preset(Preset::Front),
            animation: None,
            playing: false,
        }
    }

    /// A fresh live scene.
    pub fn go_live(&mut self, task: TaskKind, resolution: Resolution, seed: u64) {
        self.timeline = Timeline::new(EnvConfig::paper(task).with_resolution(resolution), seed);
        self.mode = Mode::Live;
        self.animation = None;
        self.playing = false;
    }

    /// A shared link's state, replayed live.
    pub fn open_shared(&mut self, shared: &SharedState) -> Result<(), TimelineError> {
        self.go_live(shared.task, shared.resolution, shared.seed);
        for &a in &shared.actions {
            self.timeline.act(a)?;
        }
        Ok(())
    }

    pub fn share(&self) -> SharedState {
        let config = self.timeline.config();
        SharedState {
            task: config.task,
            seed: self.timeline.seed(),
            resolution: config.resolution,
            actions: self.timeline.actions(),
        }
    }

    /// Replays `episode` (cursor at the start).
    pub fn open_replay(&mut self, mode: Mode, episode: &Episode) -> Result<(), TimelineError> {
        self.timeline = Timeline::from_episode(episode)?;
        self.mode = mode;
        self.animation = None;
        self.playing = false;
        Ok(())
    }

    pub fn is_live(&self) -> bool {
        self.mode == Mode::Live
    }

    /// Acts at the cursor and animates the step. Replays are read-only.
    pub fn act(&mut self, action: Action, now_ms: f64) -> Result<(), String> {
        if !self.is_live() {
            return Err("this is a replay: press 'live scene' to act".into());
        }
        self.timeline.act(action).map_err(|e| e.to_string())?;
        self.animate(self.timeline.cursor(), now_ms);
        Ok(())
    }

    /// A click on the camera image at pixel `(u, v)`: pick or place.
    pub fn click(&mut self, u: u32, v: u32, now_ms: f64) -> Result<(), String> {
        self.act(self.timeline.click_action(u, v), now_ms)
    }

    /// Moves the cursor to `k`, animating when it advances by one.
    pub fn seek(&mut self, k: usize, now_ms: f64) -> Result<(), String> {
        let from = self.timeline.cursor();
        self.timeline.seek(k).map_err(|e| e.to_string())?;
        self.animation = None;
        if self.timeline.cursor() == from + 1 {
            self.animate(self.timeline.cursor(), now_ms);
        }
        Ok(())
    }

    pub fn undo(&mut self) -> Result<bool, String> {
        self.animation = None;
        if !self.is_live() {
            return Err("this is a replay: press 'live scene' to edit".into());
        }
        self.timeline.undo().map_err(|e| e.to_string())
    }

    fn animate(&mut self, step: usize, now_ms: f64) {
        let envs = self.timeline.env_at(step - 1).and_then(|b| Ok((b, self.timeline.env_at(step)?)));
        self.animation = envs.ok().map(|(before, after)| Animation { step, started_ms: now_ms, before, after });
    }

    /// Whether the arm is still moving at `now_ms`.
    pub fn animating(&self, now_ms: f64) -> bool {
        self.animation.as_ref().is_some_and(|a| {
            let tr = &self.timeline.steps()[a.step - 1].info.trajectory;
            elapsed_s(a, now_ms) < scene::duration(tr)
        })
    }

    /// The boxes to draw at `now_ms`.
    pub fn boxes(&self, now_ms: f64) -> Vec<RenderBox> {
        match &self.animation {
            Some(a) if self.animating(now_ms) => {
                let tr = &self.timeline.steps()[a.step - 1].info.trajectory;
                scene::step_boxes(&a.before, &a.after, tr, elapsed_s(a, now_ms))
            }
            _ => scene::scene_boxes(self.timeline.env(), ArmPose::home(self.timeline.env())),
        }
    }

    /// The tool tip now (the follow camera's target).
    pub fn tool_tip(&self, now_ms: f64) -> [f32; 3] {
        let pose = match &self.animation {
            Some(a) if self.animating(now_ms) => {
                let tr = &self.timeline.steps()[a.step - 1].info.trajectory;
                scene::pose_at(tr, elapsed_s(a, now_ms))
            }
            _ => None,
        };
        let pose = pose.unwrap_or_else(|| ArmPose::home(self.timeline.env()));
        let tip = dqrm_shared::arm::forward(&pose.q.map(f64::from)).0;
        [tip.x as f32, tip.y as f32, tip.z as f32]
    }

    /// The key heatmaps of the current state are stored under.
    pub fn heat_key(&self) -> String {
        format!("{}@{}", self.timeline.state_hash(), self.timeline.cursor())
    }

    /// The heatmaps, if they belong to the current state.
    pub fn current_heat(&self) -> Option<&HeatState> {
        self.heat.as_ref().filter(|h| h.key == self.heat_key())
    }

    /// The policy's greedy action here, once its heatmaps are in (none
    /// once the episode is over).
    pub fn greedy(&self) -> Option<(Action, f32)> {
        if self.timeline.env().is_done() {
            return None;
        }
        let (policy, heat) = (self.policy.as_ref()?, self.current_heat()?);
        Some(policy.greedy(&heat.heatmaps, self.timeline.env()))
    }

    /// The demonstration to upload: the live scene once it reached the goal.
    pub fn upload(&self) -> Option<DemoUpload> {
        let env = self.timeline.env();
        (self.is_live() && env.is_goal()).then(|| {
            let config = self.timeline.config();
            DemoUpload {
                task: config.task,
                seed: self.timeline.seed(),
                resolution: config.resolution,
                horizon: config.horizon,
                actions: self.timeline.actions(),
            }
        })
    }

    /// Records the live scene as one of the person's demonstrations.
    pub fn keep_demo(&mut self) -> Result<(), String> {
        let episode = self.timeline.episode(Source::Human).map_err(|e| e.to_string())?;
        self.add_demo(episode);
        Ok(())
    }

    /// Adds a demonstration unless the same one (seed and final state) is
    /// already there.
    pub fn add_demo(&mut self, episode: Episode) {
        if !self.demos.iter().any(|d| d.final_state_hash == episode.final_state_hash && d.seed == episode.seed) {
            self.demos.push(episode);
        }
    }

    /// The RM built from the person's demonstrations of the current task.
    pub fn demo_rm(&self) -> Option<RewardMachine> {
        let task = self.timeline.config().task;
        let demos: Vec<_> = self.demos.iter().filter(|d| d.task == task).map(Episode::abstract_demo).collect();
        (!demos.is_empty()).then(|| RewardMachine::from_demonstrations(task, PAPER_GAMMA, &demos))
    }

    /// The RM to show and the current state in it: the person's own when
    /// they have demonstrations of this task, else the policy's.
    pub fn rm_view(&self) -> Option<(RewardMachine, RmState, &'static str)> {
        let features = self.timeline.env().features();
        if let Some(rm) = self.demo_rm() {
            let u = rm.state_of(features);
            return Some((rm, u, "built from your demonstrations"));
        }
        let policy = self.policy.as_ref().filter(|p| p.meta.task == self.timeline.config().task)?;
        Some((policy.rm.clone(), policy.rm.state_of(features), "the policy's reward machine"))
    }
}

fn elapsed_s(a: &Animation, now_ms: f64) -> f32 {
    ((now_ms - a.started_ms) / 1000.0) as f32 * PLAYBACK_SPEED
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timeline::tests::oracle_episode as oracle;

    #[test]
    fn a_demonstration_by_clicks_is_uploadable_and_builds_an_rm() {
        let episode = oracle(1);
        let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 1);
        assert!(app.upload().is_none() && app.rm_view().is_none());
        for a in episode.actions() {
            app.click(a.u, a.v, 0.0).expect("click");
            assert!(app.animating(1.0), "each step animates the arm");
        }
        assert!(!app.animating(1e9));
        let upload = app.upload().expect("the goal was reached");
        assert_eq!(upload.actions, episode.actions().collect::<Vec<_>>());
        let recorded = dqrm_shared::demo::record(&upload, Default::default()).expect("the server would accept it");
        assert_eq!(recorded.final_state_hash, episode.final_state_hash);
        app.keep_demo().expect("kept");
        app.keep_demo().expect("kept once");
        assert_eq!(app.demos.len(), 1);
        let (rm, u, _) = app.rm_view().expect("an RM from one demonstration");
        assert_eq!(rm.demonstrations, 1);
        assert!(rm.is_goal(u), "the scene is at the goal");
    }

    #[test]
    fn a_replay_is_read_only_and_a_shared_link_reopens_the_state() {
        let episode = oracle(2);
        let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 0);
        app.open_replay(Mode::Replay { run: "r".into(), file: "f".into(), index: 0 }, &episode).expect("replays");
        assert!(app.click(1, 1, 0.0).is_err());
        app.seek(usize::MAX, 0.0).expect("seek");
        let link = app.share();
        let mut other = App::new(TaskKind::Kitting, Resolution::SMALL, 9);
        other.open_shared(&link).expect("opens");
        assert_eq!(other.timeline.state_hash(), episode.final_state_hash);
        assert!(other.is_live());
    }

    #[test]
    fn the_scene_draws_the_static_parts_the_blocks_and_the_arm() {
        let app = App::new(TaskKind::Stack, Resolution::SMALL, 3);
        let boxes = app.boxes(0.0);
        let layout = app.timeline.env().world().layout();
        let blocks = app.timeline.env().world().num_blocks();
        assert!(boxes.len() > dqrm_shared::world::static_boxes(layout).len() + blocks + 3);
    }
}
