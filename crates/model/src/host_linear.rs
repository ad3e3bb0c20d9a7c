//! The linear layer for training on the CPU, on host slices: `y = x·W + b` and its
//! gradients `dx = dy·Wᵀ`, `dW = xᵀ·dy`, `db = Σ_rows dy` (the kernels of
//! [`crate::nn::linear_train`]).
//!
//! Why not burn's ops: burn-flex allocates every matmul output as a zeroed byte vector and then
//! copies it into a 16-byte-aligned one (`FlexTensor::empty`), adds the bias as a separate
//! pass, and differentiates a `[B, N, in]·[in, out]` product as a batched matmul whose weight
//! gradient is a `[B, in, out]` tensor summed over B afterwards. Here each product is written
//! once into its output, the bias is the gemm's initial value, the weight gradient is one
//! reduction over all rows, and the bias gradient is an f64 column sum.
//!
//! Work is split into fixed row blocks (not by thread count), so results do not depend on the
//! number of threads.
//!
//! Allows `unsafe` (denied elsewhere in the workspace) only for the `gemm` calls, whose
//! pointer arguments are checked against the slices first.
#![allow(unsafe_code)]

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// Rows per task of the forward and of the input gradient.
const ROWS: usize = 512;
/// Rows per partial sum of the weight and bias gradients.
const REDUCE_ROWS: usize = 1024;

/// A matrix view: `rows × cols`, element (i, j) at `i·rs + j·cs` of `data`.
#[derive(Clone, Copy)]
pub(crate) struct View<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> View<'a> {
    /// A contiguous row-major matrix.
    pub(crate) fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        assert_eq!(data.len(), rows * cols, "matrix of {rows}×{cols}");
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// A strided matrix (a column slice or a transpose of a stored one); panics unless every
    /// element lies inside `data`.
    pub(crate) fn strided(data: &'a [f32], [rows, cols]: [usize; 2], [rs, cs]: [usize; 2]) -> Self {
        assert!(
            rows == 0 || cols == 0 || (rows - 1) * rs + (cols - 1) * cs < data.len(),
            "matrix of {rows}×{cols} with strides ({rs}, {cs}) exceeds {} values",
            data.len()
        );
        Self {
            data,
            rows,
            cols,
            rs,
            cs,
        }
    }

    /// The transposed view of the same elements.
    fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }
}

/// dst[m, n] = a·b, or dst + a·b when `accumulate` (dst row-major, contiguous).
fn gemm_into(dst: &mut [f32], a: View, b: View, accumulate: bool) {
    let (m, n) = (a.rows, b.cols);
    assert_eq!(dst.len(), m * n, "destination of {m}×{n}");
    // SAFETY: dst is exclusively borrowed and holds exactly m·n values in rows of n.
    unsafe { gemm_into_raw(dst.as_mut_ptr(), n, a, b, accumulate) }
}

/// As [`gemm_into`] on a destination given by its first element and row stride `rs`.
///
/// # Safety
/// `dst` must be valid for writes of the `a.rows × b.cols` elements at `dst + i·rs + j`, and no
/// other thread may access them during the call.
unsafe fn gemm_into_raw(dst: *mut f32, rs: usize, a: View, b: View, accumulate: bool) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(b.rows, k, "inner dimensions disagree");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                // SAFETY: row i of the destination (the caller's contract).
                unsafe { std::slice::from_raw_parts_mut(dst.add(i * rs), n) }.fill(0.0);
            }
        }
        return;
    }
    // The last element each view reaches lies inside its slice.
    for v in [a, b] {
        assert!((v.rows - 1) * v.rs + (v.cols - 1) * v.cs < v.data.len());
    }
    // SAFETY: the destination is the caller's contract; a and b address only elements inside
    // their slices (checked just above: the strides are non-negative, so the last element is
    // the farthest); the strides passed are exactly those of the views.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            rs as isize,
            accumulate,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Work of one forward tile below which splitting the output further does not pay for the
