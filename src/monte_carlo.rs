//! Endpoint targets by Monte Carlo (model section 7, paper eqs. 5-6, Appendix C).
//!
//! A receiver knows where it *believes* it is (its fix) but not where it is. This
//! module draws samples of where it really is — re-solving the fix with fresh
//! bearing noise and fresh transmitter-position errors (a parametric bootstrap) —
//! and chooses the endpoint target that minimises the sample mean of the paper's
//! objective `P1 |rho' - rho*| + P2 |theta' - theta*|` (theta in degrees), subject
//! to the paper's correction constraints `|rho' - rho*| <= k1 |rho - rho*|` and
//! `|theta' - theta*| <= k2 |theta - theta*|` holding with a stated probability.
//!
//! Sample `i` of seed `s` is drawn from its own ChaCha stream (`s`, stream `i`), so
//! the same seed gives the same random words on any machine, and samples drawn
//! in several calls and merged give exactly what one call gives. The target is
//! the same bit for bit wherever the same build runs on the same platform (OS,
//! C library, architecture): the normal samples (rand_distr's ziggurat calls
//! `exp` and `ln`), the polar conversions (`sin`, `cos`, `atan2`) and the
//! re-solved fixes go through the platform's maths library, whose last bits
//! differ between, say, glibc, musl and macOS. Across platforms targets agree
//! to those last bits, not beyond. Noise-free, every sample is the fix itself
//! and the target is the slot.
//!
//! This module knows nothing about rounds, messages or time.

use crate::fix::{check_request, solve_perturbed, Angle, Bearing, FixRequest, Observation, Source};
use crate::geometry::{
    atan2_fast, atan_taylor, atan_terms, to_polar, wrap_angle_rad, Polar, UavId,
};
use crate::sample_stream::{self, SampleStream};
use nalgebra::{Matrix2, Vector2};
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use std::f64::consts::PI;
use std::ops::Range;
use thiserror::Error;
use wide::{f64x4, CmpLe};

/// Where the samples of the UAV's true position come from.
#[derive(Debug, Clone)]
pub enum SampleSource {
    /// Re-solve the fix problem as measured (transmitters with their believed
    /// positions and covariances, the bearings or angles, the noise level) with
    /// fresh noise and fresh transmitter errors: a parametric bootstrap for a UAV
    /// that fixes itself alone.
    Resolve(FixRequest),
    /// A Gaussian about the estimate with this covariance, metres squared: for an
    /// estimate that already carries its uncertainty (the pooled estimator).
    Gaussian {
        /// Covariance of the position estimate, m^2 (positive semi-definite).
        covariance_m2: Matrix2<f64>,
    },
}

/// What the target is chosen for.
#[derive(Debug, Clone)]
pub struct TargetProblem {
    /// Where the samples come from.
    pub source: SampleSource,
    /// Where the UAV believes it is (its fix or estimate), metres.
    pub fix_m: Vector2<f64>,
    /// The UAV's slot, metres, formation frame (origin at the cluster centre).
    pub slot_m: Vector2<f64>,
    /// Distance weight `P1`.
    pub distance_weight: f64,
    /// Angle weight `P2`.
    pub angle_weight: f64,
    /// Distance correction coefficient `k1` in [0, 1].
    pub k1: f64,
    /// Angle correction coefficient `k2` in [0, 1].
    pub k2: f64,
    /// Probability with which both constraints must hold, in [0, 1].
    pub constraint_probability: f64,
}

/// Errors of the target computation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TargetError {
    /// A parameter outside its range.
    #[error("{name} = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// Parameter.
        name: &'static str,
        /// Value given.
        value: f64,
        /// Allowed range.
        allowed: &'static str,
    },
    /// No sample could be solved (each re-solve failed).
    #[error("none of the {drawn} Monte Carlo samples could be solved; first failure: {first}")]
    NoUsableSample {
        /// Samples drawn.
        drawn: usize,
        /// The first solver failure.
        first: String,
    },
    /// The slot sits at the cluster centre: polar deviations are undefined there.
    #[error("the slot ({x}, {y}) is at the cluster centre; the centre UAV does not adjust")]
    SlotAtCentre {
        /// Slot x, metres.
        x: f64,
        /// Slot y, metres.
        y: f64,
    },
    /// Samples of different problems or seeds cannot be merged.
    #[error("cannot merge samples: {0}")]
    Merge(String),
}

/// Samples of where the UAV really is, as offsets from its fix.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleSet {
    seed: u64,
    range: Range<u64>,
    /// `true position - fix` of every solvable sample, in sample order.
    offsets_m: Vec<Vector2<f64>>,
    failed: usize,
    first_failure: Option<String>,
}

impl SampleSet {
    /// Samples drawn (solved or not).
    pub fn drawn(&self) -> usize {
        self.range.end.saturating_sub(self.range.start) as usize
    }

    /// Samples whose re-solve failed (left out of the target).
    pub fn failed(&self) -> usize {
        self.failed
    }

    /// The offsets `true position - fix`, metres.
    pub fn offsets_m(&self) -> &[Vector2<f64>] {
        &self.offsets_m
    }

    /// Appends the samples of `next`, which must continue this set's range and
    /// come from the same seed (the caller keeps the problem the same).
    pub fn merge(mut self, next: SampleSet) -> Result<SampleSet, TargetError> {
        if next.seed != self.seed {
            return Err(TargetError::Merge(format!(
                "seeds differ ({} and {})",
                self.seed, next.seed
            )));
        }
        if next.range.start != self.range.end {
            return Err(TargetError::Merge(format!(
                "ranges {:?} and {:?} do not join",
                self.range, next.range
            )));
        }
        self.range.end = next.range.end;
        self.offsets_m.extend(next.offsets_m);
        self.failed += next.failed;
        if self.first_failure.is_none() {
            self.first_failure = next.first_failure;
        }
        Ok(self)
    }
}

/// The chosen endpoint target and what it is expected to achieve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EndpointTarget {
    /// Where the UAV should fly to, in the frame it believes in, metres.
    pub target_m: Vector2<f64>,
    /// The commanded displacement `target - fix`, metres.
    pub displacement_m: Vector2<f64>,
    /// Sample mean of the paper's objective after the move.
    pub expected_cost: f64,
    /// Fraction of samples for which both correction constraints hold after the move.
    pub constraint_probability: f64,
    /// Whether that fraction reaches the required probability. When no target near
    /// the cost optimum reaches it (the UAV is already within its own uncertainty
    /// of its slot), the target is the cost optimum and this is false.
    pub constraint_met: bool,
    /// Samples used (solvable ones).
    pub samples: usize,
    /// Samples whose re-solve failed.
    pub failed_samples: usize,
}

/// Most samples [`endpoint_target`] draws (`target.samples` is bounded the
/// same): 10 million, 160 MB of offsets.
pub const MAX_SAMPLES: usize = 10_000_000;

