use dqrm_shared::net::checkpoint::CheckpointMeta;
use dqrm_shared::rm::RewardMachine;

use super::*;
use crate::timeline::tests::{oracle_episode as oracle, oracle_episode_in};

#[test]
fn a_demonstration_by_clicks_is_uploadable_and_builds_an_rm() {
    let episode = oracle(1);
    let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 1);
    assert!(app.upload().is_none() && app.rm_view().is_none());
    for a in episode.actions() {
        app.click(a.u, a.v, 0.0).expect("click");
        assert!(app.animating(1.0), "each step animates the arm");
    }
    assert!(!app.animating(1e9));
    let upload = app.upload().expect("the goal was reached");
    assert_eq!(upload.actions, episode.actions().collect::<Vec<_>>());
    let recorded = dqrm_shared::demo::record(&upload, Default::default()).expect("the server would accept it");
    assert_eq!(recorded.final_state_hash, episode.final_state_hash);
    app.keep_demo().expect("kept");
    app.keep_demo().expect("kept once");
    assert_eq!(app.demos.len(), 1);
    let (rm, u, _) = app.rm_view().expect("an RM from one demonstration");
    assert_eq!(rm.demonstrations, 1);
    assert!(rm.is_goal(u), "the scene is at the goal");
}

#[test]
fn a_replay_is_read_only_and_a_shared_link_reopens_the_state() {
    let episode = oracle(2);
    let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 0);
    app.open_replay(Mode::Replay { run: "r".into(), file: "f".into(), index: 0 }, &episode).expect("replays");
    assert!(app.click(1, 1, 0.0).is_err());
    app.seek(usize::MAX, 0.0).expect("seek");
    let link = app.share();
    let mut other = App::new(TaskKind::Kitting, Resolution::SMALL, 9);
    other.open_shared(&link).expect("opens");
    assert_eq!(other.timeline.state_hash(), episode.final_state_hash);
    assert!(other.is_live());
}

#[test]
fn the_scene_draws_the_static_parts_the_blocks_and_the_arm() {
    let app = App::new(TaskKind::Stack, Resolution::SMALL, 3);
    let boxes = app.boxes(0.0);
    let layout = app.timeline.env().world().layout();
    let blocks = app.timeline.env().world().num_blocks();
    assert!(boxes.len() > dqrm_shared::world::static_boxes(layout).len() + blocks + 3);
}

const SHIPPED_RUN: &str = "stack__dqrm__0__default";
const SHIPPED_META: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../static/runs/stack__dqrm__0__default/checkpoints/step-100/checkpoint.json"
));
const SHIPPED_RM: &str =
    include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../static/runs/stack__dqrm__0__default/rm.json"));

/// The shipped stacking checkpoint's policy, as the page loads it: the
/// run's RM only when the description does not hold its own.
fn shipped_policy() -> LoadedPolicy {
    let meta = CheckpointMeta::from_json(SHIPPED_META).expect("the shipped checkpoint description");
    let rm = RewardMachine::from_json(SHIPPED_RM).expect("the shipped rm.json");
    let older = (!meta.is_complete()).then_some((rm, false));
    let spec = meta.policy(older).expect("the description and the RM make a policy");
    LoadedPolicy { run: SHIPPED_RUN.into(), checkpoint: "step-100".into(), spec }
}

/// Heatmaps of the current state whose greedy action is `action`.
fn heat_choosing(app: &App, action: Action) -> HeatState {
    let res = app.timeline.config().resolution;
    let n = (res.width * res.height) as usize;
    let (mut pick, mut place) = (vec![0.0; n], vec![0.0; n]);
    let map = if action.primitive == Primitive::Pick { &mut pick } else { &mut place };
    map[res.index(action.u, action.v)] = 0.25;
    HeatState { key: app.heat_key(), heatmaps: Heatmaps { resolution: res, pick, place }, ms: 1.0, roundtrip_ms: 2.0 }
}

#[test]
fn a_policy_for_another_scene_brings_its_own_and_reads_its_rm() {
    let mut app = App::new(TaskKind::Kitting, Resolution::SMALL, 7);
    assert!(app.greedy_step(0.0).expect_err("no policy").contains("load a checkpoint"));
    app.set_policy(shipped_policy());
    let config = app.timeline.config();
    assert_eq!((config.task, config.resolution, app.timeline.seed()), (TaskKind::Stack, Resolution::PAPER, 7));
    let policy = app.policy.as_ref().expect("loaded");
    assert_eq!(policy.key(), format!("{SHIPPED_RUN}/step-100"));
    let input = policy.input(app.timeline.env()).expect("the policy reads this scene");
    assert_eq!(input.len(), policy.spec.input.len());
    let (rm, _, caption) = app.rm_view().expect("the policy's RM");
    assert_eq!((rm.len(), caption), (3, "the policy's reward machine"));
    let kitting = Timeline::new(EnvConfig::paper(TaskKind::Kitting).with_resolution(Resolution::SMALL), 7);
    assert!(policy.input(kitting.env()).expect_err("another task").contains("trained on stack"));
    assert_eq!(app.greedy_step(0.0), Err("the heatmaps are still coming".into()));
}

