//! The trajectory node's logic, without DDS: turns endpoint targets into a
//! running minimum-jerk plan and samples setpoints from it.
//!
//! A new target while a plan runs starts the new plan from the current state:
//! position from the target's `start` (the UAV's latest accepted fix, in the frame
//! its navigation believes), velocity and acceleration from the running plan at
//! the moment of the switch, so neither jumps. Time is an argument (seconds on the
//! ROS clock), never read here.

use crate::frames::WorldFrame;
use crate::separation::{
    closing_approach, gives_way, Approach, PathError, PeerPath, MAX_PATH_POSES,
};
use crate::trajectory::{
    plan_from_state, LimitReport, Limits, State, Trajectory, TrajectoryRequest,
};
use crate::wire::{
    EndpointTarget, Header, Path, Point, Pose, PoseStamped, Time, TrajectorySetpoint, Vector3,
};
use crate::UavId;
use std::collections::BTreeMap;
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
    /// A target of a round too far past the running plan's to be believed
    /// (see [`crate::nodes::follower::rounds_believed_ahead`]): taken, it
    /// would make every real target after it stale.
    #[error(
        "target of round {got} is more than {limit} rounds past the running plan's round \
         {running}, planned {silent_s:.1} s ago"
    )]
    FarFuture {
        /// Running plan's round.
        running: u32,
        /// The target's.
        got: u32,
        /// The rounds ahead believed.
        limit: u32,
        /// Since the running plan was made, seconds.
        silent_s: f64,
    },
    /// The arrival time is not after now.
    #[error("arrival time {arrival_s:.3} s is not after now ({now_s:.3} s)")]
    ArrivalInThePast {
        /// Arrival, seconds.
        arrival_s: f64,
        /// Now, seconds.
        now_s: f64,
    },
    /// The arrival comes sooner than one setpoint period: the plan would be
    /// flown as a jump to the target (the first setpoint is the plan's
    /// start, the next already the target).
    #[error(
        "arrival time {arrival_s:.3} s is only {:.1} ms after now ({now_s:.3} s): less than \
         one setpoint period ({:.1} ms), the UAV would jump to the target",
        (arrival_s - now_s) * 1e3,
        min_s * 1e3
    )]
    ArrivalTooSoon {
        /// Arrival, seconds.
        arrival_s: f64,
        /// Now, seconds.
        now_s: f64,
        /// The shortest plan flown, seconds.
        min_s: f64,
    },
    /// Less than [`MIN_TIME_LEFT_FRACTION`] of the flight the follower
    /// planned (from the target's stamp to its arrival) is left, more than
    /// [`LATE_BUDGET_S`] of it gone, or less than
    /// [`MIN_TIME_LEFT_ANY_FRACTION`] of it is left: flown in
    /// what is left, the move would take several times the speed and the
    /// acceleration planned (a trajectory node started mid-flight, a target
    /// delayed over the link).
    #[error(
        "target of round {round} arrives {left_s:.3} s from now, of the {planned_s:.3} s \
         flight planned from its stamp {:.3} s are gone: too late to fly as planned (less \
         than {:.0} % left once {LATE_BUDGET_S} s are gone, or less than {:.0} %)",
        planned_s - left_s,
        MIN_TIME_LEFT_FRACTION * 100.0,
        MIN_TIME_LEFT_ANY_FRACTION * 100.0
    )]
    TooLate {
        /// Its round.
        round: u32,
        /// Seconds left until its arrival.
        left_s: f64,
        /// Seconds from its stamp to its arrival.
        planned_s: f64,
    },
    /// The plan's arrival cannot be written as a ROS time (`int32` seconds),
    /// so neither can the planned path's last poses.
    #[error("arrival time {arrival_s:.3} s is past the last ROS time (2^31 s)")]
    ArrivalOutOfRange {
        /// Arrival, seconds.
        arrival_s: f64,
    },
    /// The target is the one the running plan flies to (delivered again):
    /// replanning it would restart the plan from its start.
    #[error("target of round {round} is the one being flown already")]
    Repeated {
        /// Its round.
        round: u32,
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
    /// A coordinate is farther than [`crate::cooperative::MAX_POSITION_M`]
    /// from the formation's centre, where no estimator puts a UAV (and past
    /// f32's range, PX4's setpoints would read infinity).
    #[error(
        "{field} ({x}, {y}) is beyond {:e} m of the formation's centre on an axis",
        crate::cooperative::MAX_POSITION_M
    )]
    TooFar {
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
    /// The new plan comes closer to another UAV's plan than the minimum
    /// separation (policy `hold`): the running plan is kept.
    #[error(
        "target refused: the plan passes {distance_m:.3} m from FY{peer:02}'s at {time_s:.3} s, \
         closer than the minimum separation {min_m:.3} m"
    )]
    SeparationConflict {
        /// The other UAV.
        peer: UavId,
        /// Closest approach, m.
        distance_m: f64,
        /// When, seconds.
        time_s: f64,
        /// The minimum separation, m.
        min_m: f64,
    },
}

