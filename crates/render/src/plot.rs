//! Line plots of named series over training steps (loss, validation metrics, learning rate):
//! axes with nice ticks, grid, labels, a legend placed in the emptiest corner, optional log
//! scales, and an optional right-hand axis for series of another scale.
//!
//! Points that cannot be drawn (non-finite values, or values ≤ 0 on a log axis) break the line
//! and are counted in the series' legend entry, never dropped silently.

use std::path::Path;

use crate::color::{Rgb, SERIES};
use crate::error::RenderError;
use crate::font;
use crate::svg::{Element, Num, PathData, SvgDoc};
use crate::ticks;

/// Which y axis a series is drawn against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum YAxis {
    #[default]
    Left,
    Right,
}

/// One named line: `(x, y)` points, x usually the optimisation step.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub axis: YAxis,
    /// Colour; `None` takes the next one of the palette.
    pub colour: Option<Rgb>,
}

impl Series {
    /// A left-axis series with a palette colour.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            axis: YAxis::Left,
            colour: None,
        }
    }

    /// The same series on the right-hand axis.
    pub fn on_right_axis(mut self) -> Self {
        self.axis = YAxis::Right;
        self
    }
}

/// Size, labels and scales of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    pub width_px: u32,
    pub height_px: u32,
    pub title: Option<String>,
    pub x_label: String,
    pub y_label: String,
    /// Label of the right-hand axis (drawn when a series uses it).
    pub y_right_label: String,
    pub log_y: bool,
    pub log_y_right: bool,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            width_px: 1000,
            height_px: 600,
            title: None,
            x_label: "step".into(),
            y_label: "value".into(),
            y_right_label: "value".into(),
            log_y: false,
            log_y_right: false,
        }
    }
}

/// One y axis: its range, ticks, and whether it is logarithmic.
#[derive(Debug, Clone)]
struct Scale {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    log: bool,
}

impl Scale {
    fn fit(values: &[f64], log: bool, target: usize) -> Self {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !(lo.is_finite() && hi.is_finite()) {
            let (lo, hi, ticks) = if log {
                ticks::log10(1.0, 10.0)
            } else {
                ticks::linear(0.0, 1.0, target)
            };
            return Self { lo, hi, ticks, log };
        }
        let (lo, hi, ticks) = if log {
            ticks::log10(lo, hi)
        } else {
            ticks::linear(lo, hi, target)
        };
        Self { lo, hi, ticks, log }
    }

