//! The procedural road network: one signalised or all-way-stop intersection with three or four
//! multi-lane two-way arms (some curving away), crosswalks, bike lanes, parking strips,
//! driveways and speed bumps. It produces both the WOMD map features and the lane graph the
//! traffic simulation drives on.

use crate::config::SynthConfig;
use crate::geometry::{Polyline, Vec2, bezier_connector, wrap_angle};
use rand::Rng;
use scene::{
    BoundarySegment, LaneCenter, LaneNeighbor, LaneType, MapFeature, MapFeatureKind, MapPoint,
    RoadEdge, RoadEdgeType, RoadLine, RoadLineType, StopSign,
};
use std::f64::consts::{FRAC_PI_2, PI};

/// Polyline sampling of lanes, lines and edges (WOMD samples its map at about 0.5 m).
pub(crate) const SPACING: f64 = 0.5;
/// Station (distance from the arm start) of the stop line; the crosswalk lies before it.
pub(crate) const STOP_LINE_S: f64 = 5.0;
const CROSSWALK_NEAR_S: f64 = 0.6;
const CROSSWALK_FAR_S: f64 = 4.4;
const MPH: f64 = 0.44704;

/// The local-to-world transform: WOMD scenes sit kilometres from their city origin and on
/// sloping ground, so the synthetic ones do too.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub offset: Vec2,
    pub z0: f64,
    pub grad: Vec2,
}

impl Frame {
    pub fn ground_z(&self, p: Vec2) -> f64 {
        self.z0 + self.grad.dot(p)
    }

    pub fn map_point(&self, p: Vec2) -> MapPoint {
        MapPoint::new(p.x + self.offset.x, p.y + self.offset.y, self.ground_z(p))
    }
}

/// How the intersection is controlled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Control {
    Signalised,
    AllWayStop,
}

/// Movement through the intersection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Movement {
    Straight,
    Left,
    Right,
    UTurn,
}

/// What a lane of the graph is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LaneKind {
    /// Towards the intersection on `arm`; ends at the stop line.
    Approach { arm: usize },
    /// Away from the intersection on `arm`; starts after the crosswalk.
    Exit { arm: usize },
    /// Through the intersection from lane `from` to lane `to`.
    Connector {
        from: usize,
        to: usize,
        turn: Movement,
    },
}

/// One lane of the graph the simulation drives on (vehicle or bike lane).
#[derive(Debug, Clone)]
pub(crate) struct SimLane {
    pub id: i64,
    pub kind: LaneKind,
    pub bike: bool,
    pub polyline: Polyline,
    pub speed_limit: f64,
    pub successors: Vec<usize>,
    /// Same-direction neighbours (lane indices), same station sampling as this lane.
    pub left: Option<usize>,
    pub right: Option<usize>,
    /// Arc-length intervals of crosswalks on this lane: (crosswalk index, start, end).
    pub crosswalks: Vec<(usize, f64, f64)>,
    /// Arc-length intervals of speed bumps on this lane.
    pub bumps: Vec<(f64, f64)>,
    /// Connectors whose paths cross or merge with this one (connectors only).
    pub conflicts: Vec<usize>,
}

/// One arm of the intersection, described by its reference line (the road centre).
#[derive(Debug, Clone)]
pub(crate) struct Arm {
    pub angle: f64,
    /// 0 or 1: arms on the same axis are opposite each other and share signal phases.
    pub axis: usize,
    pub lanes: usize,
    pub lane_width: f64,
    pub median: f64,
    pub bike: bool,
    pub parking: bool,
    pub start_r: f64,
    pub length: f64,
    straight: f64,
    curvature: f64,
    pub approach: Vec<usize>,
    pub exit: Vec<usize>,
    pub bike_approach: Option<usize>,
    pub bike_exit: Option<usize>,
    /// Lateral offset of the outer edge of the outermost general lane.
    pub outer_lane_edge: f64,
    /// Lateral offset of the kerb (road edge boundary).
    pub edge: f64,
}

