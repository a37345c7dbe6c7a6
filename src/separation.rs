//! Minimum separation between the planned trajectories of a cluster's UAVs.
//!
//! Each trajectory node publishes its plan as a `nav_msgs/Path` (poses stamped
//! with the time the UAV is planned to be there). A node checks every new plan
//! of its own against the latest paths of the other members of its cluster:
//! the closest approach over the time both are in the air, each UAV holding
//! its last planned position after its path ends.
//!
//! The own plan is sampled every [`CHECK_STEP_S`] while it flies (or coarser,
//! so that a check takes at most [`MAX_CHECK_STEPS`] steps, besides the
//! splits below), and at each of the peer's poses in that time; between samples both UAVs are taken to
//! move in straight lines and the closest approach on each interval is
//! solved exactly, so a crossing between two samples is not missed. A peer's path is interpolated linearly between its poses; after
//! the own plan ends, each of the peer's pose intervals is checked exactly.

use crate::wire::Path;
use crate::UavId;
use thiserror::Error;

/// Sampling step of the own plan, seconds.
pub const CHECK_STEP_S: f64 = 0.02;
/// Most steps one check takes (a longer plan is checked with a coarser step).
pub const MAX_CHECK_STEPS: usize = 20_000;
/// Most poses accepted in a peer's path.
pub const MAX_PATH_POSES: usize = 100_000;

/// Why a peer's path cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PathError {
    /// No poses.
    #[error("path of FY{uav:02} has no poses")]
    Empty {
        /// The peer.
        uav: UavId,
    },
    /// More poses than [`MAX_PATH_POSES`].
    #[error("path of FY{uav:02} has {count} poses, more than the maximum {max}")]
    TooLong {
        /// The peer.
        uav: UavId,
        /// Poses sent.
        count: usize,
        /// The maximum.
        max: usize,
    },
    /// A stamp's `nanosec` is not below 1e9 (read as up to 4.3 s more).
    #[error("path of FY{uav:02}: {field}: {why}")]
    BadStamp {
        /// The peer.
        uav: UavId,
        /// Which stamp (`header.stamp` or `poses[i].header.stamp`).
        field: String,
        /// Why.
        why: String,
    },
    /// A pose's time is not after the one before it.
    #[error("path of FY{uav:02}: poses[{index}] at {t_s} s is not after the pose before it")]
    NotIncreasing {
        /// The peer.
        uav: UavId,
        /// The pose.
        index: usize,
        /// Its time, seconds.
        t_s: f64,
    },
    /// A pose's position is not finite.
    #[error("path of FY{uav:02}: poses[{index}] position ({x}, {y}) is not finite")]
    NonFinite {
        /// The peer.
        uav: UavId,
        /// The pose.
        index: usize,
        /// x, m.
        x: f64,
        /// y, m.
        y: f64,
    },
    /// The path is in another frame than this node's plans.
    #[error("path of FY{uav:02} is in frame '{got}', this node plans in '{expected}'")]
    FrameMismatch {
        /// The peer.
        uav: UavId,
        /// This node's frame.
        expected: String,
        /// The path's.
        got: String,
    },
}

/// A peer's planned path: where it plans to be when, in the formation frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerPath {
    /// The peer.
    pub uav_id: UavId,
    /// When the peer planned it (the path's header stamp), seconds.
    pub planned_at_s: f64,
    /// Pose times, seconds, strictly increasing.
    pub times_s: Vec<f64>,
    /// Positions at those times, m.
    pub positions_m: Vec<[f64; 2]>,
}

impl PeerPath {
    /// A member that never flies (an anchor, at its slot by definition):
    /// held at `position_m` at all times, and planned before any plan, so
    /// that a plan conflicting with it gives way.
    pub fn stationary(uav_id: UavId, position_m: [f64; 2]) -> Self {
        Self {
            uav_id,
            planned_at_s: f64::NEG_INFINITY,
            times_s: vec![0.0],
            positions_m: vec![position_m],
        }
    }

