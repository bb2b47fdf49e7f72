//! `trainer sweep`: plan a sweep of training runs, run its cells (one, all
//! locally, or as a Slurm job array) and see where they stand. Results:
//! `trainer compare sweeps/NAME`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use crate::sweep::cell::{run_cell, Outcome};
use crate::sweep::slurm::{submit, write_sbatch, SlurmOptions};
use crate::sweep::{local, status, Spec, SweepDir};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Write sweeps/NAME/sweep.json from a spec (TOML, or JSON by extension):
    /// `[fixed]` settings and `[axes]`, each a training setting with a list of
    /// values; the cells are their product.
    Plan {
        /// The spec file.
        spec: PathBuf,
        /// The sweep folder to create.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one cell to its end: nothing if it is done, a resume if it was
    /// interrupted, nothing if another process is running it.
    Cell {
        sweep: PathBuf,
        #[arg(long)]
        index: usize,
    },
    /// Run every unfinished cell on this machine, N at a time (the cores
    /// shared out); run again after a stop to finish what is missing.
    Run {
        sweep: PathBuf,
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Write sweeps/NAME/slurm.sbatch (one array task per cell, requeued
    /// tasks resume) and, with --submit, submit it with sbatch.
    Slurm {
        sweep: PathBuf,
        #[command(flatten)]
        options: SlurmOptions,
        /// Submit the job (prints its id).
        #[arg(long)]
        submit: bool,
    },
    /// A table of the cells: pending, running, done or failed, batch steps,
    /// last greedy success.
    Status { sweep: PathBuf },
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Plan { spec, out } => {
            let text = std::fs::read_to_string(&spec).with_context(|| format!("reading {}", spec.display()))?;
            let is_json = spec.extension().is_some_and(|e| e == "json");
            let spec = Spec::parse(&text, is_json).with_context(|| format!("in {}", spec.display()))?;
            let sweep = SweepDir::plan(&out, spec)?;
            println!("{} cells in {}", sweep.sweep.cells.len(), out.join(crate::sweep::SWEEP_FILE).display());
            for cell in &sweep.sweep.cells {
                eprintln!("  {}", cell.name);
            }
        }
        Command::Cell { sweep, index } => {
            let sweep = SweepDir::open(&sweep)?;
            match run_cell(&sweep, index)? {
                Outcome::AlreadyDone => eprintln!("cell {index} is done already"),
                Outcome::Busy(holder) => {
                    bail!("cell {index} is being trained by another process ({holder}); not started")
                }
                Outcome::Trained { resumed } => {
                    eprintln!("cell {index} trained to its end{}", if resumed { " (resumed)" } else { "" })
                }
            }
        }
        Command::Run { sweep, jobs } => {
            let sweep = SweepDir::open(&sweep)?;
            let trained = local::run_local(&sweep, jobs)?;
            eprintln!("{trained} cells trained now; all {} done", sweep.sweep.cells.len());
        }
        Command::Slurm { sweep, options, submit: go } => {
            let sweep = SweepDir::open(&sweep)?;
            let script = write_sbatch(&sweep, &options)?;
            eprintln!("wrote {}", script.display());
            if go {
                println!("{}", submit(&script)?);
            }
        }
        Command::Status { sweep } => {
            let sweep = SweepDir::open(&sweep)?;
            print!("{}", status::table(&sweep));
            if sweep.sweep.cells.is_empty() {
                bail!("the sweep has no cells");
            }
        }
    }
    Ok(())
}
