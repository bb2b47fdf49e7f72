//! Learning curves over seeds: per group of runs (a variant, and a sweep's
//! other axes), the mean greedy success against batch steps and against
//! episodes with a 95% confidence band (Student's t over seeds), and the
//! first batch step each seed reached a level. `summary.json` holds it
//! compactly and holds only what training determines (no wall clock), so
//! the same sweep run anywhere gives the same file.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The `format` field of every summary.
pub const SUMMARY_FORMAT: &str = "dqrm-summary";
/// Version 2 added each group's `curve_by_episode`, version 3
/// `test_seeds`; older files read with them empty.
pub const SUMMARY_VERSION: u32 = 3;

/// One run's success curve.
#[derive(Clone, Debug, PartialEq)]
pub struct RunCurve {
    pub name: String,
    /// What groups it (e.g. "stack DQRM" or "kitting DQRM demos=10").
    pub group: String,
    pub seed: u64,
    /// `(batch step, success rate)` of each evaluation.
    pub points: Vec<(u64, f64)>,
    /// `(episode, success rate)` of the same evaluations.
    pub by_episode: Vec<(u64, f64)>,
}

/// The mean over seeds at one batch step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub batch_step: u64,
    pub mean: f64,
    /// The 95% confidence band of the mean (equal to it with one seed).
    pub lo: f64,
    pub hi: f64,
}

/// The mean over seeds at one episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodePoint {
    pub episode: u64,
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

/// What a curve is drawn against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    BatchSteps,
    Episodes,
}

impl Axis {
    pub fn label(self) -> &'static str {
        match self {
            Axis::BatchSteps => "batch steps",
            Axis::Episodes => "episodes",
        }
    }
}

/// A curve's point against either axis: `x` is a batch step or an episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    pub x: u64,
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

/// One group's curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Group {
    pub label: String,
    pub runs: Vec<String>,
    pub seeds: Vec<u64>,
    pub curve: Vec<Point>,
    /// The same against episodes, where the runs' evaluations line up
    /// (they evaluate every so many episodes). Empty in summaries written
    /// before it existed.
    #[serde(default)]
    pub curve_by_episode: Vec<EpisodePoint>,
    /// Per run (in `runs`' order): the first evaluated batch step at or
    /// above `level`, `None` if never.
    pub first_at_level: Vec<Option<u64>>,
    /// Per run: the lowest evaluation after that first one (`None` if the
    /// run never reached `level`, or that was its last evaluation): how far
    /// a policy fell once it had learned. Absent in summaries written
    /// before it existed.
    #[serde(default)]
    pub lowest_after_level: Vec<Option<f64>>,
    /// Mean of the runs' last evaluations.
    pub final_mean: f64,
}

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub format: String,
    pub version: u32,
    pub level: f64,
    /// The test seeds of the re-evaluations the curves are drawn from
    /// (`1000-1199`, `trainer reeval`); absent where they are the runs'
    /// in-run evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_seeds: Option<String>,
    pub groups: Vec<Group>,
}

/// Groups `runs` by their group label (sorted) and summarises each.
pub fn summarise(runs: &[RunCurve], level: f64) -> Summary {
    let mut by_group: BTreeMap<&str, Vec<&RunCurve>> = BTreeMap::new();
    for r in runs {
        by_group.entry(&r.group).or_default().push(r);
    }
    let groups = by_group.into_iter().map(|(label, runs)| group(label, &runs, level)).collect();
    Summary { format: SUMMARY_FORMAT.into(), version: SUMMARY_VERSION, level, test_seeds: None, groups }
}

impl Group {
    /// The curve against `axis`.
    pub fn curve_along(&self, axis: Axis) -> Vec<Band> {
        match axis {
            Axis::BatchSteps => {
                self.curve.iter().map(|p| Band { x: p.batch_step, mean: p.mean, lo: p.lo, hi: p.hi }).collect()
            }
            Axis::Episodes => {
                self.curve_by_episode.iter().map(|p| Band { x: p.episode, mean: p.mean, lo: p.lo, hi: p.hi }).collect()
            }
        }
    }
}

