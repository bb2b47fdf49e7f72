//! `trainer demos`: oracle demonstrations to a JSON Lines file.

use std::path::PathBuf;

use anyhow::Result;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{EnvConfig, PlaceAnchor, PAPER_HORIZON};
use dqrm_shared::episode::to_jsonl;
use dqrm_shared::task::{OracleOrder, TaskKind};

use crate::files::write_atomic;

#[derive(clap::Args)]
pub struct Args {
    /// Task: stack or kitting.
    #[arg(long)]
    task: TaskKind,
    /// Number of successful demonstrations to keep.
    #[arg(long, default_value_t = 100)]
    n: u64,
    /// Block order of the oracle: fixed (kitting: red, green, blue) or arbitrary.
    #[arg(long, default_value = "fixed", value_parser = crate::config::parse_order)]
    order: OracleOrder,
    /// Output file (JSON Lines, one episode per line).
    #[arg(long)]
    out: PathBuf,
    /// Camera resolution: WxH (2:1) or paper (320x160), half (160x80), small (64x32).
    #[arg(long, alias = "res", default_value_t = Resolution::DEFAULT)]
    resolution: Resolution,
    /// Episode horizon.
    #[arg(long, default_value_t = PAPER_HORIZON)]
    horizon: u32,
    /// What a place's pixel puts there: cup (the paper) or block (the held
    /// block's centre); a run trains on demonstrations of its own `--place`.
    #[arg(long, default_value_t = PlaceAnchor::Cup)]
    place: PlaceAnchor,
    /// First training seed; demonstrations never use test seeds.
    #[arg(long, default_value_t = 0)]
    seed_start: u64,
}

pub fn run(args: Args) -> Result<()> {
    let config = EnvConfig {
        horizon: args.horizon,
        ..EnvConfig::paper(args.task).with_resolution(args.resolution).with_place(args.place)
    };
    eprintln!(
        "demos: task={} n={} order={:?} res={} horizon={} place={} seeds from {} -> {}",
        args.task,
        args.n,
        args.order,
        args.resolution,
        args.horizon,
        args.place,
        args.seed_start,
        args.out.display()
    );
    let episodes = crate::demos::generate(config, args.order, args.n, args.seed_start)?;
    write_atomic(&args.out, to_jsonl(&episodes).as_bytes())?;
    eprintln!("wrote {} demonstrations to {}", episodes.len(), args.out.display());
    Ok(())
}
