//! The trajectory node's logic, without DDS: turns endpoint targets into a
//! running minimum-jerk plan and samples setpoints from it.
//!
//! A new target while a plan runs starts the new plan from the current state:
//! position from the target's `start` (the UAV's latest accepted fix, in the frame
//! its navigation believes), velocity and acceleration from the running plan at
//! the moment of the switch, so neither jumps. Time is an argument (seconds on the
//! ROS clock), never read here.

use crate::frames::WorldFrame;
use crate::trajectory::{
    plan_from_state, LimitReport, Limits, State, Trajectory, TrajectoryRequest,
};
use crate::wire::{
    EndpointTarget, Header, Path, Point, Pose, PoseStamped, Time, TrajectorySetpoint, Vector3,
};
use crate::UavId;
use thiserror::Error;

/// Why a target was refused; the node logs it and keeps flying the running plan.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrackerError {
    /// The target is for another UAV.
    #[error("target for FY{got:02} received by FY{expected:02}'s trajectory node")]
    WrongUav {
        /// This node's UAV.
        expected: UavId,
        /// The target's.
        got: UavId,
    },
    /// A target of an older round than the plan being flown.
    #[error("target of round {got} is older than the running plan's round {running}")]
    StaleRound {
        /// Running plan's round.
        running: u32,
        /// The target's.
        got: u32,
    },
    /// The arrival time is not after now.
    #[error("arrival time {arrival_s:.3} s is not after now ({now_s:.3} s)")]
    ArrivalInThePast {
        /// Arrival, seconds.
        arrival_s: f64,
        /// Now, seconds.
        now_s: f64,
    },
    /// A coordinate is not finite.
    #[error("{field} is not finite: ({x}, {y})")]
    NonFinite {
        /// Which point.
        field: &'static str,
        /// x.
        x: f64,
        /// y.
        y: f64,
    },
    /// The planner refused.
    #[error("planning failed: {0}")]
    Plan(String),
    /// The target cannot be reached within the speed and acceleration limits:
    /// at the predefined time (policy `refuse`) or even stretched by the largest
    /// allowed factor (policy `stretch`).
    #[error(
        "target refused: {quantity} {worst:.3} exceeds its limit {limit:.3} \
         (arrival {arrival_s:.3} s, {policy})"
    )]
    BeyondLimits {
        /// `speed` (m/s) or `acceleration` (m/s^2).
        quantity: &'static str,
        /// The worst value of the plan at the latest arrival tried.
        worst: f64,
        /// The limit.
        limit: f64,
        /// The latest arrival tried, seconds.
        arrival_s: f64,
        /// What was tried.
        policy: &'static str,
    },
}

/// What to do with a target that the limits do not allow at its arrival time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitPolicy {
    /// Arrive later: the earliest arrival within the limits, up to
    /// `max_stretch` times the predefined duration.
    Stretch,
    /// Refuse the target and keep flying the running plan.
    Refuse,
}

/// Speed and acceleration limits of a UAV's setpoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointLimits {
    /// The limits.
    pub limits: Limits,
    /// What to do when a target breaks them.
    pub policy: LimitPolicy,
    /// Largest factor a duration may be stretched by.
    pub max_stretch: f64,
}

/// Bisection steps when stretching: the arrival is found to 2^-40 of the range.
const STRETCH_BISECTIONS: usize = 40;

/// The plan being flown.
#[derive(Debug, Clone)]
struct Running {
    trajectory: Trajectory,
    round: u32,
    /// The setpoints' status (on time or stretched).
    status: u8,
}

/// Turns targets into plans and plans into setpoints, for one UAV.
#[derive(Debug, Clone)]
pub struct Tracker {
    uav_id: UavId,
    frame_id: String,
    /// Where the formation frame is, when `frame_id` is `world`.
    world: Option<WorldFrame>,
    running: Option<Running>,
    /// Where the UAV is held when no plan has been received yet.
    hold_m: Option<[f64; 2]>,
    limits: Option<SetpointLimits>,
    /// Reused for every setpoint: sampling allocates nothing.
    scratch: State,
}

impl Tracker {
    /// A tracker for `uav_id` whose setpoints are in the formation frame and
    /// carry `frame_id`.
    pub fn new(uav_id: UavId, frame_id: &str) -> Self {
        Self {
            uav_id,
            frame_id: frame_id.to_owned(),
            world: None,
            running: None,
            hold_m: None,
            limits: None,
            scratch: State::zeros(2),
        }
    }

    /// Enforces `limits` on every new plan.
    pub fn with_limits(mut self, limits: SetpointLimits) -> Self {
        self.limits = Some(limits);
        self
    }

    /// The arrival time of the running plan (later than the target's when it
    /// was stretched).
    pub fn arrival_s(&self) -> Option<f64> {
        self.running.as_ref().map(|r| r.trajectory.arrival_time_s())
    }

    /// A tracker whose setpoints and paths are in the world frame `world`
    /// (`frame_id` `world`); targets still come in the formation frame.
    pub fn in_world(uav_id: UavId, world: WorldFrame) -> Self {
        Self {
            world: Some(world),
            ..Self::new(uav_id, "world")
        }
    }

    fn position_out(&self, t_s: f64, x: f64, y: f64) -> Point {
        let p = match &self.world {
            Some(w) => w.position_to_world(t_s, [x, y, 0.0]),
            None => [x, y, 0.0],
        };
        Point::new(p[0], p[1], p[2])
    }

    /// The round of the plan being flown.
    pub fn round(&self) -> Option<u32> {
        self.running.as_ref().map(|r| r.round)
    }

