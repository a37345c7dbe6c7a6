//! Cooperative (pooled) estimation of a cluster's positions from the bearings of
//! all its receivers, accumulated over rounds.
//!
//! A receiver's own fix is biased by its transmitters' displacement, and the
//! transmitters do not know their displacement either. Pooling every bearing of
//! a round makes the transmitters' positions observable too (the centre and the
//! reference are anchors, exactly at their slots), and accumulating rounds with
//! different transmitter sets observes the directions one round leaves open.
//!
//! The estimator solves, by Gauss-Newton, the weighted least-squares problem over
//! the *current* positions of every non-anchor member and one unknown heading per
//! receiver and round:
//!
//! - each stored bearing predicts `atan2(q - p) - psi` from the positions at the
//!   time it was measured, which are the current positions minus the commanded
//!   displacements since (odometry is exact over an adjustment, model section 10);
//! - a Gaussian prior (each UAV near its slot, `initial_stddev_m`) keeps the
//!   problem well posed before enough rounds have been seen;
//! - rounds older than the window are folded into that prior (linearised at the
//!   current estimate), so the cost per round stays bounded while no information
//!   is thrown away.
//!
//! Headings are eliminated per receiver and round (a Schur complement), so the
//! normal equations have the size of the positions only. The posterior
//! information gives each UAV's covariance, which the leader assignment uses as
//! its deviation factor and the fixes use as transmitter uncertainty.
//!
//! This module knows nothing about true positions, noise generation, messages or
//! time: it sees what the UAVs publish.

use crate::assignment::{assign, Assignment, AssignmentError, AssignmentProblem, RingUav};
use crate::config::AssignmentConfig;
use crate::geometry::{atan2_fast, behind_centre_pairs, wrap_angle_rad, Cluster, UavId};
use crate::weights::{weights, Weights, WeightsError};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use thiserror::Error;

/// The fewest sigmas a round's own test allows (see
/// [`EstimatorConfig::max_residual_sigmas`]): the limit of the rise per
/// degree of freedom is at least this squared, 4, which a chi-square on 18
/// degrees of freedom (a Table A1 round) exceeds with a chance of 2e-8, on 1
/// of 5 %. At 1 sigma, the lowest setting, the limit would be the mean,
/// which a chi-square on 18 exceeds with a chance of 0.46: about half the
/// consistent rounds would be refused.
pub const MIN_ROUND_TEST_SIGMAS: f64 = 2.0;

/// Parameters of the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimatorConfig {
    /// 1-sigma of each UAV's initial position about its slot, metres (the prior).
    pub initial_stddev_m: f64,
    /// 1-sigma bearing noise, radians; 0 for noise-free data.
    pub bearing_stddev_rad: f64,
    /// Rounds solved exactly; older ones are folded into the prior.
    pub window_rounds: usize,
    /// Gauss-Newton iterations per solve at most.
    pub max_iterations: usize,
    /// A round is refused when the window's RMS bearing residual with it
    /// exceeds this many bearing sigmas (the noise level, or
    /// [`NOISE_FREE_WEIGHTING_RAD`] noise-free), or when the rise of the
    /// weighted cost the round brings exceeds the square of this per degree
    /// of freedom (its own RMS in sigmas, [`SolveReport::round_chi_square`];
    /// at least [`MIN_ROUND_TEST_SIGMAS`] there):
    /// its bearings contradict the rounds before and the moves between them,
    /// so the solution cannot be trusted. `f64::INFINITY` turns both checks
    /// off.
    pub max_residual_sigmas: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            initial_stddev_m: 10.0,
            bearing_stddev_rad: 0.0,
            window_rounds: 64,
            max_iterations: 30,
            max_residual_sigmas: DEFAULT_MAX_RESIDUAL_SIGMAS,
        }
    }
}

/// The default of [`EstimatorConfig::max_residual_sigmas`]. Consistent data
/// have an RMS weighted residual below 1 (the unknowns take up some of the
/// noise), so 5 is never reached by noise: with the 24 to 48 bearings of a
/// Table A1 round it is a chi-square of 25 times its degrees of freedom.
pub const DEFAULT_MAX_RESIDUAL_SIGMAS: f64 = 5.0;

/// Gauss-Newton that stops before its tolerance still settles when its last
/// step is below this fraction of the positions' scale (1e-7 m at 100 m);
/// a larger last step means it did not converge and the round is refused.
pub const SETTLED_STEP_FRACTION: f64 = 1e-9;

/// Noise-free bearings are weighted as if their noise were this (radians): small
/// enough that the prior's pull is below 1e-12 of a deviation, large enough that
/// the normal equations stay far from overflow.
pub const NOISE_FREE_WEIGHTING_RAD: f64 = 1e-7;

/// The farthest a member's estimate may be moved from the frame's origin on
/// either axis, metres: 10,000 km, beyond any formation, and far enough
/// below f64's range that the prior's shift by a move stays finite.
pub const MAX_POSITION_M: f64 = 1e7;

/// Errors of the estimator; each names the offending value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EstimatorError {
    /// A parameter outside its range.
    #[error("{name} = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// Parameter.
        name: &'static str,
        /// Value.
        value: f64,
        /// Allowed range.
        allowed: &'static str,
    },
    /// A UAV number that is not a member of the cluster.
    #[error("FY{id:02} is not a member of cluster {cluster_id}")]
    UnknownUav {
        /// The number.
        id: UavId,
        /// The cluster.
        cluster_id: u16,
    },
    /// A measurement that cannot be used.
    #[error("receiver FY{receiver:02}: {message}")]
    BadMeasurement {
        /// The receiver.
        receiver: UavId,
        /// Why.
        message: String,
    },
    /// An anchor was told to move; anchors are at their slots by definition.
    #[error("FY{id:02} is an anchor and cannot move")]
    AnchorMoved {
        /// The anchor.
        id: UavId,
    },
    /// The normal equations could not be solved (should not happen with a prior).
    #[error("the pooled normal equations are singular")]
    Singular,
    /// The round's own bearings contradict the window: the rise of the
    /// weighted cost they bring is over `sigmas^2` per degree of freedom. The
    /// round was refused and the estimate is as it was.
    #[error(
        "round refused: its bearings raise the window's weighted cost by {chi_square:.3e} \
         over {dof} degrees of freedom, more than {limit:.3e} ({sigmas} bearing sigmas RMS): \
         they contradict the rounds before and the moves between them"
    )]
    RoundInconsistent {
        /// The rise (a chi-square on `dof` for consistent bearings).
        chi_square: f64,
        /// The round's bearings less one heading per receiver.
        dof: usize,
        /// The limit, `sigmas^2 dof`.
        limit: f64,
        /// The limit in bearing sigmas RMS.
        sigmas: f64,
    },
    /// Gauss-Newton did not settle: the round was refused and the estimate is
    /// as it was before it.
    #[error(
        "round refused: Gauss-Newton did not converge in {iterations} iterations \
         (last step {last_step_m:.3e} m)"
    )]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// Largest position step of the last one, metres.
        last_step_m: f64,
    },
    /// The bearings contradict the window (the rounds before and the moves
    /// between them): the round was refused and the estimate is as it was.
    #[error(
        "round refused: the window's RMS bearing residual {rms_residual_rad:.3e} rad is over \
         {limit_rad:.3e} rad ({sigmas} bearing sigmas): the bearings contradict \
         the rounds before and the moves between them"
    )]
    Inconsistent {
        /// RMS residual of the window with the round, radians.
        rms_residual_rad: f64,
        /// The limit, radians.
        limit_rad: f64,
        /// The limit in bearing sigmas.
        sigmas: f64,
    },
}

impl EstimatorError {
    /// Whether the error refused a round's bearings (the estimator is as it
    /// was before them), rather than refusing an input outright.
    pub fn is_refused_round(&self) -> bool {
        matches!(
            self,
            Self::NotConverged { .. }
                | Self::Inconsistent { .. }
                | Self::RoundInconsistent { .. }
                | Self::Singular
        )
    }
}

/// One receiver's bearings in one round.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceiverBearings {
    /// The receiver.
    pub receiver: UavId,
    /// `(transmitter, bearing in the receiver's body frame, radians)`.
    pub bearings: Vec<(UavId, f64)>,
}

#[derive(Debug, Clone)]
struct Group {
    receiver: usize,
    bearings: Vec<StoredBearing>,
}