/// Draws samples `range` of `seed` from the problem's sample source. Memory
/// is reserved for at most [`MAX_SAMPLES`] up front (a longer range grows as
/// it is drawn; `Vec::with_capacity` of `u64::MAX` would abort).
pub fn draw_samples(problem: &TargetProblem, seed: u64, range: Range<u64>) -> SampleSet {
    let reserved = range
        .end
        .saturating_sub(range.start)
        .min(MAX_SAMPLES as u64);
    let mut offsets_m = Vec::with_capacity(usize::try_from(reserved).unwrap_or(MAX_SAMPLES));
    let mut failed = 0;
    let mut first_failure = None;
    match &problem.source {
        SampleSource::Gaussian { covariance_m2 } => {
            let l = cholesky_psd(covariance_m2);
            // Four samples' streams at a time (see `crate::sample_stream`): the
            // same words as `sample_rng(seed, i)`.
            let key = sample_stream::key_words(seed);
            let mut i = range.start;
            while i < range.end {
                let lanes = (range.end - i).min(4) as usize;
                let streams = [0, 1, 2, 3].map(|k| i.wrapping_add(k));
                let blocks = sample_stream::first_blocks(&key, streams);
                for (block, &stream) in blocks.iter().zip(&streams).take(lanes) {
                    let mut rng = SampleStream::new(block, seed, stream);
                    let z = Vector2::new(
                        StandardNormal.sample(&mut rng),
                        StandardNormal.sample(&mut rng),
                    );
                    offsets_m.push(l * z);
                }
                i += lanes as u64;
            }
        }
        SampleSource::Resolve(original) => {
            let sigma = original.options.bearing_stddev_rad.max(0.0);
            let chol: Vec<Matrix2<f64>> = original
                .transmitters
                .iter()
                .map(|t| cholesky_psd(&t.covariance_m2))
                .collect();
            let mut request = original.clone();
            request.prior_m = problem.fix_m;
            // What the noise cannot change is checked once: a request that
            // fails here fails every sample, with the message naming the
            // request's bad field (before the noise, so an infinite
            // covariance is named as such, not as the position it moved).
            if let Err(e) = check_request(&request) {
                return SampleSet {
                    seed,
                    offsets_m,
                    failed: range.end.saturating_sub(range.start) as usize,
                    first_failure: (range.end > range.start).then(|| e.to_string()),
                    range,
                };
            }
            let identified = identified_sources(&request);
            // Two blocks of four samples' streams at a time (see
            // `crate::sample_stream`): the same words as `sample_rng(seed, i)`.
            let key = sample_stream::key_words(seed);
            let mut blocks = [[0u32; 32]; 4];
            for i in range.clone() {
                let lane = (i - range.start) % 4;
                if lane == 0 {
                    blocks = sample_stream::first_two_blocks(
                        &key,
                        [0, 1, 2, 3].map(|k| i.wrapping_add(k)),
                    );
                }
                let mut rng = SampleStream::from_words(&blocks[lane as usize], seed, i);
                let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
                // Transmitters first, then the measurements, in a fixed order: the
                // draw of sample i depends on nothing but (seed, i).
                for ((t, orig), l) in request
                    .transmitters
                    .iter_mut()
                    .zip(&original.transmitters)
                    .zip(&chol)
                {
                    let z = Vector2::new(normal(), normal());
                    t.position_m = orig.position_m + l * z;
                }
                match (&mut request.observation, &original.observation) {
                    (Observation::Bearings(now), Observation::Bearings(orig)) => {
                        for (b, o) in now.iter_mut().zip(orig) {
                            *b = Bearing {
                                bearing_rad: wrap_angle_rad(o.bearing_rad + sigma * normal()),
                                ..*o
                            };
                        }
                    }
                    (Observation::Angles(now), Observation::Angles(orig)) => {
                        // An angle is |wrap(beta_a - beta_b)|: angles that share a
                        // transmitter share its bearing noise. Draw one noise per
                        // transmitter (in order of first appearance) and perturb each
                        // angle by the signed difference, with the sign the fix
                        // predicts; reflect past pi as |wrap(.)| does.
                        let mut sources: Vec<(Source, f64)> = Vec::new();
                        let mut noise_of = |src: Source, normal: &mut dyn FnMut() -> f64| {
                            if let Some(&(_, e)) = sources.iter().find(|(s, _)| *s == src) {
                                e
                            } else {
                                let e = sigma * normal();
                                sources.push((src, e));
                                e
                            }
                        };
                        for (a, o) in now.iter_mut().zip(orig) {
                            let ea = noise_of(o.a, &mut normal);
                            let eb = noise_of(o.b, &mut normal);
                            let sign =
                                predicted_sign(original, &identified, problem.fix_m, o.a, o.b);
                            let noisy = (o.angle_rad + sign * (ea - eb)).abs();
                            *a = Angle {
                                angle_rad: if noisy > PI { 2.0 * PI - noisy } else { noisy },
                                ..*o
                            };
                        }
                    }
                    _ => {}
                }
                match solve_perturbed(&request) {
                    // The re-solved fix scatters about the fix as the fix scatters
                    // about the truth, so the truth scatters about the fix the other
                    // way round.
                    Ok(fix) => offsets_m.push(problem.fix_m - fix.position_m),
                    Err(e) => {
                        failed += 1;
                        if first_failure.is_none() {
                            first_failure = Some(e.to_string());
                        }
                    }
                }
            }
        }
    }
    SampleSet {
        seed,
        range,
        offsets_m,
        failed,
        first_failure,
    }
}

/// For unsigned angles with anonymous ends, the transmitter the fix of the
/// original angles identifies for each (the fix lists the distinct sources'
/// transmitters in order of first appearance, `a` before `b`); empty when
/// there is none or the fix fails.
fn identified_sources(request: &FixRequest) -> Vec<(Source, UavId)> {
    let Observation::Angles(angles) = &request.observation else {
        return Vec::new();
    };
    let anonymous = |s: &Source| matches!(s, Source::Unknown(_));
    if !angles.iter().any(|a| anonymous(&a.a) || anonymous(&a.b)) {
        return Vec::new();
    }
    let Ok(fix) = solve_perturbed(request) else {
        return Vec::new();
    };
    let mut sources: Vec<Source> = Vec::new();
    for s in angles.iter().flat_map(|a| [a.a, a.b]) {
        if !sources.contains(&s) {
            sources.push(s);
        }
    }
    sources.into_iter().zip(fix.transmitter_ids).collect()
}

