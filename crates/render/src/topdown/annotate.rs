//! Everything around the map: the title band, the scale bar, and the legend column with a
//! summary of the scene, one entry per kind of element drawn, and the confidence colour bar.

use std::collections::BTreeSet;

use scene::SourceFormat;

use super::map;
use super::style;
use super::trajectories;
use super::{Ctx, LegendItem};
use crate::color::{Rgb, viridis};
use crate::font;
use crate::svg::{Element, Num, PathData, SvgDoc};
use crate::ticks;

#[allow(clippy::too_many_arguments)]
fn text(
    doc: &mut SvgDoc,
    x: f64,
    y: f64,
    size: f64,
    colour: Rgb,
    bold: bool,
    anchor: &str,
    s: &str,
) {
    doc.text(
        Element::new("text")
            .num("x", x)
            .num("y", y)
            .attr("font-family", font::FAMILY)
            .num("font-size", size)
            .attr_opt("font-weight", bold.then_some("bold"))
            .attr_opt("text-anchor", (anchor != "start").then_some(anchor))
            .attr("fill", colour),
        s,
    );
}

fn source_name(s: SourceFormat) -> &'static str {
    match s {
        SourceFormat::WomdScenario => "WOMD scenario",
        SourceFormat::WomdTfExample => "WOMD tf.Example",
        SourceFormat::Av2 => "Argoverse 2",
        SourceFormat::Synthetic => "synthetic",
    }
}

/// The title (scenario id, or the options' title) and a line about time and view.
pub(super) fn title(ctx: &Ctx, doc: &mut SvgDoc) {
    let l = ctx.layout;
    let s = ctx.scenario;
    let title = ctx
        .opts
        .title
        .clone()
        .unwrap_or_else(|| format!("Scenario {}", s.id));
    let size = ctx.font(style::FONT_TITLE);
    let baseline = l.map_y * 0.5 + size * 0.36;
    let x0 = l.map_x + ctx.k(14.0);
    doc.open(Element::new("g").attr("class", "title"));
    text(doc, x0, baseline, size, style::TEXT, true, "start", &title);
    let now = s
        .timestamps_seconds
        .get(s.current_time_index)
        .copied()
        .unwrap_or(0.0);
    let start = s.timestamps_seconds.first().copied().unwrap_or(0.0);
    let end = s.timestamps_seconds.last().copied().unwrap_or(0.0);
    let sub = format!(
        "{} · now t = {:.1} s (step {} of {}) · past {:.1} s · future {:.1} s",
        source_name(s.source),
        now - start,
        s.current_time_index,
        s.num_steps(),
        now - start,
        end - now,
    );
    let right = l.width as f64 - ctx.k(14.0);
    let sub_size = ctx.font(style::FONT_SUBTITLE);
    // Only when it fits beside the title.
    if font::text_width(&title, size) + font::text_width(&sub, sub_size) + ctx.k(40.0) < right - x0
    {
        text(
            doc,
            right,
            baseline,
            sub_size,
            style::TEXT_MUTED,
            false,
            "end",
            &sub,
        );
    }
    doc.close();
}

