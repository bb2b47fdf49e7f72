//! The kitting oracle: red, green and blue (or an order drawn from the
//! seed), each picked at its centre and placed on its plate's.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::pixel_over;
use crate::action::Action;
use crate::env::Env;
use crate::policy::Policy;
use crate::scene::plate_centre;
use crate::task::kitting::GOAL;
use crate::task::{rests_in_plate, OracleOrder};

pub fn oracle(order: OracleOrder, seed: u64) -> Box<dyn Policy> {
    let mut blocks = [0, 1, 2];
    if order == OracleOrder::Arbitrary {
        blocks.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ ORACLE_SALT));
    }
    Box::new(KittingOracle { order: blocks })
}

/// Keeps the oracle's draws apart from the scene's.
const ORACLE_SALT: u64 = 0x5eed_04ac_1e00_0002;

/// Picks the next block not yet in its plate, in `order`, and places it on
/// its plate's centre.
struct KittingOracle {
    order: [usize; 3],
}

impl Policy for KittingOracle {
    fn act(&mut self, env: &Env) -> Action {
        let world = env.world();
        let plate_of = |i: usize| GOAL[i].1;
        if let Some(i) = world.held() {
            let (x, y) = plate_centre(plate_of(i));
            let (u, v) = pixel_over(env, x, y);
            return Action::place(u, v);
        }
        let next = self
            .order
            .into_iter()
            .find(|&i| !rests_in_plate(&world.block(i), plate_centre(plate_of(i))))
            .unwrap_or(self.order[0]);
        let b = world.block(next);
        let (u, v) = pixel_over(env, b.centre[0], b.centre[1]);
        Action::pick(u, v)
    }
}
