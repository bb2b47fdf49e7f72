//! Training DQN, DQN(AS), DQN(RS) and DQRM: buffers, the agent, the batch
//! update and evaluation. The loop itself is `run::train`; its
//! settings are `crate::config`, its folder on disk `crate::rundir`.

pub mod adam;
pub mod agent;
pub mod average;
pub mod buffer;
pub mod eval;
pub mod labels;
pub mod resume;
pub mod run;
pub mod step;