/// A scale bar in the lower left of the map: a nice length of about a fifth of the panel.
pub(super) fn scale_bar(ctx: &Ctx, doc: &mut SvgDoc) {
    let l = ctx.layout;
    let metres = ticks::nice_floor(2.0 * ctx.view.radius * 0.2);
    let len = metres * ctx.view.scale;
    let pad = ctx.k(10.0);
    let size = ctx.font(style::FONT_ENTRY);
    let bar_h = ctx.k(5.0).max(2.0);
    let x0 = l.map_x + ctx.k(18.0);
    let y_bar = l.map_y + l.map_side - ctx.k(20.0) - bar_h;
    let label = if metres >= 1.0 {
        format!("{} m", metres as i64)
    } else {
        format!("{metres} m")
    };
    doc.open(Element::new("g").attr("class", "scale-bar"));
    doc.leaf(
        Element::new("rect")
            .num("x", x0 - pad)
            .num("y", y_bar - size - pad * 0.9)
            .num("width", len + 2.0 * pad)
            .num("height", size + bar_h + pad * 1.9)
            .num("rx", ctx.k(4.0))
            .attr("fill", "#ffffff")
            .attr("fill-opacity", "0.85")
            .attr("stroke", "#c8c8c8")
            .num("stroke-width", ctx.k(0.8)),
    );
    // Two-tone bar: black and white halves.
    doc.leaf(
        Element::new("rect")
            .num("x", x0)
            .num("y", y_bar)
            .num("width", len)
            .num("height", bar_h)
            .attr("fill", "#ffffff")
            .attr("stroke", "#111111")
            .num("stroke-width", ctx.k(1.0)),
    );
    doc.leaf(
        Element::new("rect")
            .num("x", x0)
            .num("y", y_bar)
            .num("width", len / 2.0)
            .num("height", bar_h)
            .attr("fill", "#111111"),
    );
    text(
        doc,
        x0 + len / 2.0,
        y_bar - ctx.k(5.0),
        size,
        style::TEXT,
        false,
        "middle",
        &label,
    );
    doc.close();
}

fn label_of(item: LegendItem) -> String {
    match item {
        LegendItem::DrivableArea => "drivable area".into(),
        LegendItem::Driveway => "driveway".into(),
        LegendItem::Lane => "lane centre line".into(),
        LegendItem::BikeLane => "bike lane centre line".into(),
        LegendItem::RoadLine(look) => look.label(),
        LegendItem::RoadEdge => "road edge".into(),
        LegendItem::Crosswalk => "crosswalk".into(),
        LegendItem::SpeedBump => "speed bump".into(),
        LegendItem::StopSign => "stop sign".into(),
        LegendItem::Agent(t) => t.name().into(),
        LegendItem::StaticAgent => "static agent".into(),
        LegendItem::Target => "target (outlined)".into(),
        LegendItem::Past => "observed past".into(),
        LegendItem::GtFuture => "ground-truth future".into(),
        LegendItem::Prediction => "predicted mode".into(),
    }
}

fn section_of(item: LegendItem) -> &'static str {
    match item {
        LegendItem::Agent(_) | LegendItem::StaticAgent | LegendItem::Target => "Agents (now)",
        LegendItem::Past | LegendItem::GtFuture | LegendItem::Prediction => "Trajectories",
        _ => "Map",
    }
}

