//! RViz output of the leader-assignment node, without DDS: a pure function
//! from a snapshot of what the leader knows (the clusters' slots and circles,
//! the current round's transmitters and listen plans, the latest fix of each
//! UAV) to a `visualization_msgs/MarkerArray` and a `geometry_msgs/PoseArray`.
//!
//! The array starts with a `DELETEALL`, and every marker after it has a stable
//! `(ns, id)`, so markers of UAVs or rounds that are gone vanish. Everything is
//! in the formation frame, at `z = 0` (the formation is planar):
//!
//! | ns | type | id | what |
//! |---|---|---|---|
//! | `slots` | `SPHERE_LIST` | cluster | every slot of the cluster |
//! | `circle` | `LINE_STRIP` | cluster | the ring's circle (circle clusters only) |
//! | `bearings` | `LINE_LIST` | cluster | transmitter to receiver, per listen plan |
//! | `transmitters` | `SPHERE` | UAV | the round's transmitters, larger and red |
//! | `fixes` | `SPHERE_LIST` | 0 | every fix heard |
//! | `fix_ellipses` | `LINE_STRIP` | UAV | the k-sigma ellipse of a fix's covariance |
//!
//! A fix whose position is not finite is left out; one whose covariance is not
//! a finite, symmetric, positive semi-definite 2x2 matrix is drawn without an
//! ellipse. Both are reported in [`VizOutput::skipped`], never a panic and
//! never a NaN in the output.

use crate::geometry::{Cluster, Shape, UavId};
use crate::wire::{
    ColorRGBA, Header, LeaderAssignment, Marker, MarkerArray, Point, Pose, PoseArray, PositionFix,
    Quaternion, Time, Vector3,
};
use std::collections::BTreeMap;
use std::f64::consts::PI;
use thiserror::Error;

/// Relative tolerance of the covariance checks (asymmetry, negative eigenvalue).
pub const COVARIANCE_TOLERANCE: f64 = 1e-9;

/// Sphere diameter of a slot, m.
pub const SLOT_SCALE_M: f64 = 3.0;
/// Sphere diameter of a transmitter, m (larger than a slot: highlighted).
pub const TRANSMITTER_SCALE_M: f64 = 6.0;
/// Sphere diameter of a fix, m.
pub const FIX_SCALE_M: f64 = 2.0;
/// Line width of the circle and the bearing lines, m.
pub const LINE_WIDTH_M: f64 = 0.5;
/// Line width of an ellipse, m.
pub const ELLIPSE_WIDTH_M: f64 = 0.2;
/// Points of the drawn circle.
pub const CIRCLE_POINTS: usize = 72;

const SLOT_COLOR: ColorRGBA = rgba(0.6, 0.6, 0.6, 1.0);
const CIRCLE_COLOR: ColorRGBA = rgba(0.9, 0.9, 0.9, 0.8);
const BEARING_COLOR: ColorRGBA = rgba(1.0, 0.85, 0.0, 0.8);
const TRANSMITTER_COLOR: ColorRGBA = rgba(1.0, 0.1, 0.1, 1.0);
const FIX_COLOR: ColorRGBA = rgba(0.1, 0.9, 0.2, 1.0);
const ELLIPSE_COLOR: ColorRGBA = rgba(0.0, 0.8, 1.0, 1.0);

const fn rgba(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

/// Why a covariance has no ellipse.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EllipseError {
    /// An entry is NaN or infinite.
    #[error("covariance[{index}] = {value}: not finite")]
    NonFinite {
        /// Row-major index.
        index: usize,
        /// The entry.
        value: f64,
    },
    /// The off-diagonal entries differ.
    #[error("covariance {covariance:?}: not symmetric")]
    Asymmetric {
        /// Row-major entries.
        covariance: [f64; 4],
    },
    /// An eigenvalue is negative.
    #[error("covariance {covariance:?}: eigenvalue {eigenvalue} < 0")]
    NotPositiveSemiDefinite {
        /// Row-major entries.
        covariance: [f64; 4],
        /// The smaller eigenvalue.
        eigenvalue: f64,
    },
    /// The sigma multiple is not a positive finite number.
    #[error("k_sigma = {0}: expected a finite number > 0")]
    BadSigma(f64),
}

