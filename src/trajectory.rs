//! Minimum-jerk piecewise-quintic trajectories through timed waypoints.
//!
//! What it does: given waypoints `R_0..R_λ` at strictly increasing times
//! `T_0..T_λ`, a start velocity and an end velocity, [`plan`] builds the unique
//! trajectory that passes through every waypoint at its time, starts and ends
//! with the given velocities and zero acceleration, and minimises the jerk
//! integral `∫ |x'''(t)|² dt` (paper eqs. 7-15, corrected). The result is one
//! quintic per segment and per axis, in local time `τ = t − T_k`. The minimiser
//! is C⁴: velocity, acceleration, jerk and snap are continuous at every
//! interior waypoint, and the last waypoint is reached at exactly `T_λ` (the
//! predefined arrival time).
//!
//! How: each segment is a quintic Hermite interpolant of (position, velocity,
//! acceleration) at both of its ends. Positions are known; the velocities and
//! accelerations at the interior waypoints are the unknowns. The jerk integral
//! is a convex quadratic in them with a block-tridiagonal symmetric positive
//! definite Hessian (2x2 blocks), solved by block Cholesky in `O(λ)` time and
//! memory, with one factorisation shared by all axes. Time is normalised by the
//! total duration and the unknowns are scaled per waypoint so that the Hessian
//! blocks are of order one, whatever the durations.
//!
//! The [`Trajectory`] can then be evaluated ([`Trajectory::state_at`],
//! allocation-free [`Trajectory::evaluate_into`]), sampled at a fixed rate,
//! and checked against speed and acceleration limits.
//!
//! What it knows nothing about: clocks (callers pass times explicitly),
//! coordinate frames and units beyond "metres and seconds", UAV identities,
//! formations, bearings, estimation, control, ROS, or I/O. It does not choose
//! waypoint times: if the plan violates limits, [`Trajectory::check_limits`]
//! reports it and the caller decides what to do.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest number of states [`Trajectory::sample`] will produce.
///
/// Each [`State`] owns four small vectors, so a million samples is already a
/// few hundred megabytes; that is 5.5 hours at 50 Hz, far beyond any mission
/// segment this crate plans. Larger requests are almost certainly unit errors
/// (e.g. kHz passed as Hz) and are rejected instead of exhausting memory.
pub const MAX_SAMPLES: usize = 1_000_000;

/// Bound on the polynomial magnitudes of a planned trajectory.
///
/// Planning fails with [`TrajectoryError::MagnitudeOutOfRange`] when a segment's
/// coefficients could make any evaluated position, velocity, acceleration or
/// jerk exceed this value. Keeping every value below `1e100` guarantees that
/// squares, dot products and integrals computed from them stay finite, so no
/// query on a planned trajectory can ever return NaN.
pub const MAGNITUDE_LIMIT: f64 = 1e100;

/// Smallest allowed ratio of one segment's duration to the total duration.
///
/// More extreme ratios cannot be represented in the normalised solve without
/// overflow, and are physically meaningless (a 1e-40 s hop inside a 1 s plan).
pub const MIN_DURATION_RATIO: f64 = 1e-40;

/// The unit-interval jerk Gram matrix of the quintic Hermite basis.
///
/// With `z = [p0, h·v0, h²·a0, p1, h·v1, h²·a1]`, the jerk integral of one
/// segment of duration `h` is `zᵀ Q0 z / h⁵`.
const Q0: [[f64; 6]; 6] = [
    [720.0, 360.0, 60.0, -720.0, 360.0, -60.0],
    [360.0, 192.0, 36.0, -360.0, 168.0, -24.0],
    [60.0, 36.0, 9.0, -60.0, 24.0, -3.0],
    [-720.0, -360.0, -60.0, 720.0, -360.0, 60.0],
    [360.0, 168.0, 24.0, -360.0, 192.0, -36.0],
    [-60.0, -24.0, -3.0, 60.0, -36.0, 9.0],
];

/// Rows of `Q0` belonging to the start (velocity, acceleration) of a segment.
const START_ROWS: [usize; 2] = [1, 2];
/// Rows of `Q0` belonging to the end (velocity, acceleration) of a segment.
const END_ROWS: [usize; 2] = [4, 5];

/// Uniform breakpoints added to the monotonicity intervals of the root finder,
/// as insurance against roots of a derivative lost to rounding.
const ROOT_GRID: usize = 8;
/// Upper bound on bisection steps (stops earlier once the interval is one ulp).
const BISECTION_STEPS: usize = 200;

/// What the caller wants: timed waypoints and boundary velocities.
///
/// Plain data so it can come from a parameter file or a message and be logged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRequest {
    /// Waypoint times `T_0..T_λ` in seconds, strictly increasing.
    pub times_s: Vec<f64>,
    /// Waypoints `R_0..R_λ` in metres, each with the same number of axes.
    pub waypoints_m: Vec<Vec<f64>>,
    /// Velocity at `T_0`, one entry per axis.
    pub start_velocity_mps: Vec<f64>,
    /// Velocity at `T_λ`, one entry per axis.
    pub end_velocity_mps: Vec<f64>,
}

/// Which boundary velocity (or acceleration) an error refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BoundaryVelocity {
    /// `start_velocity_mps`, imposed at `T_0`.
    Start,
    /// `end_velocity_mps`, imposed at `T_λ`.
    End,
    /// `start_acceleration_mps2` of [`plan_from_state`], imposed at `T_0`.
    StartAcceleration,
}

impl BoundaryVelocity {
    /// The unit of the values: m/s, or m/s^2 for the acceleration.
    pub fn unit(&self) -> &'static str {
        match self {
            BoundaryVelocity::Start | BoundaryVelocity::End => "m/s",
            BoundaryVelocity::StartAcceleration => "m/s^2",
        }
    }
}

impl std::fmt::Display for BoundaryVelocity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BoundaryVelocity::Start => f.write_str("start_velocity_mps"),
            BoundaryVelocity::End => f.write_str("end_velocity_mps"),
            BoundaryVelocity::StartAcceleration => f.write_str("start_acceleration_mps2"),
        }
    }
}

