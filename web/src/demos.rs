//! The person's demonstrations: the live scene uploaded once it reaches
//! the goal, kept on the page, and the RM built from them (or, without
//! any, the loaded policy's) for the RM view.

use dqrm_shared::api::DemoUpload;
use dqrm_shared::episode::{Episode, Source};
use dqrm_shared::rm::{RewardMachine, RmState, PAPER_GAMMA};

use crate::app::App;

impl App {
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
                place: config.place,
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
        let spec = &self.policy.as_ref().filter(|p| p.spec.task == self.timeline.config().task)?.spec;
        Some((spec.rm.clone(), spec.rm.state_of(features), "the policy's reward machine"))
    }
}
