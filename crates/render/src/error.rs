//! The errors of rendering: bad input (a scene or prediction that cannot be drawn, options out
//! of range), and failures of rasterising or writing the picture.

use std::path::PathBuf;

/// Everything that can go wrong while drawing or writing a picture.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The scenario breaks an invariant of the scene model (non-finite coordinates, ...).
    #[error("scenario cannot be drawn: {0}")]
    InvalidScene(#[from] scene::SceneError),
    /// A prediction value cannot be drawn.
    #[error("prediction for scenario {scenario}: {what}")]
    InvalidPrediction { scenario: String, what: String },
    /// An option is out of range or inconsistent with the scene.
    #[error("render option {option}: {what}")]
    InvalidOption { option: &'static str, what: String },
    /// A requested track id is not in the scenario.
    #[error("scenario {scenario} has no track with id {id} (track ids include: {known})")]
    UnknownTrack {
        scenario: String,
        id: i32,
        known: String,
    },
    /// Plot input that cannot be drawn (no series, no finite point, ...).
    #[error("plot: {0}")]
    InvalidPlot(String),
    /// The generated SVG did not parse (a bug in this crate, reported rather than hidden).
    #[error("rasterising the picture: the SVG does not parse: {0}")]
    Svg(String),
    /// The pixmap could not be created or encoded.
    #[error("rasterising the picture: {0}")]
    Raster(String),
    /// The output path names no known picture format.
    #[error("{}: unknown picture format (expected a .png or .svg extension)", path.display())]
    UnknownFormat { path: PathBuf },
    /// Writing the file failed.
    #[error("writing {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
