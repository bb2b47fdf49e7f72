//! `trainer render`: a task's initial scene as RGB and depth PNGs.

use std::path::{Path, PathBuf};

use anyhow::Result;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::scene::{BLOCK_HALF, CONTAINER_WALL_H};
use dqrm_shared::task::TaskKind;

use crate::image::{save_depth, save_rgb};

#[derive(clap::Args)]
pub struct Args {
    /// Task: stack or kitting.
    #[arg(long)]
    task: TaskKind,
    /// Scene seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output PNG of the RGB view; the depth view goes beside it as `<name>-depth.png`.
    #[arg(long)]
    out: PathBuf,
    /// Camera resolution: WxH (2:1) or paper (320x160), half (160x80), small (64x32).
    #[arg(long, alias = "res", default_value_t = Resolution::DEFAULT)]
    resolution: Resolution,
}

pub fn run(args: Args) -> Result<()> {
    let env = Env::new(EnvConfig::paper(args.task).with_resolution(args.resolution), args.seed);
    let depth_path = depth_path(&args.out);
    save_rgb(env.frame(), &args.out)?;
    // Grey scale up to two stacked blocks.
    save_depth(env.frame(), &depth_path, (4.0 * BLOCK_HALF).max(CONTAINER_WALL_H))?;
    eprintln!("wrote {} and {}", args.out.display(), depth_path.display());
    Ok(())
}

fn depth_path(rgb: &Path) -> PathBuf {
    let stem = rgb.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    rgb.with_file_name(format!("{stem}-depth.png"))
}
