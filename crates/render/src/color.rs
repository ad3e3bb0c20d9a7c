//! Colours: an sRGB triple written as `#rrggbb`, the viridis scale for confidences, and the
//! categorical palette of plot series.

use std::fmt::Display;

/// An 8-bit sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// From `0xRRGGBB`.
    pub const fn hex(v: u32) -> Self {
        Rgb((v >> 16) as u8, (v >> 8) as u8, v as u8)
    }

    /// Linear interpolation in sRGB space, `t` in `[0, 1]`.
    pub fn lerp(self, other: Rgb, t: f64) -> Rgb {
        let t = t.clamp(0.0, 1.0);
        let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
        Rgb(
            mix(self.0, other.0),
            mix(self.1, other.1),
            mix(self.2, other.2),
        )
    }

    /// The colour mixed towards black by `amount` in `[0, 1]` (for outlines).
    pub fn darker(self, amount: f64) -> Rgb {
        self.lerp(Rgb(0, 0, 0), amount)
    }

    /// The colour mixed towards white by `amount` in `[0, 1]`.
    pub fn lighter(self, amount: f64) -> Rgb {
        self.lerp(Rgb(255, 255, 255), amount)
    }

    /// Parses `#rrggbb`.
    pub fn parse(s: &str) -> Option<Rgb> {
        let h = s.strip_prefix('#')?;
        if h.len() != 6 {
            return None;
        }
        u32::from_str_radix(h, 16).ok().map(Rgb::hex)
    }
}

impl Display for Rgb {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// Viridis at 0.0, 0.1, ..., 1.0 (the perceptually uniform scale of matplotlib, public domain).
const VIRIDIS: [u32; 11] = [
    0x440154, 0x482475, 0x414487, 0x355f8d, 0x2a788e, 0x21918c, 0x22a884, 0x44bf70, 0x7ad151,
    0xbddf26, 0xfde725,
];

/// The viridis colour of `t` (clamped to `[0, 1]`; NaN maps to the low end): dark purple at 0,
/// teal at 0.5, yellow at 1.
pub fn viridis(t: f64) -> Rgb {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    Rgb::hex(VIRIDIS[i]).lerp(Rgb::hex(VIRIDIS[i + 1]), x - i as f64)
}

/// The categorical colours of plot series, in order (cycled).
pub const SERIES: [Rgb; 8] = [
    Rgb::hex(0x1f77b4),
    Rgb::hex(0xd62728),
    Rgb::hex(0x2ca02c),
    Rgb::hex(0xff7f0e),
    Rgb::hex(0x9467bd),
    Rgb::hex(0x8c564b),
    Rgb::hex(0xe377c2),
    Rgb::hex(0x17becf),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_endpoints_and_middle() {
        assert_eq!(viridis(0.0).to_string(), "#440154");
        assert_eq!(viridis(1.0).to_string(), "#fde725");
        assert_eq!(viridis(0.5).to_string(), "#21918c");
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        // Brightness grows along the scale.
        let luma = |c: Rgb| 0.3 * c.0 as f64 + 0.59 * c.1 as f64 + 0.11 * c.2 as f64;
        let mut last = -1.0;
        for k in 0..=20 {
            let l = luma(viridis(k as f64 / 20.0));
            assert!(l > last, "viridis not monotone in brightness at {k}");
            last = l;
        }
    }

    #[test]
    fn hex_round_trip() {
        let c = Rgb::hex(0x1f77b4);
        assert_eq!(c.to_string(), "#1f77b4");
        assert_eq!(Rgb::parse("#1f77b4"), Some(c));
        assert_eq!(Rgb::parse("1f77b4"), None);
        assert_eq!(c.lerp(Rgb(255, 255, 255), 1.0), Rgb(255, 255, 255));
    }
}
