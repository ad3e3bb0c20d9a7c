//! The WOMD motion metrics, per prediction group (one object, or one interacting pair):
//! minADE, minFDE, miss, overlap and the mAP / soft-mAP samples, accumulated per
//! (object type, measurement step) exactly as the official `motion_metrics.cc` does.

use std::collections::BTreeMap;

use scene::ObjectType;

use crate::average_precision::{PrBucket, PrSample};
use crate::config::{MotionMetricsConfig, StepConfig};
use crate::error::{MetricsError, Result};
use crate::geometry::{OrientedBox, average_angle};
use crate::ground_truth::{GtScenario, GtTrack};
use crate::prediction::{AgentTrajectory, JointMode, PredictionGroup, ScenarioPrediction};
use crate::trajectory_type::{TrajectoryType, classify_states};

/// What one prediction group contributes at one measurement step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepMeasurement {
    pub measurement_step: usize,
    /// `None`: no mode had a valid ground-truth state to compare with.
    pub min_ade: Option<f64>,
    pub min_fde: Option<f64>,
    /// Per counted mode (submission order): match within the thresholds, `None` = undefined
    /// (ground truth invalid at the measurement step).
    pub matches: Vec<Option<bool>>,
    /// 1 if no counted mode matches, 0 if one does, `None` if all are undefined.
    pub miss: Option<f64>,
    /// Whether the most confident mode's boxes overlap another object up to this step.
    pub overlap: bool,
}

/// Everything one prediction group contributes, with the facts that decided it.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupMeasurement {
    pub object_ids: Vec<i32>,
    /// Highest-priority type among the agents (UNSET < OTHER < VEHICLE < PEDESTRIAN < CYCLIST).
    pub object_type: ObjectType,
    /// Trajectory class used for mAP (before merging right U-turns); `None` = no mAP sample.
    pub trajectory_type: Option<TrajectoryType>,
    /// Confidences of the counted modes (submission order).
    pub confidences: Vec<f32>,
    /// Index of the mode used for the overlap test.
    pub overlap_mode: usize,
    pub steps: Vec<StepMeasurement>,
}

fn type_priority(t: ObjectType) -> u8 {
    match t {
        ObjectType::Unset => 0,
        ObjectType::Other => 1,
        ObjectType::Vehicle => 2,
        ObjectType::Pedestrian => 3,
        ObjectType::Cyclist => 4,
    }
}

/// The ground-truth tracks of one scenario that a group may refer to (its tracks_to_predict).
struct Lookup<'a> {
    gt: &'a GtScenario,
}

impl<'a> Lookup<'a> {
    fn track(&self, object_id: i32) -> Result<&'a GtTrack> {
        self.gt
            .predicted_track_by_id(object_id)
            .map(|i| &self.gt.tracks[i])
            .ok_or_else(|| MetricsError::Prediction {
                scenario_id: self.gt.scenario_id.clone(),
                object_id: Some(object_id),
                what: "predicted object is not in the scenario's tracks_to_predict".into(),
            })
    }
}

fn prediction_error(gt: &GtScenario, object_id: Option<i32>, what: String) -> MetricsError {
    MetricsError::Prediction {
        scenario_id: gt.scenario_id.clone(),
        object_id,
        what,
    }
}

