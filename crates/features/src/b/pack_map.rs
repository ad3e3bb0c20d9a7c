//! Variant B stage 1, map part (README 3.3): map features -> HPTR polylines (type mapping,
//! `[::2]` thinning, crosswalk / speed-bump polygons, stop-sign re-typing) -> 20-node chunks.
//!
//! Coordinates here are world-frame: points float64 as in the protos, chunk nodes float32
//! (x, y, z) as the reference stores them before moving them into the scene frame.

use scene::{MapFeatureKind, MapPoint, RoadEdgeType, RoadLineType, Scenario};

use super::packed::N_PL_NODE;

/// HPTR polyline types.
pub mod pl_type {
    pub const FREEWAY: u8 = 0;
    pub const SURFACE_STREET: u8 = 1;
    pub const STOP_SIGN: u8 = 2;
    pub const BIKE_LANE: u8 = 3;
    pub const ROAD_EDGE_BOUNDARY: u8 = 4;
    pub const ROAD_EDGE_MEDIAN: u8 = 5;
    pub const BROKEN: u8 = 6;
    pub const SOLID_SINGLE: u8 = 7;
    pub const DOUBLE: u8 = 8;
    pub const SPEED_BUMP: u8 = 9;
    pub const CROSSWALK: u8 = 10;
}

/// One collected polyline before chunking.
#[derive(Debug, Clone, PartialEq)]
pub struct RawPolyline {
    pub id: i64,
    pub pl_type: u8,
    /// World points, float64 (x, y, z).
    pub points: Vec<[f64; 3]>,
}

fn xyz(p: &MapPoint) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn every_second(points: &[MapPoint]) -> Vec<[f64; 3]> {
    points.iter().step_by(2).map(xyz).collect()
}

/// Points a, a + u, a + 2u, ..., a + floor(L) u, then b (L = 3-D length, u = unit vector).
/// A zero-length edge gives [a, b] (the reference divides by zero and produces NaN).
fn interp_edge(a: [f64; 3], b: [f64; 3]) -> Vec<[f64; 3]> {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let mut out = Vec::new();
    if len > 0.0 {
        let u = [d[0] / len, d[1] / len, d[2] / len];
        for i in 0..=(len as usize) {
            let k = i as f64;
            out.push([a[0] + u[0] * k, a[1] + u[1] * k, a[2] + u[2] * k]);
        }
    } else {
        out.push(a);
    }
    out.push(b);
    out
}

/// The 4 polylines of a crosswalk / speed-bump polygon (README 3.3).
fn polygon_polylines(poly: &[MapPoint]) -> Vec<Vec<[f64; 3]>> {
    let n = poly.len();
    // np.linspace(0, n, 4, endpoint=False, dtype=int): floor(j * (n / 4)).
    let step = n as f64 / 4.0;
    let c: Vec<[f64; 3]> = (0..4)
        .map(|j| xyz(&poly[((j as f64 * step) as usize).min(n - 1)]))
        .collect();
    let d2 = |p: [f64; 3], q: [f64; 3]| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
    let (e1, e2) = if d2(c[0], c[1]) > d2(c[1], c[2]) {
        (interp_edge(c[0], c[1]), interp_edge(c[2], c[3]))
    } else {
        (interp_edge(c[0], c[3]), interp_edge(c[2], c[1]))
    };
    let rev = |v: &Vec<[f64; 3]>| v.iter().rev().copied().collect::<Vec<_>>();
    vec![e1.clone(), rev(&e1), e2.clone(), rev(&e2)]
}

fn line_type(t: RoadLineType) -> u8 {
    use RoadLineType::*;
    match t {
        BrokenSingleWhite | BrokenSingleYellow | BrokenDoubleYellow => pl_type::BROKEN,
        SolidSingleWhite | SolidSingleYellow => pl_type::SOLID_SINGLE,
        // Unknown (0) asserts in the reference; without the assert it falls in this bucket.
        Unknown | SolidDoubleWhite | SolidDoubleYellow | PassingDoubleYellow => pl_type::DOUBLE,
    }
}

