//! `trainer index`: the shipped runs' index (`index.json`), which lets the
//! web app explore a runs folder bundled with it, with no lab server.

use std::path::PathBuf;

use anyhow::{bail, Result};
use dqrm_shared::api::SHIPPED_INDEX;

use crate::files::write_atomic;
use crate::serve::shipped;

#[derive(clap::Args)]
pub struct Args {
    /// The runs folder to index (the web app bundles static/runs).
    #[arg(default_value = "static/runs")]
    runs_dir: PathBuf,
    /// Only check that the folder's index.json is today's (exit 1 if not).
    #[arg(long)]
    check: bool,
}

pub fn run(args: Args) -> Result<()> {
    let text = shipped::to_json(&shipped::index(&args.runs_dir)?);
    let path = args.runs_dir.join(SHIPPED_INDEX);
    if args.check {
        let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
        if on_disk != text {
            bail!("{} is out of date: run `trainer index {}`", path.display(), args.runs_dir.display());
        }
        eprintln!("{} is up to date", path.display());
        return Ok(());
    }
    write_atomic(&path, text.as_bytes())?;
    eprintln!("wrote {}", path.display());
    Ok(())
}
