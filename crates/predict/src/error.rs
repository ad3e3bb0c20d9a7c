//! Errors of the predictors.

/// Everything that can go wrong while predicting, evaluating or writing submissions.
#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    /// Feature extraction failed for a scene.
    #[error("features of scenario {scenario_id}: {source}")]
    Features {
        scenario_id: String,
        #[source]
        source: features::FeatureError,
    },
    /// The network rejected its inputs or weights.
    #[error(transparent)]
    Model(#[from] model::ModelError),
    /// Metrics or submission writing failed.
    #[error(transparent)]
    Metrics(#[from] metrics::MetricsError),
    /// A scene cannot be predicted as asked.
    #[error("scenario {scenario_id}: {what}")]
    Scene { scenario_id: String, what: String },
    /// The predictor returned something inconsistent with its request.
    #[error("predictor {predictor}: {what}")]
    Predictor { predictor: String, what: String },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, PredictError>;
