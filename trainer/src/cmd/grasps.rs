//! `trainer grasps`: how far from its block's centre every pick of some
//! episodes took hold, and how often the place after it left the block where
//! no proposition sees it ([`dqrm_shared::grasp`]); how the failed ones left
//! the reward machine's states, and the abstract states they stepped into.
//! The camera does not see a held block, so a policy that grasps off-centre
//! places blind to it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Result;
use dqrm_shared::episode::Episode;
use dqrm_shared::features::FeatureSet;
use dqrm_shared::grasp::{grasps, Grasp, Landing};
use dqrm_shared::world::{Outcome, PhysicsConfig};

use crate::files::{episode_files, read_episodes};
use crate::progress::bar;
use crate::rundir::{is_run, RunDir};

#[derive(clap::Args)]
pub struct Args {
    /// Episode files, folders of them, or run folders (a run's in-run
    /// evaluation episodes, in batch-step order).
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Grasps at least this far from the block's centre are counted as far
    /// (millimetres; 7.5 is a kitting plate's slack around a block).
    #[arg(long, default_value_t = 7.5)]
    far_mm: f32,
}

/// Bands of grasp distance for the pooled table, millimetres.
const BANDS_MM: [f32; 7] = [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0];

pub fn run(args: Args) -> Result<()> {
    let files = files_of(&args.paths)?;
    let progress = bar(files.len() as u64, "grasps");
    println!(
        "| file | episodes | success | grasps | mean from centre | at least {} mm | landed nowhere |",
        args.far_mm
    );
    println!("|---|---|---|---|---|---|---|");
    let mut all: Vec<Grasp> = vec![];
    let mut endings: BTreeMap<Ending, usize> = BTreeMap::new();
    let mut entered: BTreeMap<String, usize> = BTreeMap::new();
    for file in &files {
        let episodes = read_episodes(file)?;
        let mut gs = vec![];
        for (i, e) in episodes.iter().enumerate() {
            let replayed = grasps(e, PhysicsConfig::default());
            let replayed = replayed.map_err(|err| anyhow::anyhow!("{} episode {i}: {err}", file.display()))?;
            if !e.success {
                *endings.entry(ending(e, &replayed)).or_default() += 1;
                if let Some(state) = first_state_off(e) {
                    let names: Vec<&str> = e.propositions.iter().map(String::as_str).collect();
                    *entered.entry(state.describe(&names)).or_default() += 1;
                }
            }
            gs.extend(replayed);
        }
        let successes = episodes.iter().filter(|e| e.success).count();
        let name = file.file_stem().unwrap_or_default().to_string_lossy();
        println!("| {name} | {} | {successes} | {} | {} |", episodes.len(), gs.len(), row(&gs, args.far_mm));
        all.extend(gs);
        progress.inc(1);
    }
    progress.finish_and_clear();
    println!("\nall {} files: {} grasps | {} |\n", files.len(), all.len(), row(&all, args.far_mm));
    println!("| from the block's centre | placed | landed nowhere |");
    println!("|---|---|---|");
    for (i, lo) in BANDS_MM.iter().enumerate() {
        let hi = BANDS_MM.get(i + 1).copied().unwrap_or(f32::INFINITY);
        let band: Vec<&Grasp> = all.iter().filter(|g| (*lo..hi).contains(&(g.distance() * 1000.0))).collect();
        let placed = band.iter().filter(|g| g.landing.is_some()).count();
        let nowhere = band.iter().filter(|g| g.landing == Some(Landing::Nowhere)).count();
        let label = if hi.is_finite() { format!("{lo}–{hi} mm") } else { format!("{lo} mm and more") };
        println!("| {label} | {placed} | {} |", share(nowhere, placed));
    }
    let failed = endings.values().sum();
    println!("\n| how the {failed} failed episodes left the reward machine's states | episodes |");
    println!("|---|---|");
    for (e, n) in &endings {
        println!("| {} | {} |", e.describe(), share(*n, failed));
    }
    print_entered(&entered, failed);
    Ok(())
}

