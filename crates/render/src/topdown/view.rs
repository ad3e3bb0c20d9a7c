//! The world-to-pixel transform of the map panel: north up, equal aspect, y flipped.

use super::options::Layout;

/// A square window onto the world mapped onto the map panel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// World centre (metres).
    pub cx: f64,
    pub cy: f64,
    /// Half the side of the window, metres.
    pub radius: f64,
    /// Pixels per metre.
    pub scale: f64,
    /// Pixel centre of the map panel.
    pub px0: f64,
    pub py0: f64,
}

impl View {
    /// The view of `radius` metres around `(cx, cy)` on the layout's map panel.
    pub fn new(cx: f64, cy: f64, radius: f64, layout: &Layout) -> Self {
        let half = layout.map_side / 2.0;
        Self {
            cx,
            cy,
            radius,
            scale: half / radius,
            px0: layout.map_x + half,
            py0: layout.map_y + half,
        }
    }

    /// Pixel position of world point `(x, y)`.
    pub fn px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.px0 + (x - self.cx) * self.scale,
            self.py0 - (y - self.cy) * self.scale,
        )
    }

    /// Whether the world box `[x0, x1] × [y0, y1]` touches the window grown by `margin` metres.
    pub fn touches(&self, x0: f64, x1: f64, y0: f64, y1: f64, margin: f64) -> bool {
        let r = self.radius + margin;
        x1 >= self.cx - r && x0 <= self.cx + r && y1 >= self.cy - r && y0 <= self.cy + r
    }

    /// Whether a set of world points has any part near the window (by its bounding box).
    pub fn touches_points(&self, pts: impl IntoIterator<Item = (f64, f64)>, margin: f64) -> bool {
        let mut b = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for (x, y) in pts {
            b[0] = b[0].min(x);
            b[1] = b[1].max(x);
            b[2] = b[2].min(y);
            b[3] = b[3].max(y);
        }
        b[0] <= b[1] && self.touches(b[0], b[1], b[2], b[3], margin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn north_up_equal_aspect() {
        let layout = crate::SceneRender {
            size_px: 1000,
            ..Default::default()
        }
        .layout();
        let v = View::new(10.0, 20.0, 50.0, &layout);
        let (x, y) = v.px(10.0, 20.0);
        assert_eq!((x, y), (500.0, layout.map_y + 500.0));
        let (x1, y1) = v.px(20.0, 30.0);
        assert!((x1 - x - 100.0).abs() < 1e-9 && (y - y1 - 100.0).abs() < 1e-9);
        assert!(v.touches_points([(61.0, 20.0)], 2.0));
        assert!(!v.touches_points([(70.0, 20.0)], 2.0));
        assert!(!v.touches_points([], 2.0));
    }
}