    /// Checks a received path and converts its positions with `to_formation`
    /// (time, world position) -> formation position; `frame_id` is the frame
    /// this node's own paths are in.
    pub fn from_path(
        uav_id: UavId,
        path: &Path,
        frame_id: &str,
        to_formation: impl Fn(f64, [f64; 2]) -> [f64; 2],
    ) -> Result<Self, PathError> {
        if path.header.frame_id != frame_id {
            return Err(PathError::FrameMismatch {
                uav: uav_id,
                expected: frame_id.to_owned(),
                got: path.header.frame_id.clone(),
            });
        }
        path.header.validate().map_err(|e| PathError::BadStamp {
            uav: uav_id,
            field: "header".into(),
            why: e.to_string(),
        })?;
        let count = path.poses.len();
        if count == 0 {
            return Err(PathError::Empty { uav: uav_id });
        }
        if count > MAX_PATH_POSES {
            return Err(PathError::TooLong {
                uav: uav_id,
                count,
                max: MAX_PATH_POSES,
            });
        }
        let mut times_s = Vec::with_capacity(count);
        let mut positions_m = Vec::with_capacity(count);
        for (index, pose) in path.poses.iter().enumerate() {
            pose.header.validate().map_err(|e| PathError::BadStamp {
                uav: uav_id,
                field: format!("poses[{index}].header"),
                why: e.to_string(),
            })?;
            let t_s = pose.header.stamp.as_secs_f64();
            if !t_s.is_finite() || times_s.last().is_some_and(|&before| t_s <= before) {
                return Err(PathError::NotIncreasing {
                    uav: uav_id,
                    index,
                    t_s,
                });
            }
            let (x, y) = (pose.pose.position.x, pose.pose.position.y);
            if !(x.is_finite() && y.is_finite()) {
                return Err(PathError::NonFinite {
                    uav: uav_id,
                    index,
                    x,
                    y,
                });
            }
            times_s.push(t_s);
            positions_m.push(to_formation(t_s, [x, y]));
        }
        Ok(Self {
            uav_id,
            planned_at_s: path.header.stamp.as_secs_f64(),
            times_s,
            positions_m,
        })
    }

    /// The last pose's time, seconds.
    pub fn end_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(f64::NEG_INFINITY)
    }

    /// Where the peer plans to be at `t_s`: interpolated between poses, at the
    /// first pose before the path and at the last after it.
    pub fn position_at(&self, t_s: f64) -> [f64; 2] {
        let n = self.times_s.len();
        let (first, last) = match (self.positions_m.first(), self.positions_m.last()) {
            (Some(f), Some(l)) => (*f, *l),
            _ => return [f64::NAN, f64::NAN],
        };
        if t_s <= self.times_s[0] {
            return first;
        }
        if t_s >= self.times_s[n - 1] {
            return last;
        }
        // The pose interval holding t_s: times_s[i - 1] < t_s <= times_s[i].
        let i = self.times_s.partition_point(|&t| t < t_s);
        let (t0, t1) = (self.times_s[i - 1], self.times_s[i]);
        let (p0, p1) = (self.positions_m[i - 1], self.positions_m[i]);
        let s = (t_s - t0) / (t1 - t0);
        [p0[0] + (p1[0] - p0[0]) * s, p0[1] + (p1[1] - p0[1]) * s]
    }
}

/// The closest approach of two UAVs' plans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// The other UAV.
    pub peer: UavId,
    /// Their distance at the closest approach, m.
    pub distance_m: f64,
    /// When, seconds.
    pub time_s: f64,
    /// Their distance at the start (`from_s`), m.
    pub start_distance_m: f64,
}

/// How much closer than the farthest it has been since its start a plan
/// must come, inside the minimum, to conflict: 5 mm, above the error of a
/// peer's path read between its 10 Hz poses (a dt^2 / 8, about 1 mm at
/// 1 m/s^2). Closer than its start by a micrometre is a conflict already.
pub const CLOSING_TOLERANCE_M: f64 = 5e-3;

/// The closest approach between the own plan `own` (time -> formation position)
/// and `peer` from `from_s` on, until both have ended (`own_end_s` and the
/// peer's last pose). `own` is called at non-decreasing times, up to
/// `own_end_s`: after it the own UAV holds where its plan ended.
///
/// The own plan is sampled over its flight only: a peer path that ends far
/// later (hours, or a clock ahead) would otherwise spread the samples over
/// the whole span and step across the own manoeuvre. After the own plan
/// ends both UAVs move in straight lines between the peer's poses, which are
/// each checked exactly.
pub fn closest_approach(
    own: impl FnMut(f64) -> [f64; 2],
    from_s: f64,
    own_end_s: f64,
    peer: &PeerPath,
) -> Approach {
    let mut best: Option<Approach> = None;
    let start = scan(own, from_s, own_end_s, peer, |a, _| {
        // A NaN (a plan evaluated out of range) never hides a real minimum.
        if !a.distance_m.is_nan() && best.is_none_or(|b| a.distance_m < b.distance_m) {
            best = Some(a);
        }
    });
    best.filter(|b| b.distance_m < start.distance_m)
        .unwrap_or(start)
}

