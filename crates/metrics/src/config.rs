//! The WOMD `MotionMetricsConfig`: time grid, speed scaling of the miss thresholds, measurement
//! steps and the number of trajectories that count.
//!
//! Float fields are `f32` because they are `float` in `motion_metrics.proto`; the official code
//! promotes them to double where it compares, and so do we, so that threshold decisions agree
//! bit for bit.

use crate::error::{MetricsError, Result};

/// One measurement horizon with its miss thresholds (`MeasurementStepConfig`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepConfig {
    /// Index into the 2 Hz prediction points (5 = 3 s, 9 = 5 s, 15 = 8 s in the challenge).
    pub measurement_step: usize,
    /// Metres, before speed scaling.
    pub lateral_miss_threshold: f32,
    /// Metres, before speed scaling.
    pub longitudinal_miss_threshold: f32,
}

/// `MotionMetricsConfig` (fields 1..10 of the proto).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionMetricsConfig {
    pub track_steps_per_second: usize,
    pub prediction_steps_per_second: usize,
    /// Number of history steps before the current one; the current step index equals it.
    pub track_history_samples: usize,
    pub track_future_samples: usize,
    pub speed_lower_bound: f32,
    pub speed_upper_bound: f32,
    pub speed_scale_lower: f32,
    pub speed_scale_upper: f32,
    pub step_configurations: Vec<StepConfig>,
    /// Only the first `max_predictions` trajectories of an object, in submission order, count.
    pub max_predictions: usize,
}

impl Default for MotionMetricsConfig {
    fn default() -> Self {
        Self::challenge()
    }
}

impl MotionMetricsConfig {
    /// The motion-challenge configuration (`GetChallengeConfig()` of the official code).
    pub fn challenge() -> Self {
        let step = |s, lat, lon| StepConfig {
            measurement_step: s,
            lateral_miss_threshold: lat,
            longitudinal_miss_threshold: lon,
        };
        Self {
            track_steps_per_second: 10,
            prediction_steps_per_second: 2,
            track_history_samples: 10,
            track_future_samples: 80,
            speed_lower_bound: 1.4,
            speed_upper_bound: 11.0,
            speed_scale_lower: 0.5,
            speed_scale_upper: 1.0,
            step_configurations: vec![step(5, 1.0, 2.0), step(9, 1.8, 3.6), step(15, 3.0, 6.0)],
            max_predictions: 6,
        }
    }

    /// Track steps per prediction step (5 in the challenge).
    pub fn step_ratio(&self) -> usize {
        self.track_steps_per_second / self.prediction_steps_per_second
    }

    /// Number of 2 Hz points a submitted trajectory must have (16 in the challenge).
    pub fn trajectory_points(&self) -> usize {
        self.track_future_samples * self.prediction_steps_per_second / self.track_steps_per_second
    }

    /// Number of track steps a ground-truth track must have (91 in the challenge).
    pub fn track_steps(&self) -> usize {
        self.track_history_samples + self.track_future_samples + 1
    }

    /// The track step of the current (last observed) state.
    pub fn current_track_step(&self) -> usize {
        self.track_history_samples
    }

    /// The track step that prediction point `prediction_step` is compared with.
    pub fn prediction_to_track_step(&self, prediction_step: usize) -> usize {
        (prediction_step + 1) * self.step_ratio() + self.track_history_samples
    }

    /// Seconds after the current step of a prediction point (3.0 for step 5 in the challenge).
    pub fn seconds_of(&self, prediction_step: usize) -> f64 {
        (prediction_step + 1) as f64 / self.prediction_steps_per_second as f64
    }

    /// Miss-threshold scale for an object moving at `speed` m/s at the current step: the lower
    /// scale below the lower bound, the upper scale above the upper bound, linear in between.
    pub fn speed_scale(&self, speed: f64) -> f64 {
        let (lo, hi) = (self.speed_lower_bound as f64, self.speed_upper_bound as f64);
        let (slo, shi) = (self.speed_scale_lower as f64, self.speed_scale_upper as f64);
        if speed < lo {
            slo
        } else if speed > hi {
            shi
        } else {
            slo + (shi - slo) * ((speed - lo) / (hi - lo))
        }
    }

