use std::collections::BTreeSet;

use dqrm_shared::camera::Resolution;
use dqrm_shared::net::NetPreset;
use dqrm_shared::task::TaskKind;

use super::select::default_for;
use super::*;

fn given(fields: &[&str]) -> BTreeSet<String> {
    fields.iter().map(|f| f.to_string()).collect()
}

#[test]
fn every_recipe_resolves_to_a_valid_config_named_as_its_file() {
    let recipes = embedded();
    assert!(recipes.len() >= 9, "{} recipes", recipes.len());
    for r in recipes {
        assert_eq!(r.source, format!("recipes/{}.toml", r.name), "a recipe is named as its file");
        assert!(r.version >= 1 && !r.about.is_empty() && !r.about.contains('\n'), "{}", r.name);
        for task in [TaskKind::Stack, TaskKind::Kitting] {
            if r.resolved_task().expect("a chain").is_some_and(|t| t != task) {
                continue;
            }
            let config = r.config(Some(task)).expect("resolves");
            assert_eq!(config.recipe, Some(r.id()));
            config.validate().unwrap_or_else(|e| panic!("{} for {task}: {e}", r.name));
        }
    }
}

#[test]
fn each_task_and_camera_has_one_default_and_it_is_backed_by_a_committed_summary() {
    for task in [TaskKind::Stack, TaskKind::Kitting] {
        for res in [Resolution::SMALL, Resolution::HALF, Resolution::PAPER] {
            let defaults: Vec<&Recipe> = embedded()
                .iter()
                .filter(|r| r.default && r.resolved_task().ok().flatten() == Some(task))
                .filter(|r| r.config(None).expect("resolves").resolution() == res)
                .collect();
            assert_eq!(
                defaults.len(),
                1,
                "{task} at {res}: {:?}",
                defaults.iter().map(|r| &r.name).collect::<Vec<_>>()
            );
            assert_eq!(default_for(task, res).map(|r| r.name), Some(defaults[0].name.clone()));
            assert!(!defaults[0].backed_by.is_empty(), "{} names its result", defaults[0].name);
        }
    }
    for r in embedded() {
        for b in &r.backed_by {
            let (_, group) = b.group().unwrap_or_else(|e| panic!("{}: {e:#}", r.name));
            assert!(!group.runs.is_empty());
        }
        backing_line(r).expect("a line");
    }
}

#[test]
fn the_backing_line_is_read_from_the_summary() {
    let line = backing_line(&load("kitting-64").expect("embedded")).expect("a line");
    assert!(line.starts_with("15 of 15 seeds ≥90% on 200 scenes"), "{line}");
    assert!(line.contains("15 of 15 never below 80% after") && line.contains("97.9% from batch step 500"), "{line}");
    assert!(line.ends_with("(kitting-ablation-place-block-10-reeval + defaults-kitting-64-reeval)"), "{line}");
    let old = backing_line(&load("paper-loop-cpu").expect("embedded")).expect("a line");
    assert!(old.contains("whether they held: not recorded"), "a version 1 summary: {old}");
}

#[test]
fn the_paper_recipe_is_the_appendix() {
    let c = load("paper").expect("embedded").config(Some(TaskKind::Stack)).expect("resolves");
    assert_eq!((c.net.preset, c.resolution(), c.fcn(6).stride), (NetPreset::Paper, Resolution::PAPER, 1));
    assert_eq!(
        (c.optim.lr, c.optim.lr_warmup, c.optim.batch_size, c.optim.train_every, c.loss.gamma),
        (1e-5, 0, 64, 8, 0.7)
    );
    assert_eq!(
        (c.explore.epsilon, c.setup.horizon, c.optim.demo_buffer, c.optim.explore_buffer, c.setup.demos),
        (0.3, 8, 1000, 1000, 10)
    );
    assert!(
        !c.explore.mask_invalid
            && c.loss.initial_q == 0.0
            && c.loss.target_update_every == 0
            && c.loss.demo_margin == 0.0
    );
    let cpu = load("paper-loop-cpu").expect("embedded").config(Some(TaskKind::Stack)).expect("resolves");
    assert_eq!(
        (cpu.net.preset, cpu.resolution(), cpu.optim.lr, cpu.explore.mask_invalid),
        (NetPreset::Cpu, Resolution::SMALL, 3e-3, false)
    );
}