/// What to do when a plan comes closer to another UAV's than the minimum
/// separation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeparationPolicy {
    /// Do not fly it: a new target is refused (the running plan is kept), and
    /// a running plan that a peer's later plan conflicts with is given up for
    /// a stop (the UAV whose plan is the later gives way).
    Hold,
    /// Fly it, with the setpoints' status saying so, and log the conflict.
    Report,
}

/// The minimum-separation check of a UAV's plans against its cluster's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeparationSettings {
    /// Plans must keep at least this far apart, m.
    pub min_separation_m: f64,
    /// What to do when they do not.
    pub policy: SeparationPolicy,
    /// How long a stop takes, seconds.
    pub brake_time_s: f64,
}

/// What a peer's new path meant for the running plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PeerOutcome {
    /// No conflict (or none that this UAV has to act on).
    Clear,
    /// The running plan conflicts with the peer's and this UAV gave way: it is
    /// stopping (policy `hold`). The later of two plans gives way; the
    /// earlier too when it conflicts with where the peer rests after its
    /// path (the peer stopped, or hovers).
    Stopping(Approach),
    /// The running plan conflicts with the peer's and is flown on (policy
    /// `report`, or the peer gives way).
    Conflict(Approach),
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
    /// When it was planned, seconds.
    planned_at_s: f64,
    /// When the last target was planned, seconds: `planned_at_s`, except
    /// that a separation stop keeps its plan's. The silence before a round
    /// far ahead counts from here, so a stop does not shorten it.
    target_planned_at_s: f64,
    /// The target it flies to (or was given up for a stop).
    target: EndpointTarget,
}

/// The time a trajectory node flies its plans on: the ROS (system) clock
/// when a plan is made, then the monotonic clock from there on.
///
/// A plan is a function of time. Evaluated on the system clock, a step of
/// that clock (chrony's `makestep`, a GPS time set on a computer without a
/// real-time clock) moved the setpoint along the plan by the step: to the
/// target at once forwards, back along the flight backwards. On this clock a
/// flight goes on smoothly; the next plan is made on the system clock again
/// ([`FlightClock::anchor`]), from the state the UAV has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightClock {
    anchor_s: f64,
    anchor_monotonic_s: f64,
}

impl FlightClock {
    /// A difference between the two clocks worth a warning, seconds.
    pub const STEP_WARNING_S: f64 = 0.5;

    /// A clock reading `system_s` at monotonic time `monotonic_s`.
    pub fn new(system_s: f64, monotonic_s: f64) -> Self {
        Self {
            anchor_s: system_s,
            anchor_monotonic_s: monotonic_s,
        }
    }

    /// The flight time at monotonic time `monotonic_s`, seconds.
    pub fn now_s(&self, monotonic_s: f64) -> f64 {
        self.anchor_s + (monotonic_s - self.anchor_monotonic_s)
    }

    /// The system clock less the flight time: the steps (and the slewing) of
    /// the system clock since the last anchor, seconds.
    pub fn offset_s(&self, system_s: f64, monotonic_s: f64) -> f64 {
        system_s - self.now_s(monotonic_s)
    }

    /// Sets the flight time to the system clock (when a plan is made).
    pub fn anchor(&mut self, system_s: f64, monotonic_s: f64) {
        *self = Self::new(system_s, monotonic_s);
    }
}

/// The least part of a target's planned flight (its stamp to its arrival)
/// that must be left when it reaches the trajectory node, once more than
/// [`LATE_BUDGET_S`] of it is gone: a half, flown in twice the speed and
/// four times the acceleration planned at most.
pub const MIN_TIME_LEFT_FRACTION: f64 = 0.5;

