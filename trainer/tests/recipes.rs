//! Recipes as a user meets them: `trainer recipes`, the defaults of
//! `trainer train`, overrides, and the help text.

use std::process::{Command, Output};

fn trainer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trainer")).args(args).output().expect("the trainer binary runs")
}

fn stdout(out: &Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The config `trainer train ARGS --dry-run` would train.
fn dry_run(args: &[&str]) -> serde_json::Value {
    let out = trainer(&[&["train"], args, &["--dry-run"]].concat());
    serde_json::from_str(&stdout(&out)).expect("a config")
}

#[test]
fn recipes_lists_each_with_the_result_behind_it() {
    let text = stdout(&trainer(&["recipes"]));
    let line = |name: &str| text.lines().skip_while(|l| !l.starts_with(name)).nth(1).unwrap_or_default().to_string();
    assert!(line("kitting-64 ").contains("15 of 15 seeds ≥90% on 200 scenes"), "{text}");
    assert!(line("kitting-64 ").contains("97.9% from batch step 500"), "{text}");
    for name in
        ["paper ", "paper-loop-cpu", "cpu-base", "stack-64", "stack-160", "stack-320", "kitting-160", "kitting-320"]
    {
        assert!(text.lines().any(|l| l.starts_with(name)), "{name} in {text}");
    }
    let show = stdout(&trainer(&["recipes", "show", "kitting-320"]));
    assert!(
        show.contains("bases: paper v1 -> paper-loop-cpu v1 -> cpu-base v1 -> kitting-64 v1 -> kitting-320 v1"),
        "{show}"
    );
    assert!(
        show.lines().any(|l| l.starts_with("lr ") && l.contains("0.0005") && l.contains("(this recipe)")),
        "{show}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&stdout(&trainer(&["recipes", "show", "paper", "--task", "stack", "--json"])))
            .expect("JSON");
    assert_eq!((json["preset"].as_str(), json["lr"].as_f64()), (Some("paper"), Some(1e-5)));
}

#[test]
fn train_starts_from_the_recipe_that_holds_for_its_task_and_camera() {
    let kitting = dry_run(&["--task", "kitting"]);
    assert_eq!((kitting["version"].as_u64(), kitting["recipe"]["name"].as_str()), (Some(13), Some("kitting-64")));
    assert_eq!((kitting["demo_margin"].as_f64(), kitting["place"].as_str()), (Some(0.05), Some("block")));
    let paper = dry_run(&["--task", "kitting", "--resolution", "320x160", "--seed", "31"]);
    assert_eq!(
        (paper["recipe"]["name"].as_str(), paper["lr"].as_f64(), paper["seed"].as_u64()),
        (Some("kitting-320"), Some(5e-4), Some(31))
    );
    assert_eq!(dry_run(&["--task", "stack", "--resolution", "half"])["recipe"]["name"], "stack-160");
    let set = dry_run(&["--recipe", "paper-loop-cpu", "--task", "stack", "--set", "lr=1e-3", "--set", "place=block"]);
    assert_eq!(
        (set["lr"].as_f64(), set["place"].as_str(), set["mask_invalid"].as_bool()),
        (Some(1e-3), Some("block"), Some(false))
    );
    // What it cannot resolve, it says how to fix, and trains nothing.
    let out = trainer(&["train", "--set", "lr=1e-3", "--dry-run"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("name a task"));
    let out = trainer(&["train", "--task", "stack", "--set", "lr_warmpu=3", "--dry-run"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"lr_warmpu\" is not a training setting"));
    let out = trainer(&["train", "--recipe", "kitting-99", "--dry-run"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("use one of"));
}

#[test]
fn train_help_has_headings_and_says_what_settings_do() {
    let help = stdout(&trainer(&["train", "--help"]));
    let headings = [
        "Task and demonstrations:",
        "Network:",
        "Acting and exploration:",
        "Optimisation:",
        "Loss and targets:",
        "Evaluation and checkpoints:",
        "Device:",
    ];
    let at: Vec<Option<usize>> = headings.iter().map(|h| help.lines().position(|l| l == *h)).collect();
    assert!(at.iter().all(Option::is_some) && at.windows(2).all(|w| w[0] < w[1]), "{headings:?} in order: {help}");
    assert!(!help.contains("RESULTS") && !help.contains("docs/"), "{help}");
    let dated = help
        .split(|c: char| !c.is_ascii_digit() && c != '-')
        .any(|w| w.len() == 10 && w.starts_with("20") && w.matches('-').count() == 2);
    assert!(!dated, "a date in --help: {help}");
    // One spelling of the camera in every command that has one.
    for command in ["demos", "render", "train", "classify"] {
        let help = stdout(&trainer(&[command, "--help"]));
        assert!(help.contains("--resolution <RESOLUTION>"), "{command}: {help}");
    }
}
