//! What the page knows of the lab server: whether it answers, its runs (and
//! the run folders it could not read), the selected run's checkpoints,
//! episode files and training curves, the selected file's episodes, the
//! demonstrations stored there and the last upload. Server answers land
//! here; the page draws its lists and lines from it.

use dqrm_shared::api::{
    CheckpointList, CheckpointSummary, DemoCreated, EpisodeFileSummary, RunList, RunSummary, ShippedRuns, UnreadableRun,
};
use dqrm_shared::episode::Episode;
use dqrm_shared::metrics::MetricRecord;

use crate::chart::escape;

/// Whether the lab server answers.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Server {
    #[default]
    Connecting,
    Connected,
    /// It did not answer the run list: the page works with demonstrations only.
    Offline,
    /// It did not answer, and the runs bundled with the page stand in
    /// ([`ShippedRuns`]): their policies, heatmaps, replays and curves, but
    /// no uploads, live curves or other runs.
    Shipped,
}

impl Server {
    /// Whether a lab server answers: it takes demonstration uploads (stores
    /// them and replays them), and its run list can be asked for again
    /// (runs started since the page loaded: a sweep's, or `trainer
    /// train`'s beside the lab).
    pub fn is_connected(&self) -> bool {
        *self == Self::Connected
    }
}

/// The last demonstration upload.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Upload {
    #[default]
    None,
    Sending,
    Stored(DemoCreated),
}

/// The selected run's training curves: (batch step, value).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curves {
    /// Greedy success rate of each evaluation.
    pub success: Vec<(f64, f64)>,
    /// TD loss of each batch update.
    pub loss: Vec<(f64, f64)>,
}

impl Curves {
    pub fn add(&mut self, record: &MetricRecord) {
        let x = record.at.batch_step as f64;
        if let Some(eval) = record.eval() {
            self.success.push((x, eval.success_rate));
        }
        if let Some(train) = record.train() {
            self.loss.push((x, f64::from(train.td_loss)));
        }
    }
}

/// `(value, label)` pairs of a `<select>`.
pub type Options = Vec<(String, String)>;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Catalog {
    pub server: Server,
    pub runs: Vec<RunSummary>,
    pub unreadable: Vec<UnreadableRun>,
    /// The selected run (empty: none).
    pub run: String,
    pub checkpoints: Vec<CheckpointSummary>,
    pub checkpoint: String,
    pub episode_files: Vec<EpisodeFileSummary>,
    pub episode_file: String,
    /// The episodes of the selected file, and the one replayed.
    pub episodes: Vec<Episode>,
    pub episode_index: Option<usize>,
    pub curves: Curves,
    /// The demonstration files on the server.
    pub demo_files: Vec<EpisodeFileSummary>,
    pub upload: Upload,
    /// The runs bundled with the page, when no server answers.
    pub shipped: Option<ShippedRuns>,
}

impl Catalog {
    /// The server's runs; a chosen run no longer among them (its folder
    /// deleted) is unchosen, with its lists.
    pub fn set_runs(&mut self, list: RunList) {
        self.server = Server::Connected;
        self.runs = list.runs;
        self.unreadable = list.unreadable;
        if !self.run.is_empty() && !self.runs.iter().any(|r| r.name == self.run) {
            self.select_run(String::new());
        }
    }

    /// No server: the bundled runs stand in.
    pub fn set_shipped(&mut self, index: ShippedRuns) {
        self.server = Server::Shipped;
        let list = index.list();
        (self.runs, self.unreadable) = (list.runs, list.unreadable);
        self.shipped = Some(index);
    }

    /// Selects `run` (empty: none), forgetting the previous run's lists.
    pub fn select_run(&mut self, run: String) {
        self.run = run;
        self.checkpoints.clear();
        self.checkpoint.clear();
        self.episode_files.clear();
        self.episode_file.clear();
        self.episodes.clear();
        self.episode_index = None;
        self.curves = Curves::default();
    }

    /// The run's checkpoints; the latest is selected.
    pub fn set_checkpoints(&mut self, list: CheckpointList) {
        self.checkpoint = list.latest.or_else(|| list.checkpoints.last().map(|c| c.name.clone())).unwrap_or_default();
        self.checkpoints = list.checkpoints;
    }