/// How late a target may reach the trajectory node whatever its flight's
/// length, s: a short flight (the demo's 0.8 s) keeps this much margin for
/// the link and for clocks apart between computers, not a half of itself,
/// down to [`MIN_TIME_LEFT_ANY_FRACTION`] of it.
pub const LATE_BUDGET_S: f64 = 1.0;

/// The least part of a target's planned flight that must be left, however
/// short the flight: a quarter, at most four times the speed and sixteen
/// times the acceleration planned (with 21 ms left of 0.8 s, a 1 m move
/// would command 89 m/s).
pub const MIN_TIME_LEFT_ANY_FRACTION: f64 = 0.25;

/// The longest a follower takes from an assignment to its target, s
/// (its pool timeout and answer delay at their bounds): the tracker counts
/// the silence before a round far ahead from its last plan, this much after
/// the follower's count began.
pub const ANSWER_SLACK_S: f64 =
    crate::nodes::follower::MAX_POOL_TIMEOUT_S + crate::nodes::follower::MAX_ANSWER_DELAY_S;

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
    separation: Option<SeparationSettings>,
    /// The latest planned path of each other member of the cluster.
    peers: BTreeMap<UavId, PeerPath>,
    /// The shortest plan taken, seconds (see [`Tracker::with_min_duration`]).
    min_duration_s: f64,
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
            separation: None,
            peers: BTreeMap::new(),
            min_duration_s: 0.0,
        }
    }

    /// Refuses targets that arrive sooner than `min_s` after they are taken
    /// (the node: one setpoint period), which would be flown as a jump.
    pub fn with_min_duration(mut self, min_s: f64) -> Self {
        self.min_duration_s = min_s;
        self
    }

    /// Whether `target` is the one the running plan flies to.
    pub fn flies(&self, target: &EndpointTarget) -> bool {
        self.running.as_ref().is_some_and(|r| r.target == *target)
    }

    /// Checks every plan against the cluster's planned paths (see
    /// [`Tracker::on_peer_path`]).
    pub fn with_separation(mut self, separation: SeparationSettings) -> Self {
        self.separation = Some(separation);
        self
    }

    /// Checks the plans against `peer` too before any path of it comes (an
    /// anchor, which never flies and so publishes none; see
    /// [`PeerPath::stationary`]). A path it publishes replaces it.
    pub fn with_peer(mut self, peer: PeerPath) -> Self {
        self.peers.insert(peer.uav_id, peer);
        self
    }

    /// The setpoints' status of the running plan.
    pub fn status(&self) -> Option<u8> {
        self.running.as_ref().map(|r| r.status)
    }

    /// The closest conflict of `trajectory` with any peer's path from
    /// `from_s` on (see [`closing_approach`]).
    fn closest(&self, trajectory: &Trajectory, from_s: f64, min_m: f64) -> Option<Approach> {
        if self.peers.is_empty() {
            return None;
        }
        // One state for every evaluation: `state_at` would allocate four
        // vectors for each of the check's 40 steps per peer.
        let mut state = State::zeros(trajectory.dimension());
        let mut own = |t: f64| {
            trajectory.evaluate_into(t, &mut state);
            [state.position_m[0], state.position_m[1]]
        };
        self.peers
            .values()
            .filter_map(|p| {
                closing_approach(&mut own, from_s, trajectory.arrival_time_s(), p, min_m)
            })
            .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
    }

    /// Takes the latest planned path of another UAV of the cluster at `now_s`,
    /// and checks the running plan against it. A path in another frame, or with
    /// non-finite or unordered poses, is refused.
    pub fn on_peer_path(
        &mut self,
        uav: UavId,
        path: &Path,
        now_s: f64,
    ) -> Result<PeerOutcome, PathError> {
        let world = self.world;
        let peer = PeerPath::from_path(uav, path, &self.frame_id, |t, p| match &world {
            Some(w) => {
                let f = w.position_to_formation(t, [p[0], p[1], 0.0]);
                [f[0], f[1]]
            }
            None => p,
        })?;
        if uav == self.uav_id {
            return Ok(PeerOutcome::Clear);
        }
        let Some(settings) = self.separation else {
            self.peers.insert(uav, peer);
            return Ok(PeerOutcome::Clear);
        };
        let outcome = match &self.running {
            Some(r) if r.status != TrajectorySetpoint::STATUS_SEPARATION_HOLD => {
                let own = |t: f64| {
                    r.trajectory.evaluate_into(t, &mut self.scratch);
                    [self.scratch.position_m[0], self.scratch.position_m[1]]
                };
                let conflict = closing_approach(
                    own,
                    now_s,
                    r.trajectory.arrival_time_s(),
                    &peer,
                    settings.min_separation_m,
                );
                // Under `hold` the later plan gives way; the earlier too when
                // the conflict is with where the peer rests after its path
                // (it stopped for this conflict, or hovers there): it has
                // nothing left to give way with.
                match conflict {
                    None => PeerOutcome::Clear,
                    Some(a)
                        if settings.policy == SeparationPolicy::Hold
                            && (gives_way(self.uav_id, r.planned_at_s, &peer)
                                || a.time_s >= peer.end_s()) =>
                    {
                        PeerOutcome::Stopping(a)
                    }
                    Some(a) => PeerOutcome::Conflict(a),
                }
            }
            _ => PeerOutcome::Clear,
        };
        self.peers.insert(uav, peer);
        let mark_conflict = |t: &mut Self| {
            if let Some(r) = t.running.as_mut() {
                r.status = TrajectorySetpoint::STATUS_SEPARATION_CONFLICT;
            }
        };
        Ok(match outcome {
            PeerOutcome::Stopping(a) => match self.stop(now_s, settings.brake_time_s) {
                Ok(()) => outcome,
                // Without a stop the running plan goes on: say so.
                Err(_) => {
                    mark_conflict(self);
                    PeerOutcome::Conflict(a)
                }
            },
            PeerOutcome::Conflict(_) => {
                mark_conflict(self);
                outcome
            }
            PeerOutcome::Clear => outcome,
        })
    }

    /// Gives up the running plan for a stop: from the current state to rest in
    /// `brake_time_s`, the speed falling smoothly (the quintic to the point a
    /// constant deceleration would stop at).
    fn stop(&mut self, now_s: f64, brake_time_s: f64) -> Result<(), TrackerError> {
        let Some(r) = &self.running else {
            return Ok(());
        };
        let s = r.trajectory.state_at(now_s);
        let p = [s.position_m[0], s.position_m[1]];
        let v = [s.velocity_mps[0], s.velocity_mps[1]];
        let rest = [
            p[0] + 0.5 * v[0] * brake_time_s,
            p[1] + 0.5 * v[1] * brake_time_s,
        ];
        let request = TrajectoryRequest {
            times_s: vec![now_s, now_s + brake_time_s],
            waypoints_m: vec![p.to_vec(), rest.to_vec()],
            start_velocity_mps: v.to_vec(),
            end_velocity_mps: vec![0.0, 0.0],
        };
        let trajectory = plan_from_state(&request, &s.acceleration_mps2)
            .map_err(|e| TrackerError::Plan(e.to_string()))?;
        let round = r.round;
        let target = r.target.clone();
        let target_planned_at_s = r.target_planned_at_s;
        self.running = Some(Running {
            trajectory,
            round,
            status: TrajectorySetpoint::STATUS_SEPARATION_HOLD,
            planned_at_s: now_s,
            target_planned_at_s,
            target,
        });
        self.hold_m = Some(rest);
        Ok(())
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
        self.on_target_at(target, now_s, now_s)
    }

    /// As [`Tracker::on_target`], the running plan being at `flown_s` on its
    /// own time (a [`FlightClock`]'s): where the system clock was stepped
    /// since it was planned, the new plan still starts with the velocity and
    /// acceleration the UAV has, not those at `now_s` on the plan.
    pub fn on_target_at(
        &mut self,
        target: &EndpointTarget,
        now_s: f64,
        flown_s: f64,
    ) -> Result<(), TrackerError> {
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
            if r.target == *target {
                return Err(TrackerError::Repeated {
                    round: target.round,
                });
            }
            // The silence on the flight's clock (the plan's own time, which
            // steps of the system clock leave alone), and as long again as a
            // follower may take from its assignment to its target: the
            // follower counts from the assignment, before the plan.
            let silent_s = flown_s - r.target_planned_at_s;
            let limit = crate::nodes::follower::rounds_believed_ahead(silent_s + ANSWER_SLACK_S);
            if target.round > r.round.saturating_add(limit) {
                return Err(TrackerError::FarFuture {
                    running: r.round,
                    got: target.round,
                    limit,
                    silent_s,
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
            let max_m = crate::cooperative::MAX_POSITION_M;
            if p.x.abs() > max_m || p.y.abs() > max_m {
                return Err(TrackerError::TooFar {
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
        if arrival_s - now_s < self.min_duration_s {
            return Err(TrackerError::ArrivalTooSoon {
                arrival_s,
                now_s,
                min_s: self.min_duration_s,
            });
        }
        // A target stamped when it was made (not 0, before its arrival)
        // says how long its flight was planned to take.
        let stamp_s = target.header.stamp.as_secs_f64();
        if stamp_s > 0.0 && stamp_s < arrival_s {
            let planned_s = arrival_s - stamp_s;
            let left_s = arrival_s - now_s;
            let late =
                left_s < MIN_TIME_LEFT_FRACTION * planned_s && planned_s - left_s > LATE_BUDGET_S;
            if late || left_s < MIN_TIME_LEFT_ANY_FRACTION * planned_s {
                return Err(TrackerError::TooLate {
                    round: target.round,
                    left_s,
                    planned_s,
                });
            }
        }
        // The plan starts where the UAV believes it is: the target's start
        // (its fix), moved by what the running plan flew since the target
        // was made (its stamp, on the flight's clock). At rest, as between
        // rounds, that is nothing; a target that comes in flight (a
        // stretched flight, a follower answering again) would otherwise
        // send the setpoint back by the distance flown.
        let mut start = [target.start.x, target.start.y];
        let (velocity, acceleration) = match &self.running {
            Some(r) => {
                let s = r.trajectory.state_at(flown_s);
                if stamp_s > 0.0 {
                    let made_flown_s = (stamp_s - (now_s - flown_s)).min(flown_s);
                    let then = r.trajectory.state_at(made_flown_s);
                    for (k, p) in start.iter_mut().enumerate() {
                        *p += s.position_m[k] - then.position_m[k];
                    }
                }
                (s.velocity_mps, s.acceleration_mps2)
            }
            None => (vec![0.0, 0.0], vec![0.0, 0.0]),
        };
        let plan_to = |arrival: f64| {
            let request = TrajectoryRequest {
                times_s: vec![now_s, arrival],
                waypoints_m: vec![start.to_vec(), vec![target.target.x, target.target.y]],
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
        let min_m = self.separation.map_or(0.0, |s| s.min_separation_m);
        let status = match (self.separation, self.closest(&trajectory, now_s, min_m)) {
            (Some(sep), Some(a)) => match sep.policy {
                SeparationPolicy::Hold => {
                    return Err(TrackerError::SeparationConflict {
                        peer: a.peer,
                        distance_m: a.distance_m,
                        time_s: a.time_s,
                        min_m: sep.min_separation_m,
                    })
                }
                SeparationPolicy::Report => TrajectorySetpoint::STATUS_SEPARATION_CONFLICT,
            },
            _ => status,
        };
        let arrival_s = trajectory.arrival_time_s();
        if Time::from_secs_f64(arrival_s).is_err() {
            return Err(TrackerError::ArrivalOutOfRange { arrival_s });
        }
        self.running = Some(Running {
            trajectory,
            round: target.round,
            status,
            planned_at_s: now_s,
            target_planned_at_s: now_s,
            target: target.clone(),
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

    /// The running plan as a `nav_msgs/Path` sampled at `rate_hz`, or more
    /// coarsely where that would give peers more than [`MAX_PATH_POSES`]
    /// poses (a plan of hours), which they refuse.
    pub fn path(&self, rate_hz: f64, stamp: Time) -> Option<Path> {
        let r = self.running.as_ref()?;
        let duration_s = r.trajectory.arrival_time_s() - r.trajectory.start_time_s();
        // Samples on the grid, plus the arrival appended, plus one for rounding.
        let max_rate_hz = (MAX_PATH_POSES - 3) as f64 / duration_s;
        let samples = r.trajectory.sample(rate_hz.min(max_rate_hz)).ok()?;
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
