//! The stacking oracle: picks one block at its centre and places it on the
//! other's.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::pixel_over;
use crate::action::Action;
use crate::env::Env;
use crate::policy::Policy;
use crate::task::OracleOrder;

pub fn oracle(order: OracleOrder, seed: u64) -> Box<dyn Policy> {
    let first = match order {
        OracleOrder::Fixed => 0,
        OracleOrder::Arbitrary => ChaCha8Rng::seed_from_u64(seed ^ ORACLE_SALT).random_range(0..2),
    };
    Box::new(StackOracle { first })
}

/// Keeps the oracle's draws apart from the scene's.
const ORACLE_SALT: u64 = 0x5eed_04ac_1e00_0001;

/// Picks block `first` at its centre, places it on the other's centre.
struct StackOracle {
    first: usize,
}

impl Policy for StackOracle {
    fn act(&mut self, env: &Env) -> Action {
        let world = env.world();
        let other = world.block(1 - self.first);
        match world.held() {
            None => {
                let b = world.block(self.first);
                let (u, v) = pixel_over(env, b.centre[0], b.centre[1]);
                Action::pick(u, v)
            }
            Some(_) => {
                let (u, v) = pixel_over(env, other.centre[0], other.centre[1]);
                Action::place(u, v)
            }
        }
    }
}
