//! The kernels' threads: rayon helpers that spread chunks of an output over
//! every core with the `parallel` feature, and run them in order on one
//! thread without it (as in the browser). Work is split by output chunk
//! and every sum inside a chunk has a fixed order, so results do not depend
//! on the thread count. Also [`warm`], which keeps the pool's workers awake
//! through a burst of short kernels.

#[cfg(feature = "parallel")]
use std::sync::atomic::{AtomicBool, Ordering};

/// `n` zeros, written on every core with the `parallel` feature: a fresh
/// output buffer is otherwise one core's memset while the others wait.
pub(crate) fn zeroed(n: usize) -> Vec<f32> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        let mut v = Vec::with_capacity(n);
        v.par_extend(rayon::iter::repeat_n(0.0, n).with_min_len(1 << 14));
        v
    }
    #[cfg(not(feature = "parallel"))]
    vec![0.0; n]
}

/// `f(i, chunk)` for each `len`-long chunk of `out`, on every core with
/// the `parallel` feature.
pub(crate) fn for_each_chunk(out: &mut [f32], len: usize, f: impl Fn(usize, &mut [f32]) + Sync + Send) {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        out.par_chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
    }
    #[cfg(not(feature = "parallel"))]
    out.chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
}

/// [`for_each_chunk`] with state that `init` makes (scratch buffers): the
/// chunks go in a few runs per core, one state for each run, passed to `f`
/// by reference. Which chunks share a state does not change the result.
pub(crate) fn for_each_chunk_with<S>(
    out: &mut [f32],
    len: usize,
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, usize, &mut [f32]) + Sync + Send,
) {
    #[cfg(feature = "parallel")]
    let runs = 4 * rayon::current_num_threads();
    #[cfg(not(feature = "parallel"))]
    let runs = 1;
    let per_run = out.len().div_ceil(len).div_ceil(runs).max(1);
    for_each_chunk(out, per_run * len, |run, chunks| {
        let mut state = init();
        for (i, c) in chunks.chunks_mut(len).enumerate() {
            f(&mut state, run * per_run + i, c);
        }
    });
}

/// `(0..n).map(f)`, in order, on every core with the `parallel` feature.
pub(crate) fn map_indices<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..n).into_par_iter().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    (0..n).map(f).collect()
}

/// `f((a[i], b[i]))` for every `i`, in order, on every core with the
/// `parallel` feature.
pub(crate) fn map_pairs(a: &[f32], b: &[f32], f: impl Fn((&f32, &f32)) -> f32 + Sync + Send) -> Vec<f32> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        a.par_iter().zip(b).map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    a.iter().zip(b).map(f).collect()
}

/// `f(a, b, c, d)` for each run of `len` values at the same place in the
/// three mutable slices and `d` (all as long as `a`), on every core with
/// the `parallel` feature.
pub(crate) fn for_each_chunk_zipped(
    [a, b, c]: [&mut [f32]; 3],
    d: &[f32],
    len: usize,
    f: impl Fn(&mut [f32], &mut [f32], &mut [f32], &[f32]) + Sync + Send,
) {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        let a = a.par_chunks_mut(len);
        a.zip(b.par_chunks_mut(len))
            .zip(c.par_chunks_mut(len))
            .zip(d.par_chunks(len))
            .for_each(|(((a, b), c), d)| f(a, b, c, d));
    }
    #[cfg(not(feature = "parallel"))]
    {
        let a = a.chunks_mut(len);
        a.zip(b.chunks_mut(len)).zip(c.chunks_mut(len)).zip(d.chunks(len)).for_each(|(((a, b), c), d)| f(a, b, c, d));
    }
}

/// Runs `f` on this rayon worker with every other worker of its pool
/// taking work as soon as it appears; they go back to sleep when `f`
/// returns. Outside a pool, or on a pool of one, it just runs `f`.
///
/// A training step is hundreds of short parallel kernels (tens of
/// microseconds each at the CPU preset) with serial work between them.
/// Rayon puts an idle worker to sleep after 32 rounds of looking for work
/// and wakes it with a futex when work arrives; at the CPU preset that came
/// too late: `perf` put 46% of the samples in the kernels on the worker
/// running the step and 13% on the other. This spins the other workers on
/// the pool's queue while `f` runs, as OpenMP's active wait does: they pick
/// up each kernel's work at once.
#[cfg(feature = "parallel")]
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

/// Without the `parallel` feature there is one thread: it runs `f`.
#[cfg(not(feature = "parallel"))]
pub fn warm<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    f()
}

#[cfg(feature = "parallel")]
struct Stop<'a>(&'a AtomicBool);

#[cfg(feature = "parallel")]
impl Drop for Stop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunk_helpers_cover_every_chunk_in_order() {
        let mut out = zeroed(10);
        for_each_chunk(&mut out, 3, |i, c| c.iter_mut().for_each(|v| *v = i as f32));
        assert_eq!(out, [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0]);
        let mut out = vec![0.0; 10];
        for_each_chunk_with(&mut out, 3, || 1.0, |s, i, c| c.iter_mut().for_each(|v| *v = i as f32 + *s));
        assert_eq!(out, [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0, 4.0]);
        assert_eq!(map_indices(4, |i| i * i), [0, 1, 4, 9]);
        assert_eq!(map_pairs(&[1.0, 2.0], &[3.0, 4.0], |(a, b)| a * b), [3.0, 8.0]);
        let (mut a, mut b, mut c) = (vec![0.0; 5], vec![0.0; 5], vec![0.0; 5]);
        for_each_chunk_zipped([&mut a, &mut b, &mut c], &[1.0, 2.0, 3.0, 4.0, 5.0], 2, |a, b, c, d| {
            for i in 0..d.len() {
                (a[i], b[i], c[i]) = (d[i], 2.0 * d[i], d.len() as f32);
            }
        });
        assert_eq!(
            (a, b, c),
            (vec![1.0, 2.0, 3.0, 4.0, 5.0], vec![2.0, 4.0, 6.0, 8.0, 10.0], vec![2.0, 2.0, 2.0, 2.0, 1.0])
        );
    }

    #[test]
    fn warm_outside_a_pool_just_runs_the_work() {
        assert_eq!(warm(|| 7), 7);
    }

    #[cfg(feature = "parallel")]
    fn pool() -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(3).build().expect("a pool")
    }

    #[cfg(feature = "parallel")]
    #[test]
    fn warm_runs_the_work_and_returns_its_value() {
        let sum: u64 = pool().install(|| {
            warm(|| {
                use rayon::prelude::*;
                (0..10_000u64).into_par_iter().sum()
            })
        });
        assert_eq!(sum, 10_000 * 9_999 / 2);
    }

    #[cfg(feature = "parallel")]
    #[test]
    fn a_panic_in_the_warm_work_stops_the_spinners() {
        let caught = pool().install(|| std::panic::catch_unwind(|| warm(|| panic!("inside"))));
        assert!(caught.is_err(), "the panic comes back instead of hanging");
    }
}