/// Why a trajectory could not be planned or sampled.
///
/// Every variant carries the offending values so the message can be acted on
/// without re-running anything.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// A trajectory needs a start and an end.
    #[error("waypoints_m has {count} waypoints; at least {min} are required")]
    TooFewWaypoints {
        /// Number of waypoints given.
        count: usize,
        /// Minimum number required (2).
        min: usize,
    },
    /// Every waypoint needs exactly one time.
    #[error("times_s has {times} entries but waypoints_m has {waypoints}; they must be equal")]
    LengthMismatch {
        /// Length of `times_s`.
        times: usize,
        /// Length of `waypoints_m`.
        waypoints: usize,
    },
    /// A trajectory in zero dimensions is meaningless.
    #[error("waypoints_m[0] has 0 axes; at least 1 is required")]
    ZeroDimension,
    /// All waypoints must live in the same space.
    #[error(
        "waypoints_m[{index}] has {got} axes, expected {expected} (the axes of waypoints_m[0])"
    )]
    InconsistentDimension {
        /// Index of the offending waypoint.
        index: usize,
        /// Number of axes of waypoint 0.
        expected: usize,
        /// Number of axes of this waypoint.
        got: usize,
    },
    /// Boundary velocities must have one entry per axis.
    #[error("{which} has {got} axes, expected {expected} (the axes of the waypoints)")]
    VelocityDimensionMismatch {
        /// Which boundary velocity.
        which: BoundaryVelocity,
        /// Number of axes of the waypoints.
        expected: usize,
        /// Number of axes given.
        got: usize,
    },
    /// Times must be finite numbers.
    #[error("times_s[{index}] = {value} s is not finite")]
    NonFiniteTime {
        /// Index of the offending time.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// Waypoint coordinates must be finite numbers.
    #[error("waypoints_m[{index}][{axis}] = {value} m is not finite")]
    NonFiniteWaypoint {
        /// Index of the offending waypoint.
        index: usize,
        /// Axis of the offending coordinate.
        axis: usize,
        /// The value found.
        value: f64,
    },
    /// Boundary velocities must be finite numbers.
    #[error("{which}[{axis}] = {value} {} is not finite", which.unit())]
    NonFiniteVelocity {
        /// Which boundary velocity.
        which: BoundaryVelocity,
        /// Axis of the offending component.
        axis: usize,
        /// The value found.
        value: f64,
    },
    /// Every segment needs a positive duration.
    #[error(
        "times_s[{index}] = {value} s must be greater than the previous time times_s[{previous_index}] = {previous} s"
    )]
    TimesNotIncreasing {
        /// Index of the offending time.
        index: usize,
        /// Index of the previous time (`index − 1`).
        previous_index: usize,
        /// The previous time.
        previous: f64,
        /// The offending time.
        value: f64,
    },
    /// The total duration must be a finite number of seconds.
    #[error("duration from times_s[0] = {start} s to the last time {end} s overflows f64")]
    DurationOverflow {
        /// First time.
        start: f64,
        /// Last time.
        end: f64,
    },
    /// Segments wildly shorter than the whole plan cannot be solved reliably.
    #[error(
        "segment {segment} lasts {duration_s} s, a ratio {ratio} of the total {total_s} s, below the minimum ratio {min_ratio}"
    )]
    DurationRatioOutOfRange {
        /// Index of the offending segment.
        segment: usize,
        /// Its duration.
        duration_s: f64,
        /// Total duration of the plan.
        total_s: f64,
        /// `duration_s / total_s`.
        ratio: f64,
        /// [`MIN_DURATION_RATIO`].
        min_ratio: f64,
    },
    /// The linear solve broke down (only for absurd duration ratios).
    #[error(
        "block Cholesky pivot {pivot} at interior waypoint {waypoint} is not positive and finite"
    )]
    SolverBreakdown {
        /// Index of the waypoint whose block failed.
        waypoint: usize,
        /// The offending pivot.
        pivot: f64,
    },
    /// The planned polynomials are too large to evaluate safely.
    #[error(
        "segment {segment} has polynomial magnitude bound {magnitude}, above the limit {limit}"
    )]
    MagnitudeOutOfRange {
        /// Index of the offending segment.
        segment: usize,
        /// The magnitude bound found (may be infinite).
        magnitude: f64,
        /// [`MAGNITUDE_LIMIT`].
        limit: f64,
    },
    /// Sampling needs a usable rate.
    #[error("sample rate {rate_hz} Hz must be finite and greater than 0")]
    InvalidSampleRate {
        /// The rate given.
        rate_hz: f64,
    },
    /// Sampling would produce more states than [`MAX_SAMPLES`].
    #[error(
        "sampling {duration_s} s at {rate_hz} Hz needs about {needed} samples, more than the maximum {max}"
    )]
    TooManySamples {
        /// The rate given.
        rate_hz: f64,
        /// Duration of the trajectory.
        duration_s: f64,
        /// Number of samples that would be needed (approximate if huge).
        needed: f64,
        /// [`MAX_SAMPLES`].
        max: usize,
    },
}

/// One segment of the trajectory: a quintic per axis on `[t0_s, t1_s]`.
///
/// Exposed so the plan can be serialised, logged or sent to a flight
/// controller that evaluates polynomials itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Start time of the segment (the time of its first waypoint), s.
    pub t0_s: f64,
    /// End time of the segment (the time of its second waypoint), s.
    pub t1_s: f64,
    /// Per axis, the coefficients `[c5, c4, c3, c2, c1, c0]` (HIGHEST power
    /// first) of `x(τ) = Σ c_n τⁿ` in local time `τ = t − t0_s`, metres.
    pub coefficients: Vec<[f64; 6]>,
}

/// The kinematic state of the trajectory at one time, per axis.
///
/// Owned vectors so it can be stored and serialised; reuse one with
/// [`Trajectory::evaluate_into`] to avoid allocating in a setpoint loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Time at which the state was evaluated (after clamping), s.
    pub t_s: f64,
    /// Position, m.
    pub position_m: Vec<f64>,
    /// Velocity, m/s.
    pub velocity_mps: Vec<f64>,
    /// Acceleration, m/s².
    pub acceleration_mps2: Vec<f64>,
    /// Jerk, m/s³.
    pub jerk_mps3: Vec<f64>,
}

