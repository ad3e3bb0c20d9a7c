//! The WOMD evaluation result: the 9 leaderboard breakdowns (vehicle, pedestrian, cyclist × the
//! measurement steps), their mean, JSON in the fixture schema and a leaderboard-style table.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use scene::ObjectType;
use serde_json::{Value, json};

use crate::womd::{BreakdownMetrics, WomdAccumulator};

/// One (object type, measurement step) row.
#[derive(Debug, Clone, PartialEq)]
pub struct Breakdown {
    /// `TYPE_VEHICLE_5` etc. (the official breakdown name).
    pub name: String,
    pub object_type: ObjectType,
    pub measurement_step: usize,
    /// Seconds after the current step.
    pub seconds: f64,
    /// `None` when no object of that type was predicted (the op reports -1).
    pub metrics: Option<BreakdownMetrics>,
}

/// Counts that describe what was evaluated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WomdCounts {
    pub scenarios: usize,
    pub predicted_objects: usize,
    pub objects_by_type: BTreeMap<String, usize>,
    /// Most trajectories submitted for one object (only `max_predictions` of them count).
    pub max_trajectories_per_object: usize,
}

/// The result of a WOMD evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct WomdReport {
    /// The 9 leaderboard breakdowns in the op's output order.
    pub breakdowns: Vec<Breakdown>,
    /// Predicted objects of type OTHER/UNSET, evaluated in their own buckets; not in the mean.
    pub other_breakdowns: Vec<Breakdown>,
    /// Plain mean over the breakdowns that are not `None`.
    pub mean: BreakdownMetrics,
    pub n_breakdowns_averaged: usize,
    pub counts: WomdCounts,
}

/// The official type names used in breakdown names.
pub fn object_type_name(t: ObjectType) -> &'static str {
    match t {
        ObjectType::Unset => "TYPE_UNSET",
        ObjectType::Vehicle => "TYPE_VEHICLE",
        ObjectType::Pedestrian => "TYPE_PEDESTRIAN",
        ObjectType::Cyclist => "TYPE_CYCLIST",
        ObjectType::Other => "TYPE_OTHER",
    }
}

fn metrics_json(m: Option<&BreakdownMetrics>) -> Value {
    let m = m.copied().unwrap_or(BreakdownMetrics {
        min_ade: -1.0,
        min_fde: -1.0,
        miss_rate: -1.0,
        overlap_rate: -1.0,
        map: -1.0,
        soft_map: -1.0,
    });
    json!({
        "min_ade": m.min_ade,
        "min_fde": m.min_fde,
        "miss_rate": m.miss_rate,
        "overlap_rate": m.overlap_rate,
        "map": m.map,
        "soft_map": m.soft_map,
    })
}

impl WomdReport {
    /// Builds the report from an accumulator.
    pub fn from_accumulator(acc: &WomdAccumulator) -> Self {
        let rows = |types: &[ObjectType]| -> Vec<Breakdown> {
            types
                .iter()
                .flat_map(|&t| {
                    acc.config
                        .step_configurations
                        .iter()
                        .enumerate()
                        .map(move |(i, s)| Breakdown {
                            name: format!("{}_{}", object_type_name(t), s.measurement_step),
                            object_type: t,
                            measurement_step: s.measurement_step,
                            seconds: acc.config.seconds_of(s.measurement_step),
                            metrics: acc.breakdown(t, i),
                        })
                })
                .collect()
        };
        let breakdowns = rows(&[
            ObjectType::Vehicle,
            ObjectType::Pedestrian,
            ObjectType::Cyclist,
        ]);
        let other_breakdowns: Vec<Breakdown> = rows(&[ObjectType::Other, ObjectType::Unset])
            .into_iter()
            .filter(|b| b.metrics.is_some())
            .collect();
        let present: Vec<&BreakdownMetrics> = breakdowns
            .iter()
            .filter_map(|b| b.metrics.as_ref())
            .collect();
        let n = present.len();
        let avg = |f: fn(&BreakdownMetrics) -> f64| {
            if n == 0 {
                0.0
            } else {
                present.iter().map(|m| f(m)).sum::<f64>() / n as f64
            }
        };
        let mean = BreakdownMetrics {
            min_ade: avg(|m| m.min_ade),
            min_fde: avg(|m| m.min_fde),
            miss_rate: avg(|m| m.miss_rate),
            overlap_rate: avg(|m| m.overlap_rate),
            map: avg(|m| m.map),
            soft_map: avg(|m| m.soft_map),
        };
        let counts = WomdCounts {
            scenarios: acc.scenarios,
            predicted_objects: acc.objects_by_type.values().sum(),
            objects_by_type: acc
                .objects_by_type
                .iter()
                .map(|(t, n)| (object_type_name(*t).to_string(), *n))
                .collect(),
            max_trajectories_per_object: acc.max_modes_submitted,
        };
        Self {
            breakdowns,
            other_breakdowns,
            mean,
            n_breakdowns_averaged: n,
            counts,
        }
    }