/// Why a fix was drawn only in part, or not at all.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SkipReason {
    /// The position is not finite: the fix is left out.
    #[error("FY{uav:02}: position ({x}, {y}) is not finite, fix not drawn")]
    Position {
        /// The UAV.
        uav: UavId,
        /// x.
        x: f64,
        /// y.
        y: f64,
    },
    /// The covariance has no ellipse: the fix is drawn without one.
    #[error("FY{uav:02}: no ellipse: {error}")]
    Ellipse {
        /// The UAV.
        uav: UavId,
        /// Why.
        error: EllipseError,
    },
}

/// A k-sigma ellipse of a 2x2 covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Half the major axis, m: `k * sqrt(larger eigenvalue)`.
    pub semi_major_m: f64,
    /// Half the minor axis, m: `k * sqrt(smaller eigenvalue)`.
    pub semi_minor_m: f64,
    /// Direction of the major axis from +x, counter-clockwise, in `(-pi/2, pi/2]`.
    pub angle_rad: f64,
}

/// The `k_sigma` ellipse of the row-major covariance `c`: eigen decomposition
/// of the (checked) symmetric matrix. Negative eigenvalues within the tolerance
/// (rounding) count as zero.
pub fn covariance_ellipse(c: &[f64; 4], k_sigma: f64) -> Result<Ellipse, EllipseError> {
    if !(k_sigma.is_finite() && k_sigma > 0.0) {
        return Err(EllipseError::BadSigma(k_sigma));
    }
    if let Some((index, &value)) = c.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EllipseError::NonFinite { index, value });
    }
    let scale = c.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if (c[1] - c[2]).abs() > COVARIANCE_TOLERANCE * scale {
        return Err(EllipseError::Asymmetric { covariance: *c });
    }
    // In units of the largest entry: the sum of two entries near f64::MAX
    // overflowed, and the ellipse's points came out NaN.
    let unit = if scale > 0.0 { scale } else { 1.0 };
    let (a, b, d) = (c[0] / unit, 0.5 * (c[1] / unit + c[2] / unit), c[3] / unit);
    let mean = 0.5 * (a + d);
    let radius = (0.5 * (a - d)).hypot(b);
    let (major, minor) = (mean + radius, mean - radius);
    if minor < -COVARIANCE_TOLERANCE {
        return Err(EllipseError::NotPositiveSemiDefinite {
            covariance: *c,
            eigenvalue: minor * unit,
        });
    }
    let mut angle_rad = 0.5 * (2.0 * b).atan2(a - d);
    if angle_rad <= -PI / 2.0 {
        angle_rad += PI;
    }
    let sqrt_unit = unit.sqrt();
    Ok(Ellipse {
        semi_major_m: k_sigma * major.max(0.0).sqrt() * sqrt_unit,
        semi_minor_m: k_sigma * minor.max(0.0).sqrt() * sqrt_unit,
        angle_rad,
    })
}

/// `n` points of `e` about `centre` (z = 0), starting on the major axis, and
/// the first again at the end (a closed `LINE_STRIP` of `n + 1` points).
pub fn ellipse_points(centre: [f64; 2], e: &Ellipse, n: usize) -> Vec<Point> {
    let (s, c) = e.angle_rad.sin_cos();
    (0..=n)
        .map(|i| {
            let t = 2.0 * PI * (i % n.max(1)) as f64 / n.max(1) as f64;
            let (u, v) = (e.semi_major_m * t.cos(), e.semi_minor_m * t.sin());
            Point::new(centre[0] + c * u - s * v, centre[1] + s * u + c * v, 0.0)
        })
        .collect()
}

/// How the markers are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VizConfig {
    /// Ellipses at this many standard deviations.
    pub ellipse_k_sigma: f64,
    /// Points of an ellipse (the strip has one more, closing it).
    pub ellipse_points: usize,
}