    /// The checks of the official `ValidateConfig`, plus the ones our indexing relies on.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(MetricsError::Config { what });
        if self.prediction_steps_per_second == 0 || self.track_steps_per_second == 0 {
            return bad("steps per second must be positive".into());
        }
        if self.prediction_steps_per_second > self.track_steps_per_second {
            return bad(format!(
                "prediction_steps_per_second {} > track_steps_per_second {}",
                self.prediction_steps_per_second, self.track_steps_per_second
            ));
        }
        if !self
            .track_steps_per_second
            .is_multiple_of(self.prediction_steps_per_second)
        {
            return bad(format!(
                "track_steps_per_second {} is not a multiple of prediction_steps_per_second {}",
                self.track_steps_per_second, self.prediction_steps_per_second
            ));
        }
        let points = self.trajectory_points();
        if points < 2 {
            return bad(format!(
                "{points} prediction points per trajectory; at least 2 are needed for box headings"
            ));
        }
        for s in &self.step_configurations {
            if s.measurement_step >= points {
                return bad(format!(
                    "measurement_step {} outside the {} prediction points",
                    s.measurement_step, points
                ));
            }
        }
        if self.speed_lower_bound >= self.speed_upper_bound {
            return bad("speed_upper_bound must be greater than speed_lower_bound".into());
        }
        if self.max_predictions == 0 {
            return bad("max_predictions must be at least 1".into());
        }
        Ok(())
    }

    /// Parses the protobuf text format of a `MotionMetricsConfig` (as in
    /// `config_challenge.textproto`). Fields not given keep the challenge values, except
    /// `step_configurations`, which are replaced when any is given.
    pub fn from_textproto(text: &str) -> Result<Self> {
        let tokens = tokenize(text)?;
        let mut config = Self::challenge();
        let mut steps = Vec::new();
        let mut pos = 0;
        while pos < tokens.len() {
            let name = expect_ident(&tokens, &mut pos)?;
            if name == "step_configurations" {
                skip_optional(&tokens, &mut pos, ":");
                expect_symbol(&tokens, &mut pos, "{")?;
                let mut step = StepConfig {
                    measurement_step: 0,
                    lateral_miss_threshold: 0.0,
                    longitudinal_miss_threshold: 0.0,
                };
                while tokens.get(pos).map(String::as_str) != Some("}") {
                    let field = expect_ident(&tokens, &mut pos)?;
                    expect_symbol(&tokens, &mut pos, ":")?;
                    let value = expect_value(&tokens, &mut pos)?;
                    match field.as_str() {
                        "measurement_step" => step.measurement_step = parse_int(&field, &value)?,
                        "lateral_miss_threshold" => {
                            step.lateral_miss_threshold = parse_float(&field, &value)?
                        }
                        "longitudinal_miss_threshold" => {
                            step.longitudinal_miss_threshold = parse_float(&field, &value)?
                        }
                        other => {
                            return Err(MetricsError::Config {
                                what: format!("unknown field step_configurations.{other}"),
                            });
                        }
                    }
                }
                pos += 1;
                steps.push(step);
                continue;
            }
            expect_symbol(&tokens, &mut pos, ":")?;
            let value = expect_value(&tokens, &mut pos)?;
            match name.as_str() {
                "track_steps_per_second" => {
                    config.track_steps_per_second = parse_int(&name, &value)?
                }
                "prediction_steps_per_second" => {
                    config.prediction_steps_per_second = parse_int(&name, &value)?
                }
                "track_history_samples" => config.track_history_samples = parse_int(&name, &value)?,
                "track_future_samples" => config.track_future_samples = parse_int(&name, &value)?,
                "speed_lower_bound" => config.speed_lower_bound = parse_float(&name, &value)?,
                "speed_upper_bound" => config.speed_upper_bound = parse_float(&name, &value)?,
                "speed_scale_lower" => config.speed_scale_lower = parse_float(&name, &value)?,
                "speed_scale_upper" => config.speed_scale_upper = parse_float(&name, &value)?,
                "max_predictions" => config.max_predictions = parse_int(&name, &value)?,
                other => {
                    return Err(MetricsError::Config {
                        what: format!("unknown field {other}"),
                    });
                }
            }
        }
        if !steps.is_empty() {
            config.step_configurations = steps;
        }
        config.validate()?;
        Ok(config)
    }
}