/// A bearing as the solver reads it every iteration: the transmitter's
/// index and the bearing's unit vector `(cos, sin)`, computed once.
#[derive(Debug, Clone, Copy)]
struct StoredBearing {
    transmitter: usize,
    unit: Vector2<f64>,
}

#[derive(Debug, Clone)]
struct StoredRound {
    groups: Vec<Group>,
    /// Per member: displacement commanded since the round was measured.
    shift_m: Vec<Vector2<f64>>,
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolveReport {
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Largest position step of the last iteration, metres.
    pub last_step_m: f64,
    /// RMS of the angular residuals of the window, radians, where the normal
    /// equations were last formed (within `last_step_m` of the estimate).
    pub rms_residual_rad: f64,
    /// Bearings in the window.
    pub bearings: usize,
    /// The rise of the window's weighted cost (twice its negative
    /// log-likelihood) that the round brought, from the minimum without it
    /// to the minimum with it, the prior on the slots left out: for
    /// consistent bearings a chi-square on [`Self::round_dof`] degrees of
    /// freedom less the unknowns the round is the first to fix (0 when it
    /// has none).
    pub round_chi_square: f64,
    /// The round's bearings less one heading per receiver heard (0, and
    /// the round not tested on its own, when no bearings came before it).
    pub round_dof: usize,
}

/// Refuses a bearing noise that is not finite and at least 0.
fn check_bearing_stddev(bearing_stddev_rad: f64) -> Result<(), EstimatorError> {
    if bearing_stddev_rad.is_finite() && bearing_stddev_rad >= 0.0 {
        Ok(())
    } else {
        Err(EstimatorError::OutOfRange {
            name: "bearing_stddev_rad",
            value: bearing_stddev_rad,
            allowed: "finite and >= 0",
        })
    }
}

/// The pooled estimator of one cluster.
#[derive(Debug, Clone)]
pub struct ClusterEstimator {
    config: EstimatorConfig,
    cluster_id: u16,
    ids: Vec<UavId>,
    is_anchor: Vec<bool>,
    /// Unknown index of each member (`None` for anchors).
    var: Vec<Option<usize>>,
    estimate_m: Vec<Vector2<f64>>,
    prior_info: DMatrix<f64>,
    prior_vec: DVector<f64>,
    /// The mean of the prior on the slots alone (their part of `prior_info`
    /// and `prior_vec`, information `1 / initial_stddev_m^2` each), moved with
    /// the members: its rise is left out of a round's own test.
    slot_prior_mean: DVector<f64>,
    /// Whether a round was ever folded into the prior.
    folded: bool,
    rounds: VecDeque<StoredRound>,
    covariance: DMatrix<f64>,
}

impl ClusterEstimator {
    /// Starts with every UAV believed at its slot, `initial_stddev_m` uncertain.
    pub fn new(cluster: &Cluster, config: EstimatorConfig) -> Result<Self, EstimatorError> {
        let check = |name: &'static str, value: f64, ok: bool, allowed: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(EstimatorError::OutOfRange {
                    name,
                    value,
                    allowed,
                })
            }
        };
        let s0 = config.initial_stddev_m;
        check(
            "initial_stddev_m",
            s0,
            s0.is_finite() && s0 > 0.0,
            "finite and > 0",
        )?;
        let sb = config.bearing_stddev_rad;
        check(
            "bearing_stddev_rad",
            sb,
            sb.is_finite() && sb >= 0.0,
            "finite and >= 0",
        )?;
        let w = config.window_rounds as f64;
        check("window_rounds", w, config.window_rounds >= 1, ">= 1")?;
        let it = config.max_iterations as f64;
        check("max_iterations", it, config.max_iterations >= 1, ">= 1")?;
        let ms = config.max_residual_sigmas;
        check("max_residual_sigmas", ms, ms >= 1.0, ">= 1 (infinity: off)")?;
        let members: Vec<_> = cluster.members().copied().collect();
        let reference = cluster.reference().id;
        let is_anchor: Vec<bool> = members
            .iter()
            .map(|s| s.id == cluster.centre.id || s.id == reference)
            .collect();
        let mut next = 0;
        let var = is_anchor
            .iter()
            .map(|&a| {
                if a {
                    None
                } else {
                    next += 1;
                    Some(next - 1)
                }
            })
            .collect::<Vec<_>>();
        let n = 2 * next;
        let info = 1.0 / (s0 * s0);
        let prior_info = DMatrix::identity(n, n) * info;
        let mut slot_prior_mean = DVector::zeros(n);
        for (k, s) in members.iter().enumerate() {
            if let Some(v) = var[k] {
                slot_prior_mean[2 * v] = s.position_m.x;
                slot_prior_mean[2 * v + 1] = s.position_m.y;
            }
        }
        let prior_vec = &slot_prior_mean * info;
        Ok(Self {
            config,
            cluster_id: cluster.cluster_id,
            ids: members.iter().map(|s| s.id).collect(),
            is_anchor,
            var,
            estimate_m: members.iter().map(|s| s.position_m).collect(),
            covariance: DMatrix::identity(n, n) * (s0 * s0),
            prior_info,
            slot_prior_mean,
            folded: false,
            prior_vec,
            rounds: VecDeque::new(),
        })
    }

    fn index(&self, id: UavId) -> Result<usize, EstimatorError> {
        self.ids
            .iter()
            .position(|&m| m == id)
            .ok_or(EstimatorError::UnknownUav {
                id,
                cluster_id: self.cluster_id,
            })
    }

    /// The members, centre first then ring order.
    pub fn ids(&self) -> &[UavId] {
        &self.ids
    }

    /// Current estimate and 2x2 covariance of a member (zero for anchors).
    pub fn estimate(&self, id: UavId) -> Result<(Vector2<f64>, Matrix2<f64>), EstimatorError> {
        let k = self.index(id)?;
        Ok((self.estimate_m[k], self.block(k)))
    }

    /// Current estimates of every member, centre first then ring order.
    pub fn estimates_m(&self) -> &[Vector2<f64>] {
        &self.estimate_m
    }

    fn block(&self, k: usize) -> Matrix2<f64> {
        match self.var[k] {
            None => Matrix2::zeros(),
            Some(v) => Matrix2::new(
                self.covariance[(2 * v, 2 * v)],
                self.covariance[(2 * v, 2 * v + 1)],
                self.covariance[(2 * v + 1, 2 * v)],
                self.covariance[(2 * v + 1, 2 * v + 1)],
            ),
        }
    }

    /// Whether [`Self::apply_motion`] would take `delta_m` for `id`: the
    /// member's (index, unknown's index), or why not.
    pub fn check_motion(
        &self,
        id: UavId,
        delta_m: Vector2<f64>,
    ) -> Result<(usize, usize), EstimatorError> {
        let k = self.index(id)?;
        let v = self.var[k].ok_or(EstimatorError::AnchorMoved { id })?;
        if !(delta_m.x.is_finite() && delta_m.y.is_finite()) {
            return Err(EstimatorError::OutOfRange {
                name: "displacement",
                value: delta_m.norm(),
                allowed: "finite",
            });
        }
        // Finite moves can still add up past f64 (two of 1.5e308): the
        // estimate must stay where a UAV can be.
        let moved_m = self.estimate_m[k] + delta_m;
        if !(moved_m.x.abs() <= MAX_POSITION_M && moved_m.y.abs() <= MAX_POSITION_M) {
            return Err(EstimatorError::OutOfRange {
                name: "estimate after the move (with the moves waiting), m",
                value: moved_m.x.abs().max(moved_m.y.abs()),
                allowed: "within MAX_POSITION_M = 1e7 m of the cluster centre on each axis",
            });
        }
        Ok((k, v))
    }

    /// Records that a member flew the displacement `delta_m` (exact odometry).
    pub fn apply_motion(&mut self, id: UavId, delta_m: Vector2<f64>) -> Result<(), EstimatorError> {
        let (k, v) = self.check_motion(id, delta_m)?;
        self.estimate_m[k] += delta_m;
        // The prior speaks of the position before the move: shift its mean.
        let mut d = DVector::zeros(self.prior_vec.len());
        d[2 * v] = delta_m.x;
        d[2 * v + 1] = delta_m.y;
        self.prior_vec += &self.prior_info * &d;
        self.slot_prior_mean += d;
        for r in &mut self.rounds {
            r.shift_m[k] += delta_m;
        }
        Ok(())
    }

    /// Adds one round of bearings and re-solves every position.
    ///
    /// A round whose solve does not converge, or whose bearings contradict the
    /// window ([`EstimatorConfig::max_residual_sigmas`]), is refused with
    /// [`EstimatorError::NotConverged`], [`EstimatorError::Inconsistent`] or
    /// [`EstimatorError::RoundInconsistent`]:
    /// the estimator is left exactly as it was before the call.
    pub fn add_round(&mut self, round: &[ReceiverBearings]) -> Result<SolveReport, EstimatorError> {
        let mut groups = Vec::with_capacity(round.len());
        for rb in round {
            let receiver = self.index(rb.receiver)?;
            let mut bearings = Vec::with_capacity(rb.bearings.len());
            for &(tx, b) in &rb.bearings {
                let t = self.index(tx)?;
                if t == receiver {
                    return Err(EstimatorError::BadMeasurement {
                        receiver: rb.receiver,
                        message: "lists itself as a transmitter".into(),
                    });
                }
                if !b.is_finite() {
                    return Err(EstimatorError::BadMeasurement {
                        receiver: rb.receiver,
                        message: format!("bearing from FY{tx:02} is {b}"),
                    });
                }
                if bearings.iter().any(|o: &StoredBearing| o.transmitter == t) {
                    return Err(EstimatorError::BadMeasurement {
                        receiver: rb.receiver,
                        message: format!("FY{tx:02} is listed twice"),
                    });
                }
                let (sin, cos) = wrap_angle_rad(b).sin_cos();
                bearings.push(StoredBearing {
                    transmitter: t,
                    unit: Vector2::new(cos, sin),
                });
            }
            // One bearing only fixes the heading: it carries no position information.
            if bearings.len() >= 2 {
                groups.push(Group { receiver, bearings });
            }
        }
        self.rounds.push_back(StoredRound {
            groups,
            shift_m: vec![Vector2::zeros(); self.ids.len()],
        });
        let (x, covariance, report) = match self.solve() {
            Ok(solution) => solution,
            Err(e) => {
                self.rounds.pop_back();
                return Err(e);
            }
        };
        self.set_state(&x);
        self.covariance = covariance;
        while self.rounds.len() > self.config.window_rounds {
            self.fold_oldest();
        }
        Ok(report)
    }

    /// Whether `other` holds this estimator's state to the last bit (-0 is not
    /// +0 here): then both give the same result, bit for bit, for the same input.
    pub fn same_bits(&self, other: &ClusterEstimator) -> bool {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        self.state_words(&mut a);
        other.state_words(&mut b);
        a == b
    }

    /// Every bit of the estimator's state, as words: two estimators with the
    /// same words give the same result, bit for bit, for the same input (the
    /// arithmetic is deterministic). [`SharedRounds`] compares these.
    fn state_words(&self, out: &mut Vec<u64>) {
        // Destructured without `..`: a field added later fails to compile here
        // until it is written too.
        let Self {
            config,
            cluster_id,
            ids,
            is_anchor,
            var,
            estimate_m,
            prior_info,
            prior_vec,
            slot_prior_mean,
            folded,
            rounds,
            covariance,
        } = self;
        let EstimatorConfig {
            initial_stddev_m,
            bearing_stddev_rad,
            window_rounds,
            max_iterations,
            max_residual_sigmas,
        } = config;
        out.clear();
        out.extend([
            initial_stddev_m.to_bits(),
            bearing_stddev_rad.to_bits(),
            *window_rounds as u64,
            *max_iterations as u64,
            max_residual_sigmas.to_bits(),
            u64::from(*cluster_id),
            ids.len() as u64,
        ]);
        out.extend(ids.iter().map(|&id| u64::from(id)));
        out.extend(is_anchor.iter().map(|&a| u64::from(a)));
        out.extend(var.iter().map(|v| v.map_or(u64::MAX, |v| v as u64)));
        let floats = |out: &mut Vec<u64>, values: &[f64]| {
            out.push(values.len() as u64);
            out.extend(values.iter().map(|v| v.to_bits()));
        };
        for p in estimate_m {
            floats(out, p.as_slice());
        }
        floats(out, prior_info.as_slice());
        floats(out, prior_vec.as_slice());
        floats(out, slot_prior_mean.as_slice());
        out.push(u64::from(*folded));
        floats(out, covariance.as_slice());
        out.push(rounds.len() as u64);
        for StoredRound { groups, shift_m } in rounds {
            out.push(groups.len() as u64);
            for Group { receiver, bearings } in groups {
                out.push(*receiver as u64);
                out.push(bearings.len() as u64);
                for StoredBearing { transmitter, unit } in bearings {
                    out.push(*transmitter as u64);
                    floats(out, unit.as_slice());
                }
            }
            for s in shift_m {
                floats(out, s.as_slice());
            }
        }
    }

    fn weight(&self) -> f64 {
        let s = self.bearing_weighting_rad();
        1.0 / (s * s)
    }

    /// The configuration it was made with (its bearing noise as
    /// [`Self::reweight`] last set it).
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// Weights the bearings by `bearing_stddev_rad` from now on, while no
    /// round has been taken (the prior and the moves do not depend on it);
    /// returns whether it did.
    pub fn reweight(&mut self, bearing_stddev_rad: f64) -> Result<bool, EstimatorError> {
        check_bearing_stddev(bearing_stddev_rad)?;
        if self.folded || !self.rounds.is_empty() {
            return Ok(false);
        }
        self.config.bearing_stddev_rad = bearing_stddev_rad;
        Ok(true)
    }

    /// The bearing noise the bearings are weighted by, radians: the
    /// configured one, or [`NOISE_FREE_WEIGHTING_RAD`] when that is zero.
    /// The covariances are of that noise.
    pub fn bearing_weighting_rad(&self) -> f64 {
        if self.config.bearing_stddev_rad > 0.0 {
            self.config.bearing_stddev_rad
        } else {
            NOISE_FREE_WEIGHTING_RAD
        }
    }

    /// Gauss-Newton over the window from the current estimate: the solution
    /// (state vector and covariance), not yet taken, and what the solve did.
    fn solve(&self) -> Result<(DVector<f64>, DMatrix<f64>, SolveReport), EstimatorError> {
        let n = self.prior_vec.len();
        let scale = self.estimate_m.iter().map(|p| p.norm()).fold(1.0, f64::max);
        let mut report = SolveReport {
            iterations: 0,
            last_step_m: 0.0,
            rms_residual_rad: 0.0,
            round_chi_square: 0.0,
            round_dof: 0,
            bearings: self
                .rounds
                .iter()
                .flat_map(|r| &r.groups)
                .map(|g| g.bearings.len())
                .sum(),
        };
        let mut x = self.state_vector();
        // The new round is the window's last; the rounds before it and where
        // they were solved, for the round's own test below.
        let old_rounds = self.rounds.len().saturating_sub(1);
        let x_before = x.clone();
        // The information at the last point the equations were formed, when
        // the step from it was below the tolerance: the covariance there
        // differs from the covariance at the final point by the order of
        // that step over the ranges (1e-13 relative), so it is not formed again.
        let mut converged = None;
        for it in 1..=self.config.max_iterations {
            let (h, g, rss) = self.normal_equations(&x, self.weight());
            // Prior: 1/2 x' L x - eta' x.
            let lhs = &self.prior_info + h;
            let rhs = g - (&self.prior_info * &x - &self.prior_vec);
            let chol = lhs.cholesky().ok_or(EstimatorError::Singular)?;
            let step = chol.solve(&rhs);
            x += &step;
            // A NaN step is kept (f64::max would drop it): it never converges.
            let max_step = (0..n / 2)
                .map(|v| Vector2::new(step[2 * v], step[2 * v + 1]).norm())
                .fold(0.0, |m: f64, s| if s > m || s.is_nan() { s } else { m });
            report.iterations = it;
            report.last_step_m = max_step;
            report.rms_residual_rad = rms_rad(rss, report.bearings);
            if max_step <= 1e-13 * scale {
                converged = Some(chol);
                break;
            }
        }
        let chol = match converged {
            Some(chol) => chol,
            None => {
                // NaN steps are not settled either.
                let settled = report.last_step_m <= SETTLED_STEP_FRACTION * scale;
                if !settled {
                    return Err(EstimatorError::NotConverged {
                        iterations: report.iterations,
                        last_step_m: report.last_step_m,
                    });
                }
                // Settled: the information and residual at the last point.
                let (h, _, rss) = self.normal_equations(&x, self.weight());
                report.rms_residual_rad = rms_rad(rss, report.bearings);
                (&self.prior_info + h)
                    .cholesky()
                    .ok_or(EstimatorError::Singular)?
            }
        };
        // The window's RMS residual: drift that every round adds to.
        let w = self.weight();
        let sigmas = self.config.max_residual_sigmas;
        let limit_rad = sigmas / w.sqrt();
        let consistent = report.rms_residual_rad <= limit_rad;
        if !consistent {
            return Err(EstimatorError::Inconsistent {
                rms_residual_rad: report.rms_residual_rad,
                limit_rad,
                sigmas,
            });
        }
        // The round's own test. The window's RMS dilutes one round's
        // contradiction by the rounds around it (a 10 m move never heard of
        // passed a full window of 64), so the rise of the weighted cost that
        // the round brings, from the window's minimum without it to the
        // minimum with it, is checked on its own: for consistent bearings it
        // is a chi-square on the round's bearings less one heading per
        // receiver. A round with no bearings before it (a fresh start) has
        // nothing to contradict but the slots' prior, which can be wrong:
        // the window's test alone holds for it.
        let history = self.folded
            || self
                .rounds
                .iter()
                .take(old_rounds)
                .any(|r| !r.groups.is_empty());
        let dof = if history {
            self.rounds
                .iter()
                .skip(old_rounds)
                .flat_map(|r| &r.groups)
                .map(|g| g.bearings.len().saturating_sub(1))
                .sum()
        } else {
            0
        };
        report.round_dof = dof;
        if dof > 0 {
            let rss_before = self.rounds_rss(self.rounds.iter().take(old_rounds), &x_before);
            let rss_old = self.rounds_rss(self.rounds.iter().take(old_rounds), &x);
            let rss_round = self.rounds_rss(self.rounds.iter().skip(old_rounds), &x);
            // The prior's rise, P(x) = x'Lx/2 - eta'x, from its gradient
            // at the old point: P's own values are large (1e17 with a
            // folded noise-free window) and their difference would be lost.
            // The slots' share is left out: a prior that is wrong (UAVs
            // 24 sigmas off their slots) would refuse every round, the
            // first after each fresh start too; the test is of the
            // bearings and the moves against the rounds before.
            let step = &x - &x_before;
            let gradient = &self.prior_info * &x_before - &self.prior_vec;
            let prior_rise = step.dot(&gradient) + 0.5 * step.dot(&(&self.prior_info * &step));
            let s0 = self.config.initial_stddev_m;
            let slot_gradient = (&x_before - &self.slot_prior_mean) / (s0 * s0);
            let slot_rise = step.dot(&slot_gradient) + 0.5 * step.norm_squared() / (s0 * s0);
            let chi_square =
                w * (rss_old - rss_before + rss_round) + 2.0 * (prior_rise - slot_rise);
            report.round_chi_square = chi_square;
            // At least MIN_ROUND_TEST_SIGMAS: at 1 sigma the limit is the
            // chi-square's mean, and half of all consistent rounds pass it.
            let sigmas = sigmas.max(MIN_ROUND_TEST_SIGMAS);
            let limit = sigmas * sigmas * dof as f64;
            if chi_square.is_nan() || chi_square > limit {
                return Err(EstimatorError::RoundInconsistent {
                    chi_square,
                    dof,
                    limit,
                    sigmas,
                });
            }
        }
        Ok((x, chol.inverse(), report))
    }

    fn state_vector(&self) -> DVector<f64> {
        let mut x = DVector::zeros(self.prior_vec.len());
        for (k, p) in self.estimate_m.iter().enumerate() {
            if let Some(v) = self.var[k] {
                x[2 * v] = p.x;
                x[2 * v + 1] = p.y;
            }
        }
        x
    }

    fn set_state(&mut self, x: &DVector<f64>) {
        for k in 0..self.ids.len() {
            if let Some(v) = self.var[k] {
                self.estimate_m[k] = Vector2::new(x[2 * v], x[2 * v + 1]);
            }
        }
    }

    fn position(&self, x: &DVector<f64>, k: usize) -> Vector2<f64> {
        match self.var[k] {
            Some(v) => Vector2::new(x[2 * v], x[2 * v + 1]),
            None => self.estimate_m[k],
        }
    }

    /// Heading-eliminated normal equations of the window at `x`: information
    /// `J'WJ` (headings profiled out), gradient term `J'W r`, and the sum of
    /// squared residuals (radians squared, unweighted).
    fn normal_equations(&self, x: &DVector<f64>, w: f64) -> (DMatrix<f64>, DVector<f64>, f64) {
        let rounds: Vec<&StoredRound> = self.rounds.iter().collect();
        self.normal_equations_of(
            &rounds,
            |k, round| self.position(x, k) - round.shift_m[k],
            w,
        )
    }

    /// The sum of squared residuals (radians squared, headings profiled
    /// out) of `rounds` at `x`: [`Self::normal_equations`]' third value,
    /// without the information.
    fn rounds_rss<'a>(
        &self,
        rounds: impl Iterator<Item = &'a StoredRound>,
        x: &DVector<f64>,
    ) -> f64 {
        let mut directions: Vec<Direction> = Vec::new();
        let mut rss = 0.0;
        for round in rounds {
            for group in &round.groups {
                let at = |k: usize| self.position(x, k) - round.shift_m[k];
                let mean = group_directions(group, at, &mut directions);
                for &(_, _, _, z) in &directions {
                    let r = heading_residual_rad(z, mean);
                    rss += r * r;
                }
            }
        }
        rss
    }

    fn normal_equations_of(
        &self,
        rounds: &[&StoredRound],
        at: impl Fn(usize, &StoredRound) -> Vector2<f64>,
        w: f64,
    ) -> (DMatrix<f64>, DVector<f64>, f64) {
        let n = self.prior_vec.len();
        let mut h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        let mut rss = 0.0;
        // Per group, reused: each bearing's transmitter, direction, squared
        // length and unit vector rotated by minus the bearing; then its
        // transmitter's unknown (if not an anchor), gradient and residual.
        let mut directions: Vec<Direction> = Vec::new();
        let mut rows: Vec<(Option<usize>, Vector2<f64>, f64)> = Vec::new();
        for round in rounds {
            for group in &round.groups {
                rows.clear();
                let mean = group_directions(group, |k| at(k, round), &mut directions);
                // Each bearing's row of J_x touches the receiver's columns with
                // `a = d phi / d p_receiver = [dy, -dx] / d^2` and its
                // transmitter's with `-a`; the predicted bearing is phi - psi.
                let mut a_sum = Vector2::zeros();
                let mut aa_sum = Matrix2::zeros();
                let mut ar_sum = Vector2::zeros();
                let mut rsum = 0.0;
                for &(t, d, d2, z) in &directions {
                    let r = heading_residual_rad(z, mean);
                    rss += r * r;
                    let a = Vector2::new(d.y, -d.x) / d2;
                    a_sum += a;
                    aa_sum += a * a.transpose();
                    ar_sum += a * r;
                    rsum += r;
                    rows.push((self.var[t], a, r));
                }
                // Eliminating psi (d/dpsi = -1 on every row, m rows) leaves
                // H = w (sum J'J - b b' / m) and g = w (sum J' r - b sum r / m)
                // with b = sum J', in 2x2 blocks: receiver R, transmitters T_j.
                let m = rows.len() as f64;
                let recv = self.var[group.receiver];
                let b_r = a_sum;
                if let Some(vr) = recv {
                    let rr = aa_sum - b_r * b_r.transpose() / m;
                    add_block(&mut h, vr, vr, &(rr * w));
                    add_pair(&mut g, vr, &((ar_sum - b_r * (rsum / m)) * w));
                }
                for (j, &(tj, aj, rj)) in rows.iter().enumerate() {
                    let Some(vj) = tj else { continue };
                    // b's block for T_j is -a_j.
                    add_pair(&mut g, vj, &((-aj * rj + aj * (rsum / m)) * w));
                    if let Some(vr) = recv {
                        let rt = (-aj * aj.transpose() + b_r * aj.transpose() / m) * w;
                        add_block(&mut h, vr, vj, &rt);
                        add_block(&mut h, vj, vr, &rt.transpose());
                    }
                    for (i, &(ti, ai, _)) in rows.iter().enumerate() {
                        let Some(vi) = ti else { continue };
                        let mut block = -(ai * aj.transpose()) / m;
                        if i == j {
                            block += aj * aj.transpose();
                        }
                        add_block(&mut h, vi, vj, &(block * w));
                    }
                }
            }
        }
        (h, g, rss)
    }

    /// Folds the oldest round into the prior, linearised at the current estimate.
    fn fold_oldest(&mut self) {
        let Some(oldest) = self.rounds.pop_front() else {
            return;
        };
        let x = self.state_vector();
        let (h, g, _) = self.normal_equations_of(
            &[&oldest],
            |k, r| self.position(&x, k) - r.shift_m[k],
            self.weight(),
        );
        // cost(x') ~ c - g'(x' - x) + 1/2 (x' - x)' H (x' - x)  =>  L += H, eta += H x + g.
        self.prior_vec += &h * &x + g;
        self.prior_info += h;
        self.folded = true;
    }

    /// The bound on the current positions' covariance that the window's bearings
    /// and the prior imply if the UAVs are where `true_positions_m` says (members
    /// centre first then ring order), with the configured bearing noise. Returns
    /// each member's 2x2 bound (zero for anchors), or `None` when the noise is zero.
    pub fn cramer_rao_bounds(
        &self,
        true_positions_m: &[Vector2<f64>],
    ) -> Option<Vec<Matrix2<f64>>> {
        let sigma = self.config.bearing_stddev_rad;
        if sigma <= 0.0 || true_positions_m.len() != self.ids.len() {
            return None;
        }
        let rounds: Vec<&StoredRound> = self.rounds.iter().collect();
        let (h, _, _) = self.normal_equations_of(
            &rounds,
            |k, r| true_positions_m[k] - r.shift_m[k],
            1.0 / (sigma * sigma),
        );
        let cov = (&self.prior_info + h).cholesky()?.inverse();
        Some(
            (0..self.ids.len())
                .map(|k| match self.var[k] {
                    None => Matrix2::zeros(),
                    Some(v) => Matrix2::new(
                        cov[(2 * v, 2 * v)],
                        cov[(2 * v, 2 * v + 1)],
                        cov[(2 * v + 1, 2 * v)],
                        cov[(2 * v + 1, 2 * v + 1)],
                    ),
                })
                .collect(),
        )
    }

    /// True for the two anchors.
    pub fn is_anchor(&self, id: UavId) -> bool {
        self.index(id).map(|k| self.is_anchor[k]).unwrap_or(false)
    }
}

