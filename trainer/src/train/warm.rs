//! Keeping the thread pool's other workers awake through a burst of
//! parallel work: [`warm`] is the kernels crate's (`dqrm_kernels::warm`,
//! with its rayon helpers), named here for the train step.

pub use dqrm_kernels::warm;