/// A policy trained placing by the block brings live scenes that place by
/// the block, and their links carry it.
#[test]
fn a_policy_placing_by_the_block_brings_scenes_that_do() {
    use dqrm_shared::env::PlaceAnchor;
    let mut app = App::new(TaskKind::Stack, Resolution::PAPER, 3);
    let mut policy = shipped_policy();
    policy.spec = policy.spec.with_place(PlaceAnchor::Block);
    app.set_policy(policy);
    assert_eq!(app.timeline.config().place, PlaceAnchor::Block);
    app.go_live(TaskKind::Stack, Resolution::PAPER, 4);
    assert_eq!(app.timeline.config().place, PlaceAnchor::Block, "a new seed keeps the policy's primitive");
    assert_eq!(app.share().place, PlaceAnchor::Block);
    app.go_live(TaskKind::Kitting, Resolution::PAPER, 4);
    assert_eq!(app.timeline.config().place, PlaceAnchor::Cup, "another task is the paper's");
}

#[test]
fn autoplay_acts_greedily_once_the_heatmaps_are_in_and_the_arm_has_stopped() {
    // The shipped policy's scenes: its resolution, 320×160, and its place primitive.
    let episode = oracle_episode_in(shipped_policy().spec.env_config(), 1);
    let actions: Vec<_> = episode.actions().collect();
    let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 1);
    app.set_policy(shipped_policy());
    assert_eq!(app.timeline.config().resolution, Resolution::PAPER);
    assert_eq!(app.advance(0.0), Advance::Idle, "nothing plays yet");
    app.autoplay = true;
    let mut now = 0.0;
    let mut acted = 0;
    while app.autoplay {
        now += 50.0;
        assert!(now < 1e6, "autoplay never ends");
        let moving = app.animating(now);
        let waiting = app.current_heat().is_none();
        match app.advance(now) {
            Advance::Moved => {
                assert!(!moving && !waiting, "acts only on a still arm with the heatmaps in");
                acted += 1;
                assert_eq!(app.timeline.actions(), actions[..acted], "the greedy action is taken");
            }
            Advance::Idle if waiting && !app.timeline.env().is_done() => {
                let next = actions[app.timeline.cursor()];
                app.heat = Some(heat_choosing(&app, next));
            }
            Advance::Idle => {}
            Advance::Failed(e) => panic!("the policy failed to act: {e}"),
        }
    }
    assert_eq!(acted, actions.len());
    assert_eq!(app.timeline.state_hash(), episode.final_state_hash);
    assert!(app.timeline.env().is_goal() && app.greedy().is_none());
    assert_eq!(app.greedy_step(now), Err("the episode is over".into()));
    app.hover = Some(Hover { map: Primitive::Pick, u: 3, v: 2 });
    assert_eq!(app.readout(), None, "no heatmaps of the goal state");
}

#[test]
fn playing_a_replay_steps_to_its_end_and_stops_there() {
    let episode = oracle(2);
    let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 0);
    app.open_replay(Mode::Replay { run: "r".into(), file: "f".into(), index: 0 }, &episode).expect("replays");
    app.autoplay = true;
    assert_eq!(app.advance(0.0), Advance::Idle, "the policy does not act in a replay");
    app.playing = true;
    let mut now = 0.0;
    let mut moves = 0;
    while app.playing {
        now += 100.0;
        assert!(now < 1e6, "playback never ends");
        if app.advance(now) == Advance::Moved {
            moves += 1;
        }
    }
    assert_eq!(moves, episode.steps.len() + 1, "a step at a time, then the stop at the end");
    assert_eq!(app.timeline.state_hash(), episode.final_state_hash);
    assert_eq!(app.advance(now + 1e5), Advance::Idle);
}

#[test]
fn the_readout_says_the_q_under_the_mouse() {
    let mut app = App::new(TaskKind::Stack, Resolution::SMALL, 3);
    app.heat = Some(heat_choosing(&app, Action::place(5, 4)));
    app.hover = Some(Hover { map: Primitive::Place, u: 5, v: 4 });
    assert_eq!(app.readout().as_deref(), Some("place Q at pixel (5, 4) = 0.2500"));
    app.hover = Some(Hover { map: Primitive::Pick, u: 64, v: 0 });
    assert_eq!(app.readout(), None, "outside the image");
}
