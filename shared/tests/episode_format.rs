//! The episode format: round trips, files written by earlier versions, and
//! clear errors for malformed records.

use dqrm_shared::env::{Env, EnvConfig, PlaceAnchor};
use dqrm_shared::episode::{parse_episode, parse_jsonl, replay, rollout, to_jsonl, EpisodeError, Source};
use dqrm_shared::task::{OracleOrder, TaskKind};
use dqrm_shared::world::PhysicsConfig;

/// Written by format version 1 (`trainer demos --res small`).
const V1: &str = include_str!("fixtures/episodes-v1.jsonl");

fn demo(task: TaskKind, seed: u64) -> dqrm_shared::episode::Episode {
    let mut env = Env::new(EnvConfig::paper(task), seed);
    let order = OracleOrder::Arbitrary;
    let mut oracle = dqrm_shared::oracle::oracle(task, order, seed);
    rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order })
}

#[test]
fn episodes_round_trip_through_json_lines() {
    let episodes = vec![demo(TaskKind::Stack, 1), demo(TaskKind::Kitting, 2)];
    let text = to_jsonl(&episodes);
    assert_eq!(parse_jsonl(&text).expect("own output parses"), episodes);
}

#[test]
fn version_1_files_still_parse_and_replay_exactly() {
    let episodes = parse_jsonl(V1).expect("v1 fixture parses");
    assert_eq!(episodes.len(), 4);
    for e in &episodes {
        assert!(e.success);
        let env = replay(e, PhysicsConfig::default()).unwrap_or_else(|err| {
            panic!(
                "{} seed {}: {err}. If the simulation changed on purpose (see the golden hashes in \
                 determinism.rs), re-mint this fixture with `trainer demos --res small`.",
                e.task, e.seed
            )
        });
        assert!(env.is_goal());
    }
}

#[test]
fn replaying_a_saved_demonstration_reaches_its_recorded_final_features() {
    let e = demo(TaskKind::Kitting, 9);
    let reread = parse_episode(&e.to_json_line()).expect("parses");
    let env = replay(&reread, PhysicsConfig::default()).expect("replays");
    assert_eq!(Some(env.features()), e.steps.last().map(|s| s.features));
}

/// The paper's place primitive is written as before (no `place` key); the
/// block anchor is written, read back, and replays with that primitive.
#[test]
fn the_place_anchor_is_written_only_when_not_the_cup() {
    let cup = demo(TaskKind::Kitting, 5);
    assert!(!cup.to_json_line().contains("\"place\":"));
    let mut env = Env::new(EnvConfig::paper(TaskKind::Kitting).with_place(PlaceAnchor::Block), 5);
    let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Kitting, OracleOrder::Arbitrary, 5);
    let block = rollout(&mut env, oracle.as_mut(), 5, Source::Oracle { order: OracleOrder::Arbitrary });
    assert!(block.success);
    let line = block.to_json_line();
    assert!(line.contains("\"place\":\"block\""), "{line}");
    let reread = parse_episode(&line).expect("parses");
    assert_eq!((reread.place, reread.version, cup.version), (PlaceAnchor::Block, 2, 1));
    let replayed = replay(&reread, PhysicsConfig::default()).expect("replays with the block anchor");
    assert_eq!(replayed.config().place, PlaceAnchor::Block);
}

#[test]
fn tampered_demonstration_fails_replay_with_the_step() {
    let mut e = demo(TaskKind::Stack, 4);
    e.steps[1].action.u = (e.steps[1].action.u + 40) % e.resolution.width;
    let err = replay(&e, PhysicsConfig::default()).expect_err("moved place misses the other block");
    assert!(err.to_string().contains("step 1"), "{err}");
}

#[test]
fn malformed_records_give_clear_errors() {
    let good = demo(TaskKind::Stack, 3).to_json_line();
    let cases: Vec<(String, &str)> = vec![
        (good[..good.len() / 2].to_string(), "not a valid episode record"),
        (good.replace("\"dqrm-episode\"", "\"other\""), "is not \"dqrm-episode\""),
        (good.replace("\"version\":1", "\"version\":99"), "newer than this build"),
        (good.replace("a_on_table", "x_on_table"), "propositions differ"),
        (good.replace("\"task\":\"stack\"", "\"task\":\"juggle\""), "unknown variant"),
        (good.replace("\"width\":320", "\"width\":300"), "not 2:1"),
        (good.replace("\"seed\":3", "\"seed\":9007199254740993"), "above 2^53"),
        (good.replace("\"success\"", "\"extra\":1,\"success\""), "unknown field"),
    ];
    for (text, expected) in cases {
        match parse_episode(&text) {
            Err(e) => assert!(e.to_string().contains(expected), "{e} should mention {expected:?}"),
            Ok(_) => panic!("{text} should not parse"),
        }
    }
    let err = parse_jsonl(&format!("{good}\n\n{{}}\n")).expect_err("third line is bad");
    assert!(matches!(err, EpisodeError::Parse { line: 3, .. }), "{err}");
}

#[test]
fn out_of_image_action_in_a_file_is_rejected() {
    let e = demo(TaskKind::Stack, 3);
    let text = e.to_json_line().replacen(&format!("\"u\":{}", e.steps[0].action.u), "\"u\":320", 1);
    let err = parse_episode(&text).expect_err("u = 320 is outside 320x160");
    assert!(err.to_string().contains("outside the 320x160 image"), "{err}");
}
