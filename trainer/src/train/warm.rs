//! Keeping the thread pool's other workers awake through a burst of
//! parallel work.
//!
//! A training step is hundreds of short parallel kernels (tens of
//! microseconds each at the CPU preset) with serial work between them.
//! Rayon puts an idle worker to sleep after 32 rounds of looking for work
//! and wakes it with a futex when work arrives; at the CPU preset that came
//! too late: `perf` put 46% of the samples in the kernels on the worker
//! running the step and 13% on the other. [`warm`] spins the other workers
//! on the pool's queue while `f` runs, as OpenMP's active wait does: they
//! pick up each kernel's work at once.

use std::sync::atomic::{AtomicBool, Ordering};

/// Runs `f` on this rayon worker with every other worker of its pool
/// taking work as soon as it appears; they go back to sleep when `f`
/// returns. Outside a pool, or on a pool of one, it just runs `f`.
pub fn warm<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    let Some(me) = rayon::current_thread_index() else {
        return f();
    };
    let done = AtomicBool::new(false);
    rayon::scope(|scope| {
        for _ in 1..rayon::current_num_threads() {
            scope.spawn(|_| {
                // The caller may pop this job itself while it waits inside
                // `f`: spinning there would never let `f` finish.
                if rayon::current_thread_index() == Some(me) {
                    return;
                }
                while !done.load(Ordering::Acquire) {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        std::hint::spin_loop();
                    }
                }
            });
        }
        // Set on return and on unwind alike: the scope waits for the
        // spinners, so a panic in `f` must stop them too.
        let _stop = Stop(&done);
        f()
    })
}

struct Stop<'a>(&'a AtomicBool);

impl Drop for Stop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool() -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(3).build().expect("a pool")
    }

    #[test]
    fn runs_the_work_and_returns_its_value() {
        let sum: u64 = pool().install(|| {
            warm(|| {
                use rayon::prelude::*;
                (0..10_000u64).into_par_iter().sum()
            })
        });
        assert_eq!(sum, 10_000 * 9_999 / 2);
        assert_eq!(warm(|| 7), 7, "outside a pool");
    }

    #[test]
    fn a_panic_in_the_work_stops_the_spinners() {
        let caught = pool().install(|| std::panic::catch_unwind(|| warm(|| panic!("inside"))));
        assert!(caught.is_err(), "the panic comes back instead of hanging");
    }
}
