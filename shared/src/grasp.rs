//! Grasps: where on its block each pick of an episode took hold, and where
//! the place that followed left that block. The suction cup keeps the block
//! at the offset it took it by, and the camera does not see a held block, so
//! neither network can tell a grasp at a block's centre from one at its
//! edge; this measures what an off-centre grasp costs the place after it.

use crate::action::Primitive;
use crate::env::Env;
use crate::episode::{Episode, ReplayError};
use crate::features::FeatureSet;
use crate::world::{Outcome, PhysicsConfig};

/// One pick that took hold of a block.
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    /// Index of the pick's step in the episode.
    pub step: usize,
    pub block: usize,
    /// The cup's point minus the block's centre in the table plane, metres.
    pub offset: [f32; 2],
    /// What the place that released the block did with it; `None` when the
    /// episode ended with the block still held.
    pub landing: Option<Landing>,
    /// Index of that place's step.
    pub place_step: Option<usize>,
}

impl Grasp {
    /// Distance of the cup from the block's centre, metres.
    pub fn distance(&self) -> f32 {
        self.offset[0].hypot(self.offset[1])
    }
}

/// Where a placed block came to rest, as the task's propositions see it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Landing {
    /// Some proposition of the block holds (on the table, in a plate, on
    /// another block).
    Seen,
    /// None does: it rests tilted on a rim, a wall or another block, or
    /// fell off the table.
    Nowhere,
}