/// Checks shapes and references of a group before any metric indexes into it.
fn check_group(
    config: &MotionMetricsConfig,
    gt: &GtScenario,
    group: &PredictionGroup,
) -> Result<()> {
    let points = config.trajectory_points();
    let first_ids = group.object_ids();
    if group.modes.is_empty() || first_ids.is_empty() {
        return Err(prediction_error(
            gt,
            first_ids.first().copied(),
            "prediction has no trajectories".into(),
        ));
    }
    let lookup = Lookup { gt };
    for (m, mode) in group.modes.iter().enumerate() {
        let ids: Vec<i32> = mode.agents.iter().map(|a| a.object_id).collect();
        let mut sorted_ids = ids.clone();
        sorted_ids.sort_unstable();
        let mut sorted_first = first_ids.clone();
        sorted_first.sort_unstable();
        if sorted_ids != sorted_first {
            return Err(prediction_error(
                gt,
                first_ids.first().copied(),
                format!("joint mode {m} predicts objects {ids:?}, mode 0 predicts {first_ids:?}"),
            ));
        }
        for a in &mode.agents {
            if a.center_x.len() != points || a.center_y.len() != points {
                return Err(prediction_error(
                    gt,
                    Some(a.object_id),
                    format!(
                        "trajectory {m} has {} x and {} y points, expected {points}",
                        a.center_x.len(),
                        a.center_y.len()
                    ),
                ));
            }
            let track = lookup.track(a.object_id)?;
            if track.states.len() != config.track_steps() {
                return Err(MetricsError::GroundTruth {
                    scenario_id: gt.scenario_id.clone(),
                    what: format!(
                        "track {} has {} states, the config needs {}",
                        track.id,
                        track.states.len(),
                        config.track_steps()
                    ),
                });
            }
        }
    }
    Ok(())
}

fn displacement(
    config: &MotionMetricsConfig,
    a: &AgentTrajectory,
    track: &GtTrack,
    i: usize,
) -> Option<(f64, f64)> {
    let s = &track.states[config.prediction_to_track_step(i)];
    s.valid.then(|| {
        (
            a.center_x[i] as f64 - s.x as f64,
            a.center_y[i] as f64 - s.y as f64,
        )
    })
}