    /// The selected episode file's episodes: the selected index is kept
    /// when the file has it, else the first episode is.
    pub fn set_episodes(&mut self, episodes: Vec<Episode>) {
        self.episode_index = match self.episode_index {
            Some(i) if i < episodes.len() => Some(i),
            _ => (!episodes.is_empty()).then_some(0),
        };
        self.episodes = episodes;
    }

    /// The episode to replay.
    pub fn episode(&self) -> Option<&Episode> {
        self.episodes.get(self.episode_index?)
    }

    pub fn run_options(&self) -> Options {
        let mut options = vec![(String::new(), "—".to_string())];
        options.extend(self.runs.iter().map(|r| {
            let recipe = r.recipe.as_ref().map(|n| format!(", {n}")).unwrap_or_default();
            let steps = r.latest_batch_steps.unwrap_or(0);
            (r.name.clone(), format!("{} ({}{recipe}, {steps} batch steps)", r.name, r.variant))
        }));
        options
    }

    /// The chosen run's recipe, as the Policy panel shows it.
    pub fn run_recipe(&self) -> String {
        match self.runs.iter().find(|r| r.name == self.run) {
            Some(r) => format!("recipe: {}", r.recipe.as_deref().unwrap_or("none (a run from before recipes)")),
            None => String::new(),
        }
    }

    /// Newest first.
    pub fn checkpoint_options(&self) -> Options {
        self.checkpoints
            .iter()
            .rev()
            .map(|c| (c.name.clone(), format!("{} ({} episodes)", c.name, c.episodes)))
            .collect()
    }

    pub fn episode_file_options(&self) -> Options {
        let mut options = vec![(String::new(), "—".to_string())];
        options.extend(
            self.episode_files
                .iter()
                .map(|f| (f.name.clone(), format!("{} ({}/{} succeeded)", f.name, f.successes, f.episodes))),
        );
        options
    }

