//! `trainer serve`: the lab server over a runs folder and a
//! demonstrations folder (see `crate::serve`).

use std::path::PathBuf;

use anyhow::Result;

use crate::serve::{Options, Server};

#[derive(clap::Args)]
pub struct Args {
    /// Folder of training runs (as `trainer train --runs-dir`).
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    #[command(flatten)]
    options: Options,
}

pub fn run(args: Args) -> Result<()> {
    Server::bind(args.runs_dir, &args.options)?.serve()
}
