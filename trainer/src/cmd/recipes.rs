//! `trainer recipes`: the recipes, each with the committed result behind
//! it, and `trainer recipes show NAME`: one recipe's resolved settings.

use anyhow::Result;
use dqrm_shared::task::TaskKind;

use crate::recipe::{backing_line, chain, embedded, load, Recipe};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Option<Sub>,
}

#[derive(clap::Subcommand)]
enum Sub {
    /// One recipe: what it is for, its bases, and every setting it gives.
    Show(ShowArgs),
}

#[derive(clap::Args)]
struct ShowArgs {
    /// A recipe's name or a recipe file.
    name: String,
    /// The task, for a recipe that is for either.
    #[arg(long)]
    task: Option<TaskKind>,
    /// The resolved settings as `config.json` holds them (JSON).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        None => list(),
        Some(Sub::Show(show)) => show_one(show),
    }
}

fn list() -> Result<()> {
    println!("{:<16} {:<8} {:<10} {:<8} purpose", "recipe", "task", "camera", "default");
    for recipe in embedded() {
        let (task, camera) = task_and_camera(recipe)?;
        let default = if recipe.default { "yes" } else { "" };
        println!("{:<16} {task:<8} {camera:<10} {default:<8} {}", recipe.name, recipe.about);
        println!("{:<16} backed by: {}", "", backing_line(recipe)?);
    }
    println!(
        "\n`trainer train --task T [--resolution R]` starts from the default recipe of T at R (64x32 without it);"
    );
    println!("`trainer recipes show NAME` prints a recipe's settings, `trainer train --recipe NAME` trains from it.");
    Ok(())
}

fn task_and_camera(recipe: &Recipe) -> Result<(String, String)> {
    let task = recipe.resolved_task()?;
    let camera = recipe.config(Some(task.unwrap_or(TaskKind::Stack)))?.resolution().to_string();
    Ok((task.map_or("either".to_string(), |t| t.to_string()), camera))
}

fn show_one(args: ShowArgs) -> Result<()> {
    let recipe = load(&args.name)?;
    let config = recipe.config(args.task)?;
    if args.json {
        println!("{}", crate::rundir::config_file::to_json(&config));
        return Ok(());
    }
    let names: Vec<String> = chain(&recipe)?.iter().map(|r| r.id().to_string()).collect();
    println!("{} ({})\n{}\n", recipe.id(), recipe.source, recipe.about);
    if !recipe.description.is_empty() {
        println!("{}\n", recipe.description);
    }
    println!("bases: {}", names.join(" -> "));
    println!("backed by: {}\n", backing_line(&recipe)?);
    let set_here: Vec<&str> = recipe.settings.iter().map(|s| s.0.as_str()).collect();
    let fields = crate::recipe::fields_of(&config);
    for (key, value) in fields.iter().filter(|(k, _)| *k != "recipe") {
        let mark = if set_here.contains(&key.as_str()) { "  (this recipe)" } else { "" };
        println!("{key:<22} {value}{mark}");
    }
    Ok(())
}
