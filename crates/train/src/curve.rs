//! The training-curve PNG (`RUN/training-curve.png`) from `RUN/metrics.jsonl`: training loss
//! and validation loss (left, log scale), validation minADE and the constant-velocity
//! minADE (right, metres).

use std::path::{Path, PathBuf};

use render::{PlotOptions, Series, YAxis};

use crate::checkpoint::{CURVE_FILE, METRICS_FILE, write_atomic};
use crate::error::{Result, TrainError};

/// `(step, value)` of `key` in the lines of kind `kind`.
fn points(lines: &[serde_json::Value], kind: &str, key: &str) -> Vec<(f64, f64)> {
    lines
        .iter()
        .filter(|l| l["kind"] == kind)
        .filter_map(|l| Some((l["step"].as_f64()?, l[key].as_f64()?)))
        .filter(|(_, v)| v.is_finite())
        .collect()
}

/// Plot the run's metrics; `None` when there is nothing to plot yet.
pub fn write_curve(run: &Path) -> Result<Option<PathBuf>> {
    let path = run.join(METRICS_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
    let lines: Vec<serde_json::Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mut series = Vec::new();
    let train = points(&lines, "train", "loss");
    if train.len() >= 2 {
        series.push(Series::new("train loss", train));
    }
    let val = points(&lines, "val", "val_loss");
    if !val.is_empty() {
        series.push(Series::new("validation loss", val));
        for (name, key) in [
            ("validation minADE 10 Hz (m)", "min_ade_10hz"),
            ("constant velocity minADE (m)", "cv_min_ade_10hz"),
        ] {
            let mut s = Series::new(name, points(&lines, "val", key));
            s.axis = YAxis::Right;
            series.push(s);
        }
    }
    if series.is_empty() {
        return Ok(None);
    }
    let opts = PlotOptions {
        title: Some(format!("training curve: {}", run.display())),
        x_label: "optimiser step".into(),
        y_label: "loss".into(),
        y_right_label: "minADE (m)".into(),
        log_y: true,
        ..PlotOptions::default()
    };
    let png = render::plot_curves(&series, &opts)
        .map_err(|e| TrainError::Data(format!("plotting the training curve: {e}")))?;
    let out = run.join(CURVE_FILE);
    write_atomic(&out, &png)?;
    Ok(Some(out))
}