/// A bearing as the residuals read it: its transmitter, the predicted
/// direction `d` from the receiver, `|d|^2`, and `d / |d|` rotated by minus
/// the bearing.
type Direction = (usize, Vector2<f64>, f64, Vector2<f64>);

/// Fills `directions` with `group`'s bearings at the positions `at` gives
/// (by member index) and returns the receiver's heading as the circular mean
/// of (predicted direction - bearing), summed as unit vectors
/// e^{i(phi - beta)} = (d / |d|) e^{-i beta} (no trigonometry per bearing).
fn group_directions(
    group: &Group,
    at: impl Fn(usize) -> Vector2<f64>,
    directions: &mut Vec<Direction>,
) -> Vector2<f64> {
    directions.clear();
    let p = at(group.receiver);
    let mut mean = Vector2::zeros();
    for b in &group.bearings {
        let d = at(b.transmitter) - p;
        let d2 = d.norm_squared().max(1e-18);
        let u = d / d2.sqrt();
        let z = Vector2::new(
            u.x * b.unit.x + u.y * b.unit.y,
            u.y * b.unit.x - u.x * b.unit.y,
        );
        mean += z;
        directions.push((b.transmitter, d, d2, z));
    }
    if mean == Vector2::zeros() {
        // atan2(0, 0) = 0: no heading information, psi = 0.
        mean = Vector2::new(1.0, 0.0);
    }
    mean
}