impl State {
    /// A zero state with `dimension` axes, to be filled by
    /// [`Trajectory::evaluate_into`] without further allocation.
    pub fn zeros(dimension: usize) -> Self {
        State {
            t_s: 0.0,
            position_m: vec![0.0; dimension],
            velocity_mps: vec![0.0; dimension],
            acceleration_mps2: vec![0.0; dimension],
            jerk_mps3: vec![0.0; dimension],
        }
    }

    /// Euclidean norm of the velocity, m/s (what speed limits apply to).
    pub fn speed_mps(&self) -> f64 {
        norm(&self.velocity_mps)
    }

    /// Euclidean norm of the acceleration, m/s² (what acceleration limits apply to).
    pub fn acceleration_norm_mps2(&self) -> f64 {
        norm(&self.acceleration_mps2)
    }
}

/// The largest value of a quantity over the trajectory, and when it occurs.
///
/// The time matters as much as the value: it tells the caller which segment
/// to stretch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extremum {
    /// The maximum value (a Euclidean norm).
    pub value: f64,
    /// The earliest time at which it is attained, s.
    pub t_s: f64,
}

/// Kinematic limits a trajectory should respect.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Limit on the Euclidean norm of the velocity, m/s.
    pub max_speed_mps: f64,
    /// Limit on the Euclidean norm of the acceleration, m/s².
    pub max_acceleration_mps2: f64,
}

/// The result of checking one quantity against its limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LimitCheck {
    /// The limit checked against.
    pub limit: f64,
    /// The worst (largest) value over the trajectory, and when.
    pub worst: Extremum,
    /// `worst.value − limit` when the limit is exceeded, `None` otherwise. A
    /// NaN limit can never be met: it is reported as an infinite excess
    /// (fail closed).
    pub excess: Option<f64>,
}

impl LimitCheck {
    fn new(limit: f64, worst: Extremum) -> Self {
        let excess = if limit.is_nan() {
            Some(f64::INFINITY)
        } else if worst.value > limit {
            Some(worst.value - limit)
        } else {
            None
        };
        LimitCheck {
            limit,
            worst,
            excess,
        }
    }

    /// Whether the quantity stays within its limit.
    pub fn is_within(&self) -> bool {
        self.excess.is_none()
    }
}

/// Speed and acceleration checks of a whole trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LimitReport {
    /// Speed (norm of velocity) against `max_speed_mps`.
    pub speed: LimitCheck,
    /// Norm of acceleration against `max_acceleration_mps2`.
    pub acceleration: LimitCheck,
}

impl LimitReport {
    /// Whether both speed and acceleration stay within their limits.
    pub fn is_within(&self) -> bool {
        self.speed.is_within() && self.acceleration.is_within()
    }
}

/// A planned minimum-jerk trajectory.
///
/// Immutable once planned; all queries are pure functions of time, so it can
/// be shared between a setpoint loop and a monitor.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    dimension: usize,
    /// `T_0..T_λ`, kept contiguous for the binary search.
    knot_times_s: Vec<f64>,
    /// Accelerates the segment lookup to O(1) for reasonable time grids.
    lookup: BucketIndex,
    segments: Vec<Segment>,
    /// All polynomials, segment-major then axis, for cache-friendly evaluation.
    flat: Vec<AxisPoly>,
    /// The exact final state (last waypoint, end velocity, zero acceleration).
    end_state: State,
}

/// Plans the minimum-jerk trajectory for `request`.
///
/// Cost and memory are linear in the number of segments.
///
/// # Errors
/// Any malformed input (see [`TrajectoryError`]), and in the absurd cases of
/// extreme duration ratios or magnitudes, the numerical guards.
pub fn plan(request: &TrajectoryRequest) -> Result<Trajectory, TrajectoryError> {
    plan_from_state(request, &[])
}

/// Like [`plan`], but starting with acceleration `start_acceleration_mps2` (one
/// value per axis; empty means zero) instead of zero: a new plan that takes over
/// from a running one at its current velocity and acceleration, so that neither
/// jumps. The end acceleration stays zero.
pub fn plan_from_state(
    request: &TrajectoryRequest,
    start_acceleration_mps2: &[f64],
) -> Result<Trajectory, TrajectoryError> {
    let dimension = validate(request)?;
    let start_acceleration: Vec<f64> = if start_acceleration_mps2.is_empty() {
        vec![0.0; dimension]
    } else {
        if start_acceleration_mps2.len() != dimension {
            return Err(TrajectoryError::VelocityDimensionMismatch {
                which: BoundaryVelocity::StartAcceleration,
                expected: dimension,
                got: start_acceleration_mps2.len(),
            });
        }
        if let Some((axis, &value)) = start_acceleration_mps2
            .iter()
            .enumerate()
            .find(|(_, a)| !a.is_finite())
        {
            return Err(TrajectoryError::NonFiniteVelocity {
                which: BoundaryVelocity::StartAcceleration,
                axis,
                value,
            });
        }
        start_acceleration_mps2.to_vec()
    };
    let times = &request.times_s;
    let waypoints = &request.waypoints_m;
    let segment_count = times.len() - 1;
    let first = times[0];
    let last = times[segment_count];
    let total = last - first;
    if !total.is_finite() {
        return Err(TrajectoryError::DurationOverflow {
            start: first,
            end: last,
        });
    }
    let durations: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    let mut eta = Vec::with_capacity(segment_count);
    for (segment, &h) in durations.iter().enumerate() {
        let ratio = h / total;
        if !ratio.is_finite() || ratio < MIN_DURATION_RATIO {
            return Err(TrajectoryError::DurationRatioOutOfRange {
                segment,
                duration_s: h,
                total_s: total,
                ratio,
                min_ratio: MIN_DURATION_RATIO,
            });
        }
        eta.push(ratio);
    }

    let knots = solve_knot_derivatives(request, &start_acceleration, dimension, &eta, total)?;

    let mut segments = Vec::with_capacity(segment_count);
    let mut flat = Vec::with_capacity(segment_count * dimension);
    for (k, &h) in durations.iter().enumerate() {
        let mut coefficients = Vec::with_capacity(dimension);
        let ends = waypoints[k].iter().zip(&waypoints[k + 1]);
        for (axis, (&p0, &p1)) in ends.enumerate() {
            let c = hermite_quintic(
                p0,
                knots.velocity(k, axis),
                knots.acceleration(k, axis),
                p1,
                knots.velocity(k + 1, axis),
                knots.acceleration(k + 1, axis),
                h,
            );
            let magnitude = magnitude_bound(&c, h);
            // Non-finite magnitudes (overflow) are rejected too.
            if !magnitude.is_finite() || magnitude > MAGNITUDE_LIMIT {
                return Err(TrajectoryError::MagnitudeOutOfRange {
                    segment: k,
                    magnitude,
                    limit: MAGNITUDE_LIMIT,
                });
            }
            coefficients.push(c);
            flat.push(AxisPoly::new(&c));
        }
        segments.push(Segment {
            t0_s: times[k],
            t1_s: times[k + 1],
            coefficients,
        });
    }

    let last_h = durations[segment_count - 1];
    let last_coefficients = &flat[(segment_count - 1) * dimension..];
    let end_state = State {
        t_s: last,
        position_m: waypoints[segment_count].clone(),
        velocity_mps: request.end_velocity_mps.clone(),
        acceleration_mps2: vec![0.0; dimension],
        jerk_mps3: last_coefficients
            .iter()
            .map(|c| c.evaluate(last_h).3)
            .collect(),
    };

    Ok(Trajectory {
        dimension,
        lookup: BucketIndex::new(&times[..segment_count]),
        knot_times_s: times.clone(),
        segments,
        flat,
        end_state,
    })
}

