//! Training DQN, DQN(AS), DQN(RS) and DQRM.

pub mod step;