impl Arm {
    /// Point and direction (pointing away from the intersection) of the reference line at
    /// station `s`: straight for a while, then a constant-curvature arc.
    pub fn reference(&self, s: f64) -> (Vec2, f64) {
        let p0 = Vec2::from_angle(self.angle).scale(self.start_r);
        if s <= self.straight || self.curvature == 0.0 {
            return (p0.add(Vec2::from_angle(self.angle).scale(s)), self.angle);
        }
        let pb = p0.add(Vec2::from_angle(self.angle).scale(self.straight));
        let u = s - self.straight;
        let k = self.curvature;
        let (t0, t1) = (self.angle, self.angle + k * u);
        let p = Vec2::new(
            pb.x + (t1.sin() - t0.sin()) / k,
            pb.y - (t1.cos() - t0.cos()) / k,
        );
        (p, t1)
    }

    /// The point `d` metres to the left (positive) or right of the reference line at `s`.
    pub fn offset_point(&self, s: f64, d: f64) -> Vec2 {
        let (p, h) = self.reference(s);
        p.add(Vec2::from_angle(h).left().scale(d))
    }

    fn stations(&self, from: f64) -> Vec<f64> {
        let n = ((self.length - from) / SPACING).floor() as usize;
        (0..=n).map(|j| from + j as f64 * SPACING).collect()
    }

    /// Lateral offset of general lane `i` (0 = next to the centre) on the outgoing (negative)
    /// or incoming (positive) side.
    pub fn lane_offset(&self, i: usize, incoming: bool) -> f64 {
        let d = self.median / 2.0 + (i as f64 + 0.5) * self.lane_width;
        if incoming { d } else { -d }
    }

    fn bike_offset(&self, incoming: bool) -> f64 {
        let d = self.outer_lane_edge + 0.9;
        if incoming { d } else { -d }
    }
}

/// A crosswalk polygon with the arm it crosses.
#[derive(Debug, Clone)]
pub(crate) struct Crosswalk {
    pub arm: usize,
    pub polygon: Vec<Vec2>,
}

/// A driveway polygon (for parked cars) with its entry point and the direction into it.
#[derive(Debug, Clone)]
pub(crate) struct Driveway {
    pub center: Vec2,
    pub heading: f64,
}

/// The whole road network.
#[derive(Debug, Clone)]
pub(crate) struct RoadNetwork {
    pub frame: Frame,
    pub control: Control,
    pub arms: Vec<Arm>,
    pub lanes: Vec<SimLane>,
    pub crosswalks: Vec<Crosswalk>,
    pub driveways: Vec<Driveway>,
    /// The WOMD map features (lanes first).
    pub features: Vec<MapFeature>,
}

struct Ids(i64);

impl Ids {
    fn next(&mut self) -> i64 {
        self.0 += 1;
        self.0
    }
}

fn polygon_feature(frame: &Frame, pts: &[Vec2]) -> Vec<MapPoint> {
    pts.iter().map(|p| frame.map_point(*p)).collect()
}

fn line_points(frame: &Frame, pts: &[Vec2]) -> Vec<MapPoint> {
    pts.iter().map(|p| frame.map_point(*p)).collect()
}

fn boundary(npts: usize, id: i64, t: RoadLineType) -> BoundarySegment {
    BoundarySegment {
        lane_start_index: 0,
        lane_end_index: npts as i32 - 1,
        boundary_feature_id: id,
        boundary_type: t,
    }
}

