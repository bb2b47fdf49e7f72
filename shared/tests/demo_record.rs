//! Demonstrations authored as task + seed + actions: a valid one records
//! the same episode the oracle did (as a person's), and each way of being
//! invalid is refused with what to change.

use dqrm_shared::api::DemoUpload;
use dqrm_shared::camera::Resolution;
use dqrm_shared::demo::{demo_id, record, DemoError};
use dqrm_shared::env::{Action, Env, EnvConfig, Primitive};
use dqrm_shared::episode::{replay, rollout, to_jsonl, BoundsError, Episode, Source};
use dqrm_shared::task::{OracleOrder, TaskKind};
use dqrm_shared::world::PhysicsConfig;

fn oracle_episode(task: TaskKind, seed: u64) -> Episode {
    let mut env = Env::new(EnvConfig::paper(task).with_resolution(Resolution::SMALL), seed);
    let mut oracle = dqrm_shared::oracle::oracle(task, OracleOrder::Fixed, seed);
    let episode = rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Fixed });
    assert!(episode.success, "the oracle solves {task} seed {seed}");
    episode
}

fn upload_of(episode: &Episode) -> DemoUpload {
    DemoUpload {
        task: episode.task,
        seed: episode.seed,
        resolution: episode.resolution,
        horizon: episode.horizon,
        place: episode.place,
        actions: episode.actions().collect(),
    }
}

#[test]
fn a_valid_demonstration_records_the_oracles_episode_as_a_persons() {
    for task in TaskKind::ALL {
        let oracle = oracle_episode(task, 4);
        let recorded = record(&upload_of(&oracle), PhysicsConfig::default()).expect("the oracle's actions are valid");
        assert_eq!(recorded.source, Source::Human);
        assert_eq!(Episode { source: oracle.source.clone(), ..recorded.clone() }, oracle);
        replay(&recorded, PhysicsConfig::default()).expect("the recording replays exactly");
        let id = demo_id(&recorded, to_jsonl([&recorded]).as_bytes());
        assert!(id.starts_with(&format!("{task}-4-")) && id.len() == format!("{task}-4-").len() + 16, "{id}");
    }
}

#[test]
fn invalid_demonstrations_are_refused_with_the_reason() {
    let oracle = oracle_episode(TaskKind::Stack, 2);
    let valid = upload_of(&oracle);
    let refuse = |upload: DemoUpload| record(&upload, PhysicsConfig::default()).expect_err("refused");

    let short = DemoUpload { actions: valid.actions[..1].to_vec(), ..valid.clone() };
    assert!(matches!(refuse(short), DemoError::GoalNotReached { steps: 1, .. }));

    let mut extra = valid.clone();
    extra.actions.push(Action::pick(1, 1));
    let err = refuse(extra);
    assert_eq!(err, DemoError::AfterGoal { step: 2, extra: 1 });
    assert!(err.to_string().contains("remove the 1 action(s) after it"), "{err}");

    let mut outside = valid.clone();
    outside.actions[1] = Action { primitive: Primitive::Place, u: 64, v: 3 };
    let err = refuse(outside);
    assert!(matches!(err, DemoError::Bounds(BoundsError::OutOfImage { step: 2, u: 64, v: 3, .. })));
    assert!(err.to_string().contains("outside the 64x32 image"), "{err}");

    assert_eq!(refuse(DemoUpload { seed: 1_000_000_007, ..valid.clone() }), DemoError::TestSeed(1_000_000_007));
    assert_eq!(
        refuse(DemoUpload { seed: 1 << 60, ..valid.clone() }),
        DemoError::Bounds(BoundsError::SeedTooLarge(1 << 60))
    );
    assert_eq!(refuse(DemoUpload { actions: vec![], ..valid.clone() }), DemoError::NoActions);
    assert_eq!(refuse(DemoUpload { horizon: 0, ..valid.clone() }), DemoError::Horizon(0));
    assert_eq!(
        refuse(DemoUpload { horizon: 1, ..valid.clone() }),
        DemoError::Bounds(BoundsError::TooManyActions { actions: 2, horizon: 1 })
    );
    let skewed = DemoUpload { resolution: Resolution { width: 100, height: 80 }, ..valid.clone() };
    assert!(refuse(skewed).to_string().contains("not 2:1"));
    // 2:1 but no run trains there: a replay at 2048x1024 rendered 2 M pixels.
    let huge = Resolution { width: 2048, height: 1024 };
    assert_eq!(refuse(DemoUpload { resolution: huge, ..valid.clone() }), DemoError::Resolution(huge));
    assert_eq!(refuse(DemoUpload { horizon: 17, ..valid }), DemoError::Horizon(17));
}
