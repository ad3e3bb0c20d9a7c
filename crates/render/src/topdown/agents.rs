//! Agents at the current step: oriented boxes (length × width, heading) coloured by type,
//! static agents grey, targets outlined; a short line from the centre to the front shows the
//! heading.

use std::collections::BTreeSet;

use scene::{ObjectState, ObjectType};

use super::prepare::current;
use super::style;
use super::{Ctx, LegendItem};
use crate::color::Rgb;
use crate::svg::{Element, PathData, SvgDoc};

/// Smallest box side drawn, metres (degenerate sizes in the data still show as a small box).
const MIN_SIDE_M: f64 = 0.4;
/// Smallest box side drawn, pixels at a 1000 px panel.
const MIN_SIDE_PX: f64 = 4.0;

/// Box size (length, width) drawn when the source has none (AV2 stores no sizes), metres.
fn default_size(t: ObjectType) -> (f64, f64) {
    match t {
        ObjectType::Vehicle => (4.5, 1.9),
        ObjectType::Pedestrian => (0.7, 0.7),
        ObjectType::Cyclist => (1.9, 0.8),
        ObjectType::Other | ObjectType::Unset => (1.0, 1.0),
    }
}

/// The four pixel corners of the box of `s` (front-left first) and the front midpoint. A state
/// without a size (both sides zero) gets the default size of its type.
pub(super) fn box_corners(
    ctx: &Ctx,
    s: &ObjectState,
    t: ObjectType,
) -> ([(f64, f64); 4], (f64, f64)) {
    let min_m = MIN_SIDE_M.max(ctx.k(MIN_SIDE_PX) / ctx.view.scale);
    let (l, w) = if s.length <= 0.0 && s.width <= 0.0 {
        default_size(t)
    } else {
        (s.length as f64, s.width as f64)
    };
    let hl = l.max(min_m) / 2.0;
    let hw = w.max(min_m) / 2.0;
    let (sin, cos) = s.heading.sin_cos();
    let at = |a: f64, b: f64| {
        ctx.view.px(
            s.center_x + a * cos - b * sin,
            s.center_y + a * sin + b * cos,
        )
    };
    (
        [at(hl, hw), at(-hl, hw), at(-hl, -hw), at(hl, -hw)],
        at(hl, 0.0),
    )
}

/// The fill of track `ti`.
pub(super) fn fill_of(ctx: &Ctx, ti: usize) -> Rgb {
    if ctx.is_static[ti] && !ctx.is_target(ti) {
        style::STATIC_AGENT
    } else {
        style::agent_colour(ctx.scenario.tracks[ti].object_type)
    }
}

/// Draws the non-target agents (`targets == false`) or the targets (`targets == true`).
pub(super) fn draw(ctx: &Ctx, doc: &mut SvgDoc, legend: &mut BTreeSet<LegendItem>, targets: bool) {
    doc.open(Element::new("g").attr("class", if targets { "targets" } else { "agents" }));
    for (ti, track) in ctx.scenario.tracks.iter().enumerate() {
        if ctx.is_target(ti) != targets {
            continue;
        }
        let Some(s) = current(ctx.scenario, ti) else {
            continue;
        };
        let reach = (s.length.max(s.width) as f64).max(1.0);
        if !ctx.view.touches(
            s.center_x - reach,
            s.center_x + reach,
            s.center_y - reach,
            s.center_y + reach,
            0.0,
        ) {
            continue;
        }
        let fill = fill_of(ctx, ti);
        let is_static = ctx.is_static[ti] && !targets;
        if is_static {
            legend.insert(LegendItem::StaticAgent);
        } else {
            legend.insert(LegendItem::Agent(track.object_type));
        }
        if targets {
            legend.insert(LegendItem::Target);
        }
        let (corners, front) = box_corners(ctx, s, track.object_type);
        let (stroke, width) = if targets {
            (Rgb::hex(0x000000), ctx.k(style::TARGET_STROKE_W))
        } else {
            (fill.darker(0.45), ctx.k(style::AGENT_STROKE_W))
        };
        doc.leaf(
            Element::new("path")
                .attr("class", "agent")
                .attr("data-id", track.id)
                .attr("data-type", track.object_type.name())
                .attr_opt("data-static", is_static.then_some("true"))
                .attr_opt("data-target", targets.then_some("true"))
                .attr("d", PathData::polyline(corners, true))
                .attr("fill", fill)
                .attr("fill-opacity", if targets { "0.95" } else { "0.85" })
                .attr("stroke", stroke)
                .num("stroke-width", width)
                .attr("stroke-linejoin", "round"),
        );
        // Heading: centre to front, only where the box is large enough to show it.
        let (cx, cy) = ctx.view.px(s.center_x, s.center_y);
        if (front.0 - cx).hypot(front.1 - cy) >= ctx.k(4.0) {
            doc.leaf(
                Element::new("path")
                    .attr("d", PathData::polyline([(cx, cy), front], false))
                    .attr(
                        "stroke",
                        if targets {
                            Rgb(255, 255, 255)
                        } else {
                            fill.darker(0.55)
                        },
                    )
                    .num("stroke-width", ctx.k(1.4))
                    .attr("stroke-linecap", "round"),
            );
        }
    }
    doc.close();
}
