//! `torch.topk` as torch 1.13 computes it on the CPU, including its tie order (README 3.7).
//!
//! torch builds (value, index) pairs with the values widened to double and runs libstdc++'s
//! `std::partial_sort` (when 64 k <= n) or `std::nth_element` followed by `std::sort` of the
//! first k - 1 pairs, with the comparator "a before b iff a > b" (largest; "<" for smallest),
//! NaN first. Ties are therefore broken by the exact sequence of swaps of GCC's algorithms, which
//! this module reproduces step by step (`stl_algo.h` / `stl_heap.h`).

type Pair = (f64, i64);

/// The comparator "a before b": a > b (largest) or a < b (smallest), NaN first. `NAN = false`
/// drops the NaN test, which gives the same answers when no value is NaN.
#[derive(Clone, Copy)]
struct Cmp<const LARGEST: bool, const NAN: bool>;

trait Less: Copy {
    fn less(&self, a: &Pair, b: &Pair) -> bool;
}

impl<const LARGEST: bool, const NAN: bool> Less for Cmp<LARGEST, NAN> {
    #[inline]
    fn less(&self, a: &Pair, b: &Pair) -> bool {
        let (x, y) = (a.0, b.0);
        (NAN && x.is_nan() && !y.is_nan()) || if LARGEST { x > y } else { x < y }
    }
}

/// The indices of the `k` largest (or smallest) `values`, in torch's order.
///
/// `k` must not exceed `values.len()` (the caller's shapes guarantee it).
pub fn topk_indices(values: &[f64], k: usize, largest: bool) -> Vec<i64> {
    let n = values.len();
    assert!(k <= n, "topk: k = {k} > n = {n}");
    if k == 0 {
        return Vec::new();
    }
    let mut q: Vec<Pair> = values
        .iter()
        .enumerate()
        .map(|(i, &v)| (v, i as i64))
        .collect();
    let nan = values.iter().any(|v| v.is_nan());
    match (largest, nan) {
        (true, true) => select(&mut q, k, Cmp::<true, true>),
        (true, false) => select(&mut q, k, Cmp::<true, false>),
        (false, true) => select(&mut q, k, Cmp::<false, true>),
        (false, false) => select(&mut q, k, Cmp::<false, false>),
    }
    q[..k].iter().map(|p| p.1).collect()
}

/// torch's choice: partial_sort when 64 k <= n, else nth_element + sort of the first k - 1.
fn select<C: Less>(q: &mut [Pair], k: usize, c: C) {
    let n = q.len();
    if k * 64 <= n {
        partial_sort(q, 0, k, n, c);
    } else {
        nth_element(q, 0, k - 1, n, c);
        sort(q, 0, k - 1, c);
    }
}

fn lg(n: usize) -> usize {
    (usize::BITS - 1 - n.leading_zeros()) as usize
}

fn nth_element<C: Less>(v: &mut [Pair], first: usize, nth: usize, last: usize, c: C) {
    if first == last || nth == last {
        return;
    }
    introselect(v, first, nth, last, lg(last - first) * 2, c);
}

fn introselect<C: Less>(
    v: &mut [Pair],
    mut first: usize,
    nth: usize,
    mut last: usize,
    mut depth: usize,
    c: C,
) {
    while last - first > 3 {
        if depth == 0 {
            heap_select(v, first, nth + 1, last, c);
            v.swap(first, nth);
            return;
        }
        depth -= 1;
        let cut = unguarded_partition_pivot(v, first, last, c);
        if cut <= nth {
            first = cut;
        } else {
            last = cut;
        }
    }
    insertion_sort(v, first, last, c);
}

fn sort<C: Less>(v: &mut [Pair], first: usize, last: usize, c: C) {
    if first != last {
        introsort_loop(v, first, last, lg(last - first) * 2, c);
        final_insertion_sort(v, first, last, c);
    }
}

const THRESHOLD: usize = 16;

fn introsort_loop<C: Less>(v: &mut [Pair], first: usize, mut last: usize, mut depth: usize, c: C) {
    while last - first > THRESHOLD {
        if depth == 0 {
            partial_sort(v, first, last, last, c);
            return;
        }
        depth -= 1;
        let cut = unguarded_partition_pivot(v, first, last, c);
        introsort_loop(v, cut, last, depth, c);
        last = cut;
    }
}

fn final_insertion_sort<C: Less>(v: &mut [Pair], first: usize, last: usize, c: C) {
    if last - first > THRESHOLD {
        insertion_sort(v, first, first + THRESHOLD, c);
        for i in first + THRESHOLD..last {
            unguarded_linear_insert(v, i, c);
        }
    } else {
        insertion_sort(v, first, last, c);
    }
}

fn insertion_sort<C: Less>(v: &mut [Pair], first: usize, last: usize, c: C) {
    if first == last {
        return;
    }
    for i in first + 1..last {
        if c.less(&v[i], &v[first]) {
            let val = v[i];
            v.copy_within(first..i, first + 1);
            v[first] = val;
        } else {
            unguarded_linear_insert(v, i, c);
        }
    }
}

fn unguarded_linear_insert<C: Less>(v: &mut [Pair], mut last: usize, c: C) {
    let val = v[last];
    let mut next = last - 1;
    while c.less(&val, &v[next]) {
        v[last] = v[next];
        last = next;
        next -= 1;
    }
    v[last] = val;
}

fn move_median_to_first<C: Less>(
    v: &mut [Pair],
    result: usize,
    a: usize,
    b: usize,
    cc: usize,
    c: C,
) {
    if c.less(&v[a], &v[b]) {
        if c.less(&v[b], &v[cc]) {
            v.swap(result, b);
        } else if c.less(&v[a], &v[cc]) {
            v.swap(result, cc);
        } else {
            v.swap(result, a);
        }
    } else if c.less(&v[a], &v[cc]) {
        v.swap(result, a);
    } else if c.less(&v[b], &v[cc]) {
        v.swap(result, cc);
    } else {
        v.swap(result, b);
    }
}