/// hand-over to another thread (~10 µs of gemm).
const MIN_TILE_FLOP: usize = 1 << 20;
/// Most column blocks of a forward output.
const MAX_COL_BLOCKS: usize = 8;
/// Longest inner dimension that gemm sums in one block (its blocking of longer ones can depend
/// on the tile's shape, so only products up to this length have their columns split).
const ONE_K_BLOCK: usize = 512;
/// Column blocks are multiples of this (the gemm kernel's vector width along the output
/// features: 4 AVX-512 registers of 16).
const COL_QUANTUM: usize = 64;

/// How [`forward`] splits a `[rows, d_out]` output into tiles: (rows per block, columns per
/// block). Rows go in an even number of near-equal blocks of at most [`ROWS`] (equal halves for
/// two threads, no ragged last block). When all rows fit one block and `split_columns` (one
/// forward alone on the pool, [`crate::parallel::alone_on_pool`]), the columns are split
/// instead, into blocks of at least [`MIN_TILE_FLOP`] work; with other forwards beside it every
/// thread is busy anyway and a split only repeats the packing of the input.
///
/// The tiling does not change any value (`forward_tiling_does_not_change_values`): each output
/// element is the same sum in the same order in any of these tiles. Row blocks stay large, and
/// columns are only split for inner dimensions of at most [`ONE_K_BLOCK`], which gemm sums in
/// one pass (its blocking of longer ones, and small tiles of them, can differ in the last bit).
fn forward_tiles(rows: usize, d_in: usize, d_out: usize, split_columns: bool) -> (usize, usize) {
    let mut row_blocks = rows.div_ceil(ROWS);
    if row_blocks > 1 {
        row_blocks += row_blocks % 2;
        return (rows.div_ceil(row_blocks), d_out);
    }
    if !split_columns || d_in > ONE_K_BLOCK {
        return (rows.max(1), d_out);
    }
    let by_work = (2 * rows * d_in * d_out / MIN_TILE_FLOP).max(1);
    let col_blocks = by_work.min(d_out / COL_QUANTUM).clamp(1, MAX_COL_BLOCKS);
    let cols = d_out
        .div_ceil(col_blocks)
        .next_multiple_of(COL_QUANTUM)
        .min(d_out);
    (rows.max(1), cols)
}

/// The output of a forward, shared by its tiles (each writes a disjoint block).
#[derive(Clone, Copy)]
struct TileDst(*mut f32);
// SAFETY: tiles write disjoint elements (see `forward`), and the buffer outlives them.
unsafe impl Send for TileDst {}
unsafe impl Sync for TileDst {}

/// y [R, out] = x [R, in] · w [in, out] (+ b [out]).
///
/// Tiles of [`forward_tiles`] run in parallel, each one gemm call writing straight into its
/// block of y with the bias as the initial value.
pub(crate) fn forward(x: &[f32], w: View, b: Option<&[f32]>, rows: usize) -> Vec<f32> {
    let (d_in, d_out) = (w.rows, w.cols);
    assert_eq!(x.len(), rows * d_in, "input of {rows}×{d_in}");
    assert!(b.is_none_or(|b| b.len() == d_out), "bias of {d_out}");
    if rows == 0 || d_out == 0 || d_in == 0 {
        let mut y = vec![0f32; rows * d_out];
        if let Some(b) = b.filter(|_| d_out > 0) {
            y.chunks_exact_mut(d_out)
                .for_each(|row| row.copy_from_slice(b));
        }
        return y;
    }
    let tiles = forward_tiles(rows, d_in, d_out, crate::parallel::alone_on_pool());
    // Not zero-filled first: every element is written by its tile.
    let mut y = Vec::with_capacity(rows * d_out);
    forward_into_tiles(
        &mut y.spare_capacity_mut()[..rows * d_out],
        x,
        w,
        b,
        rows,
        tiles,
    );
    // SAFETY: `forward_into_tiles` initialised all rows·d_out elements.
    unsafe { y.set_len(rows * d_out) };
    y
}

