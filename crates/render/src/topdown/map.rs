//! The map layer: drivable areas and driveways (filled), speed bumps and crosswalks (hatched),
//! lane centre lines (thin, light), road lines (by colour and dash), road edges (dark, thick)
//! and stop signs (octagons). Features entirely outside the view are left out of the file.

use std::collections::BTreeSet;

use scene::{MapFeatureKind, MapPoint};

use super::style::{self, LineLook};
use super::{Ctx, LegendItem};
use crate::color::Rgb;
use crate::svg::{Element, Num, PathData, SvgDoc};

/// Margin (metres) around the view within which features are still drawn.
const CULL_MARGIN: f64 = 5.0;

/// Clip path of the map panel and the hatch patterns.
pub(super) fn defs(ctx: &Ctx, doc: &mut SvgDoc) {
    let l = ctx.layout;
    doc.open(Element::new("defs"));
    doc.open(Element::new("clipPath").attr("id", "map-clip"));
    doc.leaf(
        Element::new("rect")
            .num("x", l.map_x)
            .num("y", l.map_y)
            .num("width", l.map_side)
            .num("height", l.map_side),
    );
    doc.close();
    hatch(
        doc,
        "hatch-crosswalk",
        ctx.k(7.0),
        Rgb::hex(0xf3f3f3),
        style::CROSSWALK_STRIPE,
    );
    hatch(
        doc,
        "hatch-speed-bump",
        ctx.k(6.0),
        Rgb::hex(0xfbe3bd),
        style::SPEED_BUMP_STRIPE,
    );
    doc.close();
}

fn hatch(doc: &mut SvgDoc, id: &str, period: f64, ground: Rgb, stripe: Rgb) {
    let period = period.max(3.0);
    doc.open(
        Element::new("pattern")
            .attr("id", id)
            .attr("patternUnits", "userSpaceOnUse")
            .num("width", period)
            .num("height", period)
            .attr("patternTransform", "rotate(45)"),
    );
    doc.leaf(
        Element::new("rect")
            .num("width", period)
            .num("height", period)
            .attr("fill", ground),
    );
    doc.leaf(
        Element::new("rect")
            .num("width", period * 0.45)
            .num("height", period)
            .attr("fill", stripe),
    );
    doc.close();
}

/// Pixel points of a polyline, dropping points closer than 0.6 px to the last one kept (the
/// last point is always kept).
fn pixels(ctx: &Ctx, pts: &[MapPoint]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
    for (i, p) in pts.iter().enumerate() {
        let q = ctx.view.px(p.x, p.y);
        let last = i + 1 == pts.len();
        match out.last() {
            Some(&(x, y)) if !last && (q.0 - x).hypot(q.1 - y) < 0.6 => {}
            _ => out.push(q),
        }
    }
    out
}

fn in_view(ctx: &Ctx, pts: &[MapPoint]) -> bool {
    ctx.view
        .touches_points(pts.iter().map(|p| (p.x, p.y)), CULL_MARGIN)
}

fn polygon(
    ctx: &Ctx,
    doc: &mut SvgDoc,
    class: &str,
    pts: &[MapPoint],
    fill: &str,
    stroke: Option<(Rgb, f64)>,
) {
    let d = PathData::polyline(pixels(ctx, pts), true);
    let mut e = Element::new("path")
        .attr("class", class)
        .attr("d", d)
        .attr("fill", fill);
    e = match stroke {
        Some((c, w)) => e
            .attr("stroke", c)
            .num("stroke-width", w)
            .attr("stroke-linejoin", "round"),
        None => e,
    };
    doc.leaf(e);
}

fn line(class: &str, d: &PathData, colour: Rgb, width: f64) -> Element {
    Element::new("path")
        .attr("class", class)
        .attr("d", d)
        .attr("fill", "none")
        .attr("stroke", colour)
        .num("stroke-width", width)
        .attr("stroke-linecap", "round")
        .attr("stroke-linejoin", "round")
}

/// Draws every map feature near the view, back to front by kind.
pub(super) fn draw(ctx: &Ctx, doc: &mut SvgDoc, legend: &mut BTreeSet<LegendItem>) {
    let features = &ctx.scenario.map_features;
    // Painter's order: areas, then lines, then point markers.
    let order = |k: &MapFeatureKind| match k {
        MapFeatureKind::DrivableArea(_) => 0,
        MapFeatureKind::Driveway(_) => 1,
        MapFeatureKind::SpeedBump(_) => 2,
        MapFeatureKind::Crosswalk(_) => 3,
        MapFeatureKind::Lane(_) => 4,
        MapFeatureKind::RoadLine(_) => 5,
        MapFeatureKind::RoadEdge(_) => 6,
        MapFeatureKind::StopSign(_) => 7,
    };
    for (layer, name) in LAYER_NAMES.iter().enumerate() {
        doc.open(Element::new("g").attr("class", *name));
        for f in features.iter().filter(|f| order(&f.kind) == layer) {
            if !in_view(ctx, f.kind.points()) {
                continue;
            }
            draw_feature(ctx, doc, legend, &f.kind);
        }
        doc.close();
    }
}