fn tokenize(text: &str) -> Result<Vec<String>> {
    let mut tokens = Vec::new();
    let mut chars = text.chars().peekable();
    while let Some(&c) = chars.peek() {
        if c.is_whitespace() || c == ',' || c == ';' {
            chars.next();
        } else if c == '#' {
            // Comment to end of line.
            for c in chars.by_ref() {
                if c == '\n' {
                    break;
                }
            }
        } else if c == '{' || c == '}' || c == ':' {
            tokens.push(c.to_string());
            chars.next();
        } else if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' || c == '+' {
            let mut word = String::new();
            while let Some(&c) = chars.peek() {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' || c == '+' {
                    word.push(c);
                    chars.next();
                } else {
                    break;
                }
            }
            tokens.push(word);
        } else {
            return Err(MetricsError::Config {
                what: format!("unexpected character {c:?} in text format"),
            });
        }
    }
    Ok(tokens)
}

fn expect_ident(tokens: &[String], pos: &mut usize) -> Result<String> {
    match tokens.get(*pos) {
        Some(t)
            if t.chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic() || c == '_') =>
        {
            *pos += 1;
            Ok(t.clone())
        }
        other => Err(MetricsError::Config {
            what: format!("expected a field name, found {other:?}"),
        }),
    }
}

fn expect_symbol(tokens: &[String], pos: &mut usize, symbol: &str) -> Result<()> {
    match tokens.get(*pos) {
        Some(t) if t == symbol => {
            *pos += 1;
            Ok(())
        }
        other => Err(MetricsError::Config {
            what: format!("expected {symbol:?}, found {other:?}"),
        }),
    }
}

fn skip_optional(tokens: &[String], pos: &mut usize, symbol: &str) {
    if tokens.get(*pos).map(String::as_str) == Some(symbol) {
        *pos += 1;
    }
}

fn expect_value(tokens: &[String], pos: &mut usize) -> Result<String> {
    match tokens.get(*pos) {
        Some(t) if !matches!(t.as_str(), "{" | "}" | ":") => {
            *pos += 1;
            Ok(t.clone())
        }
        other => Err(MetricsError::Config {
            what: format!("expected a value, found {other:?}"),
        }),
    }
}

fn parse_int(field: &str, value: &str) -> Result<usize> {
    value.parse().map_err(|_| MetricsError::Config {
        what: format!("{field}: expected a non-negative integer, found {value:?}"),
    })
}

