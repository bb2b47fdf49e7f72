//! The lab's state, plain and testable natively: the timeline on screen
//! (a person's live scene or a replayed episode), the loaded policy and its
//! heatmaps for the current state, the person's demonstrations (and the RM
//! built from them: [`crate::demos`]), what the server lists, the camera,
//! the arm's animation, and playback ([`App::advance`], which the page's
//! frame loop calls between frames).

use dqrm_shared::action::{Action, Primitive};
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::Episode;
use dqrm_shared::net::Heatmaps;
use dqrm_shared::net::PolicySpec;
use dqrm_shared::render::RenderBox;
use dqrm_shared::task::TaskKind;

use crate::catalog::Catalog;
use crate::scene::{self, ArmPose};
use crate::share::SharedState;
use crate::timeline::{Timeline, TimelineError};
use crate::view::{OrbitCamera, Preset};

/// Playback speed of the arm: trajectories are timed at the tool's real
/// 0.5 m/s; the page plays them faster.
pub const PLAYBACK_SPEED: f32 = 3.0;

/// A trained policy loaded from a run's checkpoint (its network lives in
/// the inference worker, under [`LoadedPolicy::key`]).
pub struct LoadedPolicy {
    pub run: String,
    pub checkpoint: String,
    pub spec: PolicySpec,
}

impl LoadedPolicy {
    /// The worker's name for the network: `run/checkpoint`.
    pub fn key(&self) -> String {
        format!("{}/{}", self.run, self.checkpoint)
    }

    /// Why the policy cannot act in `config`'s scenes, if it cannot.
    pub fn mismatch(&self, config: &EnvConfig) -> Option<String> {
        self.spec.mismatch(config)
    }

    /// The network input for `env`'s current state.
    pub fn input(&self, env: &Env) -> Result<Vec<f32>, String> {
        match self.mismatch(env.config()) {
            Some(why) => Err(why),
            None => Ok(self.spec.observe(env)),
        }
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
    /// The page's wait for them (messages both ways and the forward pass).
    pub roundtrip_ms: f64,
}

/// The mouse over one of the heatmaps, at camera pixel `(u, v)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hover {
    pub map: Primitive,
    pub u: u32,
    pub v: u32,
}

/// What [`App::advance`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Advance {
    /// Nothing changed: the arm is still moving, nothing plays, or the
    /// policy's heatmaps are still coming.
    Idle,
    /// The cursor moved a step, the policy acted, or playback reached the end.
    Moved,
    /// The step could not be taken; playback stopped.
    Failed(String),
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
    pub policy: Option<LoadedPolicy>,
    pub heat: Option<HeatState>,
    /// Why there are no heatmaps for the current state, when there cannot be.
    pub heat_note: Option<String>,
    pub hover: Option<Hover>,
    /// Demonstrations the person made (uploaded or not yet).
    pub demos: Vec<Episode>,
    pub camera: OrbitCamera,
    pub animation: Option<Animation>,
    /// The timeline plays forward, a step at a time.
    pub playing: bool,
    /// The greedy policy acts by itself until the episode ends.
    pub autoplay: bool,
    pub catalog: Catalog,
}

impl App {
    pub fn new(task: TaskKind, resolution: Resolution, seed: u64) -> Self {
        Self {
            timeline: Timeline::new(EnvConfig::paper(task).with_resolution(resolution), seed),
            mode: Mode::Live,
            policy: None,
            heat: None,
            heat_note: None,
            hover: None,
            demos: vec![],
            camera: OrbitCamera::preset(Preset::Front),
            animation: None,
            playing: false,
            autoplay: false,
            catalog: Catalog::default(),
        }
    }

    /// A fresh live scene; it places as the loaded policy was trained to
    /// when the policy is for this task and camera (else the paper's cup).
    pub fn go_live(&mut self, task: TaskKind, resolution: Resolution, seed: u64) {
        let mut config = EnvConfig::paper(task).with_resolution(resolution);
        if let Some(p) = &self.policy {
            let theirs = config.with_place(p.spec.place);
            if p.mismatch(&theirs).is_none() {
                config = theirs;
            }
        }
        self.go_live_in(config, seed);
    }