/// A bearing's residual `beta - (phi - psi)`, radians: minus the angle of
/// `z e^{-i psi}`, with `mean` the heading's (unnormalised) unit vector.
#[inline]
fn heading_residual_rad(z: Vector2<f64>, mean: Vector2<f64>) -> f64 {
    -atan2_fast(z.y * mean.x - z.x * mean.y, z.x * mean.x + z.y * mean.y)
}

/// RMS of `bearings` residuals whose squares sum to `rss` (0 for none).
fn rms_rad(rss: f64, bearings: usize) -> f64 {
    if bearings > 0 {
        (rss / bearings as f64).sqrt()
    } else {
        0.0
    }
}

/// `h[2i.., 2j..] += block`: the 2x2 block of unknowns `i` and `j`.
#[inline]
fn add_block(h: &mut DMatrix<f64>, i: usize, j: usize, block: &Matrix2<f64>) {
    let mut view = h.fixed_view_mut::<2, 2>(2 * i, 2 * j);
    view += block;
}

/// `g[2i..2i + 2] += v`.
#[inline]
fn add_pair(g: &mut DVector<f64>, i: usize, v: &Vector2<f64>) {
    let mut view = g.fixed_rows_mut::<2>(2 * i);
    view += v;
}

/// Weight of a UAV's uncertainty against its known displacement in the cooperative
/// deviation factor `sqrt(|x - slot|^2 + w trace P)`.
///
/// A transmitter cannot move in its round, so a known displacement is a correction
/// the formation waits for; its uncertainty costs the receivers little, because
/// pooling estimates the transmitters' positions too. Counting uncertainty fully
/// (w = 1) keeps the best-known UAVs transmitting round after round and their own
/// errors uncorrected; ignoring it (w = 0) loses the preference for well-known
/// references. Over 30 seeds of Table A1 at 0.1 deg, 20 rounds, the median
/// formation RMS error was 0.119 m for w = 1, 0.093 m for w = 0.3, 0.080 m for
/// w = 0.1, 0.083 m for w = 0.03 and 0.082 m for w = 0.
pub const UNCERTAINTY_WEIGHT: f64 = 0.1;

