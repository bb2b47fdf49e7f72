//! Checkpoints: saved and loaded networks give bit-identical heatmaps;
//! corrupt or mismatched files give clear errors.

use burn::module::{ModuleMapper, Param};
use burn::prelude::*;
use burn::tensor::Distribution;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig, PlaceAnchor};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::net::checkpoint::{self, CheckpointError, CheckpointMeta};
use dqrm_shared::net::PolicySpec;
use dqrm_shared::net::{FcnConfig, InputSpec, PickPlaceNet};
use dqrm_shared::rm::{RewardMachine, RewardScheme, PAPER_GAMMA};
use dqrm_shared::task::{OracleOrder, TaskKind};

/// Adds noise to every weight: a fresh network's output layer is zero, so
/// its heatmaps would be equal whatever was loaded.
struct Jitter;

impl ModuleMapper for Jitter {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.map(|t| t.clone() + t.random_like(Distribution::Normal(0.0, 0.1)))
    }
}

fn setup() -> (PickPlaceNet, InputSpec, FcnConfig, Device) {
    let device = Device::flex();
    device.seed(7);
    let spec = InputSpec { resolution: Resolution::SMALL, held_channel: false, rm_states: 3 };
    let config = FcnConfig::new(spec.channels()).with_base(4).with_skips(true);
    (PickPlaceNet::new(&config, &device).map(&mut Jitter), spec, config, device)
}

/// A stacking DQRM policy reading `spec`: the 3-state RM of one oracle
/// demonstration.
fn policy(spec: InputSpec, mask_invalid: bool) -> PolicySpec {
    let config = EnvConfig::paper(TaskKind::Stack).with_resolution(spec.resolution);
    let mut env = Env::new(config, 0);
    let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Stack, OracleOrder::Fixed, 1);
    let demo = rollout(&mut env, oracle.as_mut(), 1, Source::Oracle { order: OracleOrder::Fixed });
    let rm = RewardMachine::from_demonstrations(TaskKind::Stack, PAPER_GAMMA, &[demo.abstract_demo()]);
    PolicySpec::new(TaskKind::Stack, RewardScheme::Dqrm, spec, rm, mask_invalid).expect("a consistent policy")
}

fn input(spec: &InputSpec) -> Vec<f32> {
    let env = Env::new(EnvConfig::paper(TaskKind::Stack).with_resolution(spec.resolution), 3);
    let mut x = vec![];
    spec.encode(env.frame(), None, &[0.0, 1.0, 0.0], &mut x);
    x
}

#[test]
fn saved_and_loaded_network_gives_bit_identical_heatmaps() {
    let (net, spec, config, device) = setup();
    let before = net.heatmaps(&spec, input(&spec), &device);
    let (meta, bytes) = checkpoint::save(&net, &policy(spec, false), config, 12, 3, 96);
    let meta = CheckpointMeta::from_json(&meta.to_json()).expect("own description parses");
    let loaded = meta.load(&bytes, &device).expect("own weights load");
    let after = loaded.heatmaps(&spec, input(&spec), &device);
    let spread = |v: &[f32]| v.iter().fold(f32::MIN, |a, &b| a.max(b)) - v.iter().fold(f32::MAX, |a, &b| a.min(b));
    assert!(spread(&before.pick) > 1e-3 && spread(&before.place) > 1e-3, "the heatmaps should not be flat");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&before.pick), bits(&after.pick));
    assert_eq!(bits(&before.place), bits(&after.place));
    assert_eq!((meta.batch_steps, meta.episodes, meta.env_steps), (12, 3, 96));
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_clear_errors() {
    let (net, spec, config, device) = setup();
    let (meta, bytes) = checkpoint::save(&net, &policy(spec, false), config.clone(), 1, 1, 8);
    // Truncated weights.
    let err = meta.load(&bytes[..bytes.len() / 2], &device).expect_err("truncated");
    assert!(matches!(err, CheckpointError::Corrupt(_)), "{err}");
    // One flipped byte.
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 3] ^= 0x40;
    assert!(matches!(meta.load(&flipped, &device), Err(CheckpointError::Corrupt(_))));
    // Weights of another architecture under a matching description.
    let other = PickPlaceNet::new(&FcnConfig::new(spec.channels()).with_base(8), &device);
    let (other_meta, other_bytes) = checkpoint::save(&other, &policy(spec, false), config, 1, 1, 8);
    let lying =
        CheckpointMeta { weights_len: other_meta.weights_len, weights_hash: other_meta.weights_hash, ..meta.clone() };
    let err = lying.load(&other_bytes, &device).expect_err("shapes differ");
    assert!(matches!(err, CheckpointError::Incompatible(_)), "{err}");
    // Descriptions.
    let json = meta.to_json();
    assert!(matches!(CheckpointMeta::from_json(&json[..json.len() / 2]), Err(CheckpointError::Parse(_))));
    let newer = json.replace("\"version\": 2", "\"version\": 5");
    assert!(matches!(CheckpointMeta::from_json(&newer), Err(CheckpointError::Version(5))));
    let channels = json.replace("\"rm_states\": 3", "\"rm_states\": 5");
    assert!(matches!(CheckpointMeta::from_json(&channels), Err(CheckpointError::Channels { expected: 8, found: 6 })));
}