/// Builds a random road network for one scenario.
pub(crate) fn build(cfg: &SynthConfig, rng: &mut impl Rng) -> RoadNetwork {
    let frame = Frame {
        offset: Vec2::new(
            rng.random_range(-1.0..=1.0) * cfg.coordinate_offset_m,
            rng.random_range(-1.0..=1.0) * cfg.coordinate_offset_m,
        ),
        z0: rng.random_range(-20.0..120.0),
        grad: Vec2::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02)),
    };
    let control = if rng.random_bool(cfg.signal_probability) {
        Control::Signalised
    } else {
        Control::AllWayStop
    };
    let speed_limit_mph = [25.0, 30.0, 35.0, 40.0][rng.random_range(0..4)];
    let w = cfg.lane_width_m;

    // Axis 0 = arms 0 and 2, axis 1 = arms 1 and 3; opposite arms share their cross-section so
    // that straight movements keep their lane.
    let mut axis_lanes = [0usize; 2];
    let mut axis_median = [0.0f64; 2];
    let mut axis_bike = [false; 2];
    for a in 0..2 {
        axis_lanes[a] = rng.random_range(1..=cfg.max_lanes_per_direction);
        axis_median[a] = if axis_lanes[a] >= 2 && rng.random_bool(0.4) {
            rng.random_range(1.5..3.0)
        } else {
            0.0
        };
        axis_bike[a] = rng.random_bool(cfg.bike_lane_probability);
    }
    let half_width = |a: usize| {
        axis_median[a] / 2.0 + axis_lanes[a] as f64 * w + if axis_bike[a] { 1.8 } else { 0.0 } + 2.4
    };
    let rotation = rng.random_range(-PI..PI);
    let missing = if rng.random_bool(cfg.t_junction_probability) {
        Some(rng.random_range(0..4usize))
    } else {
        None
    };
    let mut arms = Vec::new();
    for k in 0..4usize {
        if Some(k) == missing {
            continue;
        }
        let axis = k % 2;
        let lanes = axis_lanes[axis];
        let parking = !axis_bike[axis] && rng.random_bool(0.5);
        let outer_lane_edge = axis_median[axis] / 2.0 + lanes as f64 * w;
        let edge = outer_lane_edge
            + if axis_bike[axis] { 1.8 } else { 0.0 }
            + if parking { 2.4 } else { 0.0 };
        let curved = rng.random_bool(cfg.curved_arm_probability);
        arms.push(Arm {
            angle: wrap_angle(rotation + k as f64 * FRAC_PI_2 + rng.random_range(-0.1..0.1)),
            axis,
            lanes,
            lane_width: w,
            median: axis_median[axis],
            bike: axis_bike[axis],
            parking,
            start_r: half_width(1 - axis) + 3.0,
            length: cfg.arm_length_m * rng.random_range(0.9..1.1),
            straight: rng.random_range(20.0..45.0),
            curvature: if curved {
                rng.random_range(1.0 / 300.0..1.0 / 110.0)
                    * if rng.random_bool(0.5) { 1.0 } else { -1.0 }
            } else {
                0.0
            },
            approach: Vec::new(),
            exit: Vec::new(),
            bike_approach: None,
            bike_exit: None,
            outer_lane_edge,
            edge,
        });
    }

    let mut ids = Ids(rng.random_range(0..400));
    let mut lanes: Vec<SimLane> = Vec::new();
    let mut lane_centers: Vec<LaneCenter> = Vec::new();
    let mut others: Vec<MapFeature> = Vec::new();
    let speed = speed_limit_mph * MPH;

    for (ai, arm) in arms.clone().into_iter().enumerate() {
        let st = arm.stations(STOP_LINE_S);
        let npts = st.len();
        let along = |d: f64| -> Vec<Vec2> { st.iter().map(|&s| arm.offset_point(s, d)).collect() };

        // Road lines and edges first, so lanes can name them as boundaries.
        let mut line = |t: RoadLineType, d: f64, others: &mut Vec<MapFeature>| -> i64 {
            let id = ids.next();
            others.push(MapFeature {
                id,
                kind: MapFeatureKind::RoadLine(RoadLine {
                    line_type: t,
                    polyline: line_points(&frame, &along(d)),
                }),
            });
            id
        };
        let centre = if arm.median > 0.0 {
            None
        } else {
            let t = if arm.lanes == 1 && rng.random_bool(0.3) {
                [
                    RoadLineType::BrokenSingleYellow,
                    RoadLineType::PassingDoubleYellow,
                    RoadLineType::BrokenDoubleYellow,
                    RoadLineType::SolidSingleYellow,
                ][rng.random_range(0..4)]
            } else {
                RoadLineType::SolidDoubleYellow
            };
            Some((line(t, 0.0, &mut others), t))
        };
        let divider_type = if rng.random_bool(0.85) {
            RoadLineType::BrokenSingleWhite
        } else {
            RoadLineType::SolidDoubleWhite
        };
        // dividers[side][i] separates general lanes i and i+1 (side 0 outgoing, 1 incoming).
        let mut dividers = [Vec::new(), Vec::new()];
        for (side, incoming) in [(0usize, false), (1usize, true)] {
            for i in 0..arm.lanes.saturating_sub(1) {
                let d = arm.median / 2.0 + (i as f64 + 1.0) * w;
                dividers[side].push(line(
                    divider_type,
                    if incoming { d } else { -d },
                    &mut others,
                ));
            }
        }
        let mut outer_lines = [None, None];
        if arm.bike || arm.parking {
            for (side, sign) in [(0usize, -1.0), (1usize, 1.0)] {
                outer_lines[side] = Some(line(
                    RoadLineType::SolidSingleWhite,
                    sign * arm.outer_lane_edge,
                    &mut others,
                ));
            }
        }
        let all_st = arm.stations(0.0);
        let mut edges = [0i64; 2];
        for (side, sign) in [(0usize, -1.0), (1usize, 1.0)] {
            let id = ids.next();
            let pts: Vec<Vec2> = all_st
                .iter()
                .map(|&s| arm.offset_point(s, sign * arm.edge))
                .collect();
            others.push(MapFeature {
                id,
                kind: MapFeatureKind::RoadEdge(RoadEdge {
                    edge_type: RoadEdgeType::Boundary,
                    polyline: line_points(&frame, &pts),
                }),
            });
            edges[side] = id;
        }
        let median_id = if arm.median > 0.0 {
            let id = ids.next();
            let mut pts = along(arm.median / 2.0);
            let mut back = along(-arm.median / 2.0);
            back.reverse();
            pts.extend(back);
            pts.push(pts[0]);
            others.push(MapFeature {
                id,
                kind: MapFeatureKind::RoadEdge(RoadEdge {
                    edge_type: RoadEdgeType::Median,
                    polyline: line_points(&frame, &pts),
                }),
            });
            Some(id)
        } else {
            None
        };

        // General lanes: outgoing (exit) and incoming (approach), leftmost first.
        for incoming in [false, true] {
            let side = usize::from(incoming);
            let first = lanes.len();
            for i in 0..arm.lanes {
                let mut pts = along(arm.lane_offset(i, incoming));
                if incoming {
                    pts.reverse();
                }
                let id = ids.next();
                let (lb, lt) = if i == 0 {
                    match (centre, median_id) {
                        (Some((c, t)), _) => (c, t),
                        (None, Some(m)) => (m, RoadLineType::Unknown),
                        (None, None) => unreachable!("an arm has a centre line or a median"),
                    }
                } else {
                    (dividers[side][i - 1], divider_type)
                };
                let (rb, rt) = if i + 1 < arm.lanes {
                    (dividers[side][i], divider_type)
                } else if let Some(o) = outer_lines[side] {
                    (o, RoadLineType::SolidSingleWhite)
                } else {
                    (edges[side], RoadLineType::Unknown)
                };
                lanes.push(SimLane {
                    id,
                    kind: if incoming {
                        LaneKind::Approach { arm: ai }
                    } else {
                        LaneKind::Exit { arm: ai }
                    },
                    bike: false,
                    polyline: Polyline::new(pts.clone()),
                    speed_limit: speed,
                    successors: Vec::new(),
                    left: None,
                    right: None,
                    crosswalks: Vec::new(),
                    bumps: Vec::new(),
                    conflicts: Vec::new(),
                });
                lane_centers.push(LaneCenter {
                    speed_limit_mph,
                    lane_type: LaneType::SurfaceStreet,
                    interpolating: false,
                    polyline: line_points(&frame, &pts),
                    left_boundaries: vec![boundary(npts, lb, lt)],
                    right_boundaries: vec![boundary(npts, rb, rt)],
                    ..Default::default()
                });
                if incoming {
                    arms[ai].approach.push(first + i);
                } else {
                    arms[ai].exit.push(first + i);
                }
            }
            // Neighbours, as WOMD fills them: the whole lane alongside, with the line between.
            for i in 0..arm.lanes {
                let me = first + i;
                if i > 0 {
                    lanes[me].left = Some(me - 1);
                    let nb = LaneNeighbor {
                        feature_id: lanes[me - 1].id,
                        self_start_index: 0,
                        self_end_index: npts as i32 - 1,
                        neighbor_start_index: 0,
                        neighbor_end_index: npts as i32 - 1,
                        boundaries: vec![boundary(npts, dividers[side][i - 1], divider_type)],
                    };
                    lane_centers[me].left_neighbors.push(nb);
                }
                if i + 1 < arm.lanes {
                    lanes[me].right = Some(me + 1);
                    let nb = LaneNeighbor {
                        feature_id: lanes[me + 1].id,
                        self_start_index: 0,
                        self_end_index: npts as i32 - 1,
                        neighbor_start_index: 0,
                        neighbor_end_index: npts as i32 - 1,
                        boundaries: vec![boundary(npts, dividers[side][i], divider_type)],
                    };
                    lane_centers[me].right_neighbors.push(nb);
                }
            }
        }
        if arm.bike {
            for incoming in [false, true] {
                let side = usize::from(incoming);
                let mut pts = along(arm.bike_offset(incoming));
                if incoming {
                    pts.reverse();
                }
                let id = ids.next();
                let idx = lanes.len();
                lanes.push(SimLane {
                    id,
                    kind: if incoming {
                        LaneKind::Approach { arm: ai }
                    } else {
                        LaneKind::Exit { arm: ai }
                    },
                    bike: true,
                    polyline: Polyline::new(pts.clone()),
                    speed_limit: 15.0 * MPH,
                    successors: Vec::new(),
                    left: None,
                    right: None,
                    crosswalks: Vec::new(),
                    bumps: Vec::new(),
                    conflicts: Vec::new(),
                });
                lane_centers.push(LaneCenter {
                    speed_limit_mph: 15.0,
                    lane_type: LaneType::BikeLane,
                    interpolating: false,
                    polyline: line_points(&frame, &pts),
                    left_boundaries: outer_lines[side]
                        .map(|o| vec![boundary(npts, o, RoadLineType::SolidSingleWhite)])
                        .unwrap_or_default(),
                    right_boundaries: vec![boundary(npts, edges[side], RoadLineType::Unknown)],
                    ..Default::default()
                });
                if incoming {
                    arms[ai].bike_approach = Some(idx);
                } else {
                    arms[ai].bike_exit = Some(idx);
                }
            }
        }
    }

    // Connectors through the intersection.
    let narms = arms.len();
    let mut connect = |from: usize,
                       to: usize,
                       turn: Movement,
                       bike: bool,
                       lanes: &mut Vec<SimLane>,
                       centers: &mut Vec<LaneCenter>| {
        let a = &lanes[from].polyline;
        let b = &lanes[to].polyline;
        let p0 = *a.points.last().expect("lane has points");
        let h0 = a.heading_at(a.length());
        let p3 = b.points[0];
        let h3 = b.heading_at(0.0);
        let chord = p0.dist(p3);
        let handle = match turn {
            Movement::Straight => chord / 3.0,
            Movement::Left | Movement::Right => chord * 0.39,
            Movement::UTurn => 9.0,
        };
        let poly = bezier_connector(p0, h0, p3, h3, handle, SPACING);
        let id = ids.next();
        let idx = lanes.len();
        let limit = if bike { 15.0 * MPH } else { speed };
        centers.push(LaneCenter {
            speed_limit_mph: if bike { 15.0 } else { speed_limit_mph },
            lane_type: if bike {
                LaneType::BikeLane
            } else {
                LaneType::SurfaceStreet
            },
            interpolating: true,
            polyline: line_points(&frame, &poly.points),
            entry_lanes: vec![lanes[from].id],
            exit_lanes: vec![lanes[to].id],
            ..Default::default()
        });
        lanes.push(SimLane {
            id,
            kind: LaneKind::Connector { from, to, turn },
            bike,
            polyline: poly,
            speed_limit: limit,
            successors: vec![to],
            left: None,
            right: None,
            crosswalks: Vec::new(),
            bumps: Vec::new(),
            conflicts: Vec::new(),
        });
        lanes[from].successors.push(idx);
        centers[from].exit_lanes.push(id);
        centers[to].entry_lanes.push(id);
    };
    for a in 0..narms {
        for b in 0..narms {
            let rel = if a == b {
                PI
            } else {
                wrap_angle(arms[b].angle - (arms[a].angle + PI))
            };
            let turn = if a == b {
                Movement::UTurn
            } else if rel.abs() < PI / 4.0 {
                Movement::Straight
            } else if rel > 0.0 {
                Movement::Left
            } else {
                Movement::Right
            };
            let (na, nb) = (arms[a].lanes, arms[b].lanes);
            let (ap, ex) = (arms[a].approach.clone(), arms[b].exit.clone());
            match turn {
                Movement::Straight => {
                    for i in 0..na.min(nb) {
                        connect(ap[i], ex[i], turn, false, &mut lanes, &mut lane_centers);
                    }
                    if let (Some(x), Some(y)) = (arms[a].bike_approach, arms[b].bike_exit) {
                        connect(x, y, turn, true, &mut lanes, &mut lane_centers);
                    }
                }
                Movement::Right => {
                    connect(
                        ap[na - 1],
                        ex[nb - 1],
                        turn,
                        false,
                        &mut lanes,
                        &mut lane_centers,
                    );
                    if let (Some(x), Some(y)) = (arms[a].bike_approach, arms[b].bike_exit) {
                        connect(x, y, turn, true, &mut lanes, &mut lane_centers);
                    }
                }
                Movement::Left => connect(ap[0], ex[0], turn, false, &mut lanes, &mut lane_centers),
                Movement::UTurn => {
                    if (arms[a].median > 0.0 || na >= 2) && rng.random_bool(0.5) {
                        connect(ap[0], ex[0], turn, false, &mut lanes, &mut lane_centers);
                    }
                }
            }
        }
    }

    // Crosswalks across each arm, between the kerbs, before the stop line.
    let mut crosswalks = Vec::new();
    for (ai, arm) in arms.iter().enumerate() {
        if control == Control::AllWayStop && !rng.random_bool(0.7) {
            continue;
        }
        let e = arm.edge;
        let polygon = vec![
            arm.offset_point(CROSSWALK_NEAR_S, -e),
            arm.offset_point(CROSSWALK_FAR_S, -e),
            arm.offset_point(CROSSWALK_FAR_S, e),
            arm.offset_point(CROSSWALK_NEAR_S, e),
        ];
        others.push(MapFeature {
            id: ids.next(),
            kind: MapFeatureKind::Crosswalk(polygon_feature(&frame, &polygon)),
        });
        crosswalks.push(Crosswalk { arm: ai, polygon });
    }

    // Corner kerbs joining the road edges of neighbouring arms (counter-clockwise order).
    let mut order: Vec<usize> = (0..narms).collect();
    order.sort_by(|&i, &j| arms[i].angle.total_cmp(&arms[j].angle));
    for k in 0..narms {
        let (a, b) = (&arms[order[k]], &arms[order[(k + 1) % narms]]);
        let p0 = a.offset_point(0.0, a.edge);
        let h0 = a.angle + PI;
        let p3 = b.offset_point(0.0, -b.edge);
        let h3 = b.angle;
        let chord = p0.dist(p3);
        let poly = bezier_connector(p0, h0, p3, h3, chord * 0.3, SPACING);
        others.push(MapFeature {
            id: ids.next(),
            kind: MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: RoadEdgeType::Boundary,
                polyline: line_points(&frame, &poly.points),
            }),
        });
    }

    if control == Control::AllWayStop {
        for arm in &arms {
            let mut controlled: Vec<i64> = arm.approach.iter().map(|&l| lanes[l].id).collect();
            controlled.extend(arm.bike_approach.map(|l| lanes[l].id));
            let pos = arm.offset_point(STOP_LINE_S, arm.edge + 0.8);
            others.push(MapFeature {
                id: ids.next(),
                kind: MapFeatureKind::StopSign(StopSign {
                    lanes: controlled,
                    position: frame.map_point(pos),
                }),
            });
        }
    }

    // Speed bumps across a whole arm, mid-block.
    let mut bumps: Vec<Vec<Vec2>> = Vec::new();
    for arm in &arms {
        if rng.random_bool(0.25) {
            let s = rng.random_range(30.0..arm.length * 0.6);
            let e = arm.outer_lane_edge;
            let poly = vec![
                arm.offset_point(s, -e),
                arm.offset_point(s + 3.0, -e),
                arm.offset_point(s + 3.0, e),
                arm.offset_point(s, e),
            ];
            others.push(MapFeature {
                id: ids.next(),
                kind: MapFeatureKind::SpeedBump(polygon_feature(&frame, &poly)),
            });
            bumps.push(poly);
        }
    }

    // Driveways off the kerb, pointing away from the road.
    let mut driveways = Vec::new();
    let ndrive = rng.random_range(0..=3usize);
    for _ in 0..ndrive {
        let arm = &arms[rng.random_range(0..narms)];
        let s = rng.random_range(25.0..arm.length - 15.0);
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let (_, h) = arm.reference(s);
        let poly = vec![
            arm.offset_point(s - 2.5, sign * arm.edge),
            arm.offset_point(s - 2.5, sign * (arm.edge + 7.0)),
            arm.offset_point(s + 2.5, sign * (arm.edge + 7.0)),
            arm.offset_point(s + 2.5, sign * arm.edge),
        ];
        if driveways
            .iter()
            .any(|d: &Driveway| d.center.dist(arm.offset_point(s, sign * (arm.edge + 3.5))) < 8.0)
        {
            continue;
        }
        others.push(MapFeature {
            id: ids.next(),
            kind: MapFeatureKind::Driveway(polygon_feature(&frame, &poly)),
        });
        driveways.push(Driveway {
            center: arm.offset_point(s, sign * (arm.edge + 4.0)),
            heading: h + sign * FRAC_PI_2,
        });
    }

    // Where crosswalks and bumps lie along each lane (for yielding and slowing down).
    for lane in lanes.iter_mut() {
        for (ci, cw) in crosswalks.iter().enumerate() {
            if let Some((a, b)) = interval_inside(&lane.polyline, &cw.polygon) {
                lane.crosswalks.push((ci, a, b));
            }
        }
        for poly in &bumps {
            if let Some(iv) = interval_inside(&lane.polyline, poly) {
                lane.bumps.push(iv);
            }
        }
    }
    compute_conflicts(&mut lanes);

    let mut features: Vec<MapFeature> = lanes
        .iter()
        .zip(lane_centers)
        .map(|(l, c)| MapFeature {
            id: l.id,
            kind: MapFeatureKind::Lane(c),
        })
        .collect();
    features.extend(others);
    RoadNetwork {
        frame,
        control,
        arms,
        lanes,
        crosswalks,
        driveways,
        features,
    }
}

