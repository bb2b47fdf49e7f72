//! `trainer bench net`: the network's forward and train step, in the schema
//! of the PyTorch peer (`torch_fcn_step.py`), with achieved GFLOP/s.

use std::time::Instant;

use burn::prelude::*;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::Primitive;
use dqrm_shared::net::{nhwc, FcnConfig, PickPlaceNet};
use serde_json::json;

use crate::train::step::{train_step, Batch, StepConfig};

/// Measures the network of `config` at `res`.
pub fn run(config: &FcnConfig, res: Resolution, batch: usize, reps: usize, device: &Device) {
    let channels = config.in_channels;
    let (h, w) = (res.height as usize, res.width as usize);
    let train_device = device.clone().autodiff();
    train_device.seed(0);
    let mut net = PickPlaceNet::new(config, &train_device);
    let mut optimizer = crate::train::adam::optimizer();
    let per = channels * h * w;
    let noise = |k: usize| (0..k).map(|i| ((i * 2654435761) % 1000) as f32 / 1000.0).collect::<Vec<f32>>();
    let b = Batch {
        states: noise(batch * per),
        next_states: noise(batch * per).into_iter().rev().collect(),
        primitives: (0..batch).map(|i| if i < batch / 2 { Primitive::Pick } else { Primitive::Place }).collect(),
        pixels: (0..batch).map(|i| (i * 97) % (h * w)).collect(),
        rewards: (0..batch).map(|i| (i % 7) as f32 / 7.0 - 0.5).collect(),
        dones: (0..batch).map(|i| i % 10 == 0).collect(),
        next_holding: vec![false; batch],
        demos: batch / 2,
        shape: [channels, h, w],
    };
    let step = StepConfig {
        gamma: 0.7,
        lr: 1e-5,
        huber_delta: 1.0,
        mask_invalid: false,
        demo_margin: 0.0,
        demo_margin_radius_px: 0.0,
        double_q: false,
    };
    let mut times = vec![];
    for i in 0..reps + 2 {
        let t0 = Instant::now();
        let (next, stats) = train_step(net, None, &mut optimizer, &b, step);
        net = next;
        std::hint::black_box(stats.loss);
        if i >= 2 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let macs = config.macs(h, w) as f64;
    let train_flops = batch as f64 * 2.0 * macs * 5.0;
    let setting = Setting { config, res, batch, backend: backend_name(device) };
    emit("train_step", &mut times, train_flops, &setting);

    let valid = net.valid();
    let x = Tensor::<4>::zeros([1, channels, h, w], &device.clone().without_autodiff());
    let mut times = vec![];
    for i in 0..reps * 3 + 2 {
        let t0 = Instant::now();
        let (p, q) = valid.forward(x.clone());
        std::hint::black_box((p.into_data(), q.into_data()));
        if i >= 2 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    emit("forward_b1_both", &mut times, 2.0 * 2.0 * macs, &Setting { batch: 1, ..setting });
}

/// What runs the convolutions on `device`.
fn backend_name(device: &Device) -> &'static str {
    if nhwc::runs_on(device) {
        "flex + channels-last kernels"
    } else {
        "burn conv2d"
    }
}

/// What a measurement was taken on.
#[derive(Clone, Copy)]
struct Setting<'a> {
    config: &'a FcnConfig,
    res: Resolution,
    batch: usize,
    backend: &'static str,
}

fn emit(what: &str, times: &mut [f64], flops: f64, setting: &Setting<'_>) {
    let Setting { config, res, batch, backend } = *setting;
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    println!(
        "{}",
        json!({"peer": "burn", "what": what, "median_s": med, "min_s": times[0], "reps": times.len(),
               "res": res.to_string(), "in_ch": config.in_channels, "base": config.base, "blocks": config.blocks,
               "skips": config.skips, "stride": config.stride, "batch": batch,
               "threads": rayon_threads(), "gflop": flops / 1e9, "gflop_per_s": flops / 1e9 / med,
               "backend": backend})
    );
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