/// The products of [`forward`] for its tiling `(rb, cb)`, into y (rows ≥ 1, d_in ≥ 1), which
/// it initialises completely: each tile writes its bias rows (or nothing) and then its gemm
/// accumulates onto them (or overwrites).
fn forward_into_tiles(
    y: &mut [MaybeUninit<f32>],
    x: &[f32],
    w: View,
    b: Option<&[f32]>,
    rows: usize,
    (rb, cb): (usize, usize),
) {
    let (d_in, d_out) = (w.rows, w.cols);
    assert_eq!(y.len(), rows * d_out, "output of {rows}×{d_out}");
    let (n_rb, n_cb) = (rows.div_ceil(rb), d_out.div_ceil(cb));
    let dst = TileDst(y.as_mut_ptr().cast::<f32>());
    (0..n_rb * n_cb).into_par_iter().for_each(|tile| {
        let (r0, c0) = ((tile / n_cb) * rb, (tile % n_cb) * cb);
        let (r, c) = (rb.min(rows - r0), cb.min(d_out - c0));
        let ptr = dst;
        // SAFETY: tile (r0.., c0..) covers rows r0..r0+r and columns c0..c0+c of y, inside its
        // rows·d_out values; distinct tiles cover disjoint blocks, and y outlives the loop.
        let at = unsafe { ptr.0.add(r0 * d_out + c0) };
        if let Some(b) = b {
            for i in 0..r {
                // SAFETY: row i of this tile (see above); the bias holds d_out values.
                unsafe {
                    std::ptr::copy_nonoverlapping(b[c0..c0 + c].as_ptr(), at.add(i * d_out), c)
                };
            }
        }
        let xb = View::new(&x[r0 * d_in..(r0 + r) * d_in], r, d_in);
        let wb = View::strided(&w.data[c0 * w.cs..], [d_in, c], [w.rs, w.cs]);
        // SAFETY: as above; this tile's block is written by this call only, and it is read
        // (accumulated onto) only where the bias rows were just written.
        unsafe { gemm_into_raw(at, d_out, xb, wb, b.is_some()) };
    });
}

/// dx [R, in] = dy [R, out] · wᵀ.
pub(crate) fn input_grad(dy: &[f32], w: View, rows: usize) -> Vec<f32> {
    let (d_in, d_out) = (w.rows, w.cols);
    assert_eq!(dy.len(), rows * d_out, "gradient of {rows}×{d_out}");
    let mut dx = crate::parallel::zeros(rows * d_in);
    if rows == 0 || d_in == 0 || d_out == 0 {
        return dx;
    }
    let wt = w.t();
    dx.par_chunks_mut(ROWS * d_in)
        .zip(dy.par_chunks(ROWS * d_out))
        .for_each(|(dx, dy)| {
            let r = dx.len() / d_in;
            gemm_into(dx, View::new(&dy[..r * d_out], r, d_out), wt, false);
        });
    dx
}

