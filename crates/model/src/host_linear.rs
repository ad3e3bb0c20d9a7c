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
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(b.rows, k, "inner dimensions disagree");
    assert_eq!(dst.len(), m * n, "destination of {m}×{n}");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst.fill(0.0);
        }
        return;
    }
    // The last element each view reaches lies inside its slice.
    for v in [a, b] {
        assert!((v.rows - 1) * v.rs + (v.cols - 1) * v.cs < v.data.len());
    }
    // SAFETY: dst holds m·n values (checked above); a and b address only elements inside their
    // slices (checked just above: the strides are non-negative, so the last element is the
    // farthest); the strides passed are exactly those of the views.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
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

/// y [R, out] = x [R, in] · w [in, out] (+ b [out]).
pub(crate) fn forward(x: &[f32], w: View, b: Option<&[f32]>, rows: usize) -> Vec<f32> {
    let (d_in, d_out) = (w.rows, w.cols);
    assert_eq!(x.len(), rows * d_in, "input of {rows}×{d_in}");
    assert!(b.is_none_or(|b| b.len() == d_out), "bias of {d_out}");
    let mut y = vec![0f32; rows * d_out];
    if rows == 0 || d_out == 0 {
        return y;
    }
    if d_in == 0 {
        if let Some(b) = b {
            y.chunks_exact_mut(d_out)
                .for_each(|row| row.copy_from_slice(b));
        }
        return y;
    }
    y.par_chunks_mut(ROWS * d_out)
        .zip(x.par_chunks(ROWS * d_in))
        .for_each(|(y, x)| {
            let r = y.len() / d_out;
            if let Some(b) = b {
                for row in y.chunks_exact_mut(d_out) {
                    row.copy_from_slice(b);
                }
            }
            gemm_into(y, View::new(&x[..r * d_in], r, d_in), w, b.is_some());
        });
    y
}

/// dx [R, in] = dy [R, out] · wᵀ.
pub(crate) fn input_grad(dy: &[f32], w: View, rows: usize) -> Vec<f32> {
    let (d_in, d_out) = (w.rows, w.cols);
    assert_eq!(dy.len(), rows * d_out, "gradient of {rows}×{d_out}");
    let mut dx = vec![0f32; rows * d_in];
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
