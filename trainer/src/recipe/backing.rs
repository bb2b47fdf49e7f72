//! The committed result behind a recipe, read from its summaries, never
//! typed: seeds that reached the level, how many held, the mean after a
//! batch step.

use anyhow::{Context, Result};
use serde::Deserialize;

use super::{Recipe, SUMMARIES};
use crate::rundir::reeval::TestSeeds;
use crate::summary::{Group, Summary, HOLD_FLOOR};

/// A group of runs of a committed summary (`docs/results/SUMMARY/`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Backing {
    /// The folder under `docs/results/`.
    pub summary: String,
    /// The group's label in it.
    pub group: String,
    /// Report the mean success from this batch step on.
    #[serde(default)]
    pub from: Option<u64>,
}

impl Backing {
    /// The summary's group, from the embedded summaries.
    pub fn group(&self) -> Result<(Summary, Group)> {
        let text = SUMMARIES
            .iter()
            .find(|(name, _)| *name == self.summary)
            .map(|(_, text)| *text)
            .with_context(|| format!("docs/results/{}/summary.json is not committed", self.summary))?;
        let summary: Summary = serde_json::from_str(text).with_context(|| format!("summary {}", self.summary))?;
        let group = summary.groups.iter().find(|g| g.label == self.group).cloned();
        let group = group.with_context(|| format!("summary {} has no group {:?}", self.summary, self.group))?;
        Ok((summary, group))
    }
}

/// One line on how well `recipe` is backed, e.g. "10 of 10 seeds ≥90% on
/// 200 scenes by batch step 197 (median 146), 10 of 10 never below 80%
/// after, 97.6% from batch step 500 (kitting-ablation-place-block-10-reeval)".
pub fn backing_line(recipe: &Recipe) -> Result<String> {
    if recipe.backed_by.is_empty() {
        return Ok("no result of its own (a base of other recipes)".into());
    }
    let mut parts = vec![];
    let (mut seeds, mut reached, mut held, mut held_known) = (0, 0, 0, true);
    let mut firsts = vec![];
    let (mut mean_sum, mut mean_n, mut level, mut scenes, mut budget) = (0.0, 0, 0.9, None, 0);
    for b in &recipe.backed_by {
        let (summary, group) = b.group()?;
        level = summary.level;
        scenes =
            summary.test_seeds.as_deref().and_then(|s| s.parse::<TestSeeds>().ok()).map(TestSeeds::count).or(scenes);
        budget = budget.max(group.curve.last().map_or(0, |p| p.batch_step));
        seeds += group.runs.len();
        let reached_here: Vec<u64> = group.first_at_level.iter().flatten().copied().collect();
        reached += reached_here.len();
        firsts.extend(reached_here);
        match group.held(HOLD_FLOOR) {
            Some(n) => held += n,
            None => held_known = false,
        }
        if let Some(from) = b.from {
            let after: Vec<f64> = group.curve.iter().filter(|p| p.batch_step >= from).map(|p| p.mean).collect();
            if !after.is_empty() {
                mean_sum += group.runs.len() as f64 * after.iter().sum::<f64>() / after.len() as f64;
                mean_n += group.runs.len();
            }
        }
        parts.push(b.summary.clone());
    }
    firsts.sort_unstable();
    let on = match scenes {
        Some(n) => format!("on {n} scenes"),
        None => {
            let task = recipe.resolved_task()?.unwrap_or(dqrm_shared::task::TaskKind::Stack);
            format!("on the runs' own {} evaluation scenes", recipe.config(Some(task))?.eval.eval_episodes)
        }
    };
    let mut line = format!("{reached} of {seeds} seeds ≥{:.0}% {on} within {budget} batch steps", 100.0 * level);
    if let Some(median) = firsts.get(firsts.len().saturating_sub(1) / 2) {
        line.push_str(&format!(" (median first at {median})"));
    }
    match held_known {
        true => line.push_str(&format!(", {held} of {reached} never below {:.0}% after", 100.0 * HOLD_FLOOR)),
        false => line.push_str(", whether they held: not recorded"),
    }
    if let (Some(from), true) = (recipe.backed_by[0].from, mean_n > 0) {
        line.push_str(&format!(", {:.1}% from batch step {from}", 100.0 * mean_sum / mean_n as f64));
    }
    line.push_str(&format!(" ({})", parts.join(" + ")));
    Ok(line)
}