/// The mean and band over `runs`' curves at every `x` any of them has.
fn bands(curves: &[&[(u64, f64)]]) -> Vec<Band> {
    let mut xs: Vec<u64> = curves.iter().flat_map(|c| c.iter().map(|p| p.0)).collect();
    xs.sort_unstable();
    xs.dedup();
    let band = |x| {
        let values: Vec<f64> = curves.iter().map(|c| value_at(c, x)).collect();
        let (mean, half) = mean_and_half_width(&values);
        Band { x, mean, lo: (mean - half).max(0.0), hi: (mean + half).min(1.0) }
    };
    xs.into_iter().map(band).collect()
}

fn group(label: &str, runs: &[&RunCurve], level: f64) -> Group {
    let along = |f: fn(&RunCurve) -> &[(u64, f64)]| bands(&runs.iter().map(|r| f(r)).collect::<Vec<_>>());
    let curve = along(|r| &r.points).into_iter().map(|b| Point { batch_step: b.x, mean: b.mean, lo: b.lo, hi: b.hi });
    let by_episode = along(|r| &r.by_episode).into_iter();
    let curve_by_episode =
        by_episode.map(|b| EpisodePoint { episode: b.x, mean: b.mean, lo: b.lo, hi: b.hi }).collect();
    let finals: Vec<f64> = runs.iter().map(|r| r.points.last().map_or(0.0, |p| p.1)).collect();
    Group {
        label: label.to_string(),
        runs: runs.iter().map(|r| r.name.clone()).collect(),
        seeds: runs.iter().map(|r| r.seed).collect(),
        curve: curve.collect(),
        curve_by_episode,
        first_at_level: runs.iter().map(|r| r.points.iter().find(|p| p.1 >= level).map(|p| p.0)).collect(),
        lowest_after_level: runs.iter().map(|r| lowest_after(&r.points, level)).collect(),
        final_mean: finals.iter().sum::<f64>() / finals.len().max(1) as f64,
    }
}

/// The floor a run that reached the level must stay at to "hold"
/// (`trainer compare --hold`'s default, `trainer recipes`' lines).
pub const HOLD_FLOOR: f64 = 0.8;

impl Group {
    /// How many runs reached the level and never fell below `floor` after
    /// it; `None` in summaries written before `lowest_after_level`.
    pub fn held(&self, floor: f64) -> Option<usize> {
        if self.lowest_after_level.len() != self.runs.len() {
            return None;
        }
        let held = |(first, low): &(&Option<u64>, &Option<f64>)| first.is_some() && low.is_none_or(|l| l >= floor);
        Some(self.first_at_level.iter().zip(&self.lowest_after_level).filter(held).count())
    }
}

/// The lowest evaluation after the first at or above `level`.
pub fn lowest_after(points: &[(u64, f64)], level: f64) -> Option<f64> {
    let first = points.iter().position(|p| p.1 >= level)?;
    points[first + 1..].iter().map(|p| p.1).reduce(f64::min)
}

/// A run's success at batch step `x`: its latest evaluation at or before
/// `x` (0 before the first), the value a reader of the run would have seen.
pub fn value_at(points: &[(u64, f64)], x: u64) -> f64 {
    points.iter().take_while(|p| p.0 <= x).last().map_or(0.0, |p| p.1)
}

/// The mean and the half width of its 95% confidence interval,
/// `t(0.975, n−1)·s/√n` (0 for one value).
pub fn mean_and_half_width(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, t_975(n - 1) * (var / n as f64).sqrt())
}