/// Mean error over the points 0..=step with valid ground truth (`None` if there is none).
fn average_displacement(
    config: &MotionMetricsConfig,
    a: &AgentTrajectory,
    track: &GtTrack,
    step: usize,
) -> Option<f64> {
    let (sum, n) = (0..=step)
        .filter_map(|i| displacement(config, a, track, i))
        .fold((0.0, 0usize), |(s, n), (dx, dy)| (s + dx.hypot(dy), n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The joint value of a mode: the mean over its agents, `None` if any agent has none.
fn joint_mean(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let mut sum = 0.0;
    let mut n = 0usize;
    for v in values {
        sum += v?;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// Whether all agents of a mode are within the speed-scaled thresholds at the step.
fn is_match(
    config: &MotionMetricsConfig,
    step: &StepConfig,
    mode: &JointMode,
    tracks: &[&GtTrack],
) -> Option<bool> {
    let mut miss = false;
    for (a, track) in mode.agents.iter().zip(tracks) {
        let (dx, dy) = displacement(config, a, track, step.measurement_step)?;
        let heading =
            track.states[config.prediction_to_track_step(step.measurement_step)].heading as f64;
        let (sin, cos) = (-heading).sin_cos();
        let longitudinal = dx * cos - dy * sin;
        let lateral = dx * sin + dy * cos;
        let scale = config.speed_scale(track.states[config.current_track_step()].speed());
        if (lateral / scale).abs() > step.lateral_miss_threshold as f64
            || (longitudinal / scale).abs() > step.longitudinal_miss_threshold as f64
        {
            miss = true;
        }
    }
    Some(!miss)
}

/// Heading of the predicted box at point i: forward difference at the start, backward at the
/// end, otherwise the circular mean of both neighbouring segments. A zero-length segment gives
/// atan2(0, 0) = 0 (world frame), as in the official code.
fn predicted_heading(a: &AgentTrajectory, i: usize) -> f64 {
    let p = |k: usize| (a.center_x[k] as f64, a.center_y[k] as f64);
    let angle = |from: (f64, f64), to: (f64, f64)| (to.1 - from.1).atan2(to.0 - from.0);
    let n = a.center_x.len();
    if i == 0 {
        angle(p(0), p(1))
    } else if i == n - 1 {
        angle(p(n - 2), p(n - 1))
    } else {
        average_angle(angle(p(i), p(i + 1)), angle(p(i - 1), p(i)))
    }
}

/// Normalised confidences over all submitted modes (uniform when they sum to 0), restricted to
/// the counted ones; the first maximum wins.
fn overlap_mode(config: &MotionMetricsConfig, group: &PredictionGroup) -> usize {
    let n = group.modes.len();
    let sum: f32 = group.modes.iter().map(|m| m.confidence).sum();
    let nominal = 1.0f32 / n as f32;
    let normalized = group.modes.iter().map(|m| {
        if sum == 0.0 {
            nominal
        } else {
            m.confidence / sum
        }
    });
    let mut best = 0usize;
    let mut best_value = f32::NEG_INFINITY;
    for (i, v) in normalized.take(config.max_predictions).enumerate() {
        if v > best_value {
            best = i;
            best_value = v;
        }
    }
    best
}

/// The first prediction point (≤ `last_step`) at which the mode's box of any agent overlaps
/// another object's ground-truth box.
fn first_overlap_step(
    config: &MotionMetricsConfig,
    gt: &GtScenario,
    mode: &JointMode,
    tracks: &[&GtTrack],
    last_step: usize,
) -> Option<usize> {
    let current = config.current_track_step();
    let others: Vec<&GtTrack> = gt
        .tracks
        .iter()
        .filter(|t| t.states.get(current).is_some_and(|s| s.valid))
        .collect();
    let mut first: Option<usize> = None;
    for (a, track) in mode.agents.iter().zip(tracks) {
        let limit = first.map_or(last_step, |f| f.saturating_sub(1).min(last_step));
        if first == Some(0) {
            break;
        }
        for i in 0..=limit {
            let ts = config.prediction_to_track_step(i);
            let own = &track.states[ts];
            let predicted = OrientedBox {
                center_x: a.center_x[i] as f64,
                center_y: a.center_y[i] as f64,
                heading: predicted_heading(a, i),
                length: own.length as f64,
                width: own.width as f64,
            };
            let hit = others.iter().any(|other| {
                if other.id == track.id {
                    return false;
                }
                let Some(s) = other.states.get(ts).filter(|s| s.valid) else {
                    return false;
                };
                predicted.overlaps(&OrientedBox {
                    center_x: s.x as f64,
                    center_y: s.y as f64,
                    heading: s.heading as f64,
                    length: s.length as f64,
                    width: s.width as f64,
                })
            });
            if hit {
                first = Some(first.map_or(i, |f| f.min(i)));
                break;
            }
        }
    }
    first
}

/// Measures one prediction group against its scenario's ground truth.
pub fn measure_group(
    config: &MotionMetricsConfig,
    gt: &GtScenario,
    group: &PredictionGroup,
) -> Result<GroupMeasurement> {
    check_group(config, gt, group)?;
    let lookup = Lookup { gt };
    let counted = &group.modes[..group.modes.len().min(config.max_predictions)];
    let mode_tracks: Vec<Vec<&GtTrack>> = counted
        .iter()
        .map(|m| m.agents.iter().map(|a| lookup.track(a.object_id)).collect())
        .collect::<Result<_>>()?;

    let first_tracks = &mode_tracks[0];
    let object_type = first_tracks
        .iter()
        .map(|t| t.object_type)
        .max_by_key(|t| type_priority(*t))
        .unwrap_or(ObjectType::Unset);
    let trajectory_type = first_tracks
        .iter()
        .filter_map(|t| classify_states(&t.states, config.current_track_step()))
        .max_by_key(|t| t.joint_priority());

    let overlap_index = overlap_mode(config, group);
    let last_step = config
        .step_configurations
        .iter()
        .map(|s| s.measurement_step)
        .max()
        .unwrap_or(0);
    let overlap_tracks: Vec<&GtTrack> = group.modes[overlap_index]
        .agents
        .iter()
        .map(|a| lookup.track(a.object_id))
        .collect::<Result<_>>()?;
    let first_overlap = first_overlap_step(
        config,
        gt,
        &group.modes[overlap_index],
        &overlap_tracks,
        last_step,
    );

    let steps = config
        .step_configurations
        .iter()
        .map(|step| {
            let s = step.measurement_step;
            let min_over_modes = |per_agent: &dyn Fn(&AgentTrajectory, &GtTrack) -> Option<f64>| {
                counted
                    .iter()
                    .zip(&mode_tracks)
                    .filter_map(|(m, tracks)| {
                        joint_mean(m.agents.iter().zip(tracks).map(|(a, t)| per_agent(a, t)))
                    })
                    .reduce(f64::min)
            };
            let min_ade = min_over_modes(&|a, t| average_displacement(config, a, t, s));
            let min_fde =
                min_over_modes(&|a, t| displacement(config, a, t, s).map(|(dx, dy)| dx.hypot(dy)));
            let matches: Vec<Option<bool>> = counted
                .iter()
                .zip(&mode_tracks)
                .map(|(m, tracks)| is_match(config, step, m, tracks))
                .collect();
            let miss = if matches.contains(&Some(true)) {
                Some(0.0)
            } else if matches.iter().any(Option::is_some) {
                Some(1.0)
            } else {
                None
            };
            StepMeasurement {
                measurement_step: s,
                min_ade,
                min_fde,
                matches,
                miss,
                overlap: first_overlap.is_some_and(|f| f <= s),
            }
        })
        .collect();

    Ok(GroupMeasurement {
        object_ids: group.object_ids(),
        object_type,
        trajectory_type,
        confidences: counted.iter().map(|m| m.confidence).collect(),
        overlap_mode: overlap_index,
        steps,
    })
}

/// The values of a mean metric. They are kept, not summed as they come, so that the mean does
/// not depend on the order they were added in: [`MeanAccumulator::mean`] sums them sorted by
/// value. Threads, shards and merge order therefore never change a digit, and a merged
/// evaluation is bit-identical to a single-process one.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct MeanAccumulator {
    pub values: Vec<f64>,
}

impl MeanAccumulator {
    pub fn add(&mut self, v: f64) {
        self.values.push(v);
    }

    pub fn merge(&mut self, o: &MeanAccumulator) {
        self.values.extend_from_slice(&o.values);
    }

    pub fn count(&self) -> usize {
        self.values.len()
    }

    /// The sum in ascending order of value (`f64::total_cmp`, so NaN and infinities give the
    /// IEEE result, as the official op's running sum does).
    pub fn sum(&self) -> f64 {
        let mut sorted = self.values.clone();
        sorted.sort_unstable_by(f64::total_cmp);
        sorted.iter().sum()
    }

    /// The mean; 0 over zero measurements, as in the official code.
    pub fn mean(&self) -> f64 {
        if self.values.is_empty() {
            0.0
        } else {
            self.sum() / self.values.len() as f64
        }
    }
}

/// Accumulated statistics of one (object type, measurement step).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StepStats {
    pub min_ade: MeanAccumulator,
    pub min_fde: MeanAccumulator,
    pub miss_rate: MeanAccumulator,
    pub overlap_rate: MeanAccumulator,
    /// mAP buckets indexed by `TrajectoryType as usize` (right U-turns merged into right turns).
    pub map_buckets: Vec<PrBucket>,
    /// Soft-mAP buckets: later matches of an object are dropped instead of being false positives.
    pub soft_map_buckets: Vec<PrBucket>,
}

impl StepStats {
    fn new() -> Self {
        Self {
            map_buckets: vec![PrBucket::default(); TrajectoryType::ALL.len()],
            soft_map_buckets: vec![PrBucket::default(); TrajectoryType::ALL.len()],
            ..Default::default()
        }
    }

    fn merge(&mut self, o: &StepStats) {
        self.min_ade.merge(&o.min_ade);
        self.min_fde.merge(&o.min_fde);
        self.miss_rate.merge(&o.miss_rate);
        self.overlap_rate.merge(&o.overlap_rate);
        for (a, b) in self.map_buckets.iter_mut().zip(&o.map_buckets) {
            a.merge(b);
        }
        for (a, b) in self.soft_map_buckets.iter_mut().zip(&o.soft_map_buckets) {
            a.merge(b);
        }
    }

    /// Mean AP over the buckets that have samples (0 if none).
    fn mean_ap(buckets: &mut [PrBucket]) -> f64 {
        let aps: Vec<f64> = buckets
            .iter_mut()
            .filter(|b| !b.samples.is_empty())
            .map(PrBucket::average_precision)
            .collect();
        if aps.is_empty() {
            0.0
        } else {
            aps.iter().sum::<f64>() / aps.len() as f64
        }
    }
}

/// The final metrics of one (object type, measurement step).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct BreakdownMetrics {
    pub min_ade: f64,
    pub min_fde: f64,
    pub miss_rate: f64,
    pub overlap_rate: f64,
    pub map: f64,
    pub soft_map: f64,
}

/// Mergeable accumulator over any number of scenarios (merge partial results from threads).
/// Serializable, so that partial results of other processes (data-parallel workers, shards)
/// merge exactly: the match lists themselves travel, not averages.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WomdAccumulator {
    pub config: MotionMetricsConfig,
    /// Per object type, one entry per `config.step_configurations`.
    pub stats: BTreeMap<ObjectType, Vec<StepStats>>,
    pub scenarios: usize,
    pub objects_by_type: BTreeMap<ObjectType, usize>,
    /// Largest number of submitted modes seen for one group.
    pub max_modes_submitted: usize,
}

impl WomdAccumulator {
    pub fn new(config: MotionMetricsConfig) -> Self {
        Self {
            config,
            stats: BTreeMap::new(),
            scenarios: 0,
            objects_by_type: BTreeMap::new(),
            max_modes_submitted: 0,
        }
    }

    /// Adds one group's measurement.
    pub fn add(&mut self, m: &GroupMeasurement, modes_submitted: usize) {
        let n_steps = self.config.step_configurations.len();
        let stats = self
            .stats
            .entry(m.object_type)
            .or_insert_with(|| (0..n_steps).map(|_| StepStats::new()).collect());
        *self.objects_by_type.entry(m.object_type).or_default() += 1;
        self.max_modes_submitted = self.max_modes_submitted.max(modes_submitted);
        // Modes by descending raw confidence; stable, so equal confidences keep submission order.
        let mut order: Vec<usize> = (0..m.confidences.len()).collect();
        order.sort_by(|&a, &b| {
            m.confidences[b]
                .partial_cmp(&m.confidences[a])
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        for (st, sm) in stats.iter_mut().zip(&m.steps) {
            if let Some(v) = sm.min_ade {
                st.min_ade.add(v);
            }
            if let Some(v) = sm.min_fde {
                st.min_fde.add(v);
            }
            if let Some(v) = sm.miss {
                st.miss_rate.add(v);
            }
            st.overlap_rate.add(if sm.overlap { 1.0 } else { 0.0 });
            let Some(bucket) = m.trajectory_type.map(|t| t.map_bucket() as usize) else {
                continue;
            };
            let mut found = false;
            let mut taken = false;
            let (hard, soft) = (
                &mut st.map_buckets[bucket],
                &mut st.soft_map_buckets[bucket],
            );
            for &k in &order {
                let Some(matched) = sm.matches[k] else {
                    continue;
                };
                let confidence = m.confidences[k];
                hard.samples.push(PrSample {
                    confidence,
                    true_positive: matched && !found,
                });
                if !(matched && found) {
                    soft.samples.push(PrSample {
                        confidence,
                        true_positive: matched,
                    });
                }
                found |= matched;
                taken = true;
            }
            if taken {
                hard.num_ground_truth += 1;
                soft.num_ground_truth += 1;
            }
        }
    }

    /// Adds every group of one scenario.
    pub fn add_scenario(&mut self, gt: &GtScenario, prediction: &ScenarioPrediction) -> Result<()> {
        for group in &prediction.groups {
            let m = measure_group(&self.config, gt, group)?;
            self.add(&m, group.modes.len());
        }
        self.scenarios += 1;
        Ok(())
    }

    /// The accumulator as bytes (its config, counts and every match list), for sending partial
    /// results between processes; [`Self::from_bytes`] reads them back exactly.
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_stdvec(self).expect("an accumulator always serializes")
    }

    /// Reads [`Self::to_bytes`] output.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        postcard::from_bytes(bytes)
            .map_err(|e| MetricsError::invalid(format!("not a serialized WOMD accumulator: {e}")))
    }

    /// Whether `other` can be merged into this one (same config).
    pub fn can_merge(&self, other: &WomdAccumulator) -> bool {
        self.config == other.config
    }

    /// Merges another partial accumulator (same config) into this one.
    pub fn merge(&mut self, other: &WomdAccumulator) {
        for (t, steps) in &other.stats {
            let mine = self
                .stats
                .entry(*t)
                .or_insert_with(|| (0..steps.len()).map(|_| StepStats::new()).collect());
            for (a, b) in mine.iter_mut().zip(steps) {
                a.merge(b);
            }
        }
        for (t, n) in &other.objects_by_type {
            *self.objects_by_type.entry(*t).or_default() += n;
        }
        self.scenarios += other.scenarios;
        self.max_modes_submitted = self.max_modes_submitted.max(other.max_modes_submitted);
    }

    /// Final metrics of one type and step index; `None` if no object of that type was seen.
    pub fn breakdown(
        &self,
        object_type: ObjectType,
        step_index: usize,
    ) -> Option<BreakdownMetrics> {
        let st = self.stats.get(&object_type)?.get(step_index)?;
        let mut map_buckets = st.map_buckets.clone();
        let mut soft_buckets = st.soft_map_buckets.clone();
        Some(BreakdownMetrics {
            min_ade: st.min_ade.mean(),
            min_fde: st.min_fde.mean(),
            miss_rate: st.miss_rate.mean(),
            overlap_rate: st.overlap_rate.mean(),
            map: StepStats::mean_ap(&mut map_buckets),
            soft_map: StepStats::mean_ap(&mut soft_buckets),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::MeanAccumulator;

    /// The mean does not depend on the order of the values or on how they were split into
    /// merged parts (a plain running sum does: these values are chosen so that it would).
    #[test]
    fn the_mean_is_the_same_in_any_order_and_split() {
        let values: Vec<f64> = (0..1000)
            .map(|i| ((i * 7919) % 1013) as f64 * 0.1 + 1e-9 * i as f64)
            .chain([1e16, -1e16, 3.3])
            .collect();
        let whole = |vals: &[f64]| {
            let mut a = MeanAccumulator::default();
            vals.iter().for_each(|v| a.add(*v));
            a
        };
        let reference = whole(&values).mean();
        let mut reversed = values.clone();
        reversed.reverse();
        assert_eq!(whole(&reversed).mean().to_bits(), reference.to_bits());
        let naive_forward: f64 = values.iter().sum();
        let naive_backward: f64 = reversed.iter().sum();
        assert_ne!(
            naive_forward, naive_backward,
            "the values must expose order"
        );
        for parts in [2, 3, 7] {
            let mut merged = MeanAccumulator::default();
            for chunk in values.chunks(values.len().div_ceil(parts)).rev() {
                merged.merge(&whole(chunk));
            }
            assert_eq!(
                merged.mean().to_bits(),
                reference.to_bits(),
                "{parts} parts"
            );
        }
        assert_eq!(MeanAccumulator::default().mean(), 0.0);
        assert!(whole(&[1.0, f64::NAN]).mean().is_nan());
    }
}
