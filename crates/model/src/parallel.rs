//! Row-chunk parallelism for inference on the CPU backend.
//!
//! Both networks treat every batch row independently, so an inference batch can be split into
//! row chunks that run concurrently on the rayon pool. burn's CPU backend runs elementwise ops
//! on the calling thread and only parallelises large matmuls, so concurrent chunks are what
//! keeps every core busy; small chunks also keep each op's buffers in cache.

use burn::tensor::{DType, Tensor};
use rayon::prelude::*;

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

/// Whether a forward whose inputs look like `x` may be split into parallel row chunks: not under
/// autodiff (one graph, one pass) and only in f32 (a device configured for another default float
/// type keeps that setting on the calling thread, so everything runs there).
pub(crate) fn splittable<const D: usize>(x: &Tensor<D>) -> bool {
    !x.is_autodiff() && x.dtype() == DType::F32
}
