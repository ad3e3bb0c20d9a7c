//! Training-curve plots: size, one line per series and run, log axes, non-finite values
//! reported in the legend, and errors.

use render::raster::DecodedPng;
use render::{PlotOptions, RenderError, Series, plot_curves, plot_curves_svg};

fn curves() -> Vec<Series> {
    let loss = (0..200)
        .map(|i| (i as f64, 3.0 * (-(i as f64) / 60.0).exp() + 0.5))
        .collect();
    let val = (0..10)
        .map(|i| (i as f64 * 20.0, 2.0 - 0.1 * i as f64))
        .collect();
    let lr = (0..200)
        .map(|i| (i as f64, 1e-3 * 0.98f64.powi(i)))
        .collect();
    vec![
        Series::new("train loss", loss),
        Series::new("val minADE", val),
        Series::new("learning rate", lr).on_right_axis(),
    ]
}

#[test]
fn png_has_the_requested_size_and_draws_lines() {
    let opts = PlotOptions {
        width_px: 800,
        height_px: 450,
        title: Some("Run".into()),
        log_y_right: true,
        ..Default::default()
    };
    let img = DecodedPng::decode(&plot_curves(&curves(), &opts).unwrap()).unwrap();
    assert_eq!((img.width, img.height), (800, 450));
    // The first two palette colours are on the picture.
    assert!(img.count_near([0x1f, 0x77, 0xb4], 10) > 200);
    assert!(img.count_near([0xd6, 0x27, 0x28], 10) > 50);
}

#[test]
fn svg_structure_and_log_axis_notes() {
    let mut s = curves();
    s[0].points[50].1 = f64::NAN;
    s[1].points[3].1 = -1.0;
    let opts = PlotOptions {
        log_y: true,
        ..Default::default()
    };
    let svg = plot_curves_svg(&s, &opts).unwrap();
    assert_eq!(svg.matches("class=\"series\"").count(), 3);
    // The NaN splits the loss into two runs.
    let loss = svg.split("data-name=\"train loss\"").nth(1).unwrap();
    let loss = &loss[..loss.find("</g>").unwrap()];
    assert_eq!(loss.matches("<path").count(), 2);
    assert!(
        svg.contains("train loss [not drawn: 1 not finite]"),
        "legend notes the NaN"
    );
    assert!(svg.contains("val minADE [not drawn: 1 ≤ 0 on log axis]"));
    assert!(svg.contains("(log)"));
    assert!(svg.contains("learning rate (right axis)"));
}

#[test]
fn no_series_is_an_error_and_no_finite_value_is_said() {
    assert!(matches!(
        plot_curves_svg(&[], &PlotOptions::default()),
        Err(RenderError::InvalidPlot(_))
    ));
    let nan = vec![Series::new("loss", vec![(0.0, f64::NAN), (1.0, f64::NAN)])];
    let svg = plot_curves_svg(&nan, &PlotOptions::default()).unwrap();
    assert!(svg.contains("no finite values to plot"));
    let tiny = PlotOptions {
        width_px: 10,
        ..Default::default()
    };
    assert!(plot_curves_svg(&curves(), &tiny).is_err());
}