/// Draws the swatch of `item` in the box `[x, y, x + w, y + h]`.
fn swatch(ctx: &Ctx, doc: &mut SvgDoc, item: LegendItem, x: f64, y: f64, w: f64, h: f64) {
    let mid = y + h / 2.0;
    let hline = || PathData::polyline([(x, mid), (x + w, mid)], false);
    let area = |doc: &mut SvgDoc, fill: &str, stroke: Option<Rgb>| {
        doc.leaf(
            Element::new("rect")
                .num("x", x)
                .num("y", y + h * 0.12)
                .num("width", w)
                .num("height", h * 0.76)
                .attr("fill", fill)
                .attr_opt("stroke", stroke)
                .num("stroke-width", ctx.k(style::POLYGON_STROKE_W)),
        );
    };
    let stroke_line = |doc: &mut SvgDoc, colour: Rgb, width: f64| {
        doc.leaf(
            Element::new("path")
                .attr("d", hline())
                .attr("fill", "none")
                .attr("stroke", colour)
                .num("stroke-width", width)
                .attr("stroke-linecap", "round"),
        );
    };
    let agent_box = |doc: &mut SvgDoc, fill: Rgb, stroke: Rgb, sw: f64| {
        doc.leaf(
            Element::new("rect")
                .num("x", x + w * 0.12)
                .num("y", y + h * 0.2)
                .num("width", w * 0.76)
                .num("height", h * 0.6)
                .num("rx", ctx.k(1.0))
                .attr("fill", fill)
                .attr("stroke", stroke)
                .num("stroke-width", sw),
        );
    };
    match item {
        LegendItem::DrivableArea => area(doc, &style::DRIVABLE_FILL.to_string(), None),
        LegendItem::Driveway => area(
            doc,
            &style::DRIVEWAY_FILL.to_string(),
            Some(style::DRIVEWAY_STROKE),
        ),
        LegendItem::Crosswalk => area(doc, "url(#hatch-crosswalk)", Some(style::CROSSWALK_STROKE)),
        LegendItem::SpeedBump => area(
            doc,
            "url(#hatch-speed-bump)",
            Some(style::SPEED_BUMP_STROKE),
        ),
        LegendItem::Lane => stroke_line(doc, style::LANE, ctx.k(style::LANE_W).max(1.0)),
        LegendItem::BikeLane => stroke_line(doc, style::BIKE_LANE, ctx.k(style::LANE_W).max(1.0)),
        LegendItem::RoadEdge => stroke_line(doc, style::ROAD_EDGE, ctx.k(style::ROAD_EDGE_W)),
        LegendItem::RoadLine(look) => {
            // Double lines need the map background behind them.
            if look.double {
                area(doc, &style::MAP_BACKGROUND.to_string(), None);
            }
            map::road_line(ctx, doc, &hline(), look, None)
        }
        LegendItem::StopSign => map::stop_sign(ctx, doc, x + w / 2.0, mid, None),
        LegendItem::Agent(t) => {
            let c = style::agent_colour(t);
            agent_box(doc, c, c.darker(0.45), ctx.k(style::AGENT_STROKE_W));
        }
        LegendItem::StaticAgent => agent_box(
            doc,
            style::STATIC_AGENT,
            style::STATIC_AGENT.darker(0.45),
            ctx.k(style::AGENT_STROKE_W),
        ),
        LegendItem::Target => agent_box(
            doc,
            Rgb::hex(0xffffff),
            Rgb::hex(0x000000),
            ctx.k(style::TARGET_STROKE_W),
        ),
        LegendItem::Past => {
            let pts: Vec<(f64, f64)> = (0..4)
                .map(|i| (x + w * (0.1 + 0.8 * i as f64 / 3.0), mid))
                .collect();
            trajectories::past(ctx, doc, &pts, Rgb::hex(0x3a3a3a), None);
        }
        LegendItem::GtFuture => trajectories::future(ctx, doc, &[(x, mid), (x + w, mid)], None),
        LegendItem::Prediction => {
            trajectories::mode(ctx, doc, &[(x, mid), (x + w, mid)], viridis(0.5), None)
        }
    }
}

/// The legend column: scene summary, entries by section, and the colour bar.
pub(super) fn legend(ctx: &Ctx, doc: &mut SvgDoc, items: &BTreeSet<LegendItem>) {
    let l = ctx.layout;
    let x0 = l.legend_x + ctx.k(22.0);
    let right = l.legend_x + l.legend_w - ctx.k(16.0);
    let header = ctx.font(style::FONT_HEADER);
    let entry = ctx.font(style::FONT_ENTRY);
    let row = entry * 1.75;
    let sw_w = ctx.k(34.0);
    let sw_h = entry * 1.1;
    let mut y = l.map_y + ctx.k(8.0);
    doc.open(Element::new("g").attr("class", "legend"));

    // Scene summary.
    let s = ctx.scenario;
    let observed = (0..s.tracks.len())
        .filter(|&ti| super::prepare::current(s, ti).is_some())
        .count();
    let statics = (0..s.tracks.len())
        .filter(|&ti| super::prepare::current(s, ti).is_some() && ctx.is_static[ti])
        .count();
    y += header;
    text(doc, x0, y, header, style::TEXT, true, "start", "Scene");
    y += row * 0.3;
    let side = 2.0 * ctx.view.radius;
    let mut lines = vec![
        format!("{observed} agents now ({statics} static)"),
        format!(
            "{} target{}",
            ctx.targets.len(),
            if ctx.targets.len() == 1 { "" } else { "s" }
        ),
        format!("view {} m × {} m", Num(side), Num(side)),
    ];
    if !ctx.modes.is_empty() {
        lines.push(format!("{} predicted paths", ctx.modes.len()));
    }
    for line in lines {
        y += row * 0.8;
        text(doc, x0, y, entry, style::TEXT_MUTED, false, "start", &line);
    }

    let mut section = "";
    for &item in items {
        let sec = section_of(item);
        if sec != section {
            section = sec;
            y += row * 0.55 + header;
            text(doc, x0, y, header, style::TEXT, true, "start", sec);
            y += row * 0.25;
        }
        y += row;
        doc.open(Element::new("g").attr("class", "legend-entry"));
        swatch(ctx, doc, item, x0, y - sw_h * 0.8, sw_w, sw_h);
        text(
            doc,
            x0 + sw_w + ctx.k(10.0),
            y,
            entry,
            style::TEXT,
            false,
            "start",
            &label_of(item),
        );
        doc.close();
    }

    if !ctx.modes.is_empty() {
        y += row * 0.55 + header;
        text(
            doc,
            x0,
            y,
            header,
            style::TEXT,
            true,
            "start",
            "Mode confidence",
        );
        y += row * 0.5;
        colour_bar(ctx, doc, x0, y, right - x0, ctx.k(16.0));
    }
    doc.close();
}