/// The abstract states that failed episodes stepped into off the reward
/// machine's states, the most common first: which block a wrong pick took,
/// and what was in the plates then.
fn print_entered(entered: &BTreeMap<String, usize>, failed: usize) {
    const SHOWN: usize = 8;
    let off: usize = entered.values().sum();
    if off == 0 {
        return;
    }
    let mut rows: Vec<(&String, &usize)> = entered.iter().collect();
    rows.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    println!("\n| the first abstract state off them ({off} of the {failed} failed episodes) | episodes |");
    println!("|---|---|");
    for (state, n) in rows.iter().take(SHOWN) {
        println!("| {state} | {} |", share(**n, off));
    }
    if rows.len() > SHOWN {
        let rest: usize = rows[SHOWN..].iter().map(|(_, n)| **n).sum();
        println!("| {} others | {} |", rows.len() - SHOWN, share(rest, off));
    }
}

/// The abstract state after the step that left the reward machine's
/// states (the features recorded with that step), if a recorded one did.
fn first_state_off(episode: &Episode) -> Option<FeatureSet> {
    let left = first_unrecorded(episode)?.checked_sub(1)?;
    Some(episode.steps[left].features)
}

/// The first step whose record has no RM state (it started off the
/// machine's states), if any.
fn first_unrecorded(episode: &Episode) -> Option<usize> {
    episode.steps.iter().position(|s| s.rm_state.is_none())
}

/// How a failed episode went wrong: the first step whose recorded RM state
/// is none of the machine's (the abstract state left every demonstrated
/// path), or none such.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Ending {
    /// A place left its block where no proposition of it holds (a rim, a wall).
    LandedNowhere,
    /// A place put its block somewhere no demonstration did (a wrong plate,
    /// the wrong block below).
    PlacedOffPath,
    /// A pick took a block no demonstration took then.
    PickedOffPath,
    /// Another step left the RM's states.
    OtherStep,
    /// The first state was none of the RM's.
    StartedOff,
    /// No recorded state left the RM's, and the last step changed nothing
    /// (a pick of nothing, a place with nothing held, out of reach): a
    /// greedy policy repeats such a step to the horizon.
    Stuck,
    /// No recorded state left the RM's, and the last step changed the scene
    /// (a place landed its block where some proposition of it holds): the
    /// horizon ran out first, or the last step left them unrecorded (the
    /// state after the last step is not recorded; a place that landed
    /// nowhere there is counted as such).
    OutOfSteps,
    /// The episode records no RM states (an oracle's or a person's).
    Unrecorded,
}

impl Ending {
    fn describe(self) -> &'static str {
        match self {
            Self::LandedNowhere => "a place landed its block nowhere (a rim, a wall)",
            Self::PlacedOffPath => "a place off the demonstrated paths (a wrong plate or block)",
            Self::PickedOffPath => "a pick off the demonstrated paths (the wrong block)",
            Self::OtherStep => "another step left them",
            Self::StartedOff => "the first state was none of them",
            Self::Stuck => "not seen to leave them: stuck on a step that changes nothing (a pick of nothing)",
            Self::OutOfSteps => "not seen to leave them: out of steps",
            Self::Unrecorded => "no RM states recorded",
        }
    }
}

/// [`Ending`] of a failed `episode`, given its replayed grasps. A step's
/// record holds the RM state it started in, so the step that left the
/// machine's states is the one before the first record without one; the
/// last step can only be judged by where its place landed.
fn ending(episode: &Episode, grasps: &[Grasp]) -> Ending {
    let steps = &episode.steps;
    if steps.iter().all(|s| s.rm_state.is_none()) {
        return Ending::Unrecorded;
    }
    let landed_nowhere =
        |i: usize| grasps.iter().any(|g| g.place_step == Some(i) && g.landing == Some(Landing::Nowhere));
    let Some(first_off) = first_unrecorded(episode) else {
        let last = steps.len() - 1;
        return match steps[last].outcome {
            _ if landed_nowhere(last) => Ending::LandedNowhere,
            Outcome::PickedNothing | Outcome::AlreadyHolding | Outcome::NothingHeld | Outcome::Unreachable { .. } => {
                Ending::Stuck
            }
            _ => Ending::OutOfSteps,
        };
    };
    let Some(left) = first_off.checked_sub(1) else {
        return Ending::StartedOff;
    };
    match steps[left].outcome {
        Outcome::Picked { .. } => Ending::PickedOffPath,
        Outcome::Placed { .. } if landed_nowhere(left) => Ending::LandedNowhere,
        Outcome::Placed { .. } => Ending::PlacedOffPath,
        _ => Ending::OtherStep,
    }
}