/// A UAV whose estimate is further from its slot than this many standard
/// deviations of its own uncertainty (plus [`MOVE_FLOOR_M`]) has a known correction
/// pending and may not transmit: a transmitter stands still for the round.
pub const PENDING_CORRECTION_SIGMAS: f64 = 3.0;

/// Displacements below this (metres) are rounding, not a pending correction.
pub const MOVE_FLOOR_M: f64 = 1e-9;

/// Why a round could not be planned.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanRoundError {
    /// One estimate per member is needed.
    #[error("expected {expected} member estimates, got {got}")]
    WrongLength {
        /// Members.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// The weights could not be computed.
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// No assignment serves the receivers.
    #[error(transparent)]
    Assignment(#[from] AssignmentError),
}

/// A cooperative round's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundPlan {
    /// Who transmits and who listens.
    pub assignment: Assignment,
    /// The paper's weights from the same snapshot (for the targets).
    pub weights: Weights,
}

/// Plans a cooperative round from what the formation knows: `known` is each
/// member's estimate and covariance, centre first then ring order.
///
/// Deviation factors are `sqrt(|x - slot|^2 + w trace P)` normalised (see
/// [`UNCERTAINTY_WEIGHT`]); a UAV with a known pending correction may not transmit
/// (unless too few others can, then it may, and moves in a later round); mirror
/// pairs are no ambiguity for signed bearings from numbered transmitters, so
/// that rule is off; the UAV behind the centre comes from the slots' geometry.
pub fn plan_round(
    cluster: &Cluster,
    known: &[(Vector2<f64>, Matrix2<f64>)],
    config: &AssignmentConfig,
) -> Result<RoundPlan, PlanRoundError> {
    if known.len() != cluster.ring.len() + 1 {
        return Err(PlanRoundError::WrongLength {
            expected: cluster.ring.len() + 1,
            got: known.len(),
        });
    }
    let ring_known = &known[1..];
    let expected: Vec<f64> = cluster
        .ring
        .iter()
        .zip(ring_known)
        .map(|(s, (x, p))| {
            ((x - s.position_m).norm_squared() + UNCERTAINTY_WEIGHT * p.trace()).sqrt()
        })
        .collect();
    let max = expected.iter().copied().fold(0.0_f64, f64::max);
    let eps: Vec<f64> = expected
        .iter()
        .map(|&e| {
            if max > crate::weights::DEVIATION_FLOOR {
                e / max
            } else {
                0.0
            }
        })
        .collect();
    let must_move: Vec<bool> = cluster
        .ring
        .iter()
        .zip(ring_known)
        .map(|(s, (x, p))| {
            (x - s.position_m).norm() > PENDING_CORRECTION_SIGMAS * p.trace().sqrt() + MOVE_FLOOR_M
        })
        .collect();
    let ring_estimates: Vec<Vector2<f64>> = ring_known.iter().map(|(x, _)| *x).collect();
    let w = weights(cluster, &ring_estimates)?;
    let reference = cluster.reference().id;
    let behind = behind_centre_pairs(cluster);
    let problem_with = |restrict: bool| {
        let ring = cluster
            .ring
            .iter()
            .zip(&eps)
            .zip(&must_move)
            .map(|((s, &e), &m)| {
                if s.id == reference {
                    RingUav::anchor(s.id, e)
                } else {
                    RingUav {
                        can_transmit: !(restrict && m),
                        ..RingUav::new(s.id, e)
                    }
                }
            })
            .collect();
        AssignmentProblem {
            max_ring_transmitters: config.max_ring_transmitters,
            strong_deviation_threshold: config.strong_deviation_threshold,
            exclude_mirror_pairs: false,
            behind_centre: Some(behind.clone()),
            ..AssignmentProblem::new(cluster.cluster_id, cluster.centre.id, ring)
        }
    };
    let assignment = match assign(&problem_with(true)) {
        Ok(a) => a,
        Err(_) => assign(&problem_with(false))?,
    };
    Ok(RoundPlan {
        assignment,
        weights: w,
    })
}

