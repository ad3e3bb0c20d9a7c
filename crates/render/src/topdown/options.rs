//! What a scene picture shows and how big it is.

use std::path::Path;

use crate::error::RenderError;

/// Picture file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Svg,
}

impl ImageFormat {
    /// The format named by a path's extension (`.png`, `.svg`, case-insensitive).
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "png" => Some(Self::Png),
            "svg" => Some(Self::Svg),
            _ => None,
        }
    }
}

/// Where the view is centred.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Centre {
    /// The middle of everything the targets occupy: observed past and future, and predictions
    /// (falls back to the scene when there is no target).
    #[default]
    Targets,
    /// The current position of the first target (falls back to the scene when there is none).
    FirstTarget,
    /// The current position of the track with this WOMD id.
    Track(i32),
    /// The middle of the agents observed at the current step.
    Scene,
    /// A world point (metres).
    Point { x: f64, y: f64 },
}

/// Which tracks are targets (drawn with their past, ground-truth future and predictions).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Targets {
    /// The scenario's `tracks_to_predict`.
    #[default]
    TracksToPredict,
    /// The tracks with these WOMD ids.
    Ids(Vec<i32>),
    /// The self-driving car.
    Sdc,
    /// No target: agents and map only.
    None,
}

/// How far the view reaches from its centre.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Radius {
    /// Fit the targets' past and future and the predictions (with a margin), at least 25 m; for
    /// a scene-centred view, fit the agents observed at the current step.
    #[default]
    Auto,
    /// Half the side of the square map panel, metres.
    Metres(f64),
}

/// The options of a scene picture.
///
/// The picture is `size_px` (map panel) plus a legend column of `0.3 × size_px` wide, and a
/// title band of `0.06 × size_px` high; [`SceneRender::canvas_size`] gives the exact size.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneRender {
    /// Side of the square map panel in pixels (64..=8192).
    pub size_px: u32,
    pub radius: Radius,
    pub centre: Centre,
    pub targets: Targets,
    /// Draw the targets' observed past (line with a dot per step).
    pub show_history: bool,
    /// Draw the targets' ground-truth future (dashed).
    pub show_future: bool,
    /// Draw a faint past trail behind every moving non-target agent too.
    pub show_all_history: bool,
    /// Write the confidence of the best modes next to their end points (three per target with at
    /// most two targets, else one; the colour bar covers all).
    pub label_confidences: bool,
    /// Draw the legend column (the canvas is then wider).
    pub legend: bool,
    /// Agents whose valid positions all lie within this many metres of each other are static
    /// (drawn grey).
    pub static_threshold_m: f64,
    /// Title; `None` writes the scenario id.
    pub title: Option<String>,
    /// Format for [`crate::write_scene`]; `None` picks it from the extension.
    pub format: Option<ImageFormat>,
}

impl Default for SceneRender {
    fn default() -> Self {
        Self {
            size_px: 1000,
            radius: Radius::Auto,
            centre: Centre::Targets,
            targets: Targets::TracksToPredict,
            show_history: true,
            show_future: true,
            show_all_history: false,
            label_confidences: true,
            legend: true,
            static_threshold_m: 1.0,
            title: None,
            format: None,
        }
    }
}

/// Pixel geometry of a scene picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub width: u32,
    pub height: u32,
    /// Top-left corner and side of the square map panel.
    pub map_x: f64,
    pub map_y: f64,
    pub map_side: f64,
    /// Left edge and width of the legend column (zero width without legend).
    pub legend_x: f64,
    pub legend_w: f64,
    /// The unit all strokes and fonts scale with (1 at a 1000 px map panel).
    pub k: f64,
}

impl SceneRender {
    /// Checks ranges (size, radius, threshold).
    pub fn check(&self) -> Result<(), RenderError> {
        if !(64..=8192).contains(&self.size_px) {
            return Err(RenderError::InvalidOption {
                option: "size_px",
                what: format!("{} outside 64..=8192", self.size_px),
            });
        }
        if let Radius::Metres(r) = self.radius
            && !(r.is_finite() && r > 0.0)
        {
            return Err(RenderError::InvalidOption {
                option: "radius",
                what: format!("{r} m is not a positive finite number"),
            });
        }
        if let Centre::Point { x, y } = self.centre
            && !(x.is_finite() && y.is_finite())
        {
            return Err(RenderError::InvalidOption {
                option: "centre",
                what: format!("({x}, {y}) is not finite"),
            });
        }
        if !(self.static_threshold_m.is_finite() && self.static_threshold_m >= 0.0) {
            return Err(RenderError::InvalidOption {
                option: "static_threshold_m",
                what: format!(
                    "{} is not a finite non-negative number",
                    self.static_threshold_m
                ),
            });
        }
        Ok(())
    }

    /// The pixel geometry these options give.
    pub fn layout(&self) -> Layout {
        let s = self.size_px as f64;
        let title_h = (0.06 * s).round();
        let legend_w = if self.legend { (0.3 * s).round() } else { 0.0 };
        Layout {
            width: (s + legend_w) as u32,
            height: (s + title_h) as u32,
            map_x: 0.0,
            map_y: title_h,
            map_side: s,
            legend_x: s,
            legend_w,
            k: s / 1000.0,
        }
    }

    /// `(width, height)` of the picture in pixels.
    pub fn canvas_size(&self) -> (u32, u32) {
        let l = self.layout();
        (l.width, l.height)
    }
}
