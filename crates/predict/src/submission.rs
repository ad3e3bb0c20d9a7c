//! Challenge files from forecasts: WOMD motion-challenge submissions (`.binproto` or the upload
//! `.tar.gz`) and AV2 single-agent parquet.

use std::path::Path;

use metrics::MotionMetricsConfig;
use metrics::submission::womd_file::{
    SubmissionHeader, build_submission, write_binproto, write_tar_gz,
};
use scene::Scenario;

use crate::error::{PredictError, Result};
use crate::forecast::SceneForecast;

/// Which file a path asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubmissionFormat {
    /// A single `MotionChallengeSubmission` message (`.binproto`, `.bin`).
    WomdBinproto,
    /// The upload archive of sharded messages (`.tar.gz`).
    WomdTarGz,
    /// AV2 parquet (`.parquet`).
    Av2Parquet,
}

impl SubmissionFormat {
    /// From the file name's extension.
    pub fn from_path(path: &Path) -> Result<Self> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        if name.ends_with(".tar.gz") || name.ends_with(".tgz") {
            Ok(Self::WomdTarGz)
        } else if name.ends_with(".binproto") || name.ends_with(".bin") {
            Ok(Self::WomdBinproto)
        } else if name.ends_with(".parquet") {
            Ok(Self::Av2Parquet)
        } else {
            Err(PredictError::Scene {
                scenario_id: "-".into(),
                what: format!(
                    "{}: unknown submission format (use .binproto, .tar.gz or .parquet)",
                    path.display()
                ),
            })
        }
    }
}

/// Writes `forecasts` of `scenes` to `path` in the format its extension names. WOMD files get
/// `header` and `config.trajectory_points()` points at 2 Hz; AV2 files 60 points at 10 Hz.
pub fn write_submission(
    path: &Path,
    scenes: &[Scenario],
    forecasts: &[SceneForecast],
    header: &SubmissionHeader,
    config: &MotionMetricsConfig,
) -> Result<SubmissionFormat> {
    let format = SubmissionFormat::from_path(path)?;
    match format {
        SubmissionFormat::Av2Parquet => {
            let mut rows = Vec::new();
            for (s, f) in scenes.iter().zip(forecasts) {
                rows.extend(f.to_av2_rows(s, 60)?);
            }
            metrics::submission::av2_parquet::write_av2_submission(path, &rows)?;
        }
        SubmissionFormat::WomdBinproto | SubmissionFormat::WomdTarGz => {
            let predictions = forecasts
                .iter()
                .map(|f| f.to_womd(config))
                .collect::<Result<Vec<_>>>()?;
            if format == SubmissionFormat::WomdTarGz {
                write_tar_gz(path, header, &predictions, "motion_submission.binproto", 1)?;
            } else {
                write_binproto(path, &build_submission(header, &predictions))?;
            }
        }
    }
    Ok(format)
}
