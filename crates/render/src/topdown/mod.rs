//! Top-down scene pictures like the paper's figures: the map (drivable areas, driveways, lane
//! centre lines, road lines by type, road edges, crosswalks, speed bumps, stop signs), the
//! agents at the current step as oriented boxes coloured by type (static ones grey), the
//! targets' past and ground-truth future, and predicted modes coloured by confidence (viridis),
//! with a title, a legend, a colour bar and a scale bar.
//!
//! The SVG is written directly (pixel coordinates, inline styles); the PNG is that SVG
//! rasterised with the embedded font, so both are the same picture.
//!
//! - [`options`]: [`SceneRender`] and the layout.
//! - `view`: the world-to-pixel transform and fitting.
//! - `map`, `agents`, `trajectories`: the layers.
//! - `annotate`: title, legend, colour bar, scale bar.

mod agents;
mod annotate;
mod map;
pub mod options;
mod prepare;
mod style;
mod trajectories;
pub mod view;

use std::collections::BTreeSet;
use std::path::Path;

use metrics::prediction::ScenarioPrediction;
use scene::{ObjectType, Scenario};

use crate::error::RenderError;
use crate::svg::{Element, SvgDoc};
pub use options::{Centre, ImageFormat, Layout, Radius, SceneRender, Targets};
use style::LineLook;
use view::View;

/// What the legend lists: the kinds of elements actually drawn, in legend order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum LegendItem {
    DrivableArea,
    Driveway,
    Lane,
    BikeLane,
    RoadLine(LineLook),
    RoadEdge,
    Crosswalk,
    SpeedBump,
    StopSign,
    Agent(ObjectType),
    StaticAgent,
    Target,
    Past,
    GtFuture,
    Prediction,
}

/// One predicted path of one target, ready to draw.
#[derive(Debug, Clone)]
struct ModePath {
    track_index: usize,
    confidence: f64,
    /// World points, starting at the agent's current position when it is observed.
    points: Vec<(f64, f64)>,
}

/// Everything the layers need.
struct Ctx<'a> {
    scenario: &'a Scenario,
    opts: &'a SceneRender,
    layout: Layout,
    view: View,
    /// Track indices of the targets.
    targets: Vec<usize>,
    /// Per track: static over the scene.
    is_static: Vec<bool>,
    /// Predicted modes of the targets, ascending confidence (drawn in this order).
    modes: Vec<ModePath>,
    /// Confidence range of the colour scale.
    conf_lo: f64,
    conf_hi: f64,
}

impl Ctx<'_> {
    /// A length in pixels for `base` at a 1000 px panel.
    fn k(&self, base: f64) -> f64 {
        base * self.layout.k
    }

    /// A font size for `base` at a 1000 px panel (never below 9 px, to stay legible).
    fn font(&self, base: f64) -> f64 {
        (base * self.layout.k).max(9.0)
    }

    fn is_target(&self, track_index: usize) -> bool {
        self.targets.contains(&track_index)
    }
}

/// Renders the scene as an SVG document.
///
/// `predictions`, when given, must belong to this scenario (same id); their modes are drawn for
/// the targets (objects that are not targets are left out of the picture, as the options ask).
pub fn render_scene_svg(
    scenario: &Scenario,
    predictions: Option<&ScenarioPrediction>,
    opts: &SceneRender,
) -> Result<String, RenderError> {
    let ctx = prepare::context(scenario, predictions, opts)?;
    let l = ctx.layout;
    let mut doc = SvgDoc::new(l.width, l.height);
    let mut legend = BTreeSet::new();

    map::defs(&ctx, &mut doc);
    doc.leaf(
        Element::new("rect")
            .attr("width", l.width)
            .attr("height", l.height)
            .attr("fill", style::BACKGROUND),
    );
    doc.leaf(
        Element::new("rect")
            .num("x", l.map_x)
            .num("y", l.map_y)
            .num("width", l.map_side)
            .num("height", l.map_side)
            .attr("fill", style::MAP_BACKGROUND),
    );
    doc.open(
        Element::new("g")
            .attr("class", "map-panel")
            .attr("clip-path", "url(#map-clip)"),
    );
    map::draw(&ctx, &mut doc, &mut legend);
    agents::draw(&ctx, &mut doc, &mut legend, false);
    trajectories::draw(&ctx, &mut doc, &mut legend);
    agents::draw(&ctx, &mut doc, &mut legend, true);
    trajectories::draw_confidence_labels(&ctx, &mut doc);
    doc.close();
    doc.leaf(
        Element::new("rect")
            .num("x", l.map_x + 0.5)
            .num("y", l.map_y + 0.5)
            .num("width", l.map_side - 1.0)
            .num("height", l.map_side - 1.0)
            .attr("fill", "none")
            .attr("stroke", style::PANEL_BORDER)
            .num("stroke-width", 1.0),
    );
    annotate::scale_bar(&ctx, &mut doc);
    annotate::title(&ctx, &mut doc);
    if opts.legend {
        annotate::legend(&ctx, &mut doc, &legend);
    }
    Ok(doc.finish())
}

/// Renders the scene as a PNG (the SVG of [`render_scene_svg`], rasterised).
pub fn render_scene_png(
    scenario: &Scenario,
    predictions: Option<&ScenarioPrediction>,
    opts: &SceneRender,
) -> Result<Vec<u8>, RenderError> {
    crate::raster::svg_to_png(&render_scene_svg(scenario, predictions, opts)?)
}

/// Writes the scene picture to `path`, as PNG or SVG by `opts.format` or else the extension.
pub fn write_scene(
    path: &Path,
    scenario: &Scenario,
    predictions: Option<&ScenarioPrediction>,
    opts: &SceneRender,
) -> Result<(), RenderError> {
    let format = opts
        .format
        .or_else(|| ImageFormat::from_path(path))
        .ok_or_else(|| RenderError::UnknownFormat {
            path: path.to_path_buf(),
        })?;
    let bytes = match format {
        ImageFormat::Svg => render_scene_svg(scenario, predictions, opts)?.into_bytes(),
        ImageFormat::Png => render_scene_png(scenario, predictions, opts)?,
    };
    crate::write_file(path, &bytes)
}