    pub fn episode_options(&self) -> Options {
        self.episodes
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let outcome = if e.success { "success" } else { "failure" };
                (i.to_string(), format!("#{i} seed {} · {outcome} in {} steps", e.seed, e.steps.len()))
            })
            .collect()
    }

    /// The connection line, with the run folders the server could not read.
    pub fn status(&self) -> String {
        let mut line = match self.server {
            Server::Connecting => "loading…".to_string(),
            Server::Connected => "connected to the lab server".to_string(),
            Server::Offline => "offline: demonstrations only".to_string(),
            Server::Shipped => "no lab server: the runs shipped with the page (uploads, live curves and other runs need `trainer serve`)".to_string(),
        };
        if !self.unreadable.is_empty() {
            let n = self.unreadable.len();
            let which: Vec<_> = self.unreadable.iter().map(|u| format!("{}: {}", u.name, u.error)).collect();
            let runs = if n == 1 { "run" } else { "runs" };
            line += &format!(" · {n} {runs} could not be read: {}", which.join("; "));
        }
        line
    }

    /// The demonstration files as `<li>` items.
    pub fn demo_items(&self) -> String {
        self.demo_files
            .iter()
            .map(|f| {
                let task = f.task.map_or("?".to_string(), |t| t.to_string());
                let name = escape(&f.name);
                format!("<li data-id=\"{name}\">{name} · {task}</li>")
            })
            .collect()
    }

    /// The upload's line and the stored id (empty until stored).
    pub fn upload_status(&self) -> (String, String) {
        match &self.upload {
            Upload::None => (String::new(), String::new()),
            Upload::Sending => ("uploading…".into(), String::new()),
            Upload::Stored(c) => {
                let note = if c.created { "stored" } else { "already stored" };
                (format!("{note} as {} ({} steps)", c.id, c.steps), c.id.clone())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timeline::tests::oracle_episode;

    #[test]
    fn unreadable_runs_are_named_in_the_status_line() {
        let mut catalog = Catalog::default();
        assert_eq!(catalog.status(), "loading…");
        let unreadable =
            vec![UnreadableRun { name: "stack__dqn__0__x".into(), error: "config.json: version 9".into() }];
        catalog.set_runs(RunList { runs: vec![], unreadable });
        assert_eq!(
            catalog.status(),
            "connected to the lab server · 1 run could not be read: stack__dqn__0__x: config.json: version 9"
        );
        assert_eq!(catalog.run_options(), vec![(String::new(), "—".to_string())]);
    }

    /// The run list asked for again (the page's ↻) lists the new runs and
    /// keeps the run chosen and its lists, unless the run is gone; only a
    /// connected page asks.
    #[test]
    fn a_refreshed_run_list_keeps_the_chosen_run_and_its_lists() {
        use dqrm_shared::camera::Resolution;
        use dqrm_shared::rm::RewardScheme;
        use dqrm_shared::task::TaskKind;
        let run = |name: &str| RunSummary {
            name: name.into(),
            task: TaskKind::Stack,
            variant: RewardScheme::Dqrm,
            seed: 0,
            resolution: Resolution::SMALL,
            batch_steps_budget: 100,
            checkpoints: 1,
            latest_checkpoint: Some("step-90".into()),
            latest_batch_steps: Some(90),
            recipe: (name == "b").then(|| "stack-64 v1".to_string()),
        };
        let mut catalog = Catalog::default();
        assert!(!catalog.server.is_connected(), "a page still connecting has no list to refresh");
        catalog.set_runs(RunList { runs: vec![run("a")], unreadable: vec![] });
        assert!(catalog.server.is_connected());
        catalog.select_run("a".into());
        catalog.set_episodes(vec![oracle_episode(1)]);
        catalog.set_runs(RunList { runs: vec![run("a"), run("b")], unreadable: vec![] });
        let names: Vec<String> = catalog.run_options().into_iter().map(|(v, _)| v).collect();
        assert_eq!(names, ["", "a", "b"]);
        assert_eq!((catalog.run.as_str(), catalog.episodes.len()), ("a", 1));
        // The list and the panel name each run's recipe.
        assert_eq!(catalog.run_options()[2].1, format!("b ({}, stack-64 v1, 90 batch steps)", RewardScheme::Dqrm));
        assert_eq!(catalog.run_recipe(), "recipe: none (a run from before recipes)");
        // Run "a" deleted from the disk: the list no longer chooses it.
        catalog.set_runs(RunList { runs: vec![run("b")], unreadable: vec![] });
        assert_eq!((catalog.run.as_str(), catalog.episodes.len()), ("", 0));
        catalog.select_run("b".into());
        assert_eq!(catalog.run_recipe(), "recipe: stack-64 v1");
        catalog.set_shipped(ShippedRuns { format: String::new(), version: 1, runs: vec![] });
        assert!(!catalog.server.is_connected(), "the bundled runs are all there is");
    }

    #[test]
    fn a_metric_line_lands_on_its_curve() {
        let mut curves = Curves::default();
        let eval = r#"{"batch_step":100,"episode":3,"charts/success_rate":0.5,"charts/mean_return":0.1}"#;
        let train = r#"{"batch_step":101,"episode":3,"losses/td":0.25}"#;
        for line in [eval, train] {
            curves.add(&MetricRecord::from_json_line(line).expect("a metric record"));
        }
        assert_eq!(curves.success, vec![(100.0, 0.5)]);
        assert_eq!(curves.loss, vec![(101.0, 0.25)]);
    }

    #[test]
    fn a_new_file_keeps_the_episode_index_it_has_and_a_new_run_forgets_the_old_lists() {
        let mut catalog = Catalog::default();
        catalog.select_run("r".into());
        catalog.set_episodes(vec![oracle_episode(1), oracle_episode(2)]);
        assert_eq!(catalog.episode_index, Some(0));
        catalog.episode_index = Some(1);
        catalog.set_episodes(vec![oracle_episode(1), oracle_episode(2)]);
        assert_eq!(catalog.episode().map(|e| e.seed), Some(2));
        catalog.set_episodes(vec![oracle_episode(3)]);
        assert_eq!(catalog.episode_index, Some(0));
        assert_eq!(catalog.episode_options().len(), 1);
        catalog.upload = Upload::Stored(DemoCreated { id: "abc".into(), created: true, steps: 4 });
        catalog.select_run("s".into());
        assert!(catalog.episodes.is_empty() && catalog.episode().is_none() && catalog.run == "s");
        assert_eq!(catalog.upload_status().1, "abc", "the upload is not the run's");
    }
}
