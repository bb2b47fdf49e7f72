//! The one interface of oracles and learned agents.

use crate::action::Action;
use crate::env::Env;

/// Chooses actions. Oracles read the world; learned agents read
/// [`Env::observation`] only.
pub trait Policy {
    /// The next action in the environment's current state.
    fn act(&mut self, env: &Env) -> Action;
}
