//! Counts over scenarios, as `redmotion inspect` reports them.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::scenario::Scenario;

/// Totals over one or more scenarios.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SceneSummary {
    pub scenarios: usize,
    pub tracks: usize,
    /// Tracks by WOMD object type name.
    pub tracks_by_type: BTreeMap<String, usize>,
    pub states: usize,
    pub valid_states: usize,
    pub map_features: usize,
    /// Map features by kind name.
    pub map_features_by_type: BTreeMap<String, usize>,
    pub map_points: usize,
    pub tracks_to_predict: usize,
    pub dynamic_map_steps: usize,
    pub scenario_ids: Vec<String>,
}

impl SceneSummary {
    /// Adds one scenario's counts.
    pub fn add(&mut self, s: &Scenario) {
        self.scenarios += 1;
        self.scenario_ids.push(s.id.clone());
        self.tracks += s.tracks.len();
        for t in &s.tracks {
            *self
                .tracks_by_type
                .entry(t.object_type.name().to_string())
                .or_default() += 1;
            self.states += t.states.len();
            self.valid_states += t.valid_count();
        }
        self.map_features += s.map_features.len();
        for f in &s.map_features {
            *self
                .map_features_by_type
                .entry(f.kind.feature_type().name().to_string())
                .or_default() += 1;
            self.map_points += f.kind.points().len();
        }
        self.tracks_to_predict += s.tracks_to_predict.len();
        self.dynamic_map_steps += s.dynamic_map_states.len();
    }

    /// Merges another summary into this one.
    pub fn merge(&mut self, other: &SceneSummary) {
        self.scenarios += other.scenarios;
        self.scenario_ids.extend(other.scenario_ids.iter().cloned());
        self.tracks += other.tracks;
        for (k, v) in &other.tracks_by_type {
            *self.tracks_by_type.entry(k.clone()).or_default() += v;
        }
        self.states += other.states;
        self.valid_states += other.valid_states;
        self.map_features += other.map_features;
        for (k, v) in &other.map_features_by_type {
            *self.map_features_by_type.entry(k.clone()).or_default() += v;
        }
        self.map_points += other.map_points;
        self.tracks_to_predict += other.tracks_to_predict;
        self.dynamic_map_steps += other.dynamic_map_steps;
    }

    /// Share of valid states, 0..1 (0 when there are none).
    pub fn valid_share(&self) -> f64 {
        if self.states == 0 {
            0.0
        } else {
            self.valid_states as f64 / self.states as f64
        }
    }
}