/// Rounds for which a displacement is remembered, so that its echo (a
/// transient-local target heard again) counts once.
pub const MOVES_REMEMBERED_ROUNDS: u32 = 8;

/// A cluster's estimator fed in the order things happened: the bearings of a
/// round, then the displacements flown after them. Displacements wait, in
/// whatever order they arrive, and are applied in (round, UAV) order just
/// before the next round is pooled, or at [`Self::settle`]; each (UAV, round)
/// counts once. The leader and every pooling follower keep one per cluster.
///
/// The fixed order makes the estimate independent of the order the moves came
/// in, to the last bit: a receiver learns its own move when it answers and
/// the others' when the next assignment relays them, so two followers of a
/// cluster would otherwise add the same displacements to the prior in
/// different orders, and round differently. With equal states, followers
/// composed in one process can pool each round once ([`SharedRounds`]).
///
/// A round the estimator refuses ([`EstimatorError::is_refused_round`]) is
/// still taken, and the estimator starts afresh from the slots: bearings that
/// contradict the window mean that the window, or the moves chaining it, no
/// longer describe the formation (a move flown late, a round pooled while
/// UAVs were still flying), and every later round would contradict it too.
/// A round refused by its own test alone
/// ([`EstimatorError::RoundInconsistent`], the window's RMS still within its
/// limit) is first only left out, the estimator kept as it was: one round
/// measured in flight says nothing of the rounds after it. A second refusal
/// in a row starts afresh ([`Self::last_refusal_restarted`]).
#[derive(Debug, Clone)]
pub struct PooledCluster {
    estimator: ClusterEstimator,
    /// The estimator as it started, for a fresh start.
    fresh: ClusterEstimator,
    /// Rounds refused, most followed by a fresh start.
    refused_rounds: u32,
    /// The last refused round: displacements of it and before are ignored,
    /// since the fresh start knows nothing of where they started.
    fresh_after: Option<u32>,
    /// Last round pooled (0 before the first).
    pooled_round: u32,
    /// Displacements of rounds not pooled yet, by (round, UAV).
    pending: std::collections::BTreeMap<(u32, UavId), Vector2<f64>>,
    /// (UAV, round) of the displacements taken, for the last rounds.
    taken: std::collections::BTreeSet<(UavId, u32)>,
    /// Moves dropped when applied (see [`Self::dropped_moves`]).
    dropped_moves: u64,
    /// Rounds pooled by another follower in the process, if sharing.
    shared: Option<SharedRounds>,
    /// Rounds taken from `shared` rather than solved here.
    rounds_shared: u32,
    /// The RMS bearing residual of the window at the last solve taken,
    /// radians (NaN before the first and after a fresh start; a round only
    /// left out keeps it).
    last_rms_residual_rad: f64,
    /// The last round pooled with bearings was refused by its own test and
    /// left out, the estimator kept: another refusal next (rounds without
    /// bearings in between do not count) starts afresh.
    held_refusal: bool,
    /// The last refusal started the estimator afresh.
    last_refusal_restarted: bool,
    /// Bearings were pooled (refused ones too).
    bearings_pooled: bool,
}

impl PooledCluster {
    /// Starts with `estimator` and nothing pooled.
    pub fn new(estimator: ClusterEstimator) -> Self {
        Self {
            fresh: estimator.clone(),
            estimator,
            refused_rounds: 0,
            fresh_after: None,
            pooled_round: 0,
            pending: Default::default(),
            taken: Default::default(),
            dropped_moves: 0,
            shared: None,
            rounds_shared: 0,
            last_rms_residual_rad: f64::NAN,
            held_refusal: false,
            last_refusal_restarted: false,
            bearings_pooled: false,
        }
    }

    /// Whether the last refused round started the estimator afresh from the
    /// slots (else it was only left out, the estimator as it was).
    pub fn last_refusal_restarted(&self) -> bool {
        self.last_refusal_restarted
    }

    /// Pools each round through `shared`: a round this estimator is asked to
    /// add with the same bearings, from the same state to the bit, as one
    /// already solved there is taken from it.
    pub fn share_rounds(&mut self, shared: SharedRounds) {
        self.shared = Some(shared);
    }

    /// Rounds taken from [`SharedRounds`] (solved by another follower).
    pub fn rounds_shared(&self) -> u32 {
        self.rounds_shared
    }

    /// The estimator.
    pub fn estimator(&self) -> &ClusterEstimator {
        &self.estimator
    }

    /// The last round pooled (0 before the first).
    pub fn pooled_round(&self) -> u32 {
        self.pooled_round
    }

    /// The RMS bearing residual of the window at the last solve taken,
    /// radians: NaN before the first round and after a refusal that started
    /// the estimator afresh (one that only left a round out keeps it).
    pub fn last_rms_residual_rad(&self) -> f64 {
        self.last_rms_residual_rad
    }

    /// Weights the bearings by `bearing_stddev_rad` (a noise level learnt
    /// from the first measurement), the estimator's and its fresh start's,
    /// while no bearings have been pooled; the moves taken meanwhile stay.
    /// Returns whether it did.
    pub fn reweight(&mut self, bearing_stddev_rad: f64) -> Result<bool, EstimatorError> {
        if self.bearings_pooled {
            // Checked all the same: a bad value is refused whenever given.
            return check_bearing_stddev(bearing_stddev_rad).map(|()| false);
        }
        self.fresh.reweight(bearing_stddev_rad)?;
        self.estimator.reweight(bearing_stddev_rad)
    }

    /// Rounds refused so far (see [`Self::last_refusal_restarted`]).
    pub fn refused_rounds(&self) -> u32 {
        self.refused_rounds
    }

    /// `uav` flew `delta_m` after its bearings of `round`.
    pub fn on_move(
        &mut self,
        uav: UavId,
        round: u32,
        delta_m: Vector2<f64>,
    ) -> Result<(), EstimatorError> {
        // Older than the moves remembered, it cannot be told from a copy of
        // one already taken (a restarted leader relays every member's newest
        // target, however old): too late to chain in order anyway.
        if round < self.pooled_round.saturating_sub(MOVES_REMEMBERED_ROUNDS)
            || self.fresh_after.is_some_and(|r| round <= r)
            // A copy of a move taken (DDS may deliver it again).
            || self.taken.contains(&(uav, round))
        {
            return Ok(());
        }
        // Checked now, applied later: a displacement the estimator cannot take
        // is refused here, not when the next round is pooled; with the UAV's
        // moves still waiting, since they are applied before it.
        let waiting_m: Vector2<f64> = self
            .pending
            .iter()
            .filter(|&(&(_, u), _)| u == uav)
            .map(|(_, d)| *d)
            .sum();
        self.estimator.check_motion(uav, waiting_m + delta_m)?;
        self.taken.insert((uav, round));
        self.pending.insert((round, uav), delta_m);
        Ok(())
    }