/// The sign of `wrap(phi_a - phi_b)` seen from `at`, from the transmitters'
/// positions: an anonymous one's is the one `identified` names. +1 when one
/// cannot be placed.
///
/// Angles that share a transmitter share its noise, and how depends on this
/// sign: taking +1 for an angle with an anonymous end, whose true sign is -1,
/// made the perturbed angles inconsistent, and the samples' scatter 0.19 of
/// the fix's covariance.
fn predicted_sign(
    request: &FixRequest,
    identified: &[(Source, UavId)],
    at: Vector2<f64>,
    a: Source,
    b: Source,
) -> f64 {
    let position = |s: Source| {
        let id = match s {
            Source::Known(id) => id,
            Source::Unknown(_) => identified.iter().find(|(k, _)| *k == s)?.1,
        };
        request
            .transmitters
            .iter()
            .find(|t| t.id == id)
            .map(|t| t.position_m)
    };
    match (position(a), position(b)) {
        (Some(qa), Some(qb)) => {
            let (da, db) = (qa - at, qb - at);
            if wrap_angle_rad(da.y.atan2(da.x) - db.y.atan2(db.x)) < 0.0 {
                -1.0
            } else {
                1.0
            }
        }
        _ => 1.0,
    }
}

/// Draws `samples` samples of `seed` and chooses the target.
pub fn endpoint_target(
    problem: &TargetProblem,
    seed: u64,
    samples: usize,
) -> Result<EndpointTarget, TargetError> {
    validate(problem)?;
    if samples > MAX_SAMPLES {
        return Err(TargetError::OutOfRange {
            name: "samples",
            value: samples as f64,
            allowed: "at most MAX_SAMPLES (10,000,000)",
        });
    }
    let set = draw_samples(problem, seed, 0..samples as u64);
    choose_target(problem, &set)
}

/// The compass search stops refining at this step: ten micrometres, far below
/// anything a UAV flies (and below the 0.1 mm of the paper's figures).
pub const MIN_SEARCH_STEP_M: f64 = 1e-5;

/// Chooses the target that minimises the sample mean of the paper's objective
/// subject to the constraints holding with the required probability.
///
/// The search is deterministic: it starts from the linearised optimum (the slot
/// shifted by the median sample offset, radially and along the circle) and refines
/// it by a compass search in polar coordinates with halving steps, comparing
/// candidates first by feasibility, then by cost.
pub fn choose_target(
    problem: &TargetProblem,
    set: &SampleSet,
) -> Result<EndpointTarget, TargetError> {
    validate(problem)?;
    if set.offsets_m.is_empty() {
        return Err(TargetError::NoUsableSample {
            drawn: set.drawn(),
            first: set
                .first_failure
                .clone()
                .unwrap_or_else(|| "no samples were drawn".into()),
        });
    }
    let slot = to_polar(problem.slot_m);
    // The slot's direction: angular deviations are measured from it directly
    // (atan2 of cross and dot products), which needs no wrapping.
    let s_hat = problem.slot_m / slot.rho_m;
    let columns = SlotFrameSamples::new(problem, set, s_hat, slot.rho_m);
    let evaluate = |candidate: Polar| -> Score {
        let sums = columns.deviation_sums(candidate.to_cartesian());
        let n = set.offsets_m.len() as f64;
        let probability = sums.held as f64 / n;
        Score {
            // The paper's objective: metres and degrees.
            cost: (problem.distance_weight * sums.radial_m
                + problem.angle_weight * sums.angular_rad.to_degrees())
                / n,
            probability,
            feasible: probability >= problem.constraint_probability,
        }
    };
    // Linearised start: radial and tangential components of the offsets at the slot.
    let radial_dir = Vector2::new(slot.theta_rad.cos(), slot.theta_rad.sin());
    let tangential_dir = Vector2::new(-radial_dir.y, radial_dir.x);
    let mut radial: Vec<f64> = set.offsets_m.iter().map(|e| e.dot(&radial_dir)).collect();
    let mut tangential: Vec<f64> = set
        .offsets_m
        .iter()
        .map(|e| e.dot(&tangential_dir) / slot.rho_m)
        .collect();
    let mut best = Polar {
        rho_m: slot.rho_m - median(&mut radial),
        theta_rad: slot.theta_rad - median(&mut tangential),
    };
    let mut best_score = evaluate(best);
    let spread_m = set
        .offsets_m
        .iter()
        .map(|e| e.norm())
        .fold(0.0_f64, f64::max);
    // Steps from the RMS sample offset (the start is the linearised optimum, so
    // the optimum is within a few of those, and a step that improves is taken
    // again before it is halved) down to MIN_SEARCH_STEP_M.
    let rms_m = (set.offsets_m.iter().map(|e| e.norm_squared()).sum::<f64>()
        / set.offsets_m.len() as f64)
        .sqrt();
    let mut step_m = rms_m.max(1e-9 * slot.rho_m);
    let min_step_m = MIN_SEARCH_STEP_M.max(1e-10 * slot.rho_m);
    // The cap only guards against a pathological plateau; a search halves its step
    // about 40 times and moves a few times per step.
    let mut evaluations_left = 4 * 4096;
    const DIRECTIONS: [(f64, f64); 4] = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)];
    let mut first_direction = 0usize;
    while step_m > min_step_m && spread_m > 0.0 && evaluations_left > 0 {
        evaluations_left -= 4;
        // First improvement: the first direction that improves is taken (and
        // tried first again), so a moving search costs fewer evaluations.
        let mut improved = false;
        for k in 0..4 {
            let (dr, dt) = DIRECTIONS[(first_direction + k) % 4];
            let candidate = Polar {
                rho_m: best.rho_m + dr * step_m,
                theta_rad: best.theta_rad + dt * step_m / slot.rho_m,
            };
            let score = evaluate(candidate);
            if score.better_than(&best_score) {
                best = candidate;
                best_score = score;
                improved = true;
                first_direction = (first_direction + k) % 4;
                break;
            }
        }
        if !improved {
            step_m *= 0.5;
        }
    }
    // With no spread at all (noise-free) the start is the slot itself: return the
    // slot's own coordinates rather than a polar round trip of them.
    let target_m = if spread_m == 0.0 {
        problem.slot_m
    } else {
        best.to_cartesian()
    };
    Ok(EndpointTarget {
        target_m,
        displacement_m: target_m - problem.fix_m,
        expected_cost: best_score.cost,
        constraint_probability: best_score.probability,
        constraint_met: best_score.feasible,
        samples: set.offsets_m.len(),
        failed_samples: set.failed,
    })
}

#[derive(Debug, Clone, Copy)]
struct Score {
    cost: f64,
    probability: f64,
    feasible: bool,
}

impl Score {
    fn better_than(&self, other: &Score) -> bool {
        match (self.feasible, other.feasible) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => self.cost < other.cost,
            // Neither holds the constraints with the required probability: the UAV
            // is within its own uncertainty of its slot, where no move can promise
            // to halve a deviation nobody knows. Chasing probability there would
            // push the target off the slot; the cost optimum is the honest answer.
            (false, false) => self.cost < other.cost,
        }
    }
}

