//! `trainer bench world`: medians of the world's hot paths, printed as JSON
//! lines in the schema of the peer benchmarks (`../shared/peers/`), so the
//! two can be run back to back and compared line by line.

use std::time::Instant;

use anyhow::Result;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::render::Renderer;
use dqrm_shared::scene::{plate_centre, FLOOR_RGB};
use dqrm_shared::seeds::train_seed;
use dqrm_shared::task::{OracleOrder, TaskKind};
use dqrm_shared::world::{static_boxes, Outcome, PhysicsConfig, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

#[derive(clap::Args)]
pub struct Args {
    /// What to benchmark.
    #[arg(value_enum, default_value = "world")]
    suite: Suite,
    /// Repetitions per measurement.
    #[arg(long, default_value_t = 20)]
    reps: usize,
    /// Network preset (net suite).
    #[arg(long, default_value = "cpu")]
    preset: dqrm_shared::net::NetPreset,
    /// Resolution of the network input (net suite; default: the preset's).
    #[arg(long, alias = "res")]
    resolution: Option<Resolution>,
    /// Input channels (net suite): 3 RGB + 3 RM states is stacking's DQRM.
    #[arg(long, default_value_t = 6)]
    in_ch: usize,
    /// Batch size of the train step (net suite).
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Base width (net suite; default: the preset's).
    #[arg(long)]
    base: Option<usize>,
    /// Residual blocks per stage (net suite; default: the preset's).
    #[arg(long)]
    blocks: Option<usize>,
    /// U-Net skips, true or false (net suite; default: the preset's).
    #[arg(long)]
    skips: Option<bool>,
    /// Stride 1, 2 or 4 (net suite; default: the preset's at the resolution).
    #[arg(long)]
    stride: Option<usize>,
    /// Render sizes, WxH, comma separated.
    #[arg(long, default_value = "320x160,160x80,64x32", value_delimiter = ',')]
    sizes: Vec<Resolution>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Suite {
    /// Pick+place with settling, renders, a whole kitting oracle episode.
    World,
    /// Forward pass and batch-64 train step of the Q networks (CPU, Flex).
    Net,
}

pub fn run(args: Args) -> Result<()> {
    match args.suite {
        Suite::World => world(&args),
        Suite::Net => {
            let res = args.resolution.unwrap_or(args.preset.resolution());
            let config = args.preset.fcn(args.in_ch, res).overridden(args.base, args.blocks, args.skips, args.stride);
            config.check_input(res.width, res.height).map_err(anyhow::Error::msg)?;
            super::bench_net::run(&config, res, args.batch, args.reps, &burn::prelude::Device::flex())
        }
    }
    Ok(())
}

fn world(args: &Args) {
    let physics = PhysicsConfig::default();
    let common = json!({"hz": (1.0 / physics.dt).round(), "threads": 1});
    let spec = TaskKind::Kitting.spec();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let new_world = |seed: u64| {
        let mut w = World::new(spec.layout, physics);
        (spec.spawn)(&mut w, &mut ChaCha8Rng::seed_from_u64(seed));
        w.settle();
        w
    };

    // Reset alone: build the scene and settle it.
    let ts = timed(args.reps, |i| drop(new_world(train_seed(i as u64))));
    emit("reset", &ts, &common, json!({}));

    // One pick + place with settling on a fresh scene per rep (untimed).
    let (mut ts, mut steps, mut ok) = (vec![], vec![], 0);
    for i in 0..args.reps {
        let mut w = new_world(train_seed(1000 + i as u64));
        let b = w.block(rng.random_range(0..3));
        let (px, py) = plate_centre(rng.random_range(0..3));
        let s0 = w.sim_steps();
        let t0 = Instant::now();
        let (picked, _) = w.pick(b.centre[0], b.centre[1], 2.0 * dqrm_shared::scene::BLOCK_HALF);
        let (placed, _) = w.place(px, py, dqrm_shared::scene::PLATE_TOP_Z);
        ts.push(t0.elapsed().as_secs_f64());
        steps.push((w.sim_steps() - s0) as f64);
        ok += usize::from(matches!(picked, Outcome::Picked { .. }) && matches!(placed, Outcome::Placed { .. }));
    }
    let med_steps = median(&mut steps);
    let med = median(&mut ts.clone());
    let extra = json!({"steps": med_steps, "us_per_step": 1e6 * med / med_steps.max(1.0),
                       "placed_ok": format!("{ok}/{}", args.reps)});
    emit("pick_place", &ts, &common, extra);

    // Renders of a settled kitting scene.
    let w = new_world(train_seed(7));
    let boxes = w.block_boxes();
    for &res in &args.sizes {
        let renderer = Renderer::new(res, &static_boxes(spec.layout), FLOOR_RGB);
        let ts = timed(args.reps.max(50), |_| drop(std::hint::black_box(renderer.render(&boxes))));
        emit("render", &ts, &common, json!({"res": res.to_string(), "renderer": "dqrm-cpu"}));
    }

    // A whole kitting episode: reset + 6 primitives + 7 observations.
    let config = EnvConfig::paper(TaskKind::Kitting);
    let mut env = Env::new(config, 0);
    let mut successes = vec![false; args.reps];
    let ts = timed(args.reps, |i| {
        let seed = train_seed(2000 + i as u64);
        let mut oracle = dqrm_shared::oracle::oracle(spec.kind, OracleOrder::Fixed, seed);
        let ep = rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Fixed });
        successes[i] = ep.success;
    });
    let ok = successes.iter().filter(|&&s| s).count();
    let extra = json!({"renders": 7, "res": config.resolution.to_string(), "success": format!("{ok}/{}", args.reps)});
    emit("kitting_episode", &ts, &common, extra);
}

/// Seconds per call of `f(i)` for `reps` calls, after one warm-up.
fn timed(reps: usize, mut f: impl FnMut(usize)) -> Vec<f64> {
    f(0);
    (0..reps)
        .map(|i| {
            let t0 = Instant::now();
            f(i);
            t0.elapsed().as_secs_f64()
        })
        .collect()
}

fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        (xs[n / 2 - 1] + xs[n / 2]) / 2.0
    }
}

fn load1() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

fn emit(what: &str, ts: &[f64], common: &Value, extra: Value) {
    let mut sorted = ts.to_vec();
    let mut line = json!({
        "peer": "dqrm", "what": what, "median_s": median(&mut sorted),
        "min_s": sorted.first().copied().unwrap_or(f64::NAN), "reps": ts.len(), "load1": load1(),
    });
    for v in [common, &extra] {
        if let (Some(dst), Some(src)) = (line.as_object_mut(), v.as_object()) {
            dst.extend(src.clone());
        }
    }
    println!("{line}");
}