/// A horizontal viridis bar over the picture's confidence range, with ticks.
fn colour_bar(ctx: &Ctx, doc: &mut SvgDoc, x: f64, y: f64, w: f64, h: f64) {
    doc.open(Element::new("defs"));
    doc.open(
        Element::new("linearGradient")
            .attr("id", "confidence-scale")
            .attr("x1", "0")
            .attr("y1", "0")
            .attr("x2", "1")
            .attr("y2", "0"),
    );
    for i in 0..=10 {
        let t = i as f64 / 10.0;
        doc.leaf(
            Element::new("stop")
                .attr("offset", format!("{t:.1}"))
                .attr("stop-color", viridis(t)),
        );
    }
    doc.close();
    doc.close();
    doc.open(Element::new("g").attr("class", "colour-bar"));
    doc.leaf(
        Element::new("rect")
            .num("x", x)
            .num("y", y)
            .num("width", w)
            .num("height", h)
            .attr("fill", "url(#confidence-scale)")
            .attr("stroke", "#555555")
            .num("stroke-width", ctx.k(0.8)),
    );
    let (lo, hi) = (ctx.conf_lo, ctx.conf_hi);
    let (_, _, tick_values) = ticks::linear(lo, hi, 4);
    let step = tick_values
        .get(1)
        .zip(tick_values.first())
        .map(|(b, a)| b - a)
        .unwrap_or(1.0);
    let size = ctx.font(style::FONT_SMALL);
    for v in tick_values
        .into_iter()
        .filter(|v| *v >= lo - 1e-9 && *v <= hi + 1e-9)
    {
        let tx = x + (v - lo) / (hi - lo) * w;
        doc.leaf(
            Element::new("path")
                .attr(
                    "d",
                    PathData::polyline([(tx, y + h), (tx, y + h + ctx.k(4.0))], false),
                )
                .attr("stroke", "#555555")
                .num("stroke-width", ctx.k(1.0)),
        );
        text(
            doc,
            tx,
            y + h + ctx.k(4.0) + size,
            size,
            style::TEXT,
            false,
            "middle",
            &ticks::label(v, step),
        );
    }
    // The modes drawn, as marks on the bar.
    for m in &ctx.modes {
        let tx = x + (m.confidence - lo) / (hi - lo) * w;
        doc.leaf(
            Element::new("path")
                .attr("class", "confidence-mark")
                .attr(
                    "d",
                    PathData::polyline([(tx, y - ctx.k(3.0)), (tx, y + h * 0.5)], false),
                )
                .attr("stroke", "#000000")
                .num("stroke-width", ctx.k(1.2)),
        );
    }
    doc.close();
}
