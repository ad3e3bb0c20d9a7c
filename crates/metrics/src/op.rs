//! The interface of the official `motion_metrics` op (`py_metrics_ops.motion_metrics`) on plain
//! tensors: the same arguments, shapes and outputs, so that code written against the op (MTR,
//! HPTR, ...) can use these metrics without TensorFlow.
//!
//! Each batch element is one scenario. Its `A` ground-truth objects become tracks (id
//! `object_id[b, a]`, default the agent index), every unmasked prediction becomes one prediction
//! group of the objects it points to, and the groups go through the same measurement and
//! accumulation as submissions ([`crate::womd`]), so both entry points agree by construction.

use rayon::prelude::*;
use scene::ObjectType;

use crate::config::MotionMetricsConfig;
use crate::error::{MetricsError, Result};
use crate::ground_truth::{GtScenario, GtState, GtTrack};
use crate::prediction::{AgentTrajectory, JointMode, PredictionGroup, ScenarioPrediction};
use crate::report::object_type_name;
use crate::womd::WomdAccumulator;

/// The op's arguments, flattened row-major, with their sizes.
///
/// - `prediction_trajectory`: `[B, M, K, N, T, 2]` (x, y at the prediction rate)
/// - `prediction_score`: `[B, M, K]`
/// - `ground_truth_trajectory`: `[B, A, TG, 7]` (x, y, length, width, heading, vx, vy)
/// - `ground_truth_is_valid`: `[B, A, TG]`
/// - `prediction_ground_truth_indices`: `[B, M, N]` (indices into `A`)
/// - `prediction_ground_truth_indices_mask`: `[B, M, N]`
/// - `object_type`: `[B, A]` (1 vehicle, 2 pedestrian, 3 cyclist; others are not reported)
/// - `object_id`: `[B, A]`, or `None` for the agent index
/// - `scenario_id`: `[B]`, or `None` for the batch index (used in error messages only)
#[derive(Debug, Clone, Copy)]
pub struct OpInputs<'a> {
    pub shape: OpShape,
    pub prediction_trajectory: &'a [f32],
    pub prediction_score: &'a [f32],
    pub ground_truth_trajectory: &'a [f32],
    pub ground_truth_is_valid: &'a [bool],
    pub prediction_ground_truth_indices: &'a [i64],
    pub prediction_ground_truth_indices_mask: &'a [bool],
    pub object_type: &'a [i64],
    pub object_id: Option<&'a [i64]>,
    pub scenario_id: Option<&'a [String]>,
}

/// The sizes of [`OpInputs`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OpShape {
    /// B: scenarios in the batch.
    pub batch: usize,
    /// M: predictions per scenario.
    pub predictions: usize,
    /// K: trajectories (modes) per prediction.
    pub modes: usize,
    /// N: agents per prediction (1 for the motion challenge, 2 for interaction).
    pub agents_per_prediction: usize,
    /// T: points per predicted trajectory.
    pub prediction_steps: usize,
    /// A: ground-truth objects per scenario.
    pub objects: usize,
    /// TG: ground-truth steps.
    pub track_steps: usize,
}

/// The op's five outputs plus soft mAP, one value per breakdown in [`breakdown_names`] order;
/// -1 for a breakdown without objects, as the op returns it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OpOutputs {
    pub min_ade: Vec<f32>,
    pub min_fde: Vec<f32>,
    pub miss_rate: Vec<f32>,
    pub overlap_rate: Vec<f32>,
    pub mean_average_precision: Vec<f32>,
    pub soft_mean_average_precision: Vec<f32>,
}

/// The object types the op reports, in its order.
const REPORTED_TYPES: [ObjectType; 3] = [
    ObjectType::Vehicle,
    ObjectType::Pedestrian,
    ObjectType::Cyclist,
];

/// `config_util_py.get_breakdown_names_from_motion_config`: `TYPE_VEHICLE_5`, ... (type-major,
/// then measurement step).
pub fn breakdown_names(config: &MotionMetricsConfig) -> Vec<String> {
    REPORTED_TYPES
        .iter()
        .flat_map(|&t| {
            config
                .step_configurations
                .iter()
                .map(move |s| format!("{}_{}", object_type_name(t), s.measurement_step))
        })
        .collect()
}