fn validate(problem: &TargetProblem) -> Result<(), TargetError> {
    let unit = |name: &'static str, value: f64| {
        if (0.0..=1.0).contains(&value) {
            Ok(())
        } else {
            Err(TargetError::OutOfRange {
                name,
                value,
                allowed: "[0, 1]",
            })
        }
    };
    unit("k1", problem.k1)?;
    unit("k2", problem.k2)?;
    unit("constraint_probability", problem.constraint_probability)?;
    unit("distance_weight", problem.distance_weight)?;
    unit("angle_weight", problem.angle_weight)?;
    for (name, v) in [
        ("fix x", problem.fix_m.x),
        ("fix y", problem.fix_m.y),
        ("slot x", problem.slot_m.x),
        ("slot y", problem.slot_m.y),
    ] {
        if !v.is_finite() {
            return Err(TargetError::OutOfRange {
                name,
                value: v,
                allowed: "finite",
            });
        }
    }
    if let SampleSource::Gaussian { covariance_m2 } = &problem.source {
        // Scaled by its largest entry first: the determinant of a valid
        // covariance of 1e200 m^2 overflowed to NaN and was refused.
        let scale = covariance_m2.amax();
        let c = &if scale > 0.0 && scale.is_finite() {
            covariance_m2 / scale
        } else {
            *covariance_m2
        };
        let symmetric =
            (c[(0, 1)] - c[(1, 0)]).abs() <= 1e-9 * (c[(0, 0)].abs() + c[(1, 1)].abs()).max(1e-300);
        let psd = c[(0, 0)] >= 0.0
            && c[(1, 1)] >= 0.0
            && c[(0, 0)] * c[(1, 1)] - c[(0, 1)] * c[(1, 0)]
                >= -1e-12 * (c[(0, 0)] * c[(1, 1)]).max(1e-300);
        if !c.iter().all(|v| v.is_finite()) || !symmetric || !psd {
            return Err(TargetError::OutOfRange {
                name: "covariance_m2",
                value: covariance_m2.iter().copied().fold(f64::NAN, f64::max),
                allowed: "finite, symmetric, positive semi-definite",
            });
        }
    }
    if problem.slot_m.norm() == 0.0 {
        return Err(TargetError::SlotAtCentre {
            x: problem.slot_m.x,
            y: problem.slot_m.y,
        });
    }
    Ok(())
}

/// Lanes of the search's sums: sample `i` adds to lane `i % LANES` and the lanes
/// are added in a fixed order, so the sums do not depend on the vector width while
/// the compiler keeps the lanes in vector registers.
const LANES: usize = 4;

/// Sums over the samples of their deviations from the slot after a move.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DeviationSums {
    /// Sum of `|rho - rho_slot|`, metres.
    radial_m: f64,
    /// Sum of `|theta - theta_slot|`, radians.
    angular_rad: f64,
    /// Samples whose both deviations stay within their bounds.
    held: usize,
}

/// The sample offsets in the slot's frame (along and across the slot's
/// direction) and each sample's bounds, as columns: the compass search's inner
/// loop reads nothing else.
struct SlotFrameSamples {
    along_m: Vec<f64>,
    across_m: Vec<f64>,
    rho_bound_m: Vec<f64>,
    theta_bound_rad: Vec<f64>,
    s_hat: Vector2<f64>,
    rho_slot_m: f64,
    /// Largest `|along|` and `|across|` (infinite if any offset is not finite):
    /// they bound every sample's angle from the slot before a pass.
    max_along_m: f64,
    max_across_m: f64,
}

impl SlotFrameSamples {
    /// The columns of `set`; each sample's bounds are `k1` and `k2` times its
    /// deviations before the move (at the fix).
    fn new(problem: &TargetProblem, set: &SampleSet, s_hat: Vector2<f64>, rho_slot_m: f64) -> Self {
        let n = set.offsets_m.len();
        let mut columns = SlotFrameSamples {
            along_m: Vec::with_capacity(n),
            across_m: Vec::with_capacity(n),
            rho_bound_m: Vec::with_capacity(n),
            theta_bound_rad: Vec::with_capacity(n),
            s_hat,
            rho_slot_m,
            max_along_m: 0.0,
            max_across_m: 0.0,
        };
        let (fix_along, fix_across) = columns.in_slot_frame(problem.fix_m);
        for e in &set.offsets_m {
            let (a, c) = columns.in_slot_frame(*e);
            let (dr, dt) = deviation_in_slot_frame(fix_along + a, fix_across + c, rho_slot_m);
            columns.along_m.push(a);
            columns.across_m.push(c);
            columns.rho_bound_m.push(problem.k1 * dr);
            columns.theta_bound_rad.push(problem.k2 * dt);
            columns.max_along_m = max_abs(columns.max_along_m, a);
            columns.max_across_m = max_abs(columns.max_across_m, c);
        }
        columns
    }

    /// `(s_hat . v, s_hat x v)`.
    fn in_slot_frame(&self, v: Vector2<f64>) -> (f64, f64) {
        (
            self.s_hat.x * v.x + self.s_hat.y * v.y,
            self.s_hat.x * v.y - self.s_hat.y * v.x,
        )
    }

    /// The deviation sums with the UAV moved to `target_m`.
    ///
    /// When every sample's angle from the slot is provably within 1/8 (the
    /// common case by far: samples scatter by metres about a target near a slot
    /// 100 m out), the arctangent is the series truncated to the terms that
    /// bound needs, with no branch in the loop; otherwise each sample goes
    /// through [`deviation_in_slot_frame`].
    fn deviation_sums(&self, target_m: Vector2<f64>) -> DeviationSums {
        let (along, across) = self.in_slot_frame(target_m);
        // Below this, squares of coordinates cannot overflow.
        const SAFE_M: f64 = 1e150;
        let lowest_along = along - self.max_along_m;
        let highest_across = across.abs() + self.max_across_m;
        let terms =
            if lowest_along > 0.0 && along + self.max_along_m < SAFE_M && highest_across < SAFE_M {
                atan_terms(highest_across / lowest_along)
            } else {
                None
            };
        match terms {
            Some(1) => self.series_sums::<1>(along, across),
            Some(2) => self.series_sums::<2>(along, across),
            Some(3) => self.series_sums::<3>(along, across),
            Some(4) => self.series_sums::<4>(along, across),
            Some(5) => self.series_sums::<5>(along, across),
            Some(6) => self.series_sums::<6>(along, across),
            Some(7) => self.series_sums::<7>(along, across),
            Some(8) => self.series_sums::<8>(along, across),
            Some(_) => self.series_sums::<9>(along, across),
            None => {
                let rho_slot = self.rho_slot_m;
                self.sums_with(along, across, |x, y| {
                    deviation_in_slot_frame(x, y, rho_slot)
                })
            }
        }
    }

