//! The knobs of the synthetic world. Defaults give WOMD-like scenes: one 3- or 4-arm
//! intersection with multi-lane two-way arms, 91 steps at 10 Hz, up to 8 targets.

use serde::{Deserialize, Serialize};

/// Configuration of [`crate::generate_scenario`]. Every field has a default, so a config file
/// may name only the fields it changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Length of each intersection arm, metres.
    pub arm_length_m: f64,
    /// Lane width, metres.
    pub lane_width_m: f64,
    /// Most lanes per direction on an arm (at least 1).
    pub max_lanes_per_direction: usize,
    /// Probability that the intersection is signalised (otherwise all-way stop).
    pub signal_probability: f64,
    /// Probability that the intersection has only three arms (a T junction).
    pub t_junction_probability: f64,
    /// Probability that an arm curves away from the intersection.
    pub curved_arm_probability: f64,
    /// Probability that an arm pair carries bike lanes.
    pub bike_lane_probability: f64,
    /// Vehicles per kilometre of incoming lane at the start of the scene.
    pub vehicle_density_per_km: f64,
    /// Rate at which new vehicles enter at the far end of each incoming lane, per minute.
    pub vehicle_inflow_per_lane_per_min: f64,
    /// Pedestrians per scene (inclusive range).
    pub pedestrians: (usize, usize),
    /// Cyclists per scene on bike lanes (inclusive range), when there are bike lanes.
    pub cyclists: (usize, usize),
    /// Parked vehicles per scene (inclusive range).
    pub parked_vehicles: (usize, usize),
    /// Probability that a moving vehicle changes lane during the scene, where it can.
    pub lane_change_probability: f64,
    /// Probability that a vehicle on an outgoing arm pulls over and parks.
    pub pull_over_probability: f64,
    /// Objects farther than this from the self-driving car are not perceived, metres.
    pub sensor_range_m: f64,
    /// Probability that a perceived track has a short gap of invalid states.
    pub validity_gap_probability: f64,
    /// Standard deviation of the heading noise of vehicles, radians (pedestrians get 8×).
    pub heading_noise_rad: f64,
    /// Standard deviation of the position noise, metres.
    pub position_noise_m: f64,
    /// Most tracks to predict (WOMD: 8).
    pub max_tracks_to_predict: usize,
    /// The map is moved by up to this many metres in x and y, like WOMD's city frames.
    pub coordinate_offset_m: f64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            arm_length_m: 140.0,
            lane_width_m: 3.6,
            max_lanes_per_direction: 3,
            signal_probability: 0.6,
            t_junction_probability: 0.25,
            curved_arm_probability: 0.4,
            bike_lane_probability: 0.5,
            vehicle_density_per_km: 45.0,
            vehicle_inflow_per_lane_per_min: 5.0,
            pedestrians: (2, 10),
            cyclists: (1, 3),
            parked_vehicles: (1, 5),
            lane_change_probability: 0.2,
            pull_over_probability: 0.08,
            sensor_range_m: 95.0,
            validity_gap_probability: 0.15,
            heading_noise_rad: 0.01,
            position_noise_m: 0.02,
            max_tracks_to_predict: 8,
            coordinate_offset_m: 6000.0,
        }
    }
}

impl SynthConfig {
    /// Checks the ranges the generator relies on; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("arm_length_m", self.arm_length_m),
            ("lane_width_m", self.lane_width_m),
            ("sensor_range_m", self.sensor_range_m),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        if self.arm_length_m < 60.0 {
            return Err(format!(
                "arm_length_m must be at least 60 m (room for queues and turns), got {}",
                self.arm_length_m
            ));
        }
        let probabilities = [
            ("signal_probability", self.signal_probability),
            ("t_junction_probability", self.t_junction_probability),
            ("curved_arm_probability", self.curved_arm_probability),
            ("bike_lane_probability", self.bike_lane_probability),
            ("lane_change_probability", self.lane_change_probability),
            ("pull_over_probability", self.pull_over_probability),
            ("validity_gap_probability", self.validity_gap_probability),
        ];
        for (name, p) in probabilities {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("{name} must lie in [0, 1], got {p}"));
            }
        }
        let non_negative = [
            ("vehicle_density_per_km", self.vehicle_density_per_km),
            (
                "vehicle_inflow_per_lane_per_min",
                self.vehicle_inflow_per_lane_per_min,
            ),
            ("heading_noise_rad", self.heading_noise_rad),
            ("position_noise_m", self.position_noise_m),
            ("coordinate_offset_m", self.coordinate_offset_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be a non-negative number, got {v}"));
            }
        }
        if self.max_lanes_per_direction == 0 || self.max_lanes_per_direction > 4 {
            return Err(format!(
                "max_lanes_per_direction must lie in 1..=4, got {}",
                self.max_lanes_per_direction
            ));
        }
        for (name, (lo, hi)) in [
            ("pedestrians", self.pedestrians),
            ("cyclists", self.cyclists),
            ("parked_vehicles", self.parked_vehicles),
        ] {
            if lo > hi {
                return Err(format!("{name} range is empty: ({lo}, {hi})"));
            }
        }
        Ok(())
    }
}