    fn go_live_in(&mut self, config: EnvConfig, seed: u64) {
        self.timeline = Timeline::new(config, seed);
        self.mode = Mode::Live;
        self.stop();
    }

    /// Stops the arm, playback and the policy.
    fn stop(&mut self) {
        self.animation = None;
        self.playing = false;
        self.autoplay = false;
    }

    /// A shared link's state, replayed live.
    pub fn open_shared(&mut self, shared: &SharedState) -> Result<(), TimelineError> {
        let config = EnvConfig::paper(shared.task).with_resolution(shared.resolution).with_place(shared.place);
        self.go_live_in(config, shared.seed);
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
            place: config.place,
            actions: self.timeline.actions(),
        }
    }

    /// Replays `episode` (cursor at the start).
    pub fn open_replay(&mut self, mode: Mode, episode: &Episode) -> Result<(), TimelineError> {
        self.timeline = Timeline::from_episode(episode)?;
        self.mode = mode;
        self.stop();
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
        Some(policy.spec.greedy(&heat.heatmaps, self.timeline.env()))
    }

    /// Takes the policy's greedy action, once the current state's heatmaps
    /// are in.
    pub fn greedy_step(&mut self, now_ms: f64) -> Result<(), String> {
        let Some((action, _)) = self.greedy() else {
            let (config, done) = (self.timeline.config(), self.timeline.env().is_done());
            return Err(match &self.policy {
                None => "load a checkpoint first (Policy: run and checkpoint)".into(),
                Some(p) => p.mismatch(&config).unwrap_or_else(|| {
                    let why = if done { "the episode is over" } else { "the heatmaps are still coming" };
                    why.into()
                }),
            });
        };
        self.act(action, now_ms)
    }

    /// Makes `policy` the page's; a live scene it was not trained on is
    /// replaced by one it knows (its task at its resolution with its place
    /// primitive, same seed).
    pub fn set_policy(&mut self, policy: LoadedPolicy) {
        let replace = policy.mismatch(&self.timeline.config()).is_some() && self.is_live();
        let (scene, seed) = (policy.spec.env_config(), self.timeline.seed());
        self.heat = None;
        self.heat_note = None;
        self.policy = Some(policy);
        if replace {
            self.go_live_in(scene, seed);
        }
    }

    /// Playback between frames: once the arm has stopped, the timeline
    /// plays on a step, or the greedy policy acts in a live scene (once its
    /// heatmaps are in) until the episode ends.
    pub fn advance(&mut self, now_ms: f64) -> Advance {
        if self.animating(now_ms) {
            return Advance::Idle;
        }
        if self.playing {
            let k = self.timeline.cursor();
            if k >= self.timeline.len() {
                self.playing = false;
                return Advance::Moved;
            }
            return match self.seek(k + 1, now_ms) {
                Ok(()) => Advance::Moved,
                Err(e) => {
                    self.playing = false;
                    Advance::Failed(e)
                }
            };
        }
        if !(self.autoplay && self.is_live()) {
            return Advance::Idle;
        }
        if self.timeline.env().is_done() {
            self.autoplay = false;
            return Advance::Idle;
        }
        let Some((action, _)) = self.greedy() else { return Advance::Idle };
        match self.act(action, now_ms) {
            Ok(()) => Advance::Moved,
            Err(e) => {
                self.autoplay = false;
                Advance::Failed(e)
            }
        }
    }

    /// The Q value under the mouse, once the current state's heatmaps are in.
    pub fn readout(&self) -> Option<String> {
        let (hover, heat) = (self.hover?, self.current_heat()?);
        let Hover { map, u, v } = hover;
        if !heat.heatmaps.resolution.contains(u, v) {
            return None;
        }
        let which = if map == Primitive::Pick { "pick" } else { "place" };
        let q = heat.heatmaps.q(Action { primitive: map, u, v });
        Some(format!("{which} Q at pixel ({u}, {v}) = {q:.4}"))
    }
}

fn elapsed_s(a: &Animation, now_ms: f64) -> f32 {
    ((now_ms - a.started_ms) / 1000.0) as f32 * PLAYBACK_SPEED
}

#[cfg(test)]
mod tests;