    /// The sums with the arctangent's series to `K` terms, four samples at a
    /// time in vector registers: in one 256-bit register where the CPU has AVX
    /// (checked at run time; the check is cached), otherwise in two 128-bit
    /// halves (the baseline x86-64 build has only SSE2). The two give the same
    /// sums to the bit (a test checks it), so a target does not depend on the
    /// machine.
    fn series_sums<const K: usize>(&self, along: f64, across: f64) -> DeviationSums {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, as just checked.
            return unsafe { self.series_sums_avx::<K>(along, across) };
        }
        self.series_sums_lanes::<K>(along, across)
    }

    /// [`Self::series_sums_lanes`] and its [`atan_taylor`] written out again in
    /// AVX intrinsics: the same IEEE operations on the same operands in the same
    /// order, lane `k` holding sample `i` with `i % 4 == k`. rustc never fuses a
    /// multiply and an add, so nothing is contracted.
    /// `avx_sums_are_the_portable_sums_to_the_bit` keeps the two copies the
    /// same. It cuts the cost of choosing a target by about 40 % (benches/monte_carlo.rs,
    /// `choose_target_gaussian_10k`; docs/benchmarks.md).
    ///
    /// # Safety
    ///
    /// The CPU must have AVX. (An `unsafe fn` rather than a safe one with the
    /// target feature, which needs Rust 1.86, above this crate's
    /// rust-version.)
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn series_sums_avx<const K: usize>(&self, along: f64, across: f64) -> DeviationSums {
        use crate::geometry::ATAN_TAYLOR;
        use std::arch::x86_64::{
            __m256d, _mm256_add_pd, _mm256_and_pd, _mm256_andnot_pd, _mm256_cmp_pd, _mm256_div_pd,
            _mm256_mul_pd, _mm256_set1_pd, _mm256_setr_pd, _mm256_sqrt_pd, _mm256_sub_pd,
            _CMP_LE_OQ,
        };
        let rho_slot = self.rho_slot_m;
        let (along4, across4, rho_slot4) = (
            _mm256_set1_pd(along),
            _mm256_set1_pd(across),
            _mm256_set1_pd(rho_slot),
        );
        // `|v|` clears the sign bit, as `f64::abs` does.
        let sign = _mm256_set1_pd(-0.0);
        let one = _mm256_set1_pd(1.0);
        let zero = _mm256_set1_pd(0.0);
        let (mut radial, mut angular, mut held) = (zero, zero, zero);
        let (chunks, tail) = self.chunks();
        for (a, c, rb, tb) in chunks {
            let x = _mm256_add_pd(along4, _mm256_setr_pd(a[0], a[1], a[2], a[3]));
            let y = _mm256_add_pd(across4, _mm256_setr_pd(c[0], c[1], c[2], c[3]));
            let r = _mm256_sqrt_pd(_mm256_add_pd(_mm256_mul_pd(x, x), _mm256_mul_pd(y, y)));
            let dr = _mm256_andnot_pd(sign, _mm256_sub_pd(r, rho_slot4));
            // `atan_taylor(y / x, K)`, operation for operation.
            let t = _mm256_div_pd(y, x);
            let t2 = _mm256_mul_pd(t, t);
            let mut q = _mm256_set1_pd(ATAN_TAYLOR[K - 1]);
            for &coefficient in ATAN_TAYLOR[..K - 1].iter().rev() {
                q = _mm256_add_pd(_mm256_set1_pd(coefficient), _mm256_mul_pd(t2, q));
            }
            let dt = _mm256_andnot_pd(sign, _mm256_mul_pd(t, q));
            radial = _mm256_add_pd(radial, dr);
            angular = _mm256_add_pd(angular, dt);
            let within = _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_LE_OQ>(dr, _mm256_setr_pd(rb[0], rb[1], rb[2], rb[3])),
                _mm256_cmp_pd::<_CMP_LE_OQ>(dt, _mm256_setr_pd(tb[0], tb[1], tb[2], tb[3])),
            );
            held = _mm256_add_pd(held, _mm256_and_pd(within, one));
        }
        // `__m256d` is four `f64`s, lane 0 first, with no invalid bit patterns.
        let (radial, angular, held) = (
            std::mem::transmute::<__m256d, [f64; 4]>(radial),
            std::mem::transmute::<__m256d, [f64; 4]>(angular),
            std::mem::transmute::<__m256d, [f64; 4]>(held),
        );
        let mut sums = LaneSums {
            radial_m: radial,
            angular_rad: angular,
            // Counts up to 2^53 are exact in f64.
            held: held.map(|h| h as usize),
        };
        sums.add_scalar(std::iter::empty(), tail, along, across, |x, y| {
            (
                ((x * x + y * y).sqrt() - rho_slot).abs(),
                atan_taylor(y / x, K, |c| c).abs(),
            )
        });
        sums.total()
    }

    /// The sums with the series to `K` terms, lane by lane. Each lane does what
    /// [`Self::sums_with`] does for its samples, operation for operation (IEEE
    /// operations, no fused multiply-add), so the sums do not depend on the
    /// vector width.
    #[inline(always)]
    fn series_sums_lanes<const K: usize>(&self, along: f64, across: f64) -> DeviationSums {
        let rho_slot = self.rho_slot_m;
        let (along4, across4, rho_slot4) = (
            f64x4::splat(along),
            f64x4::splat(across),
            f64x4::splat(rho_slot),
        );
        let (mut radial, mut angular, mut held) = (f64x4::ZERO, f64x4::ZERO, f64x4::ZERO);
        let lanes = |v: &[f64]| f64x4::from([v[0], v[1], v[2], v[3]]);
        let (chunks, tail) = self.chunks();
        for (a, c, rb, tb) in chunks {
            let x = along4 + lanes(a);
            let y = across4 + lanes(c);
            let dr = ((x * x + y * y).sqrt() - rho_slot4).abs();
            let dt = atan_taylor(y / x, K, f64x4::splat).abs();
            radial += dr;
            angular += dt;
            held += (dr.cmp_le(lanes(rb)) & dt.cmp_le(lanes(tb))) & f64x4::ONE;
        }
        let mut sums = LaneSums {
            radial_m: radial.to_array(),
            angular_rad: angular.to_array(),
            // Counts up to 2^53 are exact in f64.
            held: held.to_array().map(|h| h as usize),
        };
        sums.add_scalar(std::iter::empty(), tail, along, across, |x, y| {
            (
                ((x * x + y * y).sqrt() - rho_slot).abs(),
                atan_taylor(y / x, K, |c| c).abs(),
            )
        });
        sums.total()
    }

    /// The sums with `deviation(x, y)` giving `(|rho - rho_slot|, |theta -
    /// theta_slot|)` of the point `(x, y)` in the slot's frame.
    #[inline(always)]
    fn sums_with(
        &self,
        along: f64,
        across: f64,
        deviation: impl Fn(f64, f64) -> (f64, f64),
    ) -> DeviationSums {
        let mut sums = LaneSums {
            radial_m: [0.0; LANES],
            angular_rad: [0.0; LANES],
            held: [0; LANES],
        };
        let (chunks, tail) = self.chunks();
        sums.add_scalar(chunks, tail, along, across, deviation);
        sums.total()
    }

    /// The columns `LANES` samples at a time, and the samples left over.
    fn chunks(&self) -> (impl Iterator<Item = Chunk<'_>>, Chunk<'_>) {
        let a = self.along_m.chunks_exact(LANES);
        let c = self.across_m.chunks_exact(LANES);
        let rb = self.rho_bound_m.chunks_exact(LANES);
        let tb = self.theta_bound_rad.chunks_exact(LANES);
        let tail = (a.remainder(), c.remainder(), rb.remainder(), tb.remainder());
        let chunks = a
            .zip(c)
            .zip(rb)
            .zip(tb)
            .map(|(((a, c), rb), tb)| (a, c, rb, tb));
        (chunks, tail)
    }
}