fn check_len<T>(name: &str, data: &[T], dims: &[usize]) -> Result<()> {
    let want: usize = dims.iter().product();
    if data.len() != want {
        return Err(MetricsError::invalid(format!(
            "{name}: {} values, expected {want} for shape {dims:?}",
            data.len()
        )));
    }
    Ok(())
}

impl OpInputs<'_> {
    /// Checks every length against the shape and the shape against the config.
    pub fn check(&self, config: &MotionMetricsConfig) -> Result<()> {
        let s = self.shape;
        let (b, m, k, n, t, a, tg) = (
            s.batch,
            s.predictions,
            s.modes,
            s.agents_per_prediction,
            s.prediction_steps,
            s.objects,
            s.track_steps,
        );
        check_len(
            "prediction_trajectory",
            self.prediction_trajectory,
            &[b, m, k, n, t, 2],
        )?;
        check_len("prediction_score", self.prediction_score, &[b, m, k])?;
        check_len(
            "ground_truth_trajectory",
            self.ground_truth_trajectory,
            &[b, a, tg, 7],
        )?;
        check_len(
            "ground_truth_is_valid",
            self.ground_truth_is_valid,
            &[b, a, tg],
        )?;
        check_len(
            "prediction_ground_truth_indices",
            self.prediction_ground_truth_indices,
            &[b, m, n],
        )?;
        check_len(
            "prediction_ground_truth_indices_mask",
            self.prediction_ground_truth_indices_mask,
            &[b, m, n],
        )?;
        check_len("object_type", self.object_type, &[b, a])?;
        if let Some(ids) = self.object_id {
            check_len("object_id", ids, &[b, a])?;
        }
        if let Some(ids) = self.scenario_id {
            check_len("scenario_id", ids, &[b])?;
        }
        if t != config.trajectory_points() {
            return Err(MetricsError::invalid(format!(
                "prediction_trajectory has {t} points per trajectory; the config \
                 ({} future steps at {} Hz, predictions at {} Hz) needs {}",
                config.track_future_samples,
                config.track_steps_per_second,
                config.prediction_steps_per_second,
                config.trajectory_points()
            )));
        }
        if tg != config.track_steps() {
            return Err(MetricsError::invalid(format!(
                "ground_truth_trajectory has {tg} steps; the config needs {} \
                 (track_history_samples + 1 + track_future_samples)",
                config.track_steps()
            )));
        }
        if k == 0 || n == 0 {
            return Err(MetricsError::invalid(format!(
                "prediction_trajectory has {k} trajectories of {n} agents per prediction; \
                 at least one of each is needed"
            )));
        }
        Ok(())
    }

    fn scenario_name(&self, b: usize) -> String {
        match self.scenario_id {
            Some(ids) => ids[b].clone(),
            None => format!("batch element {b}"),
        }
    }

    fn object_id_of(&self, b: usize, a: usize) -> Result<i32> {
        let Some(ids) = self.object_id else {
            return i32::try_from(a).map_err(|_| MetricsError::invalid("too many objects"));
        };
        let id = ids[b * self.shape.objects + a];
        i32::try_from(id).map_err(|_| {
            MetricsError::invalid(format!(
                "object_id[{b}, {a}] = {id} does not fit the int32 ids of WOMD tracks"
            ))
        })
    }

    /// Scenario `b` as ground truth and predictions, in the form the submission path uses.
    pub fn scenario(&self, b: usize) -> Result<(GtScenario, ScenarioPrediction)> {
        let s = self.shape;
        let scenario_id = self.scenario_name(b);
        let mut tracks = Vec::with_capacity(s.objects);
        for a in 0..s.objects {
            let raw = self.object_type[b * s.objects + a];
            let object_type = i32::try_from(raw)
                .ok()
                .and_then(ObjectType::from_i32)
                .ok_or_else(|| MetricsError::Prediction {
                    scenario_id: scenario_id.clone(),
                    object_id: None,
                    what: format!("object_type[{b}, {a}] = {raw}, expected 0..=4"),
                })?;
            let states = (0..s.track_steps)
                .map(|t| {
                    let i = (b * s.objects + a) * s.track_steps + t;
                    let v = &self.ground_truth_trajectory[i * 7..i * 7 + 7];
                    GtState {
                        x: v[0],
                        y: v[1],
                        length: v[2],
                        width: v[3],
                        heading: v[4],
                        velocity_x: v[5],
                        velocity_y: v[6],
                        valid: self.ground_truth_is_valid[i],
                    }
                })
                .collect();
            tracks.push(GtTrack {
                id: self.object_id_of(b, a)?,
                object_type,
                states,
            });
        }
        let mut tracks_to_predict = Vec::new();
        let mut groups = Vec::new();
        for m in 0..s.predictions {
            // The agents of this prediction that the mask keeps.
            let mut agents = Vec::with_capacity(s.agents_per_prediction);
            for j in 0..s.agents_per_prediction {
                let i = (b * s.predictions + m) * s.agents_per_prediction + j;
                if !self.prediction_ground_truth_indices_mask[i] {
                    continue;
                }
                let index = self.prediction_ground_truth_indices[i];
                let a = usize::try_from(index)
                    .ok()
                    .filter(|&a| a < s.objects)
                    .ok_or_else(|| MetricsError::Prediction {
                        scenario_id: scenario_id.clone(),
                        object_id: None,
                        what: format!(
                            "prediction_ground_truth_indices[{b}, {m}, {j}] = {index} is not \
                             an object index (0..{})",
                            s.objects
                        ),
                    })?;
                agents.push((j, a));
                if !tracks_to_predict.contains(&a) {
                    tracks_to_predict.push(a);
                }
            }
            if agents.is_empty() {
                continue;
            }
            let modes = (0..s.modes)
                .map(|k| {
                    let score = self.prediction_score[(b * s.predictions + m) * s.modes + k];
                    let agents = agents
                        .iter()
                        .map(|&(j, a)| {
                            let base = ((((b * s.predictions + m) * s.modes + k)
                                * s.agents_per_prediction
                                + j)
                                * s.prediction_steps)
                                * 2;
                            let xy =
                                &self.prediction_trajectory[base..base + 2 * s.prediction_steps];
                            AgentTrajectory {
                                object_id: tracks[a].id,
                                center_x: xy.iter().step_by(2).copied().collect(),
                                center_y: xy.iter().skip(1).step_by(2).copied().collect(),
                            }
                        })
                        .collect();
                    JointMode {
                        confidence: score,
                        agents,
                    }
                })
                .collect();
            groups.push(PredictionGroup { modes });
        }
        Ok((
            GtScenario {
                scenario_id: scenario_id.clone(),
                tracks,
                tracks_to_predict,
            },
            ScenarioPrediction {
                scenario_id,
                groups,
            },
        ))
    }
}

