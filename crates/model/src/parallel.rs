//! Row-chunk parallelism for inference on the CPU backend.
//!
//! Both networks treat every batch row independently, so an inference batch can be split into
//! row chunks that run concurrently on the rayon pool. burn's CPU backend runs elementwise ops
//! on the calling thread and only parallelises large matmuls, so concurrent chunks are what
//! keeps every core busy; small chunks also keep each op's buffers in cache.

use burn::tensor::{DType, Tensor};
use rayon::prelude::*;
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

/// Largest chunk (rows) one task processes.
const MAX_CHUNK_ROWS: usize = 4;

/// Split `0..rows` into contiguous chunks (at least one per rayon thread when there are enough
/// rows, at most [`MAX_CHUNK_ROWS`] rows each) and map `f(start, end)` over them in parallel;
/// results come back in row order.
pub(crate) fn map_row_chunks<T: Send>(rows: usize, f: impl Fn(usize, usize) -> T + Sync) -> Vec<T> {
    let threads = rayon::current_num_threads().max(1);
    let chunk = rows.div_ceil(threads).clamp(1, MAX_CHUNK_ROWS);
    let starts: Vec<usize> = (0..rows).step_by(chunk).collect();
    starts
        .into_par_iter()
        .map(|s| f(s, (s + chunk).min(rows)))
        .collect()
}

/// Run `f` on a rayon worker thread with every other worker of the pool kept awake until it
/// returns (when allowed, see below), and return its result.
///
/// A forward that runs as one pass (one row) still splits the rows of its big ops over the pool
/// (the host kernels), hundreds of short parallel sections per forward. Left alone, the other
/// workers fall asleep in the serial stretches between those sections and every section pays
/// for waking one (a futex call that costs ~12 % of a one-target B forward on a 2-core VM); and
/// a caller outside the pool would also inject each section and sleep until it is done. Here
/// `f` runs on a worker and each other worker runs a job that keeps taking work from the pool
/// ([`rayon::yield_now`]) and spins between jobs, so no section wakes anybody. Those workers
/// burn their cores while `f` runs serial code, as OpenMP's spin-wait does.
///
/// One such forward at a time gets the helpers, and only from a caller outside the pool; any
/// other call just runs `f` where it is (a worker is busy with its caller's parallel work; a
/// second forward beside a running one shares the pool as before). The helper jobs are then the
/// only helpers in the pool and the first jobs of `f`'s worker, so every job `f` queues is younger than
/// they are; rayon steals the oldest job first, so a job of `f` is only ever stolen after every
/// helper was taken by another thread, and no thread runs a helper inside one of `f`'s jobs
/// (where it would wait for `f`). Two forwards with helpers each could run each other's helper
/// inside their own jobs and wait for one another. The helpers stop when `f` returns or unwinds.
///
/// While `f` runs, [`alone_on_pool`] is true on its thread.
pub(crate) fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some()
        || HELPED
            .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
            .is_err()
    {
        return f();
    }
    let _helped = SetOnDrop(&HELPED, false);
    let done = AtomicBool::new(false);
    let helpers = rayon::current_num_threads().saturating_sub(1);
    with_helpers(helpers, &done, || {
        let _alone = AloneWhile::set(true);
        f()
    })
}

thread_local! {
    /// Set on the thread of an [`on_pool`] forward while it runs.
    static ALONE: Cell<bool> = const { Cell::new(false) };
}

/// Sets [`ALONE`] until dropped, then restores it (also when unwinding).
struct AloneWhile(bool);

impl AloneWhile {
    fn set(alone: bool) -> Self {
        Self(ALONE.replace(alone))
    }
}

impl Drop for AloneWhile {
    fn drop(&mut self) {
        ALONE.set(self.0);
    }
}

/// Run `f` (one of several parallel parts of a forward) with [`alone_on_pool`] false: its
/// siblings keep the other threads busy.
pub(crate) fn beside_others<R>(f: impl FnOnce() -> R) -> R {
    let _alone = AloneWhile::set(false);
    f()
}

/// Whether the calling thread runs a forward alone on the pool ([`on_pool`]): its kernels may
/// then split small products finer, as no other forward keeps the other threads busy.
pub(crate) fn alone_on_pool() -> bool {
    ALONE.get()
}

/// Whether a forward runs with helpers ([`on_pool`]).
static HELPED: AtomicBool = AtomicBool::new(false);