/// Checks the request and returns its dimension.
fn validate(request: &TrajectoryRequest) -> Result<usize, TrajectoryError> {
    let waypoints = &request.waypoints_m;
    let times = &request.times_s;
    if waypoints.len() < 2 {
        return Err(TrajectoryError::TooFewWaypoints {
            count: waypoints.len(),
            min: 2,
        });
    }
    if times.len() != waypoints.len() {
        return Err(TrajectoryError::LengthMismatch {
            times: times.len(),
            waypoints: waypoints.len(),
        });
    }
    let dimension = waypoints[0].len();
    if dimension == 0 {
        return Err(TrajectoryError::ZeroDimension);
    }
    for (index, w) in waypoints.iter().enumerate() {
        if w.len() != dimension {
            return Err(TrajectoryError::InconsistentDimension {
                index,
                expected: dimension,
                got: w.len(),
            });
        }
    }
    for (which, v) in [
        (BoundaryVelocity::Start, &request.start_velocity_mps),
        (BoundaryVelocity::End, &request.end_velocity_mps),
    ] {
        if v.len() != dimension {
            return Err(TrajectoryError::VelocityDimensionMismatch {
                which,
                expected: dimension,
                got: v.len(),
            });
        }
    }
    for (index, &value) in times.iter().enumerate() {
        if !value.is_finite() {
            return Err(TrajectoryError::NonFiniteTime { index, value });
        }
    }
    for (index, w) in waypoints.iter().enumerate() {
        for (axis, &value) in w.iter().enumerate() {
            if !value.is_finite() {
                return Err(TrajectoryError::NonFiniteWaypoint { index, axis, value });
            }
        }
    }
    for (which, v) in [
        (BoundaryVelocity::Start, &request.start_velocity_mps),
        (BoundaryVelocity::End, &request.end_velocity_mps),
    ] {
        for (axis, &value) in v.iter().enumerate() {
            if !value.is_finite() {
                return Err(TrajectoryError::NonFiniteVelocity { which, axis, value });
            }
        }
    }
    for index in 1..times.len() {
        if times[index] <= times[index - 1] {
            return Err(TrajectoryError::TimesNotIncreasing {
                index,
                previous_index: index - 1,
                previous: times[index - 1],
                value: times[index],
            });
        }
    }
    Ok(dimension)
}

/// Velocities and accelerations at every waypoint, real units, knot-major.
struct KnotDerivatives {
    dimension: usize,
    velocity_mps: Vec<f64>,
    acceleration_mps2: Vec<f64>,
}

impl KnotDerivatives {
    fn velocity(&self, knot: usize, axis: usize) -> f64 {
        self.velocity_mps[knot * self.dimension + axis]
    }
    fn acceleration(&self, knot: usize, axis: usize) -> f64 {
        self.acceleration_mps2[knot * self.dimension + axis]
    }
}

type M2 = [[f64; 2]; 2];