/// (dw [in, out] = xᵀ · dy, db [out] = Σ_rows dy), each only when asked for. Both are sums
/// over the rows: blocks of [`REDUCE_ROWS`] rows run in parallel and their partial results are
/// added in block order in f64.
pub(crate) fn param_grads(
    x: &[f32],
    dy: &[f32],
    [rows, d_in, d_out]: [usize; 3],
    want_w: bool,
    want_b: bool,
) -> (Option<Vec<f32>>, Option<Vec<f32>>) {
    assert_eq!(x.len(), rows * d_in, "input of {rows}×{d_in}");
    assert_eq!(dy.len(), rows * d_out, "gradient of {rows}×{d_out}");
    if d_out == 0 {
        return (want_w.then(Vec::new), want_b.then(Vec::new));
    }
    // Per block: (xᵀ·dy, the f64 column sums of dy).
    type Partials = (Option<Vec<f32>>, Option<Vec<f64>>);
    let blocks: Vec<Partials> = (0..rows.div_ceil(REDUCE_ROWS))
        .into_par_iter()
        .map(|blk| {
            let (s, e) = (blk * REDUCE_ROWS, ((blk + 1) * REDUCE_ROWS).min(rows));
            let dy = &dy[s * d_out..e * d_out];
            let dw = want_w.then(|| {
                let mut dw = vec![0f32; d_in * d_out];
                let xb = View::new(&x[s * d_in..e * d_in], e - s, d_in);
                gemm_into(&mut dw, xb.t(), View::new(dy, e - s, d_out), false);
                dw
            });
            let db = want_b.then(|| {
                let mut db = vec![0f64; d_out];
                for row in dy.chunks_exact(d_out) {
                    for (acc, &v) in db.iter_mut().zip(row) {
                        *acc += v as f64;
                    }
                }
                db
            });
            (dw, db)
        })
        .collect();
    let (dw_parts, db_parts): (Vec<_>, Vec<_>) = blocks.into_iter().unzip();
    let dw = want_w.then(|| {
        let mut parts: Vec<Vec<f32>> = dw_parts.into_iter().flatten().collect();
        match parts.len() {
            0 => vec![0f32; d_in * d_out],
            // One block: its product is the gradient (no second rounding).
            1 => parts.pop().expect("one part"),
            _ => to_f32(sum_in_order(
                parts.iter().map(|p| p.iter().map(|&v| v as f64)),
                d_in * d_out,
            )),
        }
    });
    let db = want_b.then(|| {
        to_f32(sum_in_order(
            db_parts.into_iter().flatten().map(Vec::into_iter),
            d_out,
        ))
    });
    (dw, db)
}

/// Σ of the parts, element by element, in the parts' order, in f64. Each part yields n values.
fn sum_in_order<P: Iterator<Item = f64>>(parts: impl Iterator<Item = P>, n: usize) -> Vec<f64> {
    let mut acc = vec![0f64; n];
    for part in parts {
        for (a, v) in acc.iter_mut().zip(part) {
            *a += v;
        }
    }
    acc
}