/// Adds every scenario of the batch to `acc` (scenarios in parallel).
pub fn accumulate(acc: &mut WomdAccumulator, inputs: &OpInputs<'_>) -> Result<()> {
    acc.config.validate()?;
    inputs.check(&acc.config)?;
    let config = acc.config.clone();
    let part = (0..inputs.shape.batch)
        .into_par_iter()
        .try_fold(
            || WomdAccumulator::new(config.clone()),
            |mut part, b| {
                let (gt, prediction) = inputs.scenario(b)?;
                part.add_scenario(&gt, &prediction)?;
                Ok::<_, MetricsError>(part)
            },
        )
        .try_reduce(
            || WomdAccumulator::new(config.clone()),
            |mut x, y| {
                x.merge(&y);
                Ok(x)
            },
        )?;
    acc.merge(&part);
    Ok(())
}

/// The op's outputs of an accumulator (float32, -1 where a breakdown has no objects).
pub fn outputs(acc: &WomdAccumulator) -> OpOutputs {
    let mut out = OpOutputs::default();
    for &t in &REPORTED_TYPES {
        for i in 0..acc.config.step_configurations.len() {
            let m = acc.breakdown(t, i);
            let get = |f: fn(&crate::womd::BreakdownMetrics) -> f64| {
                m.as_ref().map_or(-1.0, |m| f(m) as f32)
            };
            out.min_ade.push(get(|m| m.min_ade));
            out.min_fde.push(get(|m| m.min_fde));
            out.miss_rate.push(get(|m| m.miss_rate));
            out.overlap_rate.push(get(|m| m.overlap_rate));
            out.mean_average_precision.push(get(|m| m.map));
            out.soft_mean_average_precision.push(get(|m| m.soft_map));
        }
    }
    out
}