#[test]
fn bad_recipes_are_errors_naming_the_file_and_line() {
    let err = |text: &str| format!("{:#}", Recipe::parse(text, "mine.toml").expect_err("refused"));
    let head = "name = \"mine\"\nversion = 1\nabout = \"x\"\n[settings]\n";
    assert!(err(&format!("{head}lr = 1e-3\nlr_warmpu = 3\n"))
        .contains("mine.toml:6: \"lr_warmpu\" is not a training setting"));
    assert!(err(&format!("{head}lr = \"fast\"\n")).contains("mine.toml:5: lr = \"fast\" does not read"));
    assert!(err(&format!("{head}task = \"stack\"\n")).contains("mine.toml:5"));
    assert!(err("name = \"mine\"\nversion = 1\nabout = \"x\"\nflavour = 2\n").contains("flavour"));
    assert!(err("name = \"mine\"\nabout = \"x\"\n").contains("version"));
}

#[test]
fn a_file_recipe_overrides_its_base_and_a_cycle_is_an_error() {
    let dir = std::env::temp_dir().join(format!("dqrm-recipes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp folder");
    let write = |name: &str, base: &str| {
        let text =
            format!("name = \"{name}\"\nversion = 2\nabout = \"a test\"\nbase = \"{base}\"\n[settings]\nseed = 7\n");
        std::fs::write(dir.join(format!("{name}.toml")), text).expect("written");
        dir.join(format!("{name}.toml")).display().to_string()
    };
    let mine = write("mine", "kitting-64");
    let c = load(&mine).expect("a file").config(None).expect("resolves");
    assert_eq!((c.setup.seed, c.loss.demo_margin, c.setup.task), (7, 0.05, TaskKind::Kitting));
    assert_eq!(c.recipe, Some(RecipeId { name: "mine".into(), version: 2 }));
    write("a", "b.toml");
    let b = write("b", "a.toml");
    let e = format!("{:#}", load(&b).and_then(|r| r.config(None)).expect_err("a cycle"));
    assert!(e.contains("cycle: b -> a -> b"), "{e}");
    let e = format!("{:#}", load("no-such-recipe").expect_err("unknown"));
    assert!(e.contains("kitting-64") && e.contains("trainer recipes"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn flags_and_sets_override_the_default_recipe() {
    let parsed = TrainConfig::defaults(TaskKind::Kitting).with(|c| (c.setup.seed, c.optim.lr) = (4, 2e-3));
    let sets = ["place=cup".to_string(), "demo-margin=0.1".to_string()];
    let o = Overrides {
        parsed: &parsed,
        given: &given(&["task", "seed", "lr"]),
        recipe: None,
        sets: &sets,
        demos_resolution: None,
    };
    let r = resolve_train(&o).expect("resolves");
    assert_eq!(r.recipe.name, "kitting-64");
    let c = &r.config;
    assert_eq!((c.setup.seed, c.optim.lr, c.loss.demo_margin, c.loss.target_update_every), (4, 2e-3, 0.1, 20));
    assert_eq!(c.setup.place, dqrm_shared::env::PlaceAnchor::Cup);
    let changed: Vec<&str> = r.changed.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(changed, ["demo_margin", "lr", "place", "seed"]);
    // The demonstrations' camera picks the recipe; a flag names it instead.
    let at_320 = Overrides { demos_resolution: Some(Resolution::PAPER), sets: &[], ..o };
    assert_eq!(resolve_train(&at_320).expect("resolves").recipe.name, "kitting-320");
    let twice = ["lr=1e-4".to_string()];
    let e = resolve_train(&Overrides { sets: &twice, ..at_320 }).err().expect("given twice");
    assert!(format!("{e}").contains("give it once"), "{e}");
    let none = Overrides { given: &given(&[]), sets: &[], ..at_320 };
    assert!(format!("{}", resolve_train(&none).err().expect("no task")).contains("--task"));
}

#[test]
fn cpu_base_is_the_built_in_defaults_so_older_runs_and_tests_stay_reachable() {
    for task in [TaskKind::Stack, TaskKind::Kitting] {
        let base = load("cpu-base").expect("embedded").config(Some(task)).expect("resolves");
        assert_eq!(TrainConfig { recipe: None, ..base }, TrainConfig::defaults(task), "{task}");
    }
}