#[test]
fn the_description_holds_the_whole_policy_and_version_1_needs_its_rm() {
    let (net, spec, config, _) = setup();
    let policy = policy(spec, true);
    let (meta, _) = checkpoint::save(&net, &policy, config.clone(), 5, 2, 16);
    let read = CheckpointMeta::from_json(&meta.to_json()).expect("parses");
    assert_eq!(read.policy(None).expect("complete"), policy);
    assert!(!meta.to_json().contains("\"place\":") && meta.version == 2, "the paper's primitive is written as before");
    // The block anchor is kept, and the policy refuses scenes placing by the cup.
    let block = policy.clone().with_place(PlaceAnchor::Block);
    let (meta, _) = checkpoint::save(&net, &block, config.clone(), 5, 2, 16);
    let read = CheckpointMeta::from_json(&meta.to_json()).expect("parses").policy(None).expect("complete");
    assert_eq!((read.clone(), meta.version), (block, 3));
    assert_eq!(read.env_config().place, PlaceAnchor::Block);
    let why = read.mismatch(&policy.env_config()).expect("a cup scene is not the policy's");
    assert!(why.contains("block") && why.contains("cup"), "{why}");
    assert_eq!(read.mismatch(&read.env_config()), None);
    // A network whose stages read the context channels is version 4, and
    // its heatmaps round-trip bit for bit.
    let device = Device::flex();
    let context = config.clone().with_context(spec.rm_states);
    let conditioned = PickPlaceNet::new(&context, &device).map(&mut Jitter);
    let (meta, bytes) = checkpoint::save(&conditioned, &policy, context.clone(), 5, 2, 16);
    let read = CheckpointMeta::from_json(&meta.to_json()).expect("parses");
    assert_eq!((meta.version, read.net.context), (4, spec.rm_states));
    let loaded = read.load(&bytes, &device).expect("loads");
    let maps = |n: &PickPlaceNet| n.heatmaps(&spec, input(&spec), &device);
    assert_eq!(maps(&loaded), maps(&conditioned));
    // A description whose network reads more context channels than the
    // input has (RGB are not context) is refused before any weights load.
    let json = meta.to_json().replace("\"context\": 3", "\"context\": 4");
    let err = CheckpointMeta::from_json(&json).expect_err("4 of 3");
    assert!(matches!(&err, CheckpointError::Parse(why) if why.contains("4 context channels of 3")), "{err}");
    // So is one whose stride the network does not take (it would panic).
    let json = meta.to_json().replace("\"stride\": 1", "\"stride\": 3");
    let err = CheckpointMeta::from_json(&json).expect_err("stride 3");
    assert!(matches!(&err, CheckpointError::Parse(why) if why.contains("1, 2 or 4")), "{err}");
    // A version 1 description (the shipped stacking run's until 2026-12-17):
    // no RM, no masking, no stride; the reader passes the RM and masking its
    // folder had, and the network has stride 1.
    let v1 = include_str!("fixtures/checkpoint-v1.json");
    let v1 = CheckpointMeta::from_json(v1).expect("version 1 still parses");
    assert_eq!((v1.net.stride, v1.net.skips, v1.net.base), (1, true, 8));
    assert!(!v1.is_complete());
    assert!(matches!(v1.policy(None), Err(CheckpointError::NoRm)));
    let rm = RewardMachine::from_json(include_str!("fixtures/rm-stack-shipped-v1.json")).expect("rm");
    let older = v1.policy(Some((rm.clone(), false))).expect("with its run's RM");
    assert_eq!((older.rm, older.mask_invalid, older.scheme), (rm, false, RewardScheme::Dqrm));
}