impl Default for VizConfig {
    fn default() -> Self {
        Self {
            ellipse_k_sigma: 3.0,
            ellipse_points: 36,
        }
    }
}

/// What one cluster looks like now.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterView {
    /// The cluster's number (the marker id of its per-cluster markers).
    pub cluster_id: u16,
    /// Every slot, formation frame, m.
    pub slots: Vec<(UavId, [f64; 2])>,
    /// Centre and radius of the ring's circle, m (circle clusters only).
    pub circle: Option<([f64; 2], f64)>,
    /// The current round's transmitters at their believed positions, m.
    pub transmitters: Vec<(UavId, [f64; 2])>,
    /// Each receiver of the round and the transmitters it listens to.
    pub plans: Vec<(UavId, Vec<UavId>)>,
}

impl ClusterView {
    /// The cluster's slots and circle, and (if any) the round of `assignment`.
    pub fn new(cluster: &Cluster, assignment: Option<&LeaderAssignment>) -> Self {
        let slots = cluster
            .members()
            .map(|s| (s.id, [s.position_m.x, s.position_m.y]))
            .collect();
        let circle = match cluster.shape {
            Shape::Circle { radius_m } => Some((
                [cluster.centre.position_m.x, cluster.centre.position_m.y],
                radius_m,
            )),
            _ => None,
        };
        let (transmitters, plans) = match assignment {
            Some(a) => (
                a.transmitter_ids
                    .iter()
                    .zip(&a.transmitter_positions)
                    .map(|(&id, p)| (id, [p.x, p.y]))
                    .collect(),
                a.plans
                    .iter()
                    .map(|p| (p.receiver_id, p.transmitter_ids.clone()))
                    .collect(),
            ),
            None => (Vec::new(), Vec::new()),
        };
        Self {
            cluster_id: cluster.cluster_id,
            slots,
            circle,
            transmitters,
            plans,
        }
    }
}

/// The latest fix of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixView {
    /// The UAV.
    pub uav_id: UavId,
    /// Formation frame, m.
    pub position_m: [f64; 2],
    /// Row-major 2x2, m^2.
    pub covariance: [f64; 4],
    /// Rad (NaN: unknown).
    pub heading_rad: f64,
}

impl From<&PositionFix> for FixView {
    fn from(f: &PositionFix) -> Self {
        Self {
            uav_id: f.uav_id,
            position_m: [f.position.x, f.position.y],
            covariance: f.covariance,
            heading_rad: f.heading,
        }
    }
}

/// Everything the markers show.
#[derive(Debug, Clone, PartialEq)]
pub struct VizSnapshot {
    /// Frame of every marker.
    pub frame_id: String,
    /// Stamp of every marker.
    pub stamp: Time,
    /// Every cluster.
    pub clusters: Vec<ClusterView>,
    /// The latest fix per UAV.
    pub fixes: BTreeMap<UavId, FixView>,
}

/// The markers, and what could not be drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct VizOutput {
    /// `DELETEALL`, then every marker.
    pub markers: MarkerArray,
    /// Fixes drawn without an ellipse or not at all, and why.
    pub skipped: Vec<SkipReason>,
}

fn finite(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

fn point(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1], 0.0)
}

