//! Paths over time: the targets' observed past (line with a dot per step), their ground-truth
//! future (dashed), predicted modes coloured by confidence (viridis, low confidence drawn
//! first), optional faint trails behind the other agents, and text labels (target ids, mode
//! confidences) placed so that they do not overlap.

use std::collections::BTreeSet;

use super::agents::fill_of;
use super::style;
use super::{Ctx, LegendItem};
use crate::color::{Rgb, viridis};
use crate::font;
use crate::svg::{Element, Num, PathData, SvgDoc};

/// World points of the valid states of track `ti` over `steps`.
fn states(ctx: &Ctx, ti: usize, steps: std::ops::Range<usize>) -> Vec<(f64, f64)> {
    ctx.scenario.tracks[ti].states[steps]
        .iter()
        .filter(|s| s.valid)
        .map(|s| (s.center_x, s.center_y))
        .collect()
}

fn to_px(ctx: &Ctx, pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    pts.iter().map(|&(x, y)| ctx.view.px(x, y)).collect()
}

/// The colour of a confidence on the picture's scale.
pub(super) fn confidence_colour(ctx: &Ctx, c: f64) -> Rgb {
    viridis((c - ctx.conf_lo) / (ctx.conf_hi - ctx.conf_lo))
}

pub(super) fn draw(ctx: &Ctx, doc: &mut SvgDoc, legend: &mut BTreeSet<LegendItem>) {
    let now = ctx.scenario.current_time_index;
    let n = ctx.scenario.num_steps();
    if ctx.opts.show_all_history {
        doc.open(Element::new("g").attr("class", "trails"));
        for ti in 0..ctx.scenario.tracks.len() {
            if ctx.is_target(ti) || ctx.is_static[ti] {
                continue;
            }
            let pts = states(ctx, ti, 0..now + 1);
            if pts.len() < 2 || !ctx.view.touches_points(pts.iter().copied(), 0.0) {
                continue;
            }
            doc.leaf(
                Element::new("path")
                    .attr("class", "trail")
                    .attr("d", PathData::polyline(to_px(ctx, &pts), false))
                    .attr("fill", "none")
                    .attr("stroke", fill_of(ctx, ti).lighter(0.35))
                    .num("stroke-width", ctx.k(1.6))
                    .attr("stroke-opacity", "0.7")
                    .attr("stroke-linecap", "round"),
            );
        }
        doc.close();
    }
    if ctx.opts.show_history {
        for &ti in &ctx.targets {
            let pts = states(ctx, ti, 0..now + 1);
            if pts.is_empty() {
                continue;
            }
            legend.insert(LegendItem::Past);
            past(
                ctx,
                doc,
                &to_px(ctx, &pts),
                fill_of(ctx, ti).darker(0.25),
                Some(ctx.scenario.tracks[ti].id),
            );
        }
    }
    if !ctx.modes.is_empty() {
        legend.insert(LegendItem::Prediction);
        doc.open(Element::new("g").attr("class", "predictions"));
        for m in &ctx.modes {
            let colour = confidence_colour(ctx, m.confidence);
            let px = to_px(ctx, &m.points);
            mode(
                ctx,
                doc,
                &px,
                colour,
                Some((ctx.scenario.tracks[m.track_index].id, m.confidence)),
            );
        }
        doc.close();
    }
    if ctx.opts.show_future {
        for &ti in &ctx.targets {
            let pts = states(ctx, ti, now..n);
            if pts.len() < 2 {
                continue;
            }
            legend.insert(LegendItem::GtFuture);
            future(
                ctx,
                doc,
                &to_px(ctx, &pts),
                Some(ctx.scenario.tracks[ti].id),
            );
        }
    }
}