/// The grasps of `episode`, replayed from its seed; a replay that departs
/// from the record is an error, as in [`crate::episode::replay`].
pub fn grasps(episode: &Episode, physics: PhysicsConfig) -> Result<Vec<Grasp>, ReplayError> {
    let mut env = Env::new(episode.env_config(physics), episode.seed);
    let resolution = env.config().resolution;
    let mut out: Vec<Grasp> = vec![];
    for (i, s) in episode.steps.iter().enumerate() {
        let (features, info) =
            env.step_blind(s.action).map_err(|e| ReplayError::Action { step: i, message: e.to_string() })?;
        if features != s.features {
            return Err(ReplayError::Features { step: i, recorded: s.features, replayed: features });
        }
        match (s.action.primitive, &info.outcome) {
            (Primitive::Pick, Outcome::Picked { block }) => {
                // A pick disables the block where it lies: its centre is still
                // the one the cup found.
                let cup = resolution.world_xy_from_pixel(s.action.u, s.action.v);
                let c = env.world().block(*block).centre;
                out.push(Grasp {
                    step: i,
                    block: *block,
                    offset: [cup.x - c[0], cup.y - c[1]],
                    landing: None,
                    place_step: None,
                });
            }
            (Primitive::Place, Outcome::Placed { block, .. }) => {
                let seen = features.0 & block_propositions(&env, *block).0 != 0;
                if let Some(g) = out.iter_mut().rev().find(|g| g.block == *block && g.landing.is_none()) {
                    g.landing = Some(if seen { Landing::Seen } else { Landing::Nowhere });
                    g.place_step = Some(i);
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

/// The propositions about block `block`. Every task lists its propositions
/// block by block, in the order the blocks were added, the same number each
/// (`red_on_table, red_in_gripper, …, green_on_table, …`; the test below
/// checks this for every task).
fn block_propositions(env: &Env, block: usize) -> FeatureSet {
    let per_block = env.spec().propositions.len() / env.world().num_blocks();
    FeatureSet(((1u64 << per_block) - 1) << (block * per_block))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action::Action;
    use crate::env::{EnvConfig, PlaceAnchor};
    use crate::episode::{rollout, EpisodeStep, Source};
    use crate::task::{OracleOrder, TaskKind};

    fn oracle_episode(task: TaskKind, seed: u64) -> Episode {
        let mut env = Env::new(EnvConfig::paper(task), seed);
        let mut oracle = crate::oracle::oracle(task, OracleOrder::Fixed, seed);
        rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Fixed })
    }

    #[test]
    fn propositions_are_listed_block_by_block() {
        for task in [TaskKind::Stack, TaskKind::Kitting] {
            let env = Env::new(EnvConfig::paper(task), 0);
            let names = env.spec().propositions;
            for b in 0..env.world().num_blocks() {
                let mask = block_propositions(&env, b).0;
                let owned: Vec<&str> = (0..names.len()).filter(|i| mask >> i & 1 == 1).map(|i| names[i]).collect();
                let prefix = owned[0].split('_').next().expect("a name");
                assert!(owned.iter().all(|n| n.starts_with(&format!("{prefix}_"))), "{task}: {owned:?}");
            }
        }
    }

    /// The oracle takes every block at its centre and lands it in view.
    #[test]
    fn the_oracle_grasps_at_centres_and_lands_every_block() {
        for task in [TaskKind::Stack, TaskKind::Kitting] {
            let episode = oracle_episode(task, 3);
            assert!(episode.success, "{task}");
            let gs = grasps(&episode, PhysicsConfig::default()).expect("replays");
            let picks = episode.steps.iter().filter(|s| matches!(s.outcome, Outcome::Picked { .. })).count();
            assert_eq!(gs.len(), picks, "{task}");
            let half_diagonal = EnvConfig::paper(task).resolution.pixel_size() * 0.5_f32.sqrt() + 1e-6;
            for g in &gs {
                assert!(g.distance() <= half_diagonal, "{task}: {g:?}");
                assert_eq!(g.landing, Some(Landing::Seen), "{task}: {g:?}");
            }
        }
    }

    /// The oracle's first pick and place on kitting, with the pick moved
    /// `du` pixels along the image's width, placing with `place`.
    fn first_block(du: i64, place: PlaceAnchor) -> Grasp {
        let seed = 3;
        let oracle = oracle_episode(TaskKind::Kitting, seed);
        let pick = oracle.steps[0].action;
        let moved = Action::pick((i64::from(pick.u) + du) as u32, pick.v);
        let mut env = Env::new(EnvConfig::paper(TaskKind::Kitting).with_place(place), seed);
        let mut episode = Episode::start(&env, Source::Human);
        assert_eq!(episode.place, place);
        for action in [moved, oracle.steps[1].action] {
            let step = env.step(action).expect("in the image");
            episode.push(&env, EpisodeStep::of(action, step));
        }
        let gs = grasps(&episode, PhysicsConfig::default()).expect("replays");
        assert_eq!(gs.len(), 1);
        gs[0].clone()
    }

    /// Pixels the edge grasp is moved along `u`: 17.6 mm at 320×160, 2.4 mm
    /// inside the block's edge.
    const EDGE_SHIFT: i64 = 11;

    /// A block taken by its edge and put down over its plate's centre comes
    /// to rest where no proposition of it holds; taken at its centre, it
    /// lands in the plate.
    #[test]
    fn an_edge_grasp_lands_a_kitting_block_nowhere() {
        let res = EnvConfig::paper(TaskKind::Kitting).resolution;
        let edge = first_block(EDGE_SHIFT, PlaceAnchor::Cup);
        assert!((edge.distance() - EDGE_SHIFT as f32 * res.pixel_size()).abs() < res.pixel_size(), "{edge:?}");
        assert_eq!(edge.landing, Some(Landing::Nowhere), "{edge:?}");
        assert_eq!(first_block(0, PlaceAnchor::Cup).landing, Some(Landing::Seen));
    }

    /// Placing with the block's centre over the pixel, the same edge grasp
    /// lands the block in its plate (and the episode replays with that
    /// primitive: `grasps` replays from the record).
    #[test]
    fn placing_by_the_block_lands_an_edge_grasp() {
        let edge = first_block(EDGE_SHIFT, PlaceAnchor::Block);
        assert!(edge.distance() > 0.015, "{edge:?}");
        assert_eq!(edge.landing, Some(Landing::Seen), "{edge:?}");
        assert_eq!(first_block(0, PlaceAnchor::Block).landing, Some(Landing::Seen));
    }
}