/// Of the plan's approaches to `peer` (as [`closest_approach`] finds them),
/// the closest of those inside `min_m` and closer than it starts (by a
/// micrometre) or, by more than [`CLOSING_TOLERANCE_M`], than the farthest
/// the two have been before it: the conflict the plan makes. A plan that
/// only keeps or opens the distance it starts at makes none, so two UAVs
/// already too close (stopped, or started so) can move apart; one that
/// opens it and comes back inside the minimum makes one.
pub fn closing_approach(
    own: impl FnMut(f64) -> [f64; 2],
    from_s: f64,
    own_end_s: f64,
    peer: &PeerPath,
    min_m: f64,
) -> Option<Approach> {
    let mut best: Option<Approach> = None;
    scan(own, from_s, own_end_s, peer, |a, farthest_before_m| {
        // Inside the minimum, and closer than it starts (by a micrometre:
        // no creeping in by steps under the tolerance) or than the farthest
        // the two have been (by the tolerance: a path read between its poses).
        let closing = a.distance_m < a.start_distance_m - 1e-6
            || a.distance_m < farthest_before_m - CLOSING_TOLERANCE_M;
        if a.distance_m < min_m && closing && best.is_none_or(|b| a.distance_m < b.distance_m) {
            best = Some(a);
        }
    });
    best
}

/// Walks the relative motion of the plan and the peer as straight segments
/// (the own plan sampled every [`CHECK_STEP_S`] and at the peer's poses in
/// its flight; then the peer's poses while the own UAV holds), calling
/// `nearest` with each segment's nearest point and the farthest distance at
/// the segments' ends before it. Returns the approach at the start.
fn scan(
    mut own: impl FnMut(f64) -> [f64; 2],
    from_s: f64,
    own_end_s: f64,
    peer: &PeerPath,
    mut nearest: impl FnMut(Approach, f64),
) -> Approach {
    let own_to_s = own_end_s.max(from_s);
    let span_s = own_to_s - from_s;
    let steps = ((span_s / CHECK_STEP_S).ceil() as usize).clamp(1, MAX_CHECK_STEPS);
    let step_s = span_s / steps as f64;
    let relative = |a: [f64; 2], t: f64| {
        let b = peer.position_at(t);
        [a[0] - b[0], a[1] - b[1]]
    };
    let mut held = own(from_s);
    let mut t0 = from_s;
    let mut r0 = relative(held, from_s);
    let start_distance_m = r0[0].hypot(r0[1]);
    let start = Approach {
        peer: peer.uav_id,
        distance_m: start_distance_m,
        time_s: from_s,
        start_distance_m,
    };
    let mut farthest_m = start_distance_m;
    // r(s) = r0 + s (r1 - r0) on s in [0, 1] from t0 to t1: the nearest
    // point in closed form. Along a straight segment the distance falls,
    // then rises: the farthest is at an end.
    let mut segment_to = |t1: f64, r1: [f64; 2], t0: f64, r0: [f64; 2]| {
        let d = [r1[0] - r0[0], r1[1] - r0[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        let s = if dd > 0.0 {
            (-(r0[0] * d[0] + r0[1] * d[1]) / dd).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let r = [r0[0] + s * d[0], r0[1] + s * d[1]];
        farthest_m = farthest_m.max(r0[0].hypot(r0[1]));
        nearest(
            Approach {
                peer: peer.uav_id,
                distance_m: r[0].hypot(r[1]),
                time_s: t0 + s * (t1 - t0),
                start_distance_m,
            },
            farthest_m,
        );
    };
    // The peer's poses inside the own flight split its steps: between two
    // of them the peer's motion bends, and the relative motion of a step
    // across one is no straight line (a closer point inside it was missed).
    let mut next_pose = peer.times_s.partition_point(|&t| t <= from_s);
    for k in 1..=steps {
        let t1 = if k == steps {
            own_to_s
        } else {
            from_s + step_s * k as f64
        };
        while let Some(&tp) = peer.times_s.get(next_pose).filter(|&&tp| tp < t1) {
            let rp = relative(own(tp), tp);
            segment_to(tp, rp, t0, r0);
            (t0, r0) = (tp, rp);
            next_pose += 1;
        }
        held = own(t1);
        let r1 = relative(held, t1);
        segment_to(t1, r1, t0, r0);
        (t0, r0) = (t1, r1);
    }
    // The own UAV holds `held`; the peer flies on, straight between poses.
    let first = peer.times_s.partition_point(|&t| t <= own_to_s);
    for &t1 in &peer.times_s[first..] {
        let r1 = relative(held, t1);
        segment_to(t1, r1, t0, r0);
        (t0, r0) = (t1, r1);
    }
    start
}

/// Whether this UAV (`own_id`, planned at `own_planned_s`) gives way to a peer
/// whose conflicting plan is `peer`: the plan made later gives way, and of two
/// made at the same instant the higher UAV number does. Exactly one of two
/// UAVs gives way.
pub fn gives_way(own_id: UavId, own_planned_s: f64, peer: &PeerPath) -> bool {
    match own_planned_s.partial_cmp(&peer.planned_at_s) {
        Some(std::cmp::Ordering::Greater) => true,
        Some(std::cmp::Ordering::Less) => false,
        _ => own_id > peer.uav_id,
    }
}