fn to_f32(v: Vec<f64>) -> Vec<f32> {
    v.into_iter().map(|x| x as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, seed: f32) -> Vec<f32> {
        (0..n)
            .map(|i| (i as f32 * 0.613 + seed).sin() * 1.7)
            .collect()
    }

    /// Every tiling of the forward gives the same bits as one gemm over the whole output (what
    /// lets the tiling depend on whether other forwards run beside it).
    #[test]
    fn forward_tiling_does_not_change_values() {
        for (rows, d_in, d_out) in [
            (100, 128, 128),
            (192, 128, 512),
            (100, 128, 200),
            (7, 700, 129),
            (6, 512, 128),
            (1, 128, 256),
            (2 * ROWS + 9, 682, 128),
            (300, 512, 128),
        ] {
            let (x, w, b) = (
                data(rows * d_in, 0.5),
                data(d_in * d_out, 0.6),
                data(d_out, 0.7),
            );
            let wv = View::new(&w, d_in, d_out);
            let tiled = |tiles| {
                let mut y = vec![f32::NAN; rows * d_out];
                // SAFETY: f32 and MaybeUninit<f32> have the same layout; the slice is
                // initialised already (NaN where the kernel would leave a hole).
                let uninit = unsafe {
                    std::slice::from_raw_parts_mut(
                        y.as_mut_ptr().cast::<MaybeUninit<f32>>(),
                        y.len(),
                    )
                };
                forward_into_tiles(uninit, &x, wv, Some(&b), rows, tiles);
                y
            };
            let whole = tiled((rows, d_out));
            assert!(whole.iter().all(|v| v.is_finite()), "every element written");
            let mut tilings = vec![
                forward_tiles(rows, d_in, d_out, true),
                forward_tiles(rows, d_in, d_out, false),
            ];
            if d_in <= ONE_K_BLOCK {
                tilings.extend([(rows, 64.min(d_out)), (rows.div_ceil(3), 64.min(d_out))]);
            }
            tilings.dedup();
            for tiles in tilings {
                let y = tiled(tiles);
                let same = y
                    .iter()
                    .zip(&whole)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{rows}×{d_in}→{d_out} tiled {tiles:?}");
            }
        }
        // Latency mode splits the columns of a one-block product, and only then.
        assert_eq!(forward_tiles(100, 128, 128, true), (100, 64));
        assert_eq!(forward_tiles(100, 128, 128, false), (100, 128));
        assert_eq!(forward_tiles(2608, 128, 384, true), (435, 384));
        assert_eq!(forward_tiles(7, 700, 129, true), (7, 129));
    }

    /// The kernels against plain f64 loops, with row counts across the block sizes.
    #[test]
    fn kernels_match_the_definitions() {
        for (rows, d_in, d_out) in [
            (1, 3, 2),
            (37, 16, 9),
            (ROWS * 2 + 5, 8, 33),
            (REDUCE_ROWS + 3, 4, 5),
            (0, 4, 3),
            (4, 0, 3),
        ] {
            let (x, w, b) = (
                data(rows * d_in, 0.1),
                data(d_in * d_out, 0.2),
                data(d_out, 0.3),
            );
            let dy = data(rows * d_out, 0.4);
            let dims = [rows, d_in, d_out];
            let wv = View::new(&w, d_in, d_out);
            let y = forward(&x, wv, Some(&b), rows);
            let y0 = forward(&x, wv, None, rows);
            let dx = input_grad(&dy, wv, rows);
            // The same weight stored transposed ([out, in]) and read through strides.
            let wt: Vec<f32> = (0..d_out * d_in)
                .map(|k| w[(k % d_in) * d_out + k / d_in])
                .collect();
            let wtv = View::strided(&wt, [d_in, d_out], [1, d_in]);
            let same = |a: &[f32], b: &[f32], what: &str| {
                assert_eq!(a.len(), b.len());
                for (x, y) in a.iter().zip(b) {
                    assert!(
                        (x - y).abs() <= 1e-5 * (1.0 + y.abs()),
                        "{what}: {x} vs {y}"
                    );
                }
            };
            same(&forward(&x, wtv, Some(&b), rows), &y, "strided weight: y");
            same(&input_grad(&dy, wtv, rows), &dx, "strided weight: dx");
            let (dw, db) = param_grads(&x, &dy, dims, true, true);
            let (dw, db) = (dw.unwrap(), db.unwrap());
            let close = |got: f32, want: f64, what: &str| {
                assert!(
                    (got as f64 - want).abs() <= 1e-5 * (1.0 + want.abs()),
                    "{rows}×{d_in}→{d_out} {what}: {got} vs {want}"
                );
            };
            for r in 0..rows {
                for j in 0..d_out {
                    let s: f64 = (0..d_in)
                        .map(|i| x[r * d_in + i] as f64 * w[i * d_out + j] as f64)
                        .sum();
                    close(y[r * d_out + j], s + b[j] as f64, "y");
                    close(y0[r * d_out + j], s, "y without bias");
                }
                for i in 0..d_in {
                    let s: f64 = (0..d_out)
                        .map(|j| dy[r * d_out + j] as f64 * w[i * d_out + j] as f64)
                        .sum();
                    close(dx[r * d_in + i], s, "dx");
                }
            }
            for i in 0..d_in {
                for j in 0..d_out {
                    let s: f64 = (0..rows)
                        .map(|r| x[r * d_in + i] as f64 * dy[r * d_out + j] as f64)
                        .sum();
                    close(dw[i * d_out + j], s, "dw");
                }
            }
            for j in 0..d_out {
                let s: f64 = (0..rows).map(|r| dy[r * d_out + j] as f64).sum();
                close(db[j], s, "db");
            }
            let (none_w, none_b) = param_grads(&x, &dy, dims, false, false);
            assert!(none_w.is_none() && none_b.is_none());
        }
    }
}