    /// The breakdown with the given official name.
    pub fn breakdown(&self, name: &str) -> Option<&Breakdown> {
        self.breakdowns.iter().find(|b| b.name == name)
    }

    /// JSON in the fixture schema: `breakdown_names`, `breakdowns.<NAME>.{min_ade, min_fde,
    /// miss_rate, overlap_rate, map, soft_map}` (-1 for a type without objects), `mean` (with
    /// `n_breakdowns_averaged`), `counts` and `other_breakdowns`.
    pub fn to_json(&self) -> Value {
        let names: Vec<&str> = self.breakdowns.iter().map(|b| b.name.as_str()).collect();
        let breakdowns: serde_json::Map<String, Value> = self
            .breakdowns
            .iter()
            .map(|b| (b.name.clone(), metrics_json(b.metrics.as_ref())))
            .collect();
        let others: serde_json::Map<String, Value> = self
            .other_breakdowns
            .iter()
            .map(|b| (b.name.clone(), metrics_json(b.metrics.as_ref())))
            .collect();
        let mut mean = metrics_json(Some(&self.mean));
        mean["n_breakdowns_averaged"] = json!(self.n_breakdowns_averaged);
        json!({
            "breakdown_names": names,
            "breakdowns": breakdowns,
            "mean": mean,
            "other_breakdowns": others,
            "counts": {
                "scenarios": self.counts.scenarios,
                "predicted_objects": self.counts.predicted_objects,
                "objects_by_type": self.counts.objects_by_type,
                "max_trajectories_per_object": self.counts.max_trajectories_per_object,
            },
        })
    }

    /// A leaderboard-style text table: one row per breakdown, then the mean.
    pub fn to_table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:<22} {:>8} {:>8} {:>9} {:>9} {:>8} {:>9}",
            "breakdown", "minADE", "minFDE", "MissRate", "Overlap", "mAP", "Soft mAP"
        );
        let row = |out: &mut String, name: &str, m: Option<&BreakdownMetrics>| {
            let _ = match m {
                Some(m) => writeln!(
                    out,
                    "{:<22} {:>8.4} {:>8.4} {:>9.4} {:>9.4} {:>8.4} {:>9.4}",
                    name, m.min_ade, m.min_fde, m.miss_rate, m.overlap_rate, m.map, m.soft_map
                ),
                None => writeln!(out, "{name:<22} {:>8}", "(no objects)"),
            };
        };
        for b in self.breakdowns.iter().chain(&self.other_breakdowns) {
            row(&mut out, &b.name, b.metrics.as_ref());
        }
        let _ = writeln!(out, "{}", "-".repeat(80));
        row(
            &mut out,
            &format!("MEAN ({} breakdowns)", self.n_breakdowns_averaged),
            Some(&self.mean),
        );
        let _ = writeln!(
            out,
            "{} scenarios, {} predicted objects",
            self.counts.scenarios, self.counts.predicted_objects
        );
        out
    }
}