/// Solves the optimality conditions for the interior (v, a).
///
/// Works in normalised time `t / total` (segment durations `eta`). The
/// unknowns at interior waypoint `j` are `ζ = (v / s^{3/2}, a / s^{1/2})` with
/// `s` the geometric mean of the adjacent normalised durations: this makes
/// every Hessian block of order one. The Hessian is block tridiagonal SPD and
/// is factorised once by block Cholesky; each axis is then a forward and a
/// backward sweep.
fn solve_knot_derivatives(
    request: &TrajectoryRequest,
    start_acceleration_mps2: &[f64],
    dimension: usize,
    eta: &[f64],
    total: f64,
) -> Result<KnotDerivatives, TrajectoryError> {
    let segment_count = eta.len();
    let knot_count = segment_count + 1;
    let interior = segment_count - 1;
    let waypoints = &request.waypoints_m;

    let mut velocity_mps = vec![0.0; knot_count * dimension];
    let mut acceleration_mps2 = vec![0.0; knot_count * dimension];
    velocity_mps[..dimension].copy_from_slice(&request.start_velocity_mps);
    velocity_mps[segment_count * dimension..].copy_from_slice(&request.end_velocity_mps);
    acceleration_mps2[..dimension].copy_from_slice(start_acceleration_mps2);

    if interior > 0 {
        // Scale of interior knot j (1..segment_count) stored at j - 1.
        let scale: Vec<f64> = (1..segment_count)
            .map(|j| (eta[j - 1] * eta[j]).sqrt())
            .collect();
        // Gains (velocity, acceleration) of knot j as seen by a segment of
        // normalised duration e: ((s/e)^{3/2}, (s/e)^{1/2}).
        let gains = |j: usize, e: f64| -> [f64; 2] {
            let r = scale[j - 1] / e;
            let sr = r.sqrt();
            [r * sr, sr]
        };

        let mut diag: Vec<M2> = vec![[[0.0; 2]; 2]; interior];
        let mut off: Vec<M2> = vec![[[0.0; 2]; 2]; interior.saturating_sub(1)];
        for (k, &e) in eta.iter().enumerate() {
            let start = (k >= 1).then(|| gains(k, e));
            let end = (k + 1 < segment_count).then(|| gains(k + 1, e));
            if let Some(g) = start {
                add_block(&mut diag[k - 1], &g, &START_ROWS, &g, &START_ROWS);
            }
            if let Some(g) = end {
                add_block(&mut diag[k], &g, &END_ROWS, &g, &END_ROWS);
            }
            if let (Some(gs), Some(ge)) = (start, end) {
                add_block(&mut off[k - 1], &gs, &START_ROWS, &ge, &END_ROWS);
            }
        }

        let factor = BlockCholesky::factor(&diag, &off)?;

        let mut rhs: Vec<[f64; 2]> = vec![[0.0; 2]; interior];
        let mut solution: Vec<[f64; 2]> = vec![[0.0; 2]; interior];
        let v_start = &request.start_velocity_mps;
        let v_end = &request.end_velocity_mps;
        for axis in 0..dimension {
            rhs.iter_mut().for_each(|r| *r = [0.0; 2]);
            for (k, &e) in eta.iter().enumerate() {
                // Known part of z: Δp (Q0 annihilates constants, so only the
                // difference matters), plus the boundary velocities.
                let dp = waypoints[k + 1][axis] - waypoints[k][axis];
                let d0 = if k == 0 {
                    e * v_start[axis] * total
                } else {
                    0.0
                };
                let d1 = if k + 1 == segment_count {
                    e * v_end[axis] * total
                } else {
                    0.0
                };
                // h^2 a in normalised time for a given start acceleration.
                let a0 = if k == 0 {
                    e * e * start_acceleration_mps2[axis] * total * total
                } else {
                    0.0
                };
                let weight = (e * e * e.sqrt()).recip();
                let w = |row: usize| {
                    Q0[row][3] * dp + Q0[row][1] * d0 + Q0[row][4] * d1 + Q0[row][2] * a0
                };
                if k >= 1 {
                    let g = gains(k, e);
                    for a in 0..2 {
                        rhs[k - 1][a] -= weight * g[a] * w(START_ROWS[a]);
                    }
                }
                if k + 1 < segment_count {
                    let g = gains(k + 1, e);
                    for a in 0..2 {
                        rhs[k][a] -= weight * g[a] * w(END_ROWS[a]);
                    }
                }
            }
            factor.solve(&rhs, &mut solution);
            for (i, zeta) in solution.iter().enumerate() {
                let knot = i + 1;
                let s = scale[i];
                let sq = s.sqrt();
                velocity_mps[knot * dimension + axis] = zeta[0] * s * sq / total;
                acceleration_mps2[knot * dimension + axis] = zeta[1] * sq / (total * total);
            }
        }
    }

    Ok(KnotDerivatives {
        dimension,
        velocity_mps,
        acceleration_mps2,
    })
}

/// `block[a][b] += g_row[a] · Q0[rows[a]][cols[b]] · g_col[b]`.
fn add_block(
    block: &mut M2,
    g_row: &[f64; 2],
    rows: &[usize; 2],
    g_col: &[f64; 2],
    cols: &[usize; 2],
) {
    for a in 0..2 {
        for b in 0..2 {
            block[a][b] += g_row[a] * Q0[rows[a]][cols[b]] * g_col[b];
        }
    }
}

/// Block Cholesky factor `A = L Lᵀ` of a block-tridiagonal SPD matrix.
///
/// `lower[i]` is the lower-triangular diagonal block of `L`, and
/// `coupling[i] = lower[i]⁻¹ · A[i][i+1]` so that `L[i+1][i] = coupling[i]ᵀ`.
struct BlockCholesky {
    lower: Vec<M2>,
    coupling: Vec<M2>,
}

impl BlockCholesky {
    fn factor(diag: &[M2], off: &[M2]) -> Result<Self, TrajectoryError> {
        let n = diag.len();
        let mut lower = Vec::with_capacity(n);
        let mut coupling = Vec::with_capacity(n.saturating_sub(1));
        let mut schur = diag[0];
        for i in 0..n {
            let l = cholesky2(&schur).map_err(|pivot| TrajectoryError::SolverBreakdown {
                waypoint: i + 1,
                pivot,
            })?;
            lower.push(l);
            if i + 1 < n {
                // C = L⁻¹ B, column by column.
                let b = off[i];
                let mut c = [[0.0; 2]; 2];
                for col in 0..2 {
                    let y = forward2(&l, [b[0][col], b[1][col]]);
                    c[0][col] = y[0];
                    c[1][col] = y[1];
                }
                // S = D − Cᵀ C.
                let d = diag[i + 1];
                for a in 0..2 {
                    for bb in 0..2 {
                        schur[a][bb] = d[a][bb] - (c[0][a] * c[0][bb] + c[1][a] * c[1][bb]);
                    }
                }
                coupling.push(c);
            }
        }
        Ok(BlockCholesky { lower, coupling })
    }

    fn solve(&self, rhs: &[[f64; 2]], out: &mut [[f64; 2]]) {
        let n = self.lower.len();
        // Forward: L y = r.
        for i in 0..n {
            let mut r = rhs[i];
            if i > 0 {
                let c = &self.coupling[i - 1];
                let y = out[i - 1];
                r[0] -= c[0][0] * y[0] + c[1][0] * y[1];
                r[1] -= c[0][1] * y[0] + c[1][1] * y[1];
            }
            out[i] = forward2(&self.lower[i], r);
        }
        // Backward: Lᵀ x = y.
        for i in (0..n).rev() {
            let mut y = out[i];
            if i + 1 < n {
                let c = &self.coupling[i];
                let x = out[i + 1];
                y[0] -= c[0][0] * x[0] + c[0][1] * x[1];
                y[1] -= c[1][0] * x[0] + c[1][1] * x[1];
            }
            out[i] = backward2(&self.lower[i], y);
        }
    }
}

