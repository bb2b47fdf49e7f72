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
    /// Several sweeps run as one queue, in the order given.
    Run {
        #[arg(required = true)]
        sweeps: Vec<PathBuf>,
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Threads of each cell's network (default: the machine's cores
        /// shared out among the jobs). Set it when other work shares the
        /// machine: two sweeps run side by side each think they own every
        /// core, and their threads' busy waits then cost both.
        #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
        threads: Option<usize>,
        /// Only the cells of these training seeds (e.g. `0,1,2` or `0-2`),
        /// to run a long sweep in parts with every variant on the same seeds.
        #[arg(long, value_parser = parse_seeds)]
        seeds: Option<Seeds>,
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

/// A list of seeds on the command line (a type of its own: clap reads a
/// bare `Vec` as a repeated option).
#[derive(Clone, Debug, PartialEq)]
struct Seeds(Vec<u64>);

/// `0,1,2`, `0-2` or a mix (`0-2,5`): the seeds, in order, each once.
fn parse_seeds(text: &str) -> Result<Seeds, String> {
    let number = |s: &str| s.trim().parse::<u64>().map_err(|_| format!("{s:?} is not a seed; write e.g. 0,1,2 or 0-2"));
    let mut seeds = vec![];
    for part in text.split(',') {
        let (lo, hi) = match part.split_once('-') {
            Some((lo, hi)) => (number(lo)?, number(hi)?),
            None => (number(part)?, number(part)?),
        };
        if lo > hi {
            return Err(format!("{part:?} is an empty range; write the lower seed first"));
        }
        seeds.extend((lo..=hi).filter(|s| !seeds.contains(s)).collect::<Vec<_>>());
    }
    Ok(Seeds(seeds))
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
        Command::Run { sweeps, jobs, threads, seeds } => {
            let mut seen = vec![];
            for sweep in &sweeps {
                let path =
                    sweep.canonicalize().with_context(|| format!("{} is not a sweep folder", sweep.display()))?;
                if seen.contains(&path) {
                    bail!("{} is given twice; name each sweep once", sweep.display());
                }
                seen.push(path);
            }
            let sweeps = sweeps.iter().map(|s| SweepDir::open(s)).collect::<Result<Vec<_>>>()?;
            let selection = local::Selection { seeds: seeds.map(|s| s.0) };
            let trained = local::run_local(&sweeps, &selection, jobs, threads)?;
            eprintln!("{trained} cells trained now; every chosen cell is done");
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

#[cfg(test)]
mod tests {
    use super::{parse_seeds, Seeds};

    #[test]
    fn seed_lists_read_ranges_and_lists() {
        assert_eq!(parse_seeds("0-2,5"), Ok(Seeds(vec![0, 1, 2, 5])));
        assert_eq!(parse_seeds("3"), Ok(Seeds(vec![3])));
        assert_eq!(parse_seeds("1,0-1"), Ok(Seeds(vec![1, 0])));
        assert!(parse_seeds("2-0").expect_err("a reversed range").contains("empty range"));
        assert!(parse_seeds("a").expect_err("a word").contains("not a seed"));
        assert!(parse_seeds("").expect_err("nothing").contains("not a seed"));
    }
}