/// A past path with a dot per observed step.
pub(super) fn past(ctx: &Ctx, doc: &mut SvgDoc, px: &[(f64, f64)], colour: Rgb, id: Option<i32>) {
    let legend = id.is_none();
    doc.open(
        Element::new("g")
            .attr_opt("class", (!legend).then_some("past"))
            .attr_opt("data-id", id),
    );
    doc.leaf(
        Element::new("path")
            .attr("d", PathData::polyline(px.iter().copied(), false))
            .attr("fill", "none")
            .attr("stroke", colour)
            .num("stroke-width", ctx.k(style::PAST_W))
            .attr("stroke-linecap", "round")
            .attr("stroke-linejoin", "round"),
    );
    // A dot per step, thinned so that dots never touch.
    let min_gap = ctx.k(5.0);
    let mut last: Option<(f64, f64)> = None;
    for &(x, y) in px {
        if last.is_some_and(|(a, b)| (x - a).hypot(y - b) < min_gap) {
            continue;
        }
        last = Some((x, y));
        doc.leaf(
            Element::new("circle")
                .num("cx", x)
                .num("cy", y)
                .num("r", ctx.k(2.2).max(1.0))
                .attr("fill", colour)
                .attr("stroke", "#ffffff")
                .num("stroke-width", ctx.k(0.8)),
        );
    }
    doc.close();
}

/// A ground-truth future path (dashed), ending in a ring.
pub(super) fn future(ctx: &Ctx, doc: &mut SvgDoc, px: &[(f64, f64)], id: Option<i32>) {
    let legend = id.is_none();
    doc.open(
        Element::new("g")
            .attr_opt("class", (!legend).then_some("future"))
            .attr_opt("data-id", id),
    );
    doc.leaf(
        Element::new("path")
            .attr("d", PathData::polyline(px.iter().copied(), false))
            .attr("fill", "none")
            .attr("stroke", style::GT_FUTURE)
            .num("stroke-width", ctx.k(style::FUTURE_W))
            .attr(
                "stroke-dasharray",
                format!("{} {}", Num(ctx.k(6.0)), Num(ctx.k(4.5))),
            )
            .attr("stroke-linecap", "butt")
            .attr("stroke-linejoin", "round"),
    );
    if let Some(&(x, y)) = px.last().filter(|_| !legend) {
        doc.leaf(
            Element::new("circle")
                .num("cx", x)
                .num("cy", y)
                .num("r", ctx.k(3.4))
                .attr("fill", "#ffffff")
                .attr("stroke", style::GT_FUTURE)
                .num("stroke-width", ctx.k(1.8)),
        );
    }
    doc.close();
}

/// One predicted mode, ending in a dot.
pub(super) fn mode(
    ctx: &Ctx,
    doc: &mut SvgDoc,
    px: &[(f64, f64)],
    colour: Rgb,
    of: Option<(i32, f64)>,
) {
    let legend = of.is_none();
    doc.open(
        Element::new("g")
            .attr_opt("class", (!legend).then_some("mode"))
            .attr_opt("data-id", of.map(|o| o.0))
            .attr_opt("data-confidence", of.map(|o| format!("{:.4}", o.1))),
    );
    // A thin white casing keeps overlapping modes apart.
    let d = PathData::polyline(px.iter().copied(), false);
    doc.leaf(
        Element::new("path")
            .attr("d", &d)
            .attr("fill", "none")
            .attr("stroke", "#ffffff")
            .attr("stroke-opacity", "0.8")
            .num("stroke-width", ctx.k(style::MODE_W + 1.6))
            .attr("stroke-linecap", "round")
            .attr("stroke-linejoin", "round"),
    );
    doc.leaf(
        Element::new("path")
            .attr("d", &d)
            .attr("fill", "none")
            .attr("stroke", colour)
            .num("stroke-width", ctx.k(style::MODE_W))
            .attr("stroke-linecap", "round")
            .attr("stroke-linejoin", "round"),
    );
    if let Some(&(x, y)) = px.last().filter(|_| !legend) {
        doc.leaf(
            Element::new("circle")
                .num("cx", x)
                .num("cy", y)
                .num("r", ctx.k(3.6))
                .attr("fill", colour)
                .attr("stroke", "#ffffff")
                .num("stroke-width", ctx.k(1.0)),
        );
    }
    doc.close();
}