/// Cholesky of a 2x2 SPD block; `Err(pivot)` if a pivot is not positive finite.
fn cholesky2(s: &M2) -> Result<M2, f64> {
    let p0 = s[0][0];
    if !(p0 > 0.0 && p0.is_finite()) {
        return Err(p0);
    }
    let l00 = p0.sqrt();
    let l10 = s[1][0] / l00;
    let p1 = s[1][1] - l10 * l10;
    if !(p1 > 0.0 && p1.is_finite()) {
        return Err(p1);
    }
    Ok([[l00, 0.0], [l10, p1.sqrt()]])
}

fn forward2(l: &M2, r: [f64; 2]) -> [f64; 2] {
    let y0 = r[0] / l[0][0];
    [y0, (r[1] - l[1][0] * y0) / l[1][1]]
}

fn backward2(l: &M2, y: [f64; 2]) -> [f64; 2] {
    let x1 = y[1] / l[1][1];
    [(y[0] - l[1][0] * x1) / l[0][0], x1]
}

/// Quintic Hermite interpolant on `[0, h]`, coefficients highest power first.
fn hermite_quintic(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, h: f64) -> [f64; 6] {
    let dp = p1 - p0;
    let h2 = h * h;
    let h3 = h2 * h;
    let c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h2) / (2.0 * h3);
    let c4 =
        (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h2) / (2.0 * h3 * h);
    let c5 = (12.0 * dp - 6.0 * (v1 + v0) * h - (a0 - a1) * h2) / (2.0 * h3 * h2);
    [c5, c4, c3, 0.5 * a0, v0, p0]
}

/// Bound on every Horner intermediate of the quintic and its derivatives on
/// `[0, h]`: `120 · Σ |c_n| · max(1, h)ⁿ`.
fn magnitude_bound(c: &[f64; 6], h: f64) -> f64 {
    let m = h.max(1.0);
    let mut power = 1.0;
    let mut sum = 0.0;
    for &cn in c.iter().rev() {
        sum += cn.abs() * power;
        power *= m;
    }
    120.0 * sum
}

/// One axis of one segment, with the derivative coefficients precomputed
/// (ascending powers) so that the setpoint path is a handful of multiply-adds.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisPoly {
    p: [f64; 6],
    v: [f64; 5],
    a: [f64; 4],
    j: [f64; 3],
}

impl AxisPoly {
    fn new(c: &[f64; 6]) -> Self {
        let [c5, c4, c3, c2, c1, c0] = *c;
        AxisPoly {
            p: [c0, c1, c2, c3, c4, c5],
            v: [c1, 2.0 * c2, 3.0 * c3, 4.0 * c4, 5.0 * c5],
            a: [2.0 * c2, 6.0 * c3, 12.0 * c4, 20.0 * c5],
            j: [6.0 * c3, 24.0 * c4, 60.0 * c5],
        }
    }

    /// Position, velocity, acceleration and jerk at local time τ.
    ///
    /// Estrin's scheme (pairs in τ, combined in τ²) instead of plain Horner:
    /// the same operation count with half the dependency depth.
    #[inline(always)]
    fn evaluate(&self, tau: f64) -> (f64, f64, f64, f64) {
        let t2 = tau * tau;
        let p = &self.p;
        let v = &self.v;
        let a = &self.a;
        let j = &self.j;
        let pos = (p[0] + p[1] * tau) + t2 * ((p[2] + p[3] * tau) + t2 * (p[4] + p[5] * tau));
        let vel = (v[0] + v[1] * tau) + t2 * ((v[2] + v[3] * tau) + t2 * v[4]);
        let acc = (a[0] + a[1] * tau) + t2 * (a[2] + a[3] * tau);
        let jerk = (j[0] + j[1] * tau) + t2 * j[2];
        (pos, vel, acc, jerk)
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Which quantity an extremum search maximises.
#[derive(Clone, Copy)]
enum Quantity {
    Speed,
    Acceleration,
}

impl Trajectory {
    /// Number of axes (2 or 3 for UAVs, any positive number is accepted).
    pub fn dimension(&self) -> usize {
        self.dimension
    }

    /// Number of segments λ (waypoints minus one).
    pub fn segment_count(&self) -> usize {
        self.segments.len()
    }

    /// `T_0`, the time of the first waypoint, s.
    pub fn start_time_s(&self) -> f64 {
        self.knot_times_s[0]
    }

    /// `T_λ`, the predefined arrival time at the last waypoint, s. It is the
    /// requested last time, bit for bit.
    pub fn arrival_time_s(&self) -> f64 {
        self.knot_times_s[self.knot_times_s.len() - 1]
    }

    /// The segments, in time order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The state at `t_s`, allocating a new [`State`].
    ///
    /// Times before `T_0` are clamped to `T_0` and times after `T_λ` to `T_λ`
    /// (the trajectory holds its end states; the reported `t_s` is the clamped
    /// time). A NaN time is treated as `T_0`. At and after `T_λ` the state is
    /// exactly the last waypoint, the end velocity and zero acceleration; the
    /// jerk is the plan's at `T_λ` itself and zero after it (holding).
    pub fn state_at(&self, t_s: f64) -> State {
        let mut out = State::zeros(self.dimension);
        self.evaluate_into(t_s, &mut out);
        out
    }

    /// Like [`Trajectory::state_at`] but writes into `out`, for setpoint loops.
    ///
    /// Does not allocate when `out` already has [`Trajectory::dimension`]
    /// axes (e.g. from [`State::zeros`]); otherwise resizes it once. Segment
    /// lookup is a binary search over the waypoint times.
    pub fn evaluate_into(&self, t_s: f64, out: &mut State) {
        let d = self.dimension;
        if out.position_m.len() != d
            || out.velocity_mps.len() != d
            || out.acceleration_mps2.len() != d
            || out.jerk_mps3.len() != d
        {
            out.position_m.resize(d, 0.0);
            out.velocity_mps.resize(d, 0.0);
            out.acceleration_mps2.resize(d, 0.0);
            out.jerk_mps3.resize(d, 0.0);
        }
        let first = self.start_time_s();
        let t = if t_s.is_nan() { first } else { t_s.max(first) };
        if t >= self.arrival_time_s() {
            let end = &self.end_state;
            out.t_s = end.t_s;
            out.position_m.copy_from_slice(&end.position_m);
            out.velocity_mps.copy_from_slice(&end.velocity_mps);
            out.acceleration_mps2
                .copy_from_slice(&end.acceleration_mps2);
            if t > self.arrival_time_s() {
                // Holding: no jerk (at T_λ itself, the plan's own, as it ends).
                out.jerk_mps3.fill(0.0);
            } else {
                out.jerk_mps3.copy_from_slice(&end.jerk_mps3);
            }
            return;
        }
        let (k, tau) = self.locate(t);
        out.t_s = t;
        let coefficients = &self.flat[k * d..(k + 1) * d];
        let axes = coefficients
            .iter()
            .zip(out.position_m.iter_mut())
            .zip(out.velocity_mps.iter_mut())
            .zip(out.acceleration_mps2.iter_mut())
            .zip(out.jerk_mps3.iter_mut());
        for ((((c, p), v), a), j) in axes {
            (*p, *v, *a, *j) = c.evaluate(tau);
        }
    }

    /// Segment index and local time for `T_0 <= t < T_λ`.
    #[inline]
    fn locate(&self, t: f64) -> (usize, f64) {
        let starts = &self.knot_times_s[..self.segments.len()];
        let k = self.lookup.locate(starts, t);
        (k, t - starts[k])
    }

    /// Samples the trajectory at `rate_hz` from `T_0` to `T_λ` inclusive.
    ///
    /// Sample `i` is at `T_0 + i / rate_hz` (computed from `i`, never
    /// accumulated, so there is no drift). If `T_λ` is not on that grid it is
    /// appended as the last sample, so the final setpoint is always the last
    /// waypoint at the predefined arrival time.
    ///
    /// # Errors
    /// [`TrajectoryError::InvalidSampleRate`] unless `rate_hz` is finite and
    /// positive; [`TrajectoryError::TooManySamples`] beyond [`MAX_SAMPLES`].
    pub fn sample(&self, rate_hz: f64) -> Result<Vec<State>, TrajectoryError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(TrajectoryError::InvalidSampleRate { rate_hz });
        }
        let first = self.start_time_s();
        let last = self.arrival_time_s();
        let duration_s = last - first;
        let estimate = duration_s * rate_hz;
        let too_many = |needed: f64| TrajectoryError::TooManySamples {
            rate_hz,
            duration_s,
            needed,
            max: MAX_SAMPLES,
        };
        // Cheap pre-check before any integer conversion; exact check below.
        if !estimate.is_finite() || estimate > MAX_SAMPLES as f64 {
            return Err(too_many(estimate.floor() + 1.0));
        }
        let grid_time = |i: usize| first + (i as f64) / rate_hz;
        // `estimate` is finite and small here, so the cast is exact.
        let mut last_index = estimate.floor() as usize;
        while last_index > 0 && grid_time(last_index) > last {
            last_index -= 1;
        }
        while grid_time(last_index + 1) <= last {
            last_index += 1;
        }
        let append_arrival = grid_time(last_index) < last;
        let count = last_index + 1 + usize::from(append_arrival);
        if count > MAX_SAMPLES {
            return Err(too_many(count as f64));
        }
        let mut samples = Vec::with_capacity(count);
        for i in 0..=last_index {
            samples.push(self.state_at(grid_time(i)));
        }
        if append_arrival {
            samples.push(self.state_at(last));
        }
        Ok(samples)
    }