/// Along, across, radial bound and angular bound of some consecutive samples.
type Chunk<'a> = (&'a [f64], &'a [f64], &'a [f64], &'a [f64]);

/// The search's sums, lane by lane: sample `i` adds to lane `i % LANES`.
struct LaneSums {
    radial_m: [f64; LANES],
    angular_rad: [f64; LANES],
    held: [usize; LANES],
}

impl LaneSums {
    /// Adds the samples of `chunks` (each `LANES` long), then of `tail` (shorter),
    /// one at a time, with the UAV at `(along, across)` in the slot's frame.
    #[inline(always)]
    fn add_scalar<'a>(
        &mut self,
        chunks: impl Iterator<Item = Chunk<'a>>,
        tail: Chunk<'a>,
        along: f64,
        across: f64,
        deviation: impl Fn(f64, f64) -> (f64, f64),
    ) {
        let mut add = |lane: usize, a: f64, c: f64, rho_bound: f64, theta_bound: f64| {
            let (dr, dt) = deviation(along + a, across + c);
            self.radial_m[lane] += dr;
            self.angular_rad[lane] += dt;
            self.held[lane] += usize::from((dr <= rho_bound) & (dt <= theta_bound));
        };
        for (a, c, rb, tb) in chunks.chain(std::iter::once(tail)) {
            for (lane, (((&a, &c), &rb), &tb)) in a.iter().zip(c).zip(rb).zip(tb).enumerate() {
                add(lane, a, c, rb, tb);
            }
        }
    }

    /// The lanes added in a fixed order.
    fn total(&self) -> DeviationSums {
        let (r, a) = (&self.radial_m, &self.angular_rad);
        DeviationSums {
            radial_m: (r[0] + r[1]) + (r[2] + r[3]),
            angular_rad: (a[0] + a[1]) + (a[2] + a[3]),
            held: self.held.iter().sum(),
        }
    }
}

/// The larger of `max` and `|v|`; infinite for a `v` that is not finite, so
/// that a NaN offset makes the bound infinite instead of being passed over.
fn max_abs(max: f64, v: f64) -> f64 {
    if !v.is_finite() {
        f64::INFINITY
    } else {
        max.max(v.abs())
    }
}

/// `(|rho - rho_slot|, |theta - theta_slot|)` of the point `(along, across)` in
/// the slot's frame, metres and radians: the angle is `atan2(across, along)`.
#[inline]
fn deviation_in_slot_frame(along: f64, across: f64, rho_slot_m: f64) -> (f64, f64) {
    let r2 = along * along + across * across;
    let rho = if r2.is_finite() {
        r2.sqrt()
    } else {
        along.hypot(across)
    };
    ((rho - rho_slot_m).abs(), atan2_fast(across, along).abs())
}