fn parse_float(field: &str, value: &str) -> Result<f32> {
    let v: f32 = value
        .trim_end_matches(['f', 'F'])
        .parse()
        .map_err(|_| MetricsError::Config {
            what: format!("{field}: expected a number, found {value:?}"),
        })?;
    if !v.is_finite() {
        return Err(MetricsError::Config {
            what: format!("{field}: {value} is not finite"),
        });
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn challenge_text_parses_to_the_builtin_config() {
        let text = "track_steps_per_second: 10\nprediction_steps_per_second: 2\n\
            track_history_samples: 10 track_future_samples: 80 speed_lower_bound: 1.4\n\
            speed_upper_bound: 11.0 speed_scale_lower: 0.5 speed_scale_upper: 1.0 # comment\n\
            step_configurations { measurement_step: 5 lateral_miss_threshold: 1.0 longitudinal_miss_threshold: 2.0 }\n\
            step_configurations { measurement_step: 9 lateral_miss_threshold: 1.8 longitudinal_miss_threshold: 3.6 }\n\
            step_configurations { measurement_step: 15 lateral_miss_threshold: 3.0 longitudinal_miss_threshold: 6.0 }\n\
            max_predictions: 6";
        assert_eq!(
            MotionMetricsConfig::from_textproto(text).unwrap(),
            MotionMetricsConfig::challenge()
        );
    }

    #[test]
    fn custom_steps_replace_the_challenge_steps() {
        let c = MotionMetricsConfig::from_textproto(
            "max_predictions: 3 step_configurations { measurement_step: 3 lateral_miss_threshold: 0.5 longitudinal_miss_threshold: 1 }",
        )
        .unwrap();
        assert_eq!(c.max_predictions, 3);
        assert_eq!(c.step_configurations.len(), 1);
        assert_eq!(c.step_configurations[0].measurement_step, 3);
        assert_eq!(c.prediction_to_track_step(3), 30);
    }

    #[test]
    fn bad_configs_are_rejected_with_the_field_named() {
        let e = MotionMetricsConfig::from_textproto("max_predictions: x").unwrap_err();
        assert!(e.to_string().contains("max_predictions"), "{e}");
        let e = MotionMetricsConfig::from_textproto("bogus: 1").unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = MotionMetricsConfig::from_textproto(
            "step_configurations { measurement_step: 16 lateral_miss_threshold: 1 longitudinal_miss_threshold: 2 }",
        )
        .unwrap_err();
        assert!(e.to_string().contains("measurement_step 16"), "{e}");
    }

    #[test]
    fn speed_scale_is_piecewise_linear() {
        let c = MotionMetricsConfig::challenge();
        assert_eq!(c.speed_scale(0.0), 0.5);
        assert_eq!(c.speed_scale(20.0), 1.0);
        let mid = 1.4f32 as f64 + 4.8;
        assert!((c.speed_scale(mid) - 0.75).abs() < 1e-6);
    }
}

/// `MotionMetricsConfig` on the wire (`motion_metrics.proto`, fields 1..10).
#[derive(Clone, PartialEq, prost::Message)]
struct ConfigProto {
    #[prost(int32, optional, tag = "1")]
    track_steps_per_second: Option<i32>,
    #[prost(int32, optional, tag = "2")]
    prediction_steps_per_second: Option<i32>,
    #[prost(int32, optional, tag = "3")]
    track_history_samples: Option<i32>,
    #[prost(int32, optional, tag = "4")]
    track_future_samples: Option<i32>,
    #[prost(float, optional, tag = "5")]
    speed_lower_bound: Option<f32>,
    #[prost(float, optional, tag = "6")]
    speed_upper_bound: Option<f32>,
    #[prost(float, optional, tag = "7")]
    speed_scale_lower: Option<f32>,
    #[prost(float, optional, tag = "8")]
    speed_scale_upper: Option<f32>,
    #[prost(message, repeated, tag = "9")]
    step_configurations: Vec<StepProto>,
    #[prost(int32, optional, tag = "10")]
    max_predictions: Option<i32>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct StepProto {
    #[prost(int32, optional, tag = "1")]
    measurement_step: Option<i32>,
    #[prost(float, optional, tag = "2")]
    lateral_miss_threshold: Option<f32>,
    #[prost(float, optional, tag = "3")]
    longitudinal_miss_threshold: Option<f32>,
}

impl MotionMetricsConfig {
    /// Parses a serialized `MotionMetricsConfig` (what `config.SerializeToString()` gives, the
    /// form MTR and HPTR pass to the op). Fields not set keep the challenge values (the proto's
    /// defaults), except `step_configurations`, which are replaced when any is given, as in
    /// [`Self::from_textproto`].
    pub fn from_proto_bytes(bytes: &[u8]) -> Result<Self> {
        let p =
            <ConfigProto as prost::Message>::decode(bytes).map_err(|e| MetricsError::Config {
                what: format!("not a serialized MotionMetricsConfig: {e}"),
            })?;
        let count = |name: &str, v: i32| -> Result<usize> {
            usize::try_from(v).map_err(|_| MetricsError::Config {
                what: format!("{name} = {v} is negative"),
            })
        };
        let mut c = Self::challenge();
        if let Some(v) = p.track_steps_per_second {
            c.track_steps_per_second = count("track_steps_per_second", v)?;
        }
        if let Some(v) = p.prediction_steps_per_second {
            c.prediction_steps_per_second = count("prediction_steps_per_second", v)?;
        }
        if let Some(v) = p.track_history_samples {
            c.track_history_samples = count("track_history_samples", v)?;
        }
        if let Some(v) = p.track_future_samples {
            c.track_future_samples = count("track_future_samples", v)?;
        }
        c.speed_lower_bound = p.speed_lower_bound.unwrap_or(c.speed_lower_bound);
        c.speed_upper_bound = p.speed_upper_bound.unwrap_or(c.speed_upper_bound);
        c.speed_scale_lower = p.speed_scale_lower.unwrap_or(c.speed_scale_lower);
        c.speed_scale_upper = p.speed_scale_upper.unwrap_or(c.speed_scale_upper);
        if !p.step_configurations.is_empty() {
            c.step_configurations = p
                .step_configurations
                .iter()
                .map(|s| {
                    Ok(StepConfig {
                        measurement_step: count(
                            "step_configurations.measurement_step",
                            s.measurement_step.unwrap_or(0),
                        )?,
                        lateral_miss_threshold: s.lateral_miss_threshold.unwrap_or(0.0),
                        longitudinal_miss_threshold: s.longitudinal_miss_threshold.unwrap_or(0.0),
                    })
                })
                .collect::<Result<_>>()?;
        }
        if let Some(v) = p.max_predictions {
            c.max_predictions = count("max_predictions", v)?;
        }
        c.validate()?;
        Ok(c)
    }

    /// The serialized form of this config (the inverse of [`Self::from_proto_bytes`]).
    pub fn to_proto_bytes(&self) -> Vec<u8> {
        let int = |v: usize| Some(i32::try_from(v).unwrap_or(i32::MAX));
        let p = ConfigProto {
            track_steps_per_second: int(self.track_steps_per_second),
            prediction_steps_per_second: int(self.prediction_steps_per_second),
            track_history_samples: int(self.track_history_samples),
            track_future_samples: int(self.track_future_samples),
            speed_lower_bound: Some(self.speed_lower_bound),
            speed_upper_bound: Some(self.speed_upper_bound),
            speed_scale_lower: Some(self.speed_scale_lower),
            speed_scale_upper: Some(self.speed_scale_upper),
            step_configurations: self
                .step_configurations
                .iter()
                .map(|s| StepProto {
                    measurement_step: int(s.measurement_step),
                    lateral_miss_threshold: Some(s.lateral_miss_threshold),
                    longitudinal_miss_threshold: Some(s.longitudinal_miss_threshold),
                })
                .collect(),
            max_predictions: int(self.max_predictions),
        };
        prost::Message::encode_to_vec(&p)
    }
}

#[cfg(test)]
mod proto_bytes_tests {
    use super::*;

    #[test]
    fn round_trip_and_defaults() {
        let mut c = MotionMetricsConfig::challenge();
        c.max_predictions = 3;
        c.step_configurations.truncate(2);
        let back = MotionMetricsConfig::from_proto_bytes(&c.to_proto_bytes()).unwrap();
        assert_eq!(back, c);
        // An empty message is the challenge config (the proto's defaults).
        assert_eq!(
            MotionMetricsConfig::from_proto_bytes(&[]).unwrap(),
            MotionMetricsConfig::challenge()
        );
        let e = MotionMetricsConfig::from_proto_bytes(&[0xff, 0xff]).unwrap_err();
        assert!(e.to_string().contains("MotionMetricsConfig"), "{e}");
    }
}