    /// The jerk integral `∫ |x'''(t)|² dt` over `[T_0, T_λ]`, m²/s⁵.
    ///
    /// Exact up to rounding: jerk² is a quartic per segment and axis, which
    /// 3-point Gauss–Legendre integrates exactly (and as a sum of non-negative
    /// terms, without cancellation).
    pub fn jerk_integral(&self) -> f64 {
        const NODE: f64 = 0.774_596_669_241_483_4; // sqrt(3/5)
        const W_OUTER: f64 = 5.0 / 9.0;
        const W_CENTRE: f64 = 8.0 / 9.0;
        let d = self.dimension;
        let mut total = 0.0;
        for (k, seg) in self.segments.iter().enumerate() {
            let h = seg.t1_s - seg.t0_s;
            let half = 0.5 * h;
            let nodes = [half * (1.0 - NODE), half, half * (1.0 + NODE)];
            let weights = [W_OUTER, W_CENTRE, W_OUTER];
            let mut segment_sum = 0.0;
            for c in &self.flat[k * d..(k + 1) * d] {
                for (&tau, &w) in nodes.iter().zip(weights.iter()) {
                    let j = c.evaluate(tau).3;
                    segment_sum += w * j * j;
                }
            }
            total += half * segment_sum;
        }
        total
    }

    /// The largest speed (norm of velocity) and the earliest time it occurs.
    ///
    /// Exact up to rounding: per segment, the critical points of `|v|²` (roots
    /// of `v·a`, degree ≤ 7) are isolated between the critical points of that
    /// polynomial (recursively) and refined by bisection; segment ends are
    /// candidates too.
    pub fn max_speed(&self) -> Extremum {
        self.maximise(Quantity::Speed)
    }

    /// The largest acceleration norm and the earliest time it occurs.
    ///
    /// Same method as [`Trajectory::max_speed`] with the roots of `a·j`
    /// (degree ≤ 5).
    pub fn max_acceleration(&self) -> Extremum {
        self.maximise(Quantity::Acceleration)
    }

    /// Checks the trajectory against `limits`, reporting each worst case.
    pub fn check_limits(&self, limits: &Limits) -> LimitReport {
        LimitReport {
            speed: LimitCheck::new(limits.max_speed_mps, self.max_speed()),
            acceleration: LimitCheck::new(limits.max_acceleration_mps2, self.max_acceleration()),
        }
    }

