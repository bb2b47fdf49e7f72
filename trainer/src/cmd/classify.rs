//! `trainer classify`: trains the abstract-state classifier of a task (the
//! paper's section 6 claim that the abstract state is easy to tell from
//! the image) and reports its accuracy on held-out seeds: per image (the
//! whole set of true propositions right), per proposition, and per true
//! abstract state with what the worst ones are taken for. The folder it
//! writes is what `trainer train --labels learned --classifier` reads.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::EnvConfig;
use dqrm_shared::features::FeatureSet;
use dqrm_shared::net::classifier::{self, ClassifierConfig, CLASSIFIER_META_FILE, CLASSIFIER_WEIGHTS_FILE};
use dqrm_shared::net::NetPreset;
use dqrm_shared::task::TaskKind;
use serde::Serialize;

use crate::classify::{collect, fit, is_test_episode, predict, Fit, Sample};
use crate::files::write_atomic;
use crate::plots::line_svg;

#[derive(clap::Args, Serialize)]
pub struct Args {
    #[arg(long)]
    task: TaskKind,
    /// Camera resolution: WxH (2:1) or paper (320x160), half (160x80), small (64x32).
    #[arg(long, alias = "res", default_value_t = Resolution::DEFAULT)]
    resolution: Resolution,
    /// Episodes to collect images from; every fifth is held out.
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    /// Chance of a random action in every other episode (the rest follow
    /// the oracle), so that blocks also end on rims and in wrong plates.
    #[arg(long, default_value_t = 0.5)]
    epsilon: f32,
    /// Adam updates.
    #[arg(long, default_value_t = 1500)]
    batch_steps: u64,
    #[arg(long, default_value_t = 32)]
    batch_size: usize,
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// The encoder's first width (default: the CPU preset's base, 8).
    #[arg(long)]
    base: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Held-out accuracy every this many updates: the learning curve in
    /// report.json and accuracy.svg (0: at the end only).
    #[arg(long, default_value_t = 100)]
    probe_every: u64,
    /// Output folder (default: classifiers/<task>-<resolution>-s<seed>).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// A point of the learning curve: after `batch_step` updates, the mean
/// training loss since the previous point and the share of held-out images
/// with every proposition right.
#[derive(Serialize)]
struct CurvePoint {
    batch_step: u64,
    train_loss: f64,
    test_accuracy: f64,
}

/// Accuracy on the images of one true abstract state.
#[derive(Serialize)]
struct StateRow {
    state: String,
    images: usize,
    accuracy: f64,
    /// The most frequent wrong prediction, and how often.
    taken_for: Option<(String, usize)>,
}

#[derive(Serialize)]
struct Report<'a> {
    format: &'static str,
    args: &'a Args,
    train_images: usize,
    test_images: usize,
    train_accuracy: f64,
    test_accuracy: f64,
    per_proposition: BTreeMap<&'static str, f64>,
    /// Worst first.
    states: Vec<StateRow>,
    curve: Vec<CurvePoint>,
    wall_s: f64,
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    eprintln!("{}", serde_json::to_string_pretty(&args)?);
    let preset = NetPreset::Cpu;
    let res = args.resolution;
    let base = args.base.unwrap_or(preset.fcn(0, res).base);
    let config = ClassifierConfig::new(args.task, res, base);
    config.check().map_err(anyhow::Error::msg)?;
    let env = EnvConfig::paper(args.task).with_resolution(res);
    let samples = collect(env, args.episodes, args.epsilon, args.seed);
    let (test, train): (Vec<&Sample>, Vec<&Sample>) = samples.iter().partition(|s| is_test_episode(s.episode));
    eprintln!("{} training and {} held-out images", train.len(), test.len());

    let device = crate::device::select(crate::config::DeviceKind::Flex)?;
    let settings = Fit {
        batch_steps: args.batch_steps,
        batch_size: args.batch_size,
        lr: args.lr,
        seed: args.seed,
        probe_every: args.probe_every,
    };
    // The probe after the last update sees the final network, so its
    // predictions are the held-out set's.
    let (mut curve, mut predicted) = (vec![], vec![]);
    let net = fit(&config, &train, settings, &device, |batch_step, train_loss, net| {
        predicted = predict(net, &config, &test, &device);
        curve.push(CurvePoint { batch_step, train_loss, test_accuracy: exact_share(&test, &predicted) });
    })?;
    let train_accuracy = exact_share(&train, &predict(&net, &config, &train, &device));
    let test_accuracy = exact_share(&test, &predicted);
    let names = args.task.spec().propositions;
    let report = Report {
        format: "dqrm-classifier-report",
        args: &args,
        train_images: train.len(),
        test_images: test.len(),
        train_accuracy,
        test_accuracy,
        per_proposition: per_proposition(names, &test, &predicted),
        states: per_state(names, &test, &predicted),
        curve,
        wall_s: started.elapsed().as_secs_f64(),
    };

