//! Training DQN, DQN(AS), DQN(RS) and DQRM: configuration, buffers, the
//! agent, the batch update, evaluation, runs on disk and plots. The loop
//! itself is `run::train`.

pub mod adam;
pub mod agent;
pub mod buffer;
pub mod config;
pub mod eval;
pub mod plots;
pub mod run;
pub mod rundir;
pub mod step;
pub mod warm;
