//! `trainer replay`: checks that an episode file replays exactly.

use std::path::PathBuf;

use anyhow::{bail, Result};
use dqrm_shared::episode::replay;
use dqrm_shared::world::PhysicsConfig;

use crate::files::read_episodes;
use crate::progress::bar;

#[derive(clap::Args)]
pub struct Args {
    /// Episode or demonstration file (JSON Lines).
    file: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let episodes = read_episodes(&args.file)?;
    let progress = bar(episodes.len() as u64, "replay");
    let mut bad = vec![];
    for (i, e) in episodes.iter().enumerate() {
        if let Err(err) = replay(e, PhysicsConfig::default()) {
            bad.push(format!("episode {} (line {}, seed {}): {err}", i, i + 1, e.seed));
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    if !bad.is_empty() {
        bail!("{} of {} episodes do not replay:\n{}", bad.len(), episodes.len(), bad.join("\n"));
    }
    println!("all {} episodes of {} replay exactly", episodes.len(), args.file.display());
    Ok(())
}