    fn maximise(&self, quantity: Quantity) -> Extremum {
        let d = self.dimension;
        let mut best = Extremum {
            value: -1.0,
            t_s: self.start_time_s(),
        };
        let mut best_squared = -1.0;
        let mut roots = Vec::new();
        for (k, seg) in self.segments.iter().enumerate() {
            let h = seg.t1_s - seg.t0_s;
            let polys = &self.flat[k * d..(k + 1) * d];
            // Slope polynomial in u = τ/h ∈ [0, 1] (ascending powers):
            // Σ P'(u)·P''(u) for speed, Σ P''(u)·P'''(u) for acceleration,
            // where P(u) = x(h·u); positive multiples of v·a and a·j.
            let mut slope = [0.0; 8];
            for c in &seg.coefficients {
                let q = scaled_ascending(c, h);
                let d1 = derivative(&q);
                let d2 = derivative(&d1);
                let (f, g) = match quantity {
                    Quantity::Speed => (d1, d2),
                    Quantity::Acceleration => (d2, derivative(&d2)),
                };
                for (i, &fi) in f.iter().enumerate() {
                    for (j, &gj) in g.iter().enumerate() {
                        if i + j < slope.len() {
                            slope[i + j] += fi * gj;
                        }
                    }
                }
            }
            roots.clear();
            roots.push(0.0);
            unit_interval_roots(&slope, &mut roots);
            roots.push(1.0);
            for &u in &roots {
                let (tau, t) = if u >= 1.0 {
                    (h, seg.t1_s)
                } else {
                    (u * h, seg.t0_s + u * h)
                };
                let mut squared = 0.0;
                for c in polys {
                    let (_, v, a, _) = c.evaluate(tau);
                    let x = match quantity {
                        Quantity::Speed => v,
                        Quantity::Acceleration => a,
                    };
                    squared += x * x;
                }
                if squared > best_squared {
                    best_squared = squared;
                    best = Extremum {
                        value: squared.sqrt(),
                        t_s: t,
                    };
                }
            }
        }
        best
    }
}

/// Uniform time buckets narrowing the binary search for the segment.
///
/// Bucket `b` covers `[T_0 + b·w, T_0 + (b+1)·w)` with `w = (T_λ − T_0)/λ`,
/// and records the segments containing its two ends; the binary search then
/// runs over those few segments only. The candidate range is verified
/// against the knot times before use, so rounding in the bucket arithmetic
/// can never give a wrong segment (it falls back to the global search).
#[derive(Debug, Clone, PartialEq)]
struct BucketIndex {
    start_s: f64,
    buckets_per_s: f64,
    /// `first[b]`: segment containing the start of bucket `b`; `first[B]` is
    /// the last segment.
    first: Vec<usize>,
}

impl BucketIndex {
    fn new(starts: &[f64]) -> Self {
        let n = starts.len();
        let start_s = starts[0];
        let bucket_count = n;
        let mut first = Vec::with_capacity(bucket_count + 1);
        // Filled by `plan` only after validation, so the span is positive.
        let span = match starts.last() {
            Some(&last_start) if n > 1 => last_start - start_s,
            _ => 0.0,
        };
        // Buckets span [T_0, T_λ); use the last start to keep them populated
        // when the final segment is long. The exact choice only affects speed.
        let width = if span > 0.0 {
            span / bucket_count as f64
        } else {
            1.0
        };
        let mut k = 0;
        for b in 0..bucket_count {
            let t = start_s + b as f64 * width;
            while k + 1 < n && starts[k + 1] <= t {
                k += 1;
            }
            first.push(k);
        }
        first.push(n - 1);
        BucketIndex {
            start_s,
            buckets_per_s: width.recip(),
            first,
        }
    }

    /// `max{k : starts[k] <= t}` for `t >= starts[0]`.
    #[inline]
    fn locate(&self, starts: &[f64], t: f64) -> usize {
        let n = starts.len();
        let buckets = self.first.len() - 1;
        // The float-to-int cast saturates, so huge or odd values are safe.
        let b = (((t - self.start_s) * self.buckets_per_s) as usize).min(buckets - 1);
        let lo = self.first[b];
        let hi = self.first[b + 1];
        if starts[lo] <= t && (hi + 1 >= n || starts[hi + 1] > t) {
            lo + starts[lo + 1..=hi].partition_point(|&x| x <= t)
        } else {
            starts.partition_point(|&x| x <= t).saturating_sub(1)
        }
    }
}

/// Coefficients of `P(u) = x(h·u)` in ascending powers: `c_n · hⁿ`.
fn scaled_ascending(c: &[f64; 6], h: f64) -> [f64; 8] {
    let mut q = [0.0; 8];
    let mut power = 1.0;
    for (n, &cn) in c.iter().rev().enumerate() {
        q[n] = cn * power;
        power *= h;
    }
    q
}

/// Derivative of an ascending-power polynomial of degree < 8.
fn derivative(p: &[f64; 8]) -> [f64; 8] {
    let mut d = [0.0; 8];
    for n in 1..8 {
        d[n - 1] = p[n] * n as f64;
    }
    d
}

fn horner_ascending(p: &[f64], u: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &c| acc * u + c)
}

/// Appends the sign-change roots in `(0, 1)` of the ascending polynomial `p`.
///
/// Recursive isolation: between consecutive roots of `p'` (plus a uniform
/// grid as insurance) `p` is monotonic, so each sign change there brackets
/// exactly one root, refined by bisection. Roots of even multiplicity (no sign
/// change) are not extrema of the quantity whose slope `p` is, so missing them
/// is harmless.
fn unit_interval_roots(p: &[f64], out: &mut Vec<f64>) {
    let mut degree = p.len();
    while degree > 0 && p[degree - 1] == 0.0 {
        degree -= 1;
    }
    if degree <= 1 {
        return; // constant (or zero): no sign changes
    }
    let p = &p[..degree];
    let dp: Vec<f64> = p[1..]
        .iter()
        .enumerate()
        .map(|(n, &c)| c * (n + 1) as f64)
        .collect();
    let mut breaks: Vec<f64> = (0..=ROOT_GRID)
        .map(|i| i as f64 / ROOT_GRID as f64)
        .collect();
    unit_interval_roots(&dp, &mut breaks);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup();
    for w in breaks.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let f_lo = horner_ascending(p, lo);
        let f_hi = horner_ascending(p, hi);
        if f_lo == 0.0 {
            if lo > 0.0 {
                out.push(lo);
            }
            continue;
        }
        if f_hi == 0.0 || (f_lo < 0.0) == (f_hi < 0.0) {
            continue; // a zero at `hi` is pushed as the next interval's `lo`
        }
        let lo_negative = f_lo < 0.0;
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            let f_mid = horner_ascending(p, mid);
            if f_mid == 0.0 {
                lo = mid;
                hi = mid;
                break;
            }
            if (f_mid < 0.0) == lo_negative {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        out.push(lo);
        if hi > lo {
            out.push(hi);
        }
    }
}