/// Collects the polylines of a scene in proto order. `notes` receives one line per case
/// where the reference would crash (type-0 edges/lines, stop signs naming unknown lanes,
/// empty polygons).
pub fn collect_polylines(s: &Scenario, notes: &mut Vec<String>) -> Vec<RawPolyline> {
    let mut out: Vec<RawPolyline> = Vec::new();
    let mut stop_lanes: Vec<(i64, i64)> = Vec::new();
    for mf in &s.map_features {
        match &mf.kind {
            MapFeatureKind::Lane(l) => {
                use scene::LaneType::*;
                let t = match l.lane_type {
                    Freeway => pl_type::FREEWAY,
                    Undefined | SurfaceStreet => pl_type::SURFACE_STREET,
                    BikeLane => pl_type::BIKE_LANE,
                };
                out.push(RawPolyline {
                    id: mf.id,
                    pl_type: t,
                    points: every_second(&l.polyline),
                });
            }
            MapFeatureKind::StopSign(st) => {
                stop_lanes.extend(st.lanes.iter().map(|&lane| (mf.id, lane)));
            }
            MapFeatureKind::RoadEdge(e) => {
                let t = match e.edge_type {
                    RoadEdgeType::Boundary => pl_type::ROAD_EDGE_BOUNDARY,
                    RoadEdgeType::Median => pl_type::ROAD_EDGE_MEDIAN,
                    RoadEdgeType::Unknown => {
                        notes.push(format!(
                            "road edge {} has type UNKNOWN (reference: AssertionError); packed as ROAD_EDGE_BOUNDARY",
                            mf.id
                        ));
                        pl_type::ROAD_EDGE_BOUNDARY
                    }
                };
                out.push(RawPolyline {
                    id: mf.id,
                    pl_type: t,
                    points: every_second(&e.polyline),
                });
            }
            MapFeatureKind::RoadLine(l) => {
                if l.line_type == RoadLineType::Unknown {
                    notes.push(format!(
                        "road line {} has type UNKNOWN (reference: AssertionError); packed as DOUBLE",
                        mf.id
                    ));
                }
                out.push(RawPolyline {
                    id: mf.id,
                    pl_type: line_type(l.line_type),
                    points: every_second(&l.polyline),
                });
            }
            MapFeatureKind::Crosswalk(p) | MapFeatureKind::SpeedBump(p) => {
                let t = if matches!(mf.kind, MapFeatureKind::SpeedBump(_)) {
                    pl_type::SPEED_BUMP
                } else {
                    pl_type::CROSSWALK
                };
                if p.is_empty() {
                    notes.push(format!(
                        "polygon {} has no points (reference: IndexError); skipped",
                        mf.id
                    ));
                    continue;
                }
                for points in polygon_polylines(p) {
                    out.push(RawPolyline {
                        id: mf.id,
                        pl_type: t,
                        points,
                    });
                }
            }
            MapFeatureKind::DrivableArea(p) => {
                // AV2 only; the WOMD writer stores it as a closed road-edge boundary, and so
                // do we here.
                let mut closed = p.clone();
                if let Some(&first) = p.first() {
                    closed.push(first);
                }
                out.push(RawPolyline {
                    id: mf.id,
                    pl_type: pl_type::ROAD_EDGE_BOUNDARY,
                    points: every_second(&closed),
                });
            }
            MapFeatureKind::Driveway(_) => {}
        }
    }
    // Stop signs re-type their lanes. The reference looks only at features collected before
    // the sign and crashes otherwise; applying all signs after collection gives the same result
    // whenever the reference succeeds and also handles a sign placed before its lane.
    for (sign, lane) in stop_lanes {
        match out.iter_mut().find(|p| p.id == lane) {
            Some(p) => {
                if p.pl_type < pl_type::STOP_SIGN {
                    p.pl_type = pl_type::STOP_SIGN;
                }
            }
            None => notes.push(format!(
                "stop sign {sign} names lane {lane}, which is not in the map (reference: ValueError); ignored"
            )),
        }
    }
    out
}

/// One 20-node slot of the unfiltered map (world frame, float32).
#[derive(Debug, Clone, PartialEq)]
pub struct MapSlot {
    pub id: i64,
    pub pl_type: u8,
    pub valid: [bool; N_PL_NODE],
    pub pos: [[f32; 3]; N_PL_NODE],
    pub dir: [[f32; 3]; N_PL_NODE],
}

/// Splits every polyline into chunks of at most 20 segments (README 3.3 "Chunking").
pub fn chunk_polylines(polylines: &[RawPolyline]) -> Vec<MapSlot> {
    let mut out = Vec::new();
    for pl in polylines {
        let n = pl.points.len().saturating_sub(1);
        let m = n / N_PL_NODE + 1;
        let step = n as f64 / m as f64;
        let cuts: Vec<usize> = (0..m).map(|j| (j as f64 * step) as usize).collect();
        for (c, &start) in cuts.iter().enumerate() {
            let end = if c + 1 == m { n } else { cuts[c + 1] };
            let mut slot = MapSlot {
                id: pl.id,
                pl_type: pl.pl_type,
                valid: [false; N_PL_NODE],
                pos: [[0.0; 3]; N_PL_NODE],
                dir: [[0.0; 3]; N_PL_NODE],
            };
            for (k, s) in (start..end).enumerate() {
                let p = pl.points[s];
                let q = pl.points[s + 1];
                slot.valid[k] = true;
                slot.pos[k] = [p[0] as f32, p[1] as f32, p[2] as f32];
                slot.dir[k] = [
                    (q[0] - p[0]) as f32,
                    (q[1] - p[1]) as f32,
                    (q[2] - p[2]) as f32,
                ];
            }
            out.push(slot);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> RawPolyline {
        RawPolyline {
            id: 1,
            pl_type: 1,
            points: (0..n).map(|i| [i as f64, 0.0, 0.0]).collect(),
        }
    }

    fn lens(n_points: usize) -> Vec<usize> {
        chunk_polylines(&[line(n_points)])
            .iter()
            .map(|s| s.valid.iter().filter(|&&v| v).count())
            .collect()
    }

    #[test]
    fn chunk_sizes_follow_linspace() {
        assert_eq!(lens(20), vec![19]);
        assert_eq!(lens(21), vec![10, 10]);
        assert_eq!(lens(22), vec![10, 11]);
        assert_eq!(lens(41), vec![13, 13, 14]);
        assert_eq!(lens(1), vec![0]);
    }

    #[test]
    fn polygon_corners_and_edges() {
        let sq: Vec<MapPoint> = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (0.0, 1.0)]
            .iter()
            .map(|&(x, y)| MapPoint::new(x, y, 0.0))
            .collect();
        let pls = polygon_polylines(&sq);
        assert_eq!(pls.len(), 4);
        // |p1 - p0| = 3 > |p2 - p1| = 1: e1 = p0 -> p1 with points 0, 1, 2, 3 then p1 again.
        assert_eq!(pls[0].len(), 5);
        assert_eq!(pls[0][4], [3.0, 0.0, 0.0]);
        assert_eq!(pls[1][0], [3.0, 0.0, 0.0]);
        assert_eq!(pls[2][0], [3.0, 1.0, 0.0]);
    }
}