/// Stores the value in the flag when dropped (when the scope returns or unwinds).
struct SetOnDrop<'a>(&'a AtomicBool, bool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(self.1, Ordering::Release);
    }
}

/// `f` beside `n` helper jobs that run until `f` is done (see [`on_pool`]).
fn with_helpers<R: Send>(n: usize, done: &AtomicBool, f: impl FnOnce() -> R + Send) -> R {
    if n == 0 {
        let _done = SetOnDrop(done, true);
        return f();
    }
    rayon::join(|| with_helpers(n - 1, done, f), || keep_working(done)).0
}

/// Run the pool's jobs as they come, spinning between them, until `done`.
fn keep_working(done: &AtomicBool) {
    while !done.load(Ordering::Acquire) {
        if rayon::yield_now() != Some(rayon::Yield::Executed) {
            std::hint::spin_loop();
        }
    }
}

/// `n` zeros, written on every core of the pool: `vec![0.0; n]` zero-fills on the calling
/// thread, and the host kernels' outputs, weights and gradients run to tens of megabytes in
/// training (a serial stretch while the other cores wait). Below 256 KiB one thread fills it
/// (the split would cost more). (Collecting `rayon::iter::repeat_n` wrote element by element:
/// slower than the serial `memset`.)
#[allow(unsafe_code)]
pub(crate) fn zeros(n: usize) -> Vec<f32> {
    const CHUNK: usize = 1 << 14;
    if n < 4 * CHUNK {
        return vec![0.0; n];
    }
    let mut v = Vec::with_capacity(n);
    v.spare_capacity_mut()[..n]
        .par_chunks_mut(CHUNK)
        .for_each(|c| c.fill(std::mem::MaybeUninit::new(0.0)));
    // SAFETY: the capacity holds n elements, and every one of them was written just above.
    unsafe { v.set_len(n) };
    v
}

/// Whether a forward whose inputs look like `x` may be split into parallel row chunks: not under
/// autodiff (one graph, one pass) and only in f32 (a device configured for another default float
/// type keeps that setting on the calling thread, so everything runs there).
pub(crate) fn splittable<const D: usize>(x: &Tensor<D>) -> bool {
    !x.is_autodiff() && x.dtype() == DType::F32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The result comes back, the parallel sections inside run, the flag is set only inside, a
    /// call from a worker runs in place, and a panic reaches the caller (the helpers stop).
    #[test]
    fn on_pool_runs_the_forward_beside_spinning_helpers() {
        let sum = on_pool(|| {
            assert!(alone_on_pool());
            assert!(!beside_others(alone_on_pool));
            (0..10_000u64).into_par_iter().map(|i| i * i).sum::<u64>()
        });
        assert_eq!(sum, (0..10_000u64).map(|i| i * i).sum::<u64>());
        assert!(!alone_on_pool());
        let nested = rayon::join(
            || on_pool(|| rayon::current_thread_index().is_some()),
            || (),
        );
        assert!(nested.0);
        let caught = std::panic::catch_unwind(|| on_pool(|| panic!("inside")));
        assert!(caught.is_err());
        assert!(!alone_on_pool());
        assert_eq!(on_pool(|| 7), 7);
        // Forwards from several threads at once: one gets the helpers, the others run in place.
        let sums: Vec<u64> = std::thread::scope(|scope| {
            let calls: Vec<_> = (0..4u64)
                .map(|t| {
                    scope.spawn(move || {
                        on_pool(|| (0..20_000u64).into_par_iter().map(|i| i ^ t).sum::<u64>())
                    })
                })
                .collect();
            calls.into_iter().map(|c| c.join().unwrap()).collect()
        });
        for (t, sum) in sums.into_iter().enumerate() {
            assert_eq!(sum, (0..20_000u64).map(|i| i ^ t as u64).sum::<u64>());
        }
    }

    /// Every size (below, at and above the parallel threshold, and not a multiple of a chunk)
    /// comes back with its length, all zeros, in memory that held other values before.
    #[test]
    fn zeros_fill_every_element() {
        for n in [0, 1, 1000, 1 << 16, (1 << 16) + 1, 3 << 17] {
            drop(vec![7f32; n]);
            let z = zeros(n);
            assert_eq!(z.len(), n);
            assert!(z.iter().all(|&x| x.to_bits() == 0), "{n} values");
        }
    }
}