/// The arc-length interval of `line` inside the convex `polygon`, if any.
fn interval_inside(line: &Polyline, polygon: &[Vec2]) -> Option<(f64, f64)> {
    let mut closed = polygon.to_vec();
    closed.push(polygon[0]);
    let edge = Polyline::new(closed);
    let xs = line.crossings(&edge);
    if xs.is_empty() {
        return None;
    }
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if xs.len() == 1 {
        // The lane starts or ends inside the polygon.
        if crate::geometry::point_in_polygon(line.points[0], polygon) {
            (0.0, lo)
        } else {
            (lo, line.length())
        }
    } else {
        (lo, hi)
    };
    Some((lo, hi))
}

/// Connectors conflict when their paths cross or when they merge into the same lane; two
/// connectors leaving the same lane do not (the car-following model keeps them apart).
fn compute_conflicts(lanes: &mut [SimLane]) {
    let connectors: Vec<(usize, usize, usize, Polyline)> = lanes
        .iter()
        .enumerate()
        .filter_map(|(i, l)| match l.kind {
            LaneKind::Connector { from, to, .. } => Some((i, from, to, l.polyline.resampled(1.5))),
            _ => None,
        })
        .collect();
    for x in 0..connectors.len() {
        for y in x + 1..connectors.len() {
            let (i, fi, ti, pi) = &connectors[x];
            let (j, fj, tj, pj) = &connectors[y];
            if fi == fj {
                continue;
            }
            let conflict = ti == tj || !pi.crossings(pj).is_empty() || near_miss(pi, pj);
            if conflict {
                lanes[*i].conflicts.push(*j);
                lanes[*j].conflicts.push(*i);
            }
        }
    }
}

/// Paths that pass within a car width of each other conflict even without crossing.
fn near_miss(a: &Polyline, b: &Polyline) -> bool {
    a.points.iter().any(|p| {
        b.points.iter().any(|q| {
            let d = p.sub(*q);
            d.dot(d) < 2.2 * 2.2
        })
    })
}