/// The rotation by `yaw_rad` about z; identity when `yaw_rad` is not finite.
pub fn yaw_quaternion(yaw_rad: f64) -> Quaternion {
    if !yaw_rad.is_finite() {
        return Quaternion::default();
    }
    let (s, c) = (0.5 * yaw_rad).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// The markers of `snapshot`.
pub fn build_markers(snapshot: &VizSnapshot, config: &VizConfig) -> VizOutput {
    let header = Header::new(snapshot.stamp, snapshot.frame_id.clone());
    let marker = |ns: &str, id: i32, kind: i32, scale: f64, color: ColorRGBA| Marker {
        header: header.clone(),
        ns: ns.to_owned(),
        id,
        r#type: kind,
        action: Marker::ADD,
        scale: Vector3::new(scale, scale, scale),
        color,
        ..Marker::default()
    };
    let mut markers = vec![Marker {
        header: header.clone(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];
    let mut skipped = Vec::new();
    let fix_position = |id: UavId| {
        snapshot
            .fixes
            .get(&id)
            .map(|f| f.position_m)
            .filter(|p| finite(*p))
    };
    for c in &snapshot.clusters {
        let id = i32::from(c.cluster_id);
        let mut slots = marker("slots", id, Marker::SPHERE_LIST, SLOT_SCALE_M, SLOT_COLOR);
        slots.points = c
            .slots
            .iter()
            .filter(|(_, p)| finite(*p))
            .map(|(_, p)| point(*p))
            .collect();
        markers.push(slots);
        if let Some((centre, radius_m)) = c.circle.filter(|(c, r)| finite(*c) && r.is_finite()) {
            let mut circle = marker("circle", id, Marker::LINE_STRIP, LINE_WIDTH_M, CIRCLE_COLOR);
            let round = Ellipse {
                semi_major_m: radius_m,
                semi_minor_m: radius_m,
                angle_rad: 0.0,
            };
            circle.points = ellipse_points(centre, &round, CIRCLE_POINTS);
            markers.push(circle);
        }
        let slot_of = |uav: UavId| c.slots.iter().find(|(s, _)| *s == uav).map(|(_, p)| *p);
        let transmitter_at = |uav: UavId| {
            c.transmitters
                .iter()
                .find(|(t, _)| *t == uav)
                .map(|(_, p)| *p)
                .filter(|p| finite(*p))
        };
        let mut bearings = marker(
            "bearings",
            id,
            Marker::LINE_LIST,
            LINE_WIDTH_M,
            BEARING_COLOR,
        );
        for (receiver, heard) in &c.plans {
            let Some(at) = fix_position(*receiver).or_else(|| slot_of(*receiver)) else {
                continue;
            };
            if !finite(at) {
                continue;
            }
            for t in heard {
                if let Some(from) = transmitter_at(*t) {
                    bearings.points.push(point(from));
                    bearings.points.push(point(at));
                }
            }
        }
        markers.push(bearings);
        for (uav, p) in c.transmitters.iter().filter(|(_, p)| finite(*p)) {
            let mut m = marker(
                "transmitters",
                i32::from(*uav),
                Marker::SPHERE,
                TRANSMITTER_SCALE_M,
                TRANSMITTER_COLOR,
            );
            m.pose = Pose {
                position: point(*p),
                ..Pose::default()
            };
            markers.push(m);
        }
    }
    let mut fixes = marker("fixes", 0, Marker::SPHERE_LIST, FIX_SCALE_M, FIX_COLOR);
    for f in snapshot.fixes.values() {
        if !finite(f.position_m) {
            skipped.push(SkipReason::Position {
                uav: f.uav_id,
                x: f.position_m[0],
                y: f.position_m[1],
            });
            continue;
        }
        fixes.points.push(point(f.position_m));
        match covariance_ellipse(&f.covariance, config.ellipse_k_sigma) {
            Ok(e) => {
                let mut m = marker(
                    "fix_ellipses",
                    i32::from(f.uav_id),
                    Marker::LINE_STRIP,
                    ELLIPSE_WIDTH_M,
                    ELLIPSE_COLOR,
                );
                m.points = ellipse_points(f.position_m, &e, config.ellipse_points);
                markers.push(m);
            }
            Err(error) => skipped.push(SkipReason::Ellipse {
                uav: f.uav_id,
                error,
            }),
        }
    }
    markers.push(fixes);
    VizOutput {
        markers: MarkerArray { markers },
        skipped,
    }
}

/// The fixes as poses: position, and the fix's heading as yaw (identity when
/// the heading is unknown). Fixes without a finite position are left out.
pub fn build_fix_poses(snapshot: &VizSnapshot) -> PoseArray {
    PoseArray {
        header: Header::new(snapshot.stamp, snapshot.frame_id.clone()),
        poses: snapshot
            .fixes
            .values()
            .filter(|f| finite(f.position_m))
            .map(|f| Pose {
                position: point(f.position_m),
                orientation: yaw_quaternion(f.heading_rad),
            })
            .collect(),
    }
}