    /// Takes a new target at time `now_s` (seconds on the ROS clock).
    pub fn on_target(&mut self, target: &EndpointTarget, now_s: f64) -> Result<(), TrackerError> {
        if target.uav_id != self.uav_id {
            return Err(TrackerError::WrongUav {
                expected: self.uav_id,
                got: target.uav_id,
            });
        }
        if let Some(r) = &self.running {
            if target.round < r.round {
                return Err(TrackerError::StaleRound {
                    running: r.round,
                    got: target.round,
                });
            }
        }
        for (field, p) in [("start", target.start), ("target", target.target)] {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(TrackerError::NonFinite {
                    field,
                    x: p.x,
                    y: p.y,
                });
            }
        }
        let arrival_s = target.arrival_time.as_secs_f64();
        if !arrival_s.is_finite() || arrival_s <= now_s {
            return Err(TrackerError::ArrivalInThePast { arrival_s, now_s });
        }
        let (velocity, acceleration) = match &self.running {
            Some(r) => {
                let s = r.trajectory.state_at(now_s);
                (s.velocity_mps, s.acceleration_mps2)
            }
            None => (vec![0.0, 0.0], vec![0.0, 0.0]),
        };
        let plan_to = |arrival: f64| {
            let request = TrajectoryRequest {
                times_s: vec![now_s, arrival],
                waypoints_m: vec![
                    vec![target.start.x, target.start.y],
                    vec![target.target.x, target.target.y],
                ],
                start_velocity_mps: velocity.clone(),
                end_velocity_mps: vec![0.0, 0.0],
            };
            plan_from_state(&request, &acceleration).map_err(|e| TrackerError::Plan(e.to_string()))
        };
        let trajectory = plan_to(arrival_s)?;
        let (trajectory, status) = match self.limits {
            None => (trajectory, TrajectorySetpoint::STATUS_ON_TIME),
            Some(l) => {
                let report = trajectory.check_limits(&l.limits);
                if report.is_within() {
                    (trajectory, TrajectorySetpoint::STATUS_ON_TIME)
                } else if l.policy == LimitPolicy::Refuse {
                    return Err(beyond(&report, arrival_s, "refused at the predefined time"));
                } else {
                    // The earliest arrival within the limits, by bisection between
                    // the predefined time (too early) and the longest stretch.
                    let duration = arrival_s - now_s;
                    let latest = now_s + duration * l.max_stretch;
                    let longest = plan_to(latest)?;
                    let report = longest.check_limits(&l.limits);
                    if !report.is_within() {
                        return Err(beyond(
                            &report,
                            latest,
                            "not within the limits even stretched",
                        ));
                    }
                    let (mut early, mut late, mut best) = (arrival_s, latest, longest);
                    for _ in 0..STRETCH_BISECTIONS {
                        let mid = 0.5 * (early + late);
                        let t = plan_to(mid)?;
                        if t.check_limits(&l.limits).is_within() {
                            late = mid;
                            best = t;
                        } else {
                            early = mid;
                        }
                    }
                    (best, TrajectorySetpoint::STATUS_STRETCHED)
                }
            }
        };
        self.running = Some(Running {
            trajectory,
            round: target.round,
            status,
        });
        self.hold_m = Some([target.target.x, target.target.y]);
        Ok(())
    }

    /// The setpoint at `now_s`, or `None` before the first target.
    pub fn setpoint(&mut self, now_s: f64, stamp: Time) -> Option<TrajectorySetpoint> {
        let r = self.running.as_ref()?;
        r.trajectory.evaluate_into(now_s, &mut self.scratch);
        let s = &self.scratch;
        let v3 = |v: [f64; 3]| Vector3::new(v[0], v[1], v[2]);
        let d = |v: &[f64]| [v[0], v[1], 0.0];
        let (velocity, acceleration, jerk) = match &self.world {
            Some(w) => (
                w.velocity_to_world(d(&s.velocity_mps)),
                w.derivative_to_world(d(&s.acceleration_mps2)),
                w.derivative_to_world(d(&s.jerk_mps3)),
            ),
            None => (d(&s.velocity_mps), d(&s.acceleration_mps2), d(&s.jerk_mps3)),
        };
        Some(TrajectorySetpoint {
            header: Header {
                stamp,
                frame_id: self.frame_id.clone(),
            },
            uav_id: self.uav_id,
            round: r.round,
            position: self.position_out(now_s, s.position_m[0], s.position_m[1]),
            velocity: v3(velocity),
            acceleration: v3(acceleration),
            jerk: v3(jerk),
            status: r.status,
        })
    }

    /// The running plan as a `nav_msgs/Path` sampled at `rate_hz`.
    pub fn path(&self, rate_hz: f64, stamp: Time) -> Option<Path> {
        let r = self.running.as_ref()?;
        let samples = r.trajectory.sample(rate_hz).ok()?;
        let header = Header {
            stamp,
            frame_id: self.frame_id.clone(),
        };
        Some(Path {
            header: header.clone(),
            poses: samples
                .iter()
                .map(|s| PoseStamped {
                    header: Header {
                        stamp: Time::from_secs_f64(s.t_s).unwrap_or(stamp),
                        frame_id: self.frame_id.clone(),
                    },
                    pose: Pose {
                        position: self.position_out(s.t_s, s.position_m[0], s.position_m[1]),
                        ..Pose::default()
                    },
                })
                .collect(),
        })
    }
}

fn beyond(report: &LimitReport, arrival_s: f64, policy: &'static str) -> TrackerError {
    let (quantity, check) = if report.speed.is_within() {
        ("acceleration", report.acceleration)
    } else {
        ("speed", report.speed)
    };
    TrackerError::BeyondLimits {
        quantity,
        worst: check.worst.value,
        limit: check.limit,
        arrival_s,
        policy,
    }
}