fn unguarded_partition<C: Less>(
    v: &mut [Pair],
    mut first: usize,
    mut last: usize,
    pivot: usize,
    c: C,
) -> usize {
    loop {
        while c.less(&v[first], &v[pivot]) {
            first += 1;
        }
        last -= 1;
        while c.less(&v[pivot], &v[last]) {
            last -= 1;
        }
        if first >= last {
            return first;
        }
        v.swap(first, last);
        first += 1;
    }
}

fn unguarded_partition_pivot<C: Less>(v: &mut [Pair], first: usize, last: usize, c: C) -> usize {
    let mid = first + (last - first) / 2;
    move_median_to_first(v, first, first + 1, mid, last - 1, c);
    unguarded_partition(v, first + 1, last, first, c)
}

fn partial_sort<C: Less>(v: &mut [Pair], first: usize, middle: usize, last: usize, c: C) {
    heap_select(v, first, middle, last, c);
    // sort_heap
    let mut end = middle;
    while end - first > 1 {
        end -= 1;
        pop_heap(v, first, end, end, c);
    }
}

fn heap_select<C: Less>(v: &mut [Pair], first: usize, middle: usize, last: usize, c: C) {
    make_heap(v, first, middle, c);
    for i in middle..last {
        if c.less(&v[i], &v[first]) {
            pop_heap(v, first, middle, i, c);
        }
    }
}

fn make_heap<C: Less>(v: &mut [Pair], first: usize, last: usize, c: C) {
    let len = last - first;
    if len < 2 {
        return;
    }
    let mut parent = (len - 2) / 2;
    loop {
        let value = v[first + parent];
        adjust_heap(v, first, parent, len, value, c);
        if parent == 0 {
            return;
        }
        parent -= 1;
    }
}

fn pop_heap<C: Less>(v: &mut [Pair], first: usize, last: usize, result: usize, c: C) {
    let value = v[result];
    v[result] = v[first];
    adjust_heap(v, first, 0, last - first, value, c);
}

fn adjust_heap<C: Less>(
    v: &mut [Pair],
    first: usize,
    mut hole: usize,
    len: usize,
    value: Pair,
    c: C,
) {
    let top = hole;
    let mut second = hole;
    while len >= 2 && second < (len - 1) / 2 {
        second = 2 * (second + 1);
        if c.less(&v[first + second], &v[first + second - 1]) {
            second -= 1;
        }
        v[first + hole] = v[first + second];
        hole = second;
    }
    if len & 1 == 0 && len >= 2 && second == (len - 2) / 2 {
        second = 2 * (second + 1);
        v[first + hole] = v[first + second - 1];
        hole = second - 1;
    }
    // push_heap
    let mut parent = if hole > 0 { (hole - 1) / 2 } else { 0 };
    while hole > top && c.less(&v[first + parent], &value) {
        v[first + hole] = v[first + parent];
        hole = parent;
        parent = if hole > 0 { (hole - 1) / 2 } else { 0 };
    }
    v[first + hole] = value;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selects_the_right_set_and_sorts_all_but_the_last() {
        let vals: Vec<f64> = (0..50).map(|i| ((i * 37) % 50) as f64).collect();
        let idx = topk_indices(&vals, 10, false);
        let mut got: Vec<f64> = idx.iter().map(|&i| vals[i as usize]).collect();
        // The first k - 1 are sorted; the k-th is the k-th smallest (nth_element).
        assert_eq!(&got[..9], &[0., 1., 2., 3., 4., 5., 6., 7., 8.]);
        assert_eq!(got[9], 9.0);
        got.sort_by(f64::total_cmp);
        let idx = topk_indices(&vals, 3, true);
        assert_eq!(
            idx.iter().map(|&i| vals[i as usize]).collect::<Vec<_>>(),
            vec![49., 48., 47.]
        );
        // partial_sort path (64 k <= n) and NaN first.
        let mut big: Vec<f64> = (0..200).map(|i| i as f64).collect();
        big[17] = f64::NAN;
        let idx = topk_indices(&big, 3, true);
        assert_eq!(idx, vec![17, 199, 198]);
    }

    #[test]
    fn nan_free_comparator_gives_the_same_order() {
        // Many ties, both algorithms (partial_sort for n >= 64 k, nth_element otherwise).
        for (n, k) in [
            (1024usize, 128usize),
            (1024, 8),
            (64, 48),
            (40, 24),
            (64, 8),
        ] {
            let vals: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64).collect();
            let run = |c: &dyn Fn(&mut [Pair])| {
                let mut q: Vec<Pair> = vals
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (v, i as i64))
                    .collect();
                c(&mut q);
                q[..k].to_vec()
            };
            assert_eq!(
                run(&|q| select(q, k, Cmp::<false, true>)),
                run(&|q| select(q, k, Cmp::<false, false>))
            );
            assert_eq!(
                run(&|q| select(q, k, Cmp::<true, true>)),
                run(&|q| select(q, k, Cmp::<true, false>))
            );
        }
    }

    #[test]
    fn ties_follow_libstdcxx_not_index_order() {
        // 8 of 64 with all-equal weights: libstdc++'s introselect moves the median-of-three
        // pivot first and partitions, so the result is not simply 0..8.
        let w = vec![1.0; 64];
        let idx = topk_indices(&w, 8, true);
        let mut sorted = idx.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 8);
        assert_ne!(idx, (0..8).collect::<Vec<i64>>());
    }
}
