//! `redmotion render`: a top-down picture (PNG or SVG) of one scenario, optionally with the
//! predicted modes of a submission file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use metrics::prediction::{PredictionGroup, ScenarioPrediction};
use scene::Scenario;

use crate::datasets;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A WOMD Scenario TFRecord, a WOMD tf.Example TFRecord, or an AV2 scenario folder.
    #[arg(long)]
    pub data: PathBuf,
    /// Predictions to draw: a WOMD submission (`.binproto`/`.bin` or `.tar.gz`) or an AV2
    /// submission parquet.
    #[arg(long)]
    pub predictions: Option<PathBuf>,
    /// Scenario id (may be left out when the data holds a single scenario).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Output picture; `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
    /// Side of the square map panel in pixels (the legend column and title band come on top).
    #[arg(long, default_value_t = 1000)]
    pub size: u32,
    /// Half the side of the view in metres (default: fit the targets and predictions).
    #[arg(long)]
    pub radius: Option<f64>,
    /// Draw only this object as the target and centre the view on it (default: the
    /// scenario's tracks to predict).
    #[arg(long)]
    pub target: Option<i32>,
    /// Also draw a faint past trail behind every moving agent.
    #[arg(long)]
    pub all_history: bool,
    /// Leave out the legend column.
    #[arg(long)]
    pub no_legend: bool,
}

/// Reads the scenario with `id` (or the only one) from `data`.
fn find_scenario(data: &Path, id: Option<&str>) -> Result<Scenario> {
    let inputs = datasets::resolve(&[data.to_path_buf()])?;
    let mut found = None;
    let mut ids = Vec::new();
    for input in &inputs {
        datasets::for_each_scenario(input, false, |s| {
            ids.push(s.id.clone());
            if found.is_none() && id.is_none_or(|want| want == s.id) {
                found = Some(s);
            }
            Ok(())
        })
        .with_context(|| format!("reading {}", input.path.display()))?;
    }
    let list = || {
        let mut shown: Vec<&str> = ids.iter().take(8).map(String::as_str).collect();
        if ids.len() > 8 {
            shown.push("...");
        }
        format!("{} scenario(s): {}", ids.len(), shown.join(", "))
    };
    match (id, found) {
        (None, Some(_)) if ids.len() > 1 => bail!(
            "{} holds {}; choose one with --scenario",
            data.display(),
            list()
        ),
        (_, Some(s)) => Ok(s),
        (Some(want), None) => bail!(
            "scenario {want} is not in {} (it holds {})",
            data.display(),
            list()
        ),
        (None, None) => bail!("{} holds no scenario", data.display()),
    }
}

/// The predictions of `scenario` from a WOMD submission or an AV2 submission parquet.
fn read_predictions(path: &Path, scenario: &Scenario) -> Result<ScenarioPrediction> {
    let mut magic = [0u8; 4];
    {
        use std::io::Read;
        let mut f =
            std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let _ = f.read(&mut magic)?;
    }
    if &magic == b"PAR1" {
        let rows = metrics::submission::av2_parquet::read_av2_submission(path)?;
        let mut groups: Vec<(String, PredictionGroup)> = Vec::new();
        for r in rows.iter().filter(|r| r.scenario_id == scenario.id) {
            let track = scenario
                .tracks
                .iter()
                .find(|t| t.av2.as_ref().is_some_and(|a| a.track_id == r.track_id))
                .with_context(|| {
                    format!(
                        "{}: track {} of scenario {} is not in the scenario",
                        path.display(),
                        r.track_id,
                        scenario.id
                    )
                })?;
            let mode = metrics::JointMode {
                confidence: r.probability as f32,
                agents: vec![metrics::AgentTrajectory {
                    object_id: track.id,
                    center_x: r.predicted_trajectory_x.iter().map(|&v| v as f32).collect(),
                    center_y: r.predicted_trajectory_y.iter().map(|&v| v as f32).collect(),
                }],
            };
            match groups.iter_mut().find(|(id, _)| *id == r.track_id) {
                Some((_, g)) => g.modes.push(mode),
                None => groups.push((r.track_id.clone(), PredictionGroup { modes: vec![mode] })),
            }
        }
        if groups.is_empty() {
            bail!(
                "{} has no predictions for scenario {}",
                path.display(),
                scenario.id
            );
        }
        return Ok(ScenarioPrediction {
            scenario_id: scenario.id.clone(),
            groups: groups.into_iter().map(|(_, g)| g).collect(),
        });
    }
    let loaded = metrics::submission::womd_file::read_submission(path)?;
    let all = metrics::submission::womd_file::predictions_from_submission(&loaded.submission)?;
    all.into_iter()
        .find(|p| p.scenario_id == scenario.id)
        .with_context(|| {
            format!(
                "{} has no predictions for scenario {}",
                path.display(),
                scenario.id
            )
        })
}

pub fn run(args: Args) -> Result<()> {
    let scenario = find_scenario(&args.data, args.scenario.as_deref())?;
    let predictions = args
        .predictions
        .as_deref()
        .map(|p| read_predictions(p, &scenario))
        .transpose()?;
    let mut opts = render::SceneRender {
        size_px: args.size,
        show_all_history: args.all_history,
        legend: !args.no_legend,
        ..Default::default()
    };
    if let Some(r) = args.radius {
        opts.radius = render::Radius::Metres(r);
    }
    if let Some(id) = args.target {
        opts.targets = render::Targets::Ids(vec![id]);
        opts.centre = render::Centre::Track(id);
    }
    render::write_scene(&args.out, &scenario, predictions.as_ref(), &opts).with_context(|| {
        format!(
            "rendering scenario {} to {}",
            scenario.id,
            args.out.display()
        )
    })?;
    let (w, h) = opts.canvas_size();
    println!(
        "wrote {} ({w}x{h} px, scenario {})",
        args.out.display(),
        scenario.id
    );
    Ok(())
}