    /// Moves taken by [`Self::on_move`] but dropped when applied, since they
    /// took an estimate out of range on the way (crafted ones only).
    pub fn dropped_moves(&self) -> u64 {
        self.dropped_moves
    }

    /// Applies the displacements of the rounds pooled so far (in (round, UAV)
    /// order), so that [`Self::estimator`] shows where the UAVs are now.
    /// Pooling the next round does this first.
    pub fn settle(&mut self) {
        self.apply_pending_before(self.pooled_round.saturating_add(1));
    }

    /// Pools round `round`: the waiting displacements of earlier rounds, then
    /// its bearings (none: nothing to add). Its own displacements wait, as
    /// those arriving later do, for the next round or [`Self::settle`]; they
    /// leave the other members' estimates as they are.
    ///
    /// When the estimator refuses the bearings, the round is taken all the
    /// same, the estimator starts afresh from the slots, the round's
    /// displacements (waiting, or arriving later) are dropped, and the refusal
    /// is returned; a first refusal by the round's own test alone leaves the
    /// estimator and the displacements as they were (see [`PooledCluster`]).
    pub fn pool(
        &mut self,
        round: u32,
        bearings: &[ReceiverBearings],
    ) -> Result<(), EstimatorError> {
        self.apply_pending_before(round);
        let mut refused = None;
        if !bearings.is_empty() {
            self.bearings_pooled = true;
            let added = match &self.shared {
                Some(shared) => {
                    let (added, reused) = shared.add_round(&mut self.estimator, bearings);
                    if reused {
                        self.rounds_shared = self.rounds_shared.saturating_add(1);
                    }
                    added
                }
                None => self.estimator.add_round(bearings),
            };
            match added {
                Ok(report) => {
                    self.last_rms_residual_rad = report.rms_residual_rad;
                    // Only a round the own test judged ends a held refusal:
                    // one of single bearings (no degree of freedom) says
                    // nothing of whether the window is right.
                    if report.round_dof > 0 {
                        self.held_refusal = false;
                    }
                }
                Err(e @ EstimatorError::RoundInconsistent { .. }) if !self.held_refusal => {
                    // Left out, the estimator as it was; its moves (none
                    // from a refused round's answers) chain on as usual.
                    self.held_refusal = true;
                    self.last_refusal_restarted = false;
                    self.refused_rounds = self.refused_rounds.saturating_add(1);
                    refused = Some(e);
                }
                Err(e) if e.is_refused_round() => {
                    self.held_refusal = false;
                    self.last_refusal_restarted = true;
                    self.last_rms_residual_rad = f64::NAN;
                    // Afresh from the slots, where the moves of this round
                    // head: they are dropped, as are their late copies.
                    self.estimator = self.fresh.clone();
                    self.refused_rounds = self.refused_rounds.saturating_add(1);
                    self.fresh_after = Some(round);
                    self.pending.retain(|&(r, _), _| r > round);
                    refused = Some(e);
                }
                Err(e) => return Err(e),
            }
        }
        self.pooled_round = round;
        let oldest = round.saturating_sub(MOVES_REMEMBERED_ROUNDS);
        self.taken.retain(|&(_, r)| r >= oldest);
        refused.map_or(Ok(()), Err)
    }

    fn apply_pending_before(&mut self, round: u32) {
        while let Some((&(r, uav), &delta)) = self.pending.first_key_value() {
            if r >= round {
                break;
            }
            self.pending.remove(&(r, uav));
            // Each move passed `on_move`'s check with the moves waiting then;
            // applied in round order, crafted ones can still pass the bound on
            // the way (or a round pooled since moved the estimate). Such a
            // move is dropped, not the round: the next round's bearings show
            // where the UAV is.
            if self.estimator.apply_motion(uav, delta).is_err() {
                self.dropped_moves = self.dropped_moves.saturating_add(1);
            }
        }
    }
}

/// Rounds kept per cluster by [`SharedRounds`], the last taken first: a
/// follower whose state has left the others' (it restarted, or missed a move)
/// solves its own rounds without pushing out theirs.
const SHARED_ROUNDS_KEPT: usize = 4;

/// The pooled rounds of the followers composed in one process (`uav_nodes`
/// with `uav_ids`, `formation demo`), solved once for all of a cluster.
///
/// Each follower of a cluster pools the same bearings into an estimator that
/// holds, to the bit, the same state as the others' ([`PooledCluster`] applies
/// the moves in one order), so each would solve the same Gauss-Newton problem
/// to the same result: the first to get there solves it, and the others take a
/// copy of its result (one that comes while it is being solved waits for it).
/// A follower whose state or bearings differ in any bit (it restarted, timed
/// out waiting for a receiver, missed a move) solves its own, and holds no
/// one up meanwhile. Followers on separate flight computers share nothing:
/// this is the composed process's saving, as intra-process communication is.
#[derive(Debug, Clone, Default)]
pub struct SharedRounds {
    clusters: Arc<Mutex<BTreeMap<u16, Arc<SharedCluster>>>>,
}

/// One cluster's rounds: those solved, those being solved, and a signal for
/// each solve that ends.
#[derive(Debug, Default)]
struct SharedCluster {
    rounds: Mutex<ClusterRounds>,
    solved: Condvar,
}

#[derive(Debug, Default)]
struct ClusterRounds {
    done: VecDeque<SolvedRound>,
    /// The (state, bearings) of the solves under way.
    solving: Vec<RoundKey>,
}

/// A round's input: the estimator's state before it (as
/// [`ClusterEstimator::state_words`]) and its bearings (as [`bearing_words`]).
#[derive(Debug, Clone, PartialEq)]
struct RoundKey {
    before: Vec<u64>,
    bearings: Vec<u64>,
}

/// One round as solved: its input, and what came of it.
#[derive(Debug)]
struct SolvedRound {
    key: RoundKey,
    after: ClusterEstimator,
    result: Result<SolveReport, EstimatorError>,
}

/// The bearings of a round as words, bit for bit (-0 is not +0, and one NaN
/// equals itself).
fn bearing_words(round: &[ReceiverBearings], out: &mut Vec<u64>) {
    out.clear();
    out.push(round.len() as u64);
    for rb in round {
        out.push(u64::from(rb.receiver));
        out.push(rb.bearings.len() as u64);
        for &(tx, b) in &rb.bearings {
            out.push(u64::from(tx));
            out.push(b.to_bits());
        }
    }
}

/// Locks `m`. A follower that panicked while holding it left the data whole
/// (each change is one insert or removal, made after its solve): go on with it.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A solve under way: when it ends, however it ends (a panic included), its
/// key is removed and the followers waiting for it are woken, to take its
/// result or, if there is none, to solve it themselves.
struct Solving<'a> {
    cluster: &'a SharedCluster,
    key: RoundKey,
}

impl Drop for Solving<'_> {
    fn drop(&mut self) {
        let mut rounds = lock(&self.cluster.rounds);
        if let Some(i) = rounds.solving.iter().position(|k| *k == self.key) {
            rounds.solving.swap_remove(i);
        }
        drop(rounds);
        self.cluster.solved.notify_all();
    }
}