    /// Position of `v` in `[0, 1]` along the axis.
    fn frac(&self, v: f64) -> f64 {
        if self.log {
            (v.log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }

    fn step(&self) -> f64 {
        match self.ticks.as_slice() {
            [a, b, ..] => b - a,
            _ => 1.0,
        }
    }

    fn label(&self, v: f64) -> String {
        if self.log {
            ticks::label(v, v / 10.0)
        } else {
            ticks::label(v, self.step())
        }
    }
}

/// A series split into drawable runs, with the number of points left out.
struct Prepared {
    name: String,
    colour: Rgb,
    axis: YAxis,
    runs: Vec<Vec<(f64, f64)>>,
    omitted_non_finite: usize,
    omitted_non_positive: usize,
    points: usize,
}

fn prepare(series: &[Series], opts: &PlotOptions) -> Vec<Prepared> {
    series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let log = match s.axis {
                YAxis::Left => opts.log_y,
                YAxis::Right => opts.log_y_right,
            };
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            let (mut nf, mut np, mut n) = (0, 0, 0);
            for &(x, y) in &s.points {
                let ok = if !(x.is_finite() && y.is_finite()) {
                    nf += 1;
                    false
                } else if log && y <= 0.0 {
                    np += 1;
                    false
                } else {
                    true
                };
                if ok {
                    n += 1;
                    runs.last_mut().expect("at least one run").push((x, y));
                } else if runs.last().is_some_and(|r| !r.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            runs.retain(|r| !r.is_empty());
            Prepared {
                name: s.name.clone(),
                colour: s.colour.unwrap_or(SERIES[i % SERIES.len()]),
                axis: s.axis,
                runs,
                omitted_non_finite: nf,
                omitted_non_positive: np,
                points: n,
            }
        })
        .collect()
}

fn legend_label(p: &Prepared) -> String {
    let mut notes = Vec::new();
    if p.omitted_non_finite > 0 {
        notes.push(format!("{} not finite", p.omitted_non_finite));
    }
    if p.omitted_non_positive > 0 {
        notes.push(format!("{} ≤ 0 on log axis", p.omitted_non_positive));
    }
    let axis = if p.axis == YAxis::Right {
        " (right axis)"
    } else {
        ""
    };
    if notes.is_empty() {
        format!("{}{axis}", p.name)
    } else {
        format!("{}{axis} [not drawn: {}]", p.name, notes.join(", "))
    }
}

#[allow(clippy::too_many_arguments)]
fn text(
    doc: &mut SvgDoc,
    x: f64,
    y: f64,
    size: f64,
    colour: &str,
    anchor: &str,
    bold: bool,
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

/// The plot as an SVG document.
pub fn plot_curves_svg(series: &[Series], opts: &PlotOptions) -> Result<String, RenderError> {
    if series.is_empty() {
        return Err(RenderError::InvalidPlot("no series to plot".into()));
    }
    if !(200..=8192).contains(&opts.width_px) || !(150..=8192).contains(&opts.height_px) {
        return Err(RenderError::InvalidPlot(format!(
            "size {}x{} outside 200..=8192 x 150..=8192",
            opts.width_px, opts.height_px
        )));
    }
    let prepared = prepare(series, opts);
    let (w, h) = (opts.width_px as f64, opts.height_px as f64);
    let k = (w.min(h * 1.6) / 1000.0).max(0.5);
    let f = |base: f64| (base * k).max(9.0);
    let has_right = prepared.iter().any(|p| p.axis == YAxis::Right);

    let all = |axis: Option<YAxis>, pick: fn(&(f64, f64)) -> f64| -> Vec<f64> {
        prepared
            .iter()
            .filter(|p| axis.is_none_or(|a| p.axis == a))
            .flat_map(|p| p.runs.iter().flatten().map(pick))
            .collect()
    };
    let xs = all(None, |p| p.0);
    let x_scale = Scale::fit(&xs, false, 8);
    let y_left = Scale::fit(&all(Some(YAxis::Left), |p| p.1), opts.log_y, 6);
    let y_right = Scale::fit(&all(Some(YAxis::Right), |p| p.1), opts.log_y_right, 6);

    let tick_font = f(15.0);
    let label_font = f(17.0);
    let title_font = f(22.0);
    let tick_w = |s: &Scale| {
        s.ticks
            .iter()
            .map(|&v| font::text_width(&s.label(v), tick_font))
            .fold(0.0, f64::max)
    };
    let left = tick_w(&y_left) + label_font * 1.6 + 16.0 * k;
    let right = if has_right {
        tick_w(&y_right) + label_font * 1.6 + 16.0 * k
    } else {
        28.0 * k
    };
    let top = if opts.title.is_some() {
        title_font * 2.4
    } else {
        24.0 * k
    };
    let bottom = tick_font * 1.6 + label_font * 2.0 + 10.0 * k;
    let (x0, x1, y0, y1) = (left, w - right, top, h - bottom);
    let px = |x: f64| x0 + x_scale.frac(x) * (x1 - x0);
    let py = |s: &Scale, y: f64| y1 - s.frac(y) * (y1 - y0);

    let mut doc = SvgDoc::new(opts.width_px, opts.height_px);
    doc.leaf(
        Element::new("rect")
            .attr("width", opts.width_px)
            .attr("height", opts.height_px)
            .attr("fill", "#ffffff"),
    );
    if let Some(t) = &opts.title {
        text(
            &mut doc,
            (x0 + x1) / 2.0,
            top * 0.55,
            title_font,
            "#1a1a1a",
            "middle",
            true,
            t,
        );
    }
    // Grid and ticks.
    doc.open(Element::new("g").attr("class", "grid"));
    let grid = |doc: &mut SvgDoc, d: PathData| {
        doc.leaf(
            Element::new("path")
                .attr("d", d)
                .attr("stroke", "#e3e3e3")
                .num("stroke-width", (1.0 * k).max(0.8)),
        );
    };
    for &v in &x_scale.ticks {
        grid(
            &mut doc,
            PathData::polyline([(px(v), y0), (px(v), y1)], false),
        );
    }
    for &v in &y_left.ticks {
        grid(
            &mut doc,
            PathData::polyline([(x0, py(&y_left, v)), (x1, py(&y_left, v))], false),
        );
    }
    doc.close();
    doc.open(Element::new("g").attr("class", "axes"));
    doc.leaf(
        Element::new("rect")
            .num("x", x0)
            .num("y", y0)
            .num("width", x1 - x0)
            .num("height", y1 - y0)
            .attr("fill", "none")
            .attr("stroke", "#333333")
            .num("stroke-width", (1.2 * k).max(1.0)),
    );
    let tick_len = 6.0 * k;
    let tick = |doc: &mut SvgDoc, a: (f64, f64), b: (f64, f64)| {
        doc.leaf(
            Element::new("path")
                .attr("d", PathData::polyline([a, b], false))
                .attr("stroke", "#333333")
                .num("stroke-width", (1.2 * k).max(1.0)),
        );
    };
    for &v in &x_scale.ticks {
        tick(&mut doc, (px(v), y1), (px(v), y1 + tick_len));
        text(
            &mut doc,
            px(v),
            y1 + tick_len + tick_font * 1.05,
            tick_font,
            "#333333",
            "middle",
            false,
            &x_scale.label(v),
        );
    }
    for &v in &y_left.ticks {
        let y = py(&y_left, v);
        tick(&mut doc, (x0 - tick_len, y), (x0, y));
        text(
            &mut doc,
            x0 - tick_len - 4.0 * k,
            y + tick_font * 0.35,
            tick_font,
            "#333333",
            "end",
            false,
            &y_left.label(v),
        );
    }
    if has_right {
        for &v in &y_right.ticks {
            let y = py(&y_right, v);
            tick(&mut doc, (x1, y), (x1 + tick_len, y));
            text(
                &mut doc,
                x1 + tick_len + 4.0 * k,
                y + tick_font * 0.35,
                tick_font,
                "#333333",
                "start",
                false,
                &y_right.label(v),
            );
        }
    }
    text(
        &mut doc,
        (x0 + x1) / 2.0,
        h - label_font * 0.7,
        label_font,
        "#1a1a1a",
        "middle",
        false,
        &opts.x_label,
    );
    let rotated = |doc: &mut SvgDoc, x: f64, angle: i32, s: &str| {
        let y = (y0 + y1) / 2.0;
        doc.text(
            Element::new("text")
                .num("x", x)
                .num("y", y)
                .attr(
                    "transform",
                    format!("rotate({angle} {} {})", Num(x), Num(y)),
                )
                .attr("font-family", font::FAMILY)
                .num("font-size", label_font)
                .attr("text-anchor", "middle")
                .attr("fill", "#1a1a1a"),
            s,
        );
    };
    let y_label = if opts.log_y {
        format!("{} (log)", opts.y_label)
    } else {
        opts.y_label.clone()
    };
    rotated(&mut doc, label_font * 1.1, -90, &y_label);
    if has_right {
        let l = if opts.log_y_right {
            format!("{} (log)", opts.y_right_label)
        } else {
            opts.y_right_label.clone()
        };
        rotated(&mut doc, w - label_font * 0.9, 90, &l);
    }
    doc.close();

    // Lines, clipped to the plot area.
    doc.open(Element::new("defs"));
    doc.open(Element::new("clipPath").attr("id", "plot-clip"));
    doc.leaf(
        Element::new("rect")
            .num("x", x0)
            .num("y", y0)
            .num("width", x1 - x0)
            .num("height", y1 - y0),
    );
    doc.close();
    doc.close();
    doc.open(Element::new("g").attr("clip-path", "url(#plot-clip)"));
    let mut screen_points: Vec<(f64, f64)> = Vec::new();
    for p in &prepared {
        let scale = if p.axis == YAxis::Left {
            &y_left
        } else {
            &y_right
        };
        doc.open(
            Element::new("g")
                .attr("class", "series")
                .attr("data-name", &p.name),
        );
        let markers = p.points <= 40;
        for run in &p.runs {
            let pts: Vec<(f64, f64)> = run.iter().map(|&(x, y)| (px(x), py(scale, y))).collect();
            screen_points.extend(&pts);
            if pts.len() >= 2 {
                doc.leaf(
                    Element::new("path")
                        .attr("d", PathData::polyline(pts.iter().copied(), false))
                        .attr("fill", "none")
                        .attr("stroke", p.colour)
                        .num("stroke-width", (2.2 * k).max(1.2))
                        .attr("stroke-linejoin", "round")
                        .attr("stroke-linecap", "round"),
                );
            }
            if markers || pts.len() == 1 {
                for &(x, y) in &pts {
                    doc.leaf(
                        Element::new("circle")
                            .num("cx", x)
                            .num("cy", y)
                            .num("r", (3.5 * k).max(2.0))
                            .attr("fill", p.colour)
                            .attr("stroke", "#ffffff")
                            .num("stroke-width", (1.0 * k).max(0.6)),
                    );
                }
            }
        }
        doc.close();
    }
    doc.close();
    if xs.is_empty() {
        text(
            &mut doc,
            (x0 + x1) / 2.0,
            (y0 + y1) / 2.0,
            label_font,
            "#8a8a8a",
            "middle",
            false,
            "no finite values to plot",
        );
    }

    // Legend in the corner with the fewest points under it.
    let entry_font = f(15.0);
    let row = entry_font * 1.6;
    let labels: Vec<String> = prepared.iter().map(legend_label).collect();
    let sw = 30.0 * k;
    let lw = labels
        .iter()
        .map(|l| font::text_width(l, entry_font))
        .fold(0.0, f64::max)
        + sw
        + 30.0 * k;
    let lh = row * labels.len() as f64 + 10.0 * k;
    let pad = 10.0 * k;
    let corners = [
        (x1 - pad - lw, y0 + pad),
        (x0 + pad, y0 + pad),
        (x1 - pad - lw, y1 - pad - lh),
        (x0 + pad, y1 - pad - lh),
    ];
    let under = |&(cx, cy): &(f64, f64)| {
        screen_points
            .iter()
            .filter(|&&(x, y)| x >= cx && x <= cx + lw && y >= cy && y <= cy + lh)
            .count()
    };
    let (lx, ly) = corners
        .iter()
        .min_by_key(|c| under(c))
        .copied()
        .unwrap_or(corners[0]);
    doc.open(Element::new("g").attr("class", "legend"));
    doc.leaf(
        Element::new("rect")
            .num("x", lx)
            .num("y", ly)
            .num("width", lw)
            .num("height", lh)
            .num("rx", 4.0 * k)
            .attr("fill", "#ffffff")
            .attr("fill-opacity", "0.9")
            .attr("stroke", "#bdbdbd")
            .num("stroke-width", (1.0 * k).max(0.8)),
    );
    for (i, (p, label)) in prepared.iter().zip(&labels).enumerate() {
        let y = ly + 5.0 * k + row * (i as f64 + 0.5);
        doc.leaf(
            Element::new("path")
                .attr(
                    "d",
                    PathData::polyline([(lx + 10.0 * k, y), (lx + 10.0 * k + sw, y)], false),
                )
                .attr("stroke", p.colour)
                .num("stroke-width", (2.6 * k).max(1.5))
                .attr("stroke-linecap", "round"),
        );
        text(
            &mut doc,
            lx + 18.0 * k + sw,
            y + entry_font * 0.35,
            entry_font,
            "#1a1a1a",
            "start",
            false,
            label,
        );
    }
    doc.close();
    Ok(doc.finish())
}

/// The plot as a PNG.
pub fn plot_curves(series: &[Series], opts: &PlotOptions) -> Result<Vec<u8>, RenderError> {
    crate::raster::svg_to_png(&plot_curves_svg(series, opts)?)
}

/// Writes the plot to `path` as PNG or SVG by extension.
pub fn write_plot(path: &Path, series: &[Series], opts: &PlotOptions) -> Result<(), RenderError> {
    let bytes = match crate::ImageFormat::from_path(path) {
        Some(crate::ImageFormat::Png) => plot_curves(series, opts)?,
        Some(crate::ImageFormat::Svg) => plot_curves_svg(series, opts)?.into_bytes(),
        None => {
            return Err(RenderError::UnknownFormat {
                path: path.to_path_buf(),
            });
        }
    };
    crate::write_file(path, &bytes)
}