fn median(values: &mut [f64]) -> f64 {
    let n = values.len();
    if n == 0 {
        return 0.0;
    }
    // Selection, not a sort: the same values, in linear time.
    let (lower, middle, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    let middle = *middle;
    if n % 2 == 1 {
        middle
    } else {
        let below = lower
            .iter()
            .copied()
            .max_by(f64::total_cmp)
            .unwrap_or(middle);
        0.5 * (below + middle)
    }
}

/// Lower-triangular `L` with `L L^T = c` for a positive semi-definite 2x2 `c`
/// (zero where `c` is zero, so exact transmitters stay exact).
fn cholesky_psd(c: &Matrix2<f64>) -> Matrix2<f64> {
    let a = c[(0, 0)].max(0.0);
    let l00 = a.sqrt();
    let l10 = if l00 > 0.0 { c[(1, 0)] / l00 } else { 0.0 };
    let l11 = (c[(1, 1)] - l10 * l10).max(0.0).sqrt();
    Matrix2::new(l00, 0.0, l10, l11)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fix::solve;
    use crate::geometry::{wrap_angle_deg, ATAN_TAYLOR};
    use crate::sample_stream::sample_rng;
    use proptest::prelude::*;

    /// A problem with equal weights, k1 = k2 = 0.5 and probability 0.9.
    fn even_problem(
        source: SampleSource,
        fix_m: Vector2<f64>,
        slot_m: Vector2<f64>,
    ) -> TargetProblem {
        TargetProblem {
            source,
            fix_m,
            slot_m,
            distance_weight: 1.0,
            angle_weight: 1.0,
            k1: 0.5,
            k2: 0.5,
            constraint_probability: 0.9,
        }
    }

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64).abs_diff(b.to_bits() as i64)
    }

    proptest! {
        /// The Gaussian samples, drawn four streams at a time, are the samples
        /// of one `sample_rng(seed, i)` per sample, bit for bit, for any range.
        #[test]
        fn gaussian_samples_are_those_of_one_stream_per_sample(
            seed in any::<u64>(),
            start in prop_oneof![0u64..10, (u64::MAX - 20)..(u64::MAX - 12)],
            len in 0u64..11,
            sxx in 0.0f64..4.0,
            syy in 0.0f64..4.0,
            rho in -0.99f64..0.99,
        ) {
            let sxy = rho * (sxx * syy).sqrt();
            let covariance_m2 = Matrix2::new(sxx, sxy, sxy, syy);
            let problem = even_problem(
                SampleSource::Gaussian { covariance_m2 },
                Vector2::new(40.0, 90.0),
                Vector2::new(30.0, 95.0),
            );
            let drawn = draw_samples(&problem, seed, start..start + len);
            let l = cholesky_psd(&covariance_m2);
            let expected: Vec<Vector2<f64>> = (start..start + len)
                .map(|i| {
                    let mut rng = sample_rng(seed, i);
                    l * Vector2::new(StandardNormal.sample(&mut rng), StandardNormal.sample(&mut rng))
                })
                .collect();
            prop_assert_eq!(drawn.offsets_m.len(), expected.len());
            for (a, b) in drawn.offsets_m.iter().zip(&expected) {
                prop_assert_eq!(a.x.to_bits(), b.x.to_bits());
                prop_assert_eq!(a.y.to_bits(), b.y.to_bits());
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// The re-solved samples, their noise read two blocks of four streams
        /// at a time, are those of one `sample_rng(seed, i)` per sample, bit
        /// for bit, for any range (also past the two blocks: six transmitters
        /// draw eighteen normals, 36 of the blocks' 32 words).
        #[test]
        fn resolved_samples_are_those_of_one_stream_per_sample(
            seed in any::<u64>(),
            start in prop_oneof![0u64..10, (u64::MAX - 20)..(u64::MAX - 12)],
            len in 0u64..11,
            n_tx in 3usize..=6,
            spread_m2 in prop_oneof![Just(0.0), 0.01f64..1.0],
        ) {
            use crate::fix::{FixOptions, Transmitter};
            let receiver = Vector2::new(75.0, 63.0);
            let transmitters: Vec<Transmitter> = (0..n_tx as u16)
                .map(|id| {
                    let at = if id == 0 {
                        Vector2::zeros()
                    } else {
                        Polar::from_deg(100.0, 40.0 * f64::from(id) + 60.0).to_cartesian()
                    };
                    Transmitter { covariance_m2: Matrix2::identity() * spread_m2, ..Transmitter::exact(id, at) }
                })
                .collect();
            let bearings: Vec<Bearing> = transmitters
                .iter()
                .map(|t| {
                    let d = t.position_m - receiver;
                    Bearing { source: Source::Known(t.id), bearing_rad: d.y.atan2(d.x) - 0.3 }
                })
                .collect();
            let sigma = 1e-3;
            let request = FixRequest {
                transmitters,
                observation: Observation::Bearings(bearings),
                prior_m: receiver,
                receiver_id: Some(9),
                options: FixOptions { bearing_stddev_rad: sigma, ..FixOptions::default() },
            };
            let problem = even_problem(
                SampleSource::Resolve(request.clone()),
                receiver,
                Vector2::new(70.0, 70.0),
            );
            let drawn = draw_samples(&problem, seed, start..start + len);
            let mut expected = Vec::new();
            for i in start..start + len {
                let mut rng = sample_rng(seed, i);
                let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
                let mut r = request.clone();
                for t in &mut r.transmitters {
                    let z = Vector2::new(normal(), normal());
                    t.position_m += cholesky_psd(&t.covariance_m2) * z;
                }
                if let Observation::Bearings(b) = &mut r.observation {
                    for x in b.iter_mut() {
                        x.bearing_rad = wrap_angle_rad(x.bearing_rad + sigma * normal());
                    }
                }
                if let Ok(fix) = solve(&r) {
                    expected.push(receiver - fix.position_m);
                }
            }
            prop_assert_eq!(drawn.offsets_m.len(), expected.len());
            for (a, b) in drawn.offsets_m.iter().zip(&expected) {
                prop_assert_eq!(a.x.to_bits(), b.x.to_bits());
                prop_assert_eq!(a.y.to_bits(), b.y.to_bits());
            }
        }
    }

    #[test]
    fn a_request_that_fails_its_checks_fails_every_sample_with_the_reason() {
        use crate::fix::{FixOptions, Transmitter};
        let mut bad = Transmitter::exact(1, Vector2::new(100.0, 0.0));
        bad.covariance_m2[(0, 0)] = f64::INFINITY;
        let request = FixRequest {
            transmitters: vec![
                Transmitter::exact(0, Vector2::zeros()),
                bad,
                Transmitter::exact(2, Vector2::new(0.0, 100.0)),
            ],
            observation: Observation::Bearings(
                [(0, 1.0), (1, 2.0), (2, 3.0)]
                    .map(|(id, b)| Bearing {
                        source: Source::Known(id),
                        bearing_rad: b,
                    })
                    .to_vec(),
            ),
            prior_m: Vector2::new(50.0, 50.0),
            receiver_id: None,
            options: FixOptions {
                bearing_stddev_rad: 1e-3,
                ..FixOptions::default()
            },
        };
        let problem = even_problem(
            SampleSource::Resolve(request),
            Vector2::new(50.0, 50.0),
            Vector2::new(60.0, 60.0),
        );
        let set = draw_samples(&problem, 7, 3..10);
        assert_eq!((set.drawn(), set.failed(), set.offsets_m.len()), (7, 7, 0));
        let reason = set.first_failure.expect("a reason");
        assert!(reason.contains("FY01 covariance_m2.xx"), "{reason}");
        assert!(draw_samples(&problem, 7, 4..4).first_failure.is_none());
    }

    #[test]
    fn the_truncated_arctangent_series_is_exact_to_its_last_place() {
        // From 2^-40 to 1/8: the terms chosen for a bound give atan to 2 ulp of
        // libm's at the bound and below it; dropping one term does not, at the
        // bounds where that term was needed.
        let mut t_max = 0.125f64;
        let mut needed_every_term = [false; 10];
        while t_max > 2f64.powi(-40) {
            let k = atan_terms(t_max).expect("within 1/8");
            let series = |t: f64, k: usize| atan_taylor(t, k, |c| c);
            for t in [t_max, -t_max, t_max / 3.0] {
                assert!(ulps(series(t, k), t.atan()) <= 2, "k = {k} at t = {t}");
            }
            if k > 1 && ulps(series(t_max, k - 1), t_max.atan()) > 2 {
                needed_every_term[k] = true;
            }
            t_max *= 0.97;
        }
        assert_eq!(atan_terms(0.125), Some(ATAN_TAYLOR.len()));
        assert_eq!(atan_terms(0.13), None);
        assert_eq!(atan_terms(f64::NAN), None);
        // The choice is not wasteful: at some bound, one term fewer is too few,
        // for most term counts.
        assert!(
            needed_every_term.iter().filter(|&&b| b).count() >= 5,
            "{needed_every_term:?}"
        );
    }

    /// A problem of equal weights about `slot_m` with its fix at `fix_m`, and
    /// the samples `unit_offsets` times `scale_m` (metres) as if drawn.
    fn problem_and_samples(
        slot_m: Vector2<f64>,
        fix_m: Vector2<f64>,
        k1: f64,
        k2: f64,
        unit_offsets: &[[f64; 2]],
        scale_m: f64,
    ) -> (TargetProblem, SampleSet) {
        let problem = TargetProblem {
            source: SampleSource::Gaussian {
                covariance_m2: Matrix2::identity(),
            },
            fix_m,
            slot_m,
            distance_weight: 0.5,
            angle_weight: 0.5,
            k1,
            k2,
            constraint_probability: 0.9,
        };
        let set = SampleSet {
            seed: 0,
            range: 0..unit_offsets.len() as u64,
            offsets_m: unit_offsets
                .iter()
                .map(|u| Vector2::new(u[0], u[1]) * scale_m)
                .collect(),
            failed: 0,
            first_failure: None,
        };
        (problem, set)
    }

    proptest! {
        /// The deviation equals polar coordinates and wrapped angles, in the
        /// series region and out of it (any direction, any radius).
        #[test]
        fn deviation_matches_polar_coordinates(
            slot_deg in -180.0f64..180.0,
            rho_slot in 1.0f64..1000.0,
            along in -2000.0f64..2000.0,
            across in -2000.0f64..2000.0,
            small in -0.2f64..0.2,
        ) {
            let s_hat = Vector2::new(slot_deg.to_radians().cos(), slot_deg.to_radians().sin());
            let n_hat = Vector2::new(-s_hat.y, s_hat.x);
            for (a, c) in [(along, across), (along.abs(), small * along.abs())] {
                let p = s_hat * a + n_hat * c;
                let (dr, dt) = deviation_in_slot_frame(a, c, rho_slot);
                let polar = to_polar(p);
                let want_dr = (polar.rho_m - rho_slot).abs();
                let want_dt = wrap_angle_deg(polar.theta_rad.to_degrees() - slot_deg).abs().to_radians();
                prop_assert!((dr - want_dr).abs() <= 1e-12 * (1.0 + polar.rho_m));
                prop_assert!((dt - want_dt).abs() <= 1e-12, "{dt} vs {want_dt} at {p:?}");
            }
        }

        /// The AVX sums are the portable lanes' sums to the bit, for every
        /// number of series terms, any number of samples (a tail shorter than
        /// four included) and any move, in the series region and out of it.
        #[cfg(target_arch = "x86_64")]
        #[test]
        fn avx_sums_are_the_portable_sums_to_the_bit(
            slot_deg in -180.0f64..180.0,
            rho_slot in 1.0f64..500.0,
            move_off in prop::array::uniform2(-0.3f64..0.3),
            log_scale in -4.0f64..2.5,
            unit_offsets in prop::collection::vec(prop::array::uniform2(-1.0f64..1.0), 0..41),
            k1 in 0.0f64..1.0,
            k2 in 0.0f64..1.0,
        ) {
            if !std::arch::is_x86_feature_detected!("avx") {
                // Nothing to compare: this CPU takes the portable path only.
                return Ok(());
            }
            let slot_m = Polar::from_deg(rho_slot, slot_deg).to_cartesian();
            let scale_m = 10f64.powf(log_scale);
            let (problem, set) = problem_and_samples(slot_m, slot_m, k1, k2, &unit_offsets, scale_m);
            let slot = to_polar(slot_m);
            let columns = SlotFrameSamples::new(&problem, &set, slot_m / slot.rho_m, slot.rho_m);
            let target_m = slot_m * (1.0 + move_off[0]) + Vector2::new(-slot_m.y, slot_m.x) * move_off[1];
            let (along, across) = columns.in_slot_frame(target_m);
            fn both<const K: usize>(c: &SlotFrameSamples, along: f64, across: f64) -> [DeviationSums; 2] {
                // SAFETY: the test returned above unless the CPU has AVX.
                [c.series_sums_lanes::<K>(along, across), unsafe { c.series_sums_avx::<K>(along, across) }]
            }
            let pairs = [
                both::<1>(&columns, along, across),
                both::<2>(&columns, along, across),
                both::<3>(&columns, along, across),
                both::<4>(&columns, along, across),
                both::<5>(&columns, along, across),
                both::<6>(&columns, along, across),
                both::<7>(&columns, along, across),
                both::<8>(&columns, along, across),
                both::<9>(&columns, along, across),
            ];
            for (k, [lanes, avx]) in pairs.iter().enumerate() {
                prop_assert_eq!(lanes.radial_m.to_bits(), avx.radial_m.to_bits(), "K = {}", k + 1);
                prop_assert_eq!(lanes.angular_rad.to_bits(), avx.angular_rad.to_bits(), "K = {}", k + 1);
                prop_assert_eq!(lanes.held, avx.held, "K = {}", k + 1);
            }
        }

        /// The columns' sums, by the truncated series or per sample, equal the
        /// sums of polar deviations sample by sample, and count the same
        /// samples within their bounds.
        #[test]
        fn column_sums_match_polar_deviations_sample_by_sample(
            slot_deg in -180.0f64..180.0,
            rho_slot in 1.0f64..500.0,
            fix_off in prop::array::uniform2(-0.3f64..0.3),
            move_off in prop::array::uniform2(-0.3f64..0.3),
            log_scale in -4.0f64..1.5,
            unit_offsets in prop::collection::vec(prop::array::uniform2(-1.0f64..1.0), 0..40),
            k1 in 0.1f64..0.9,
            k2 in 0.1f64..0.9,
        ) {
            let slot_m = Polar::from_deg(rho_slot, slot_deg).to_cartesian();
            let scale_m = 10f64.powf(log_scale);
            let fix_m = slot_m * (1.0 + fix_off[0]) + Vector2::new(-slot_m.y, slot_m.x) * fix_off[1];
            let (problem, set) = problem_and_samples(slot_m, fix_m, k1, k2, &unit_offsets, scale_m);
            let slot = to_polar(slot_m);
            let columns = SlotFrameSamples::new(&problem, &set, slot_m / slot.rho_m, slot.rho_m);
            let target_m = slot_m * (1.0 + move_off[0]) + Vector2::new(-slot_m.y, slot_m.x) * move_off[1];
            let polar_deviation = |p: Vector2<f64>| {
                let q = to_polar(p);
                (
                    (q.rho_m - slot.rho_m).abs(),
                    wrap_angle_deg((q.theta_rad - slot.theta_rad).to_degrees()).abs().to_radians(),
                )
            };
            let (mut radial, mut angular, mut held) = (0.0, 0.0, 0usize);
            for e in &set.offsets_m {
                let (dr, dt) = polar_deviation(target_m + e);
                let (dr0, dt0) = polar_deviation(problem.fix_m + e);
                radial += dr;
                angular += dt;
                held += usize::from(dr <= k1 * dr0 && dt <= k2 * dt0);
            }
            let fast = columns.deviation_sums(target_m);
            let general = columns.sums_with(
                columns.in_slot_frame(target_m).0,
                columns.in_slot_frame(target_m).1,
                |x, y| deviation_in_slot_frame(x, y, slot.rho_m),
            );
            let n = set.offsets_m.len() as f64;
            for sums in [fast, general] {
                prop_assert!((sums.radial_m - radial).abs() <= 1e-12 * rho_slot * (1.0 + n), "{sums:?} vs {radial}");
                prop_assert!((sums.angular_rad - angular).abs() <= 1e-12 * (1.0 + n), "{sums:?} vs {angular}");
                prop_assert_eq!(sums.held, held);
            }
            prop_assert!((fast.radial_m - general.radial_m).abs() <= 4.0 * f64::EPSILON * general.radial_m.max(1e-300) + 1e-300);
            prop_assert!((fast.angular_rad - general.angular_rad).abs() <= 4.0 * f64::EPSILON * general.angular_rad + 1e-300);
        }
    }
}
