//! "Nice" numbers for axes and scale bars: steps of 1, 2 or 5 times a power of ten, and their
//! labels.

/// The largest 1/2/5 × 10^k that is at most `x` (`x > 0`).
pub fn nice_floor(x: f64) -> f64 {
    if !(x > 0.0 && x.is_finite()) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    let m = x / p;
    let f = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    f * p
}

/// A 1/2/5 step giving about `target` intervals over `span`.
fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let f = if m < 1.5 {
        1.0
    } else if m < 3.0 {
        2.0
    } else if m < 7.0 {
        5.0
    } else {
        10.0
    };
    f * p
}

/// Linear axis: the nice range enclosing `[lo, hi]` and its ticks (about `target` intervals).
/// A zero-width range is widened around its value.
pub fn linear(lo: f64, hi: f64, target: usize) -> (f64, f64, Vec<f64>) {
    let (mut lo, mut hi) = (lo.min(hi), lo.max(hi));
    if hi - lo <= f64::EPSILON * lo.abs().max(1.0) {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        lo -= pad;
        hi += pad;
    }
    let step = nice_step(hi - lo, target);
    let start = (lo / step).floor() * step;
    let end = (hi / step).ceil() * step;
    let n = ((end - start) / step).round() as usize;
    let ticks = (0..=n).map(|i| start + i as f64 * step).collect();
    (start, end, ticks)
}

/// Log axis over positive `[lo, hi]`: whole decades enclosing it, ticks at 1, 2, 5 × 10^k
/// when it spans at most two decades, else at powers of ten.
pub fn log10(lo: f64, hi: f64) -> (f64, f64, Vec<f64>) {
    let mut a = lo.min(hi).log10().floor();
    let mut b = lo.max(hi).log10().ceil();
    if b <= a {
        a -= 1.0;
        b += 1.0;
    }
    let mut ticks = Vec::new();
    let decades = (b - a) as i32;
    for k in a as i32..=b as i32 {
        let p = 10f64.powi(k);
        ticks.push(p);
        if decades <= 2 && k < b as i32 {
            ticks.push(2.0 * p);
            ticks.push(5.0 * p);
        }
    }
    (10f64.powf(a), 10f64.powf(b), ticks)
}

/// A short label for a tick value: integers plainly, small or large magnitudes in scientific
/// notation, others with the decimals the step needs.
pub fn label(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.0e}");
        return s.replace("e-", "e−");
    }
    let decimals = if step >= 1.0 || step <= 0.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_numbers() {
        assert_eq!(nice_floor(37.0), 20.0);
        assert_eq!(nice_floor(5.0), 5.0);
        assert_eq!(nice_floor(0.9), 0.5);
        let (lo, hi, t) = linear(0.13, 9.7, 5);
        assert_eq!((lo, hi), (0.0, 10.0));
        assert_eq!(t, vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let (lo, hi, t) = linear(3.0, 3.0, 5);
        assert!(lo < 3.0 && hi > 3.0 && t.len() >= 2);
        let (lo, hi, t) = log10(2e-4, 3e-3);
        assert_eq!((lo, hi), (1e-4, 1e-2));
        assert_eq!(t.len(), 7);
        assert_eq!(label(0.25, 0.05), "0.25");
        assert_eq!(label(1500.0, 500.0), "1500");
        assert_eq!(label(1e-4, 1e-4), "1e−4");
    }
}