/// `motion_metrics(...)` of one call: the batch's metrics per breakdown.
pub fn motion_metrics(config: &MotionMetricsConfig, inputs: &OpInputs<'_>) -> Result<OpOutputs> {
    let mut acc = WomdAccumulator::new(config.clone());
    accumulate(&mut acc, inputs)?;
    Ok(outputs(&acc))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One scenario, one vehicle driving straight at 10 m/s, predicted exactly (mode 0) and
    /// 50 m off (mode 1); a second, masked prediction that must not count.
    #[test]
    fn exact_prediction_scores_zero_error_and_full_map() {
        let config = MotionMetricsConfig::challenge();
        let (tg, t) = (config.track_steps(), config.trajectory_points());
        let mut gt = Vec::new();
        for step in 0..tg {
            gt.extend_from_slice(&[step as f32, 0.0, 4.5, 2.0, 0.0, 10.0, 0.0]);
        }
        let valid = vec![true; tg];
        let mut traj = Vec::new();
        for k in 0..2 {
            for p in 0..t {
                let step = config.prediction_to_track_step(p) as f32;
                traj.extend_from_slice(&[step + 50.0 * k as f32, 0.0]);
            }
        }
        // The masked second prediction: garbage that would change every metric.
        let garbage = vec![1e4_f32; 2 * t * 2];
        traj.extend_from_slice(&garbage);
        let inputs = OpInputs {
            shape: OpShape {
                batch: 1,
                predictions: 2,
                modes: 2,
                agents_per_prediction: 1,
                prediction_steps: t,
                objects: 1,
                track_steps: tg,
            },
            prediction_trajectory: &traj,
            prediction_score: &[0.9, 0.1, 0.5, 0.5],
            ground_truth_trajectory: &gt,
            ground_truth_is_valid: &valid,
            prediction_ground_truth_indices: &[0, 0],
            prediction_ground_truth_indices_mask: &[true, false],
            object_type: &[1],
            object_id: None,
            scenario_id: None,
        };
        let out = motion_metrics(&config, &inputs).unwrap();
        let names = breakdown_names(&config);
        assert_eq!(names.len(), 9);
        assert_eq!(names[0], "TYPE_VEHICLE_5");
        assert_eq!(names[8], "TYPE_CYCLIST_15");
        for i in 0..3 {
            assert_eq!(out.min_ade[i], 0.0);
            assert_eq!(out.min_fde[i], 0.0);
            assert_eq!(out.miss_rate[i], 0.0);
            assert_eq!(out.mean_average_precision[i], 1.0);
        }
        // No pedestrians or cyclists: -1, as the op returns.
        assert!(out.min_ade[3..].iter().all(|&v| v == -1.0));
    }

    #[test]
    fn wrong_lengths_and_indices_are_named() {
        let config = MotionMetricsConfig::challenge();
        let inputs = OpInputs {
            shape: OpShape {
                batch: 1,
                predictions: 1,
                modes: 1,
                agents_per_prediction: 1,
                prediction_steps: 16,
                objects: 1,
                track_steps: 91,
            },
            prediction_trajectory: &[0.0; 32],
            prediction_score: &[1.0],
            ground_truth_trajectory: &[0.0; 91 * 7],
            ground_truth_is_valid: &[true; 90],
            prediction_ground_truth_indices: &[0],
            prediction_ground_truth_indices_mask: &[true],
            object_type: &[1],
            object_id: None,
            scenario_id: None,
        };
        let e = motion_metrics(&config, &inputs).unwrap_err().to_string();
        assert!(e.contains("ground_truth_is_valid"), "{e}");
        let valid = [true; 91];
        let bad_index = OpInputs {
            ground_truth_is_valid: &valid,
            prediction_ground_truth_indices: &[3],
            ..inputs
        };
        let e = motion_metrics(&config, &bad_index).unwrap_err().to_string();
        assert!(
            e.contains("prediction_ground_truth_indices[0, 0, 0] = 3"),
            "{e}"
        );
    }
}