/// Mean distance, share of far grasps and share of placed blocks that
/// landed nowhere.
fn row(gs: &[Grasp], far_mm: f32) -> String {
    let mean_mm = gs.iter().map(|g| g.distance()).sum::<f32>() * 1000.0 / gs.len().max(1) as f32;
    let far = gs.iter().filter(|g| g.distance() * 1000.0 >= far_mm).count();
    let placed = gs.iter().filter(|g| g.landing.is_some()).count();
    let nowhere = gs.iter().filter(|g| g.landing == Some(Landing::Nowhere)).count();
    format!("{mean_mm:.1} mm | {} | {}", share(far, gs.len()), share(nowhere, placed))
}

fn share(n: usize, of: usize) -> String {
    if of == 0 {
        return "—".into();
    }
    format!("{n} ({:.0}%)", 100.0 * n as f64 / of as f64)
}

/// The episode files of `paths`: a run folder gives its evaluation episodes
/// in batch-step order, anything else goes through [`episode_files`].
fn files_of(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = vec![];
    for path in paths {
        if !is_run(path) {
            out.extend(episode_files(std::slice::from_ref(path))?);
            continue;
        }
        let mut files = episode_files(&[RunDir::open(path)?.episodes_dir()])?;
        files.sort_by_key(|f| trailing_number(f));
        out.extend(files);
    }
    Ok(out)
}

/// The number that ends a file's stem (`eval-step-250` gives 250).
fn trailing_number(file: &Path) -> Option<u64> {
    let stem = file.file_stem()?.to_string_lossy().into_owned();
    let digits: String = stem.chars().rev().take_while(char::is_ascii_digit).collect();
    digits.chars().rev().collect::<String>().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluation_files_sort_by_batch_step() {
        let mut files: Vec<PathBuf> =
            ["eval-step-100.jsonl", "eval-step-20.jsonl", "eval-step-1000.jsonl"].map(PathBuf::from).into();
        files.sort_by_key(|f| trailing_number(f));
        let names: Vec<_> = files.iter().map(|f| f.to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["eval-step-20.jsonl", "eval-step-100.jsonl", "eval-step-1000.jsonl"]);
        assert_eq!(trailing_number(Path::new("demos.jsonl")), None);
    }

    /// The first step whose record has no RM state was started off the
    /// machine's states; the step before it left them.
    #[test]
    fn a_failed_episode_ends_by_the_step_that_left_the_rm() {
        use dqrm_shared::env::{Env, EnvConfig};
        use dqrm_shared::episode::{rollout, Source};
        use dqrm_shared::task::{OracleOrder, TaskKind};
        let order = OracleOrder::Fixed;
        let mut env = Env::new(EnvConfig::paper(TaskKind::Kitting), 4);
        let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Kitting, order, 4);
        let mut episode = rollout(&mut env, oracle.as_mut(), 4, Source::Oracle { order });
        assert!(matches!(episode.steps[1].outcome, Outcome::Placed { .. }));
        let placed =
            |landing| Grasp { step: 0, block: 0, offset: [0.0; 2], landing: Some(landing), place_step: Some(1) };
        assert_eq!(ending(&episode, &[]), Ending::Unrecorded);
        assert_eq!(first_state_off(&episode), None, "no recorded state left them");
        let off_from = |episode: &mut Episode, k: usize| {
            for (i, s) in episode.steps.iter_mut().enumerate() {
                s.rm_state = (i < k).then_some(i as u32);
            }
        };
        let n = episode.steps.len();
        off_from(&mut episode, n);
        assert_eq!(ending(&episode, &[]), Ending::OutOfSteps);
        let last = episode.steps[n - 1].outcome.clone();
        episode.steps[n - 1].outcome = Outcome::PickedNothing;
        assert_eq!(ending(&episode, &[]), Ending::Stuck, "a last step that changed nothing");
        episode.steps[n - 1].outcome = last;
        off_from(&mut episode, 2);
        assert_eq!(ending(&episode, &[placed(Landing::Nowhere)]), Ending::LandedNowhere);
        assert_eq!(ending(&episode, &[placed(Landing::Seen)]), Ending::PlacedOffPath);
        off_from(&mut episode, 3);
        assert_eq!(ending(&episode, &[placed(Landing::Seen)]), Ending::PickedOffPath);
        assert_eq!(first_state_off(&episode), Some(episode.steps[2].features), "the state after the pick");
        let names: Vec<&str> = episode.propositions.iter().map(String::as_str).collect();
        let after = episode.steps[2].features.describe(&names);
        assert!(after.contains("_in_gripper") && after.contains("_in_plate"), "{after}");
    }
}