/// Student's t quantile at 0.975 for `dof` degrees of freedom.
fn t_975(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    T.get(dof.wrapping_sub(1)).copied().unwrap_or(1.960)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_reads_as_its_latest_evaluation_so_far() {
        let points = [(10, 0.2), (20, 0.6), (30, 1.0)];
        assert_eq!(value_at(&points, 5), 0.0);
        assert_eq!(value_at(&points, 10), 0.2);
        assert_eq!(value_at(&points, 25), 0.6);
        assert_eq!(value_at(&points, 99), 1.0);
    }

    #[test]
    fn the_band_is_students_t_over_seeds() {
        // Mean 0.5, s = 0.1, n = 4: 3.182 · 0.1 / 2.
        let (mean, half) = mean_and_half_width(&[0.4, 0.5, 0.6, 0.5 + 0.0]);
        assert!((mean - 0.5).abs() < 1e-12);
        let s = (0.02f64 / 3.0).sqrt();
        assert!((half - 3.182 * s / 2.0).abs() < 1e-12, "{half}");
        assert_eq!(mean_and_half_width(&[0.7]), (0.7, 0.0));
    }

    #[test]
    fn runs_group_by_label_with_first_steps_per_seed() {
        // Each evaluation's episode is its batch step + 1 here, but b's
        // first came one batch step later (a shorter episode before it).
        let run = |name: &str, group: &str, seed, points: Vec<(u64, f64)>| RunCurve {
            name: name.into(),
            group: group.into(),
            seed,
            by_episode: points.iter().map(|&(x, y)| (if x == 11 { 11 } else { x + 1 }, y)).collect(),
            points,
        };
        let runs = [
            run("a", "stack DQRM", 0, vec![(10, 0.5), (20, 1.0)]),
            run("b", "stack DQRM", 1, vec![(11, 0.95), (20, 0.9)]),
            run("c", "stack DQN", 0, vec![(10, 0.0), (20, 0.1)]),
        ];
        let s = summarise(&runs, 0.9);
        let labels: Vec<&str> = s.groups.iter().map(|g| g.label.as_str()).collect();
        assert_eq!(labels, ["stack DQN", "stack DQRM"]);
        let dqrm = &s.groups[1];
        assert_eq!(dqrm.first_at_level, [Some(20), Some(11)]);
        // Against batch steps b reads 0 at 10 (not yet evaluated)...
        assert_eq!(dqrm.curve.iter().map(|p| p.mean).collect::<Vec<_>>(), [0.25, 0.725, 0.95]);
        assert!(dqrm.curve[1].lo < 0.725 && dqrm.curve[1].hi <= 1.0);
        // ...against episodes both runs' evaluations line up.
        let by_episode: Vec<(u64, f64)> = dqrm.curve_by_episode.iter().map(|p| (p.episode, p.mean)).collect();
        assert_eq!(by_episode, [(11, 0.725), (21, 0.95)]);
        let along: Vec<u64> = dqrm.curve_along(Axis::Episodes).iter().map(|b| b.x).collect();
        assert_eq!(along, [11, 21]);
        assert_eq!(s.groups[0].first_at_level, [None]);
        assert_eq!(dqrm.lowest_after_level, [None, Some(0.9)]);
    }

    #[test]
    fn the_lowest_evaluation_counts_only_after_the_level_was_reached() {
        let points = [(5, 0.0), (10, 0.95), (15, 0.6), (20, 1.0)];
        assert_eq!(lowest_after(&points, 0.9), Some(0.6));
        assert_eq!(lowest_after(&points, 0.99), None, "reached only at the last evaluation");
        assert_eq!(lowest_after(&points[..2], 0.9), None);
        // summary.json files written before the field read as empty.
        let old = r#"{"label":"x","runs":[],"seeds":[],"curve":[],"first_at_level":[],"final_mean":0.0}"#;
        let old: Group = serde_json::from_str(old).expect("an older group");
        assert_eq!((old.lowest_after_level, old.curve_by_episode), (vec![], vec![]));
    }
}