    let out = args.out.clone().unwrap_or_else(|| format!("classifiers/{}-{res}-s{}", args.task, args.seed).into());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let (meta, weights) = classifier::save(&net, &config, test_accuracy);
    write_atomic(&out.join(CLASSIFIER_WEIGHTS_FILE), &weights)?;
    write_atomic(&out.join(CLASSIFIER_META_FILE), meta.to_json().as_bytes())?;
    write_atomic(&out.join("report.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    write_atomic(&out.join("accuracy.svg"), accuracy_svg(&report)?.as_bytes())?;
    print_report(&report);
    println!("-> {}", out.display());
    Ok(())
}

/// The learning curve: held-out images right in every proposition against
/// updates.
fn accuracy_svg(r: &Report) -> Result<String> {
    let points: Vec<(f64, f64)> = r.curve.iter().map(|p| (p.batch_step as f64, p.test_accuracy)).collect();
    let title = format!("{} classifier: held-out images right in every proposition", r.args.task);
    line_svg(&title, "updates", "share of held-out images", &points, Some((0.0, 1.0)))
}

fn exact_share(samples: &[&Sample], predicted: &[FeatureSet]) -> f64 {
    let right = samples.iter().zip(predicted).filter(|(s, p)| s.features == **p).count();
    right as f64 / samples.len().max(1) as f64
}

fn per_proposition(
    names: &'static [&'static str],
    test: &[&Sample],
    predicted: &[FeatureSet],
) -> BTreeMap<&'static str, f64> {
    let n = test.len().max(1) as f64;
    let right = |i: usize| test.iter().zip(predicted).filter(|(s, p)| s.features.get(i) == p.get(i)).count();
    names.iter().enumerate().map(|(i, &name)| (name, right(i) as f64 / n)).collect()
}

fn per_state(names: &[&str], test: &[&Sample], predicted: &[FeatureSet]) -> Vec<StateRow> {
    let mut by_state: BTreeMap<FeatureSet, Vec<FeatureSet>> = BTreeMap::new();
    for (s, p) in test.iter().zip(predicted) {
        by_state.entry(s.features).or_default().push(*p);
    }
    let mut rows: Vec<StateRow> = by_state
        .into_iter()
        .map(|(truth, preds)| {
            let mut wrong: BTreeMap<FeatureSet, usize> = BTreeMap::new();
            preds.iter().filter(|p| **p != truth).for_each(|p| *wrong.entry(*p).or_default() += 1);
            let right = preds.len() - wrong.values().sum::<usize>();
            let taken_for = wrong.into_iter().max_by_key(|&(f, n)| (n, std::cmp::Reverse(f)));
            StateRow {
                state: truth.describe(names),
                images: preds.len(),
                accuracy: right as f64 / preds.len() as f64,
                taken_for: taken_for.map(|(f, n)| (f.describe(names), n)),
            }
        })
        .collect();
    rows.sort_by(|a, b| a.accuracy.total_cmp(&b.accuracy).then(b.images.cmp(&a.images)));
    rows
}

fn print_report(r: &Report) {
    println!(
        "{} classifier: {:.1}% of {} held-out images right in every proposition ({:.1}% of {} training images)",
        r.args.task,
        100.0 * r.test_accuracy,
        r.test_images,
        100.0 * r.train_accuracy,
        r.train_images
    );
    let (worst, acc) = r.per_proposition.iter().min_by(|a, b| a.1.total_cmp(b.1)).expect("a task has propositions");
    println!("per proposition: the worst is {worst} at {:.1}%", 100.0 * acc);
    println!("{:>6} {:>7}  true abstract state  (most often taken for)", "images", "right");
    for row in r.states.iter().take(5) {
        let taken = row.taken_for.as_ref().map_or(String::new(), |(f, n)| format!("  ({n}× {f})"));
        println!("{:>6} {:>6.1}%  {}{taken}", row.images, 100.0 * row.accuracy, row.state);
    }
}