/// An axis-aligned pixel rectangle `[x0, y0, x1, y1]`.
type Rect = [f64; 4];

fn overlaps(a: &Rect, b: &Rect) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// Text with a white halo, placed near `(x, y)` at the first free spot of a few candidates
/// (right, left, below, above, then stepping further down).
#[allow(clippy::too_many_arguments)]
fn place_label(
    ctx: &Ctx,
    doc: &mut SvgDoc,
    placed: &mut Vec<Rect>,
    x: f64,
    y: f64,
    text: &str,
    size: f64,
    colour: Rgb,
    class: &str,
) {
    let w = font::text_width(text, size);
    let h = size * 1.05;
    let gap = ctx.k(6.0);
    let l = ctx.layout;
    let mut candidates = vec![
        (x + gap, y - h / 2.0),
        (x - gap - w, y - h / 2.0),
        (x - w / 2.0, y + gap),
        (x - w / 2.0, y - gap - h),
    ];
    for k in 1..6 {
        candidates.push((x + gap, y - h / 2.0 + k as f64 * h));
        candidates.push((x + gap, y - h / 2.0 - k as f64 * h));
    }
    let inside = |r: &Rect| {
        r[0] >= l.map_x + 2.0
            && r[2] <= l.map_x + l.map_side - 2.0
            && r[1] >= l.map_y + 2.0
            && r[3] <= l.map_y + l.map_side - 2.0
    };
    let rect_at = |(a, b): (f64, f64)| [a, b, a + w, b + h];
    let spot = candidates
        .iter()
        .map(|&c| rect_at(c))
        .find(|r| inside(r) && !placed.iter().any(|p| overlaps(p, r)))
        .unwrap_or_else(|| rect_at(candidates[0]));
    placed.push(spot);
    doc.text(
        Element::new("text")
            .attr("class", class)
            .num("x", spot[0])
            .num("y", spot[1] + 0.8 * h)
            .attr("font-family", font::FAMILY)
            .num("font-size", size)
            .attr("fill", colour)
            .attr("stroke", "#ffffff")
            .num("stroke-width", (size * 0.22).max(1.5))
            .attr("stroke-linejoin", "round")
            .attr("paint-order", "stroke"),
        text,
    );
}

/// Target ids beside their boxes and each mode's confidence beside its end point.
pub(super) fn draw_confidence_labels(ctx: &Ctx, doc: &mut SvgDoc) {
    let mut placed: Vec<Rect> = Vec::new();
    doc.open(Element::new("g").attr("class", "labels"));
    for &ti in &ctx.targets {
        let Some(s) = super::prepare::current(ctx.scenario, ti) else {
            continue;
        };
        let (x, y) = ctx.view.px(s.center_x, s.center_y);
        let t = &ctx.scenario.tracks[ti];
        // Keep the label clear of the box itself.
        let r = (s.length.max(s.width) as f64 / 2.0) * ctx.view.scale;
        place_label(
            ctx,
            doc,
            &mut placed,
            x + r,
            y,
            &t.id.to_string(),
            ctx.font(style::FONT_SMALL + 1.0),
            style::TEXT,
            "target-label",
        );
    }
    if ctx.opts.label_confidences {
        // The best modes of each target (three when there are at most two targets, else one),
        // highest confidence first so that it gets the best spot.
        let per_target = if ctx.targets.len() <= 2 { 3 } else { 1 };
        let mut labelled = std::collections::HashMap::new();
        for m in ctx.modes.iter().rev() {
            let n = labelled.entry(m.track_index).or_insert(0usize);
            *n += 1;
            if *n > per_target {
                continue;
            }
            let Some(&(wx, wy)) = m.points.last() else {
                continue;
            };
            let (x, y) = ctx.view.px(wx, wy);
            let colour = confidence_colour(ctx, m.confidence).darker(0.25);
            place_label(
                ctx,
                doc,
                &mut placed,
                x,
                y,
                &format!("{:.2}", m.confidence),
                ctx.font(style::FONT_SMALL),
                colour,
                "confidence-label",
            );
        }
    }
    doc.close();
}