impl SharedRounds {
    /// [`ClusterEstimator::add_round`], or its result taken from a follower
    /// that added the same bearings to the same state; also whether it was taken.
    pub fn add_round(
        &self,
        estimator: &mut ClusterEstimator,
        round: &[ReceiverBearings],
    ) -> (Result<SolveReport, EstimatorError>, bool) {
        let cluster = lock(&self.clusters)
            .entry(estimator.cluster_id)
            .or_default()
            .clone();
        let mut key = RoundKey {
            before: Vec::new(),
            bearings: Vec::new(),
        };
        estimator.state_words(&mut key.before);
        bearing_words(round, &mut key.bearings);
        let mut rounds = lock(&cluster.rounds);
        loop {
            if let Some(i) = rounds.done.iter().position(|s| s.key == key) {
                if let Some(s) = rounds.done.remove(i) {
                    *estimator = s.after.clone();
                    let result = s.result.clone();
                    rounds.done.push_front(s);
                    return (result, true);
                }
            }
            // The cluster's other followers, woken by the same bearings, wait
            // for the one solving them rather than solve them again.
            if !rounds.solving.contains(&key) {
                break;
            }
            rounds = cluster
                .solved
                .wait(rounds)
                .unwrap_or_else(PoisonError::into_inner);
        }
        rounds.solving.push(key.clone());
        drop(rounds);
        let solving = Solving {
            cluster: &cluster,
            key,
        };
        let result = estimator.add_round(round);
        let mut rounds = lock(&cluster.rounds);
        rounds.done.push_front(SolvedRound {
            key: solving.key.clone(),
            after: estimator.clone(),
            result: result.clone(),
        });
        rounds.done.truncate(SHARED_ROUNDS_KEPT);
        drop(rounds);
        drop(solving);
        (result, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::table_a1_positions_m;
    use proptest::prelude::*;

    /// The normal equations the plain way, as the block code's reference: per
    /// group the dense Jacobian of the bearings in the unknown positions and
    /// the heading (angles by `atan2`, the heading by the circular mean of
    /// sines and cosines), the heading eliminated by its Schur complement.
    fn reference(
        est: &ClusterEstimator,
        x: &DVector<f64>,
        w: f64,
    ) -> (DMatrix<f64>, DVector<f64>, f64, f64) {
        let n = est.prior_vec.len();
        let mut h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        let mut rss = 0.0;
        // The gradient sums terms that cancel near a solution: its rounding
        // is relative to the terms' sizes, sum |J|' |r| w.
        let mut g_terms = DVector::zeros(n + 1);
        for round in &est.rounds {
            for group in &round.groups {
                let at = |k: usize| est.position(x, k) - round.shift_m[k];
                let p = at(group.receiver);
                let m = group.bearings.len();
                let betas: Vec<f64> = group
                    .bearings
                    .iter()
                    .map(|b| b.unit.y.atan2(b.unit.x))
                    .collect();
                let phis: Vec<f64> = group
                    .bearings
                    .iter()
                    .map(|b| {
                        let d = at(b.transmitter) - p;
                        d.y.atan2(d.x)
                    })
                    .collect();
                let (s, c) = phis.iter().zip(&betas).fold((0.0, 0.0), |(s, c), (f, b)| {
                    (s + (f - b).sin(), c + (f - b).cos())
                });
                let psi = s.atan2(c);
                // Columns: the n position unknowns, then the heading.
                let mut jac = DMatrix::zeros(m, n + 1);
                let mut r = DVector::zeros(m);
                for (row, b) in group.bearings.iter().enumerate() {
                    let d = at(b.transmitter) - p;
                    let a = Vector2::new(d.y, -d.x) / d.norm_squared();
                    if let Some(v) = est.var[group.receiver] {
                        jac[(row, 2 * v)] += a.x;
                        jac[(row, 2 * v + 1)] += a.y;
                    }
                    if let Some(v) = est.var[b.transmitter] {
                        jac[(row, 2 * v)] -= a.x;
                        jac[(row, 2 * v + 1)] -= a.y;
                    }
                    jac[(row, n)] = -1.0;
                    r[row] = wrap_angle_rad(betas[row] - (phis[row] - psi));
                }
                rss += r.norm_squared();
                let full_h = jac.transpose() * &jac * w;
                let full_g = jac.transpose() * &r * w;
                g_terms += jac.abs().transpose() * r.abs() * w;
                let hxx = full_h.view((0, 0), (n, n));
                let hxp = full_h.view((0, n), (n, 1));
                let hpp = full_h[(n, n)];
                h += hxx - hxp * hxp.transpose() / hpp;
                g += full_g.rows(0, n) - hxp * (full_g[n] / hpp);
            }
        }
        (h, g, rss, g_terms.amax())
    }

    #[test]
    fn a_move_older_than_those_remembered_is_not_taken_again() {
        let cluster = Cluster::circle(0, 0, 9, 100.0).unwrap();
        let estimator = ClusterEstimator::new(&cluster, EstimatorConfig::default()).unwrap();
        let mut pool = PooledCluster::new(estimator);
        let at = |pool: &mut PooledCluster| {
            pool.settle();
            pool.estimator().estimate(3).unwrap().0
        };
        pool.pool(1, &[]).unwrap();
        let before = at(&mut pool);
        pool.on_move(3, 1, Vector2::new(1.0, 0.0)).unwrap();
        assert_eq!(at(&mut pool), before + Vector2::new(1.0, 0.0));
        // A copy within the rounds remembered counts once.
        pool.on_move(3, 1, Vector2::new(1.0, 0.0)).unwrap();
        assert_eq!(at(&mut pool), before + Vector2::new(1.0, 0.0));
        for round in 2..=20 {
            pool.pool(round, &[]).unwrap();
        }
        // Past them (a restarted leader relays every member's newest target,
        // however old), it is still a copy, not a new move.
        pool.on_move(3, 1, Vector2::new(1.0, 0.0)).unwrap();
        assert_eq!(at(&mut pool), before + Vector2::new(1.0, 0.0));
        // A move of a recent round is taken.
        pool.on_move(3, 20, Vector2::new(0.0, 2.0)).unwrap();
        assert_eq!(at(&mut pool), before + Vector2::new(1.0, 2.0));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The block form with unit vectors equals the dense reference to
        /// rounding, anchors and shifts included, away from the solution too.
        #[test]
        fn block_normal_equations_equal_the_dense_reference(
            seed in any::<u64>(),
            rounds in 1usize..5,
            offset_m in 0.0f64..5.0,
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let cluster = Cluster::circle(0, 0, 9, 100.0).expect("the paper's circle");
            let mut truth = table_a1_positions_m();
            // The noise below is uniform in +-0.01 rad: 1-sigma 0.0058 rad.
            let mut est = ClusterEstimator::new(
                &cluster,
                EstimatorConfig { bearing_stddev_rad: 0.006, ..EstimatorConfig::default() },
            ).expect("a valid configuration");
            for _ in 0..rounds {
                // Any 2 to 5 transmitters, anchors or not, and every other
                // member (anchors too) a receiver: groups with several
                // non-anchor transmitters and with anchor receivers.
                let mut transmitters: Vec<UavId> = Vec::new();
                let count = rng.random_range(2..=5);
                while transmitters.len() < count {
                    let t: UavId = rng.random_range(0..=9);
                    if !transmitters.contains(&t) {
                        transmitters.push(t);
                    }
                }
                let round: Vec<ReceiverBearings> = (0..=9u16)
                    .filter(|id| !transmitters.contains(id))
                    .map(|receiver| {
                        let psi: f64 = rng.random_range(-3.0..3.0);
                        let p = truth[usize::from(receiver)];
                        ReceiverBearings {
                            receiver,
                            bearings: transmitters.iter().map(|&t| {
                                let d = truth[usize::from(t)] - p;
                                let noise: f64 = rng.random_range(-0.01..0.01);
                                (t, d.y.atan2(d.x) - psi + noise)
                            }).collect(),
                        }
                    })
                    .collect();
                est.add_round(&round).expect("a well-formed round");
                let mover: UavId = rng.random_range(2..=9);
                let delta = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                est.apply_motion(mover, delta).expect("a ring member moves");
                truth[usize::from(mover)] += delta;
            }
            let mut x = est.state_vector();
            for v in x.iter_mut() {
                *v += rng.random_range(-offset_m..=offset_m);
            }
            let w = est.weight();
            let (h, g, rss) = est.normal_equations(&x, w);
            let (h_ref, g_ref, rss_ref, g_scale) = reference(&est, &x, w);
            let h_scale = h_ref.amax();
            prop_assert!((&h - &h_ref).amax() <= 1e-12 * h_scale, "H off by {}", (&h - &h_ref).amax());
            prop_assert!((&g - &g_ref).amax() <= 1e-12 * g_scale, "g off by {}", (&g - &g_ref).amax());
            // The reference's residuals are differences of angles of order
            // 1 rad, each rounded to about 8 pi eps absolute: near the
            // solution (residuals of 1e-4 rad) that is 1e-12 of a residual,
            // so its rss carries 2 sqrt(rows rss) times that (at most 100
            // rows: 4 rounds of k transmitters heard by 10 - k receivers).
            let rounding = 2.0 * (100.0 * rss_ref).sqrt() * 8.0 * std::f64::consts::PI * f64::EPSILON;
            prop_assert!((rss - rss_ref).abs() <= 1e-12 * rss_ref + rounding, "rss {rss} vs {rss_ref}");
        }
    }
}