const LAYER_NAMES: [&str; 8] = [
    "drivable-areas",
    "driveways",
    "speed-bumps",
    "crosswalks",
    "lanes",
    "road-lines",
    "road-edges",
    "stop-signs",
];

fn draw_feature(
    ctx: &Ctx,
    doc: &mut SvgDoc,
    legend: &mut BTreeSet<LegendItem>,
    kind: &MapFeatureKind,
) {
    match kind {
        MapFeatureKind::DrivableArea(pts) => {
            legend.insert(LegendItem::DrivableArea);
            polygon(
                ctx,
                doc,
                "drivable-area",
                pts,
                &style::DRIVABLE_FILL.to_string(),
                None,
            );
        }
        MapFeatureKind::Driveway(pts) => {
            legend.insert(LegendItem::Driveway);
            polygon(
                ctx,
                doc,
                "driveway",
                pts,
                &style::DRIVEWAY_FILL.to_string(),
                Some((style::DRIVEWAY_STROKE, ctx.k(style::POLYGON_STROKE_W))),
            );
        }
        MapFeatureKind::SpeedBump(pts) => {
            legend.insert(LegendItem::SpeedBump);
            polygon(
                ctx,
                doc,
                "speed-bump",
                pts,
                "url(#hatch-speed-bump)",
                Some((style::SPEED_BUMP_STROKE, ctx.k(style::POLYGON_STROKE_W))),
            );
        }
        MapFeatureKind::Crosswalk(pts) => {
            legend.insert(LegendItem::Crosswalk);
            polygon(
                ctx,
                doc,
                "crosswalk",
                pts,
                "url(#hatch-crosswalk)",
                Some((style::CROSSWALK_STROKE, ctx.k(style::POLYGON_STROKE_W))),
            );
        }
        MapFeatureKind::Lane(lane) => {
            let colour = style::lane_colour(lane.lane_type);
            legend.insert(if colour == style::BIKE_LANE {
                LegendItem::BikeLane
            } else {
                LegendItem::Lane
            });
            let d = PathData::polyline(pixels(ctx, &lane.polyline), false);
            doc.leaf(line("lane", &d, colour, ctx.k(style::LANE_W)));
        }
        MapFeatureKind::RoadLine(rl) => {
            let look = LineLook::of(rl.line_type);
            legend.insert(LegendItem::RoadLine(look));
            let d = PathData::polyline(pixels(ctx, &rl.polyline), false);
            road_line(ctx, doc, &d, look, Some("road-line"));
        }
        MapFeatureKind::RoadEdge(edge) => {
            legend.insert(LegendItem::RoadEdge);
            let d = PathData::polyline(pixels(ctx, &edge.polyline), false);
            doc.leaf(line(
                "road-edge",
                &d,
                style::ROAD_EDGE,
                ctx.k(style::ROAD_EDGE_W),
            ));
        }
        MapFeatureKind::StopSign(sign) => {
            legend.insert(LegendItem::StopSign);
            let (x, y) = ctx.view.px(sign.position.x, sign.position.y);
            stop_sign(ctx, doc, x, y, Some("stop-sign"));
        }
    }
}

/// A road line along `d`: single lines solid or dashed; double lines as a wide stroke with the
/// map background down its middle.
pub(super) fn road_line(
    ctx: &Ctx,
    doc: &mut SvgDoc,
    d: &PathData,
    look: LineLook,
    class: Option<&str>,
) {
    let w = ctx.k(style::ROAD_LINE_W);
    let dash = format!("{} {}", Num(ctx.k(7.0)), Num(ctx.k(6.0)));
    let colour = look.colour();
    let mut outer = Element::new("path")
        .attr("d", d)
        .attr("fill", "none")
        .attr("stroke", colour)
        .attr("stroke-linejoin", "round");
    if look.broken {
        outer = outer.attr("stroke-dasharray", &dash);
    }
    if look.double {
        doc.open(Element::new("g").attr_opt("class", class));
        doc.leaf(outer.num("stroke-width", w * 2.6));
        doc.leaf(
            Element::new("path")
                .attr("d", d)
                .attr("fill", "none")
                .attr("stroke", style::MAP_BACKGROUND)
                .num("stroke-width", w * 0.9)
                .attr("stroke-linejoin", "round"),
        );
        doc.close();
    } else {
        let w = if look.unknown { w * 0.8 } else { w };
        doc.leaf(outer.attr_opt("class", class).num("stroke-width", w));
    }
}

/// A stop-sign octagon centred on pixel `(x, y)`.
pub(super) fn stop_sign(ctx: &Ctx, doc: &mut SvgDoc, x: f64, y: f64, class: Option<&str>) {
    let r = ctx.k(style::STOP_SIGN_R).max(3.0);
    let pts = (0..8).map(|i| {
        let a = std::f64::consts::PI / 8.0 + i as f64 * std::f64::consts::PI / 4.0;
        (x + r * a.cos(), y + r * a.sin())
    });
    doc.leaf(
        Element::new("path")
            .attr_opt("class", class)
            .attr("d", PathData::polyline(pts, true))
            .attr("fill", style::STOP_SIGN)
            .attr("stroke", "#ffffff")
            .num("stroke-width", ctx.k(1.3)),
    );
}
