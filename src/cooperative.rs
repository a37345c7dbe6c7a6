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
use crate::geometry::{behind_centre_pairs, wrap_angle_rad, Cluster, UavId};
use crate::weights::{weights, Weights, WeightsError};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use serde::Serialize;
use std::collections::VecDeque;
use thiserror::Error;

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
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            initial_stddev_m: 10.0,
            bearing_stddev_rad: 0.0,
            window_rounds: 64,
            max_iterations: 30,
        }
    }
}

/// Noise-free bearings are weighted as if their noise were this (radians): small
/// enough that the prior's pull is below 1e-12 of a deviation, large enough that
/// the normal equations stay far from overflow.
pub const NOISE_FREE_WEIGHTING_RAD: f64 = 1e-7;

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
    bearings: Vec<(usize, f64)>,
}

#[derive(Debug, Clone)]
struct StoredRound {
    groups: Vec<Group>,
    /// Per member: displacement commanded since the round was measured.
    shift_m: Vec<Vector2<f64>>,
}

/// One linearised bearing: the (at most four) position columns it touches.
struct Row {
    cols: [(usize, f64); 4],
    used: usize,
    residual: f64,
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolveReport {
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Largest position step of the last iteration, metres.
    pub last_step_m: f64,
    /// RMS of the angular residuals of the window, radians.
    pub rms_residual_rad: f64,
    /// Bearings in the window.
    pub bearings: usize,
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
        let mut prior_vec = DVector::zeros(n);
        for (k, s) in members.iter().enumerate() {
            if let Some(v) = var[k] {
                prior_vec[2 * v] = info * s.position_m.x;
                prior_vec[2 * v + 1] = info * s.position_m.y;
            }
        }
        Ok(Self {
            config,
            cluster_id: cluster.cluster_id,
            ids: members.iter().map(|s| s.id).collect(),
            is_anchor,
            var,
            estimate_m: members.iter().map(|s| s.position_m).collect(),
            covariance: DMatrix::identity(n, n) * (s0 * s0),
            prior_info,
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

    /// Records that a member flew the displacement `delta_m` (exact odometry).
    pub fn apply_motion(&mut self, id: UavId, delta_m: Vector2<f64>) -> Result<(), EstimatorError> {
        let k = self.index(id)?;
        let v = self.var[k].ok_or(EstimatorError::AnchorMoved { id })?;
        if !(delta_m.x.is_finite() && delta_m.y.is_finite()) {
            return Err(EstimatorError::OutOfRange {
                name: "displacement",
                value: delta_m.norm(),
                allowed: "finite",
            });
        }
        self.estimate_m[k] += delta_m;
        // The prior speaks of the position before the move: shift its mean.
        let mut d = DVector::zeros(self.prior_vec.len());
        d[2 * v] = delta_m.x;
        d[2 * v + 1] = delta_m.y;
        self.prior_vec += &self.prior_info * d;
        for r in &mut self.rounds {
            r.shift_m[k] += delta_m;
        }
        Ok(())
    }

    /// Adds one round of bearings and re-solves every position.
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
                if bearings.iter().any(|&(o, _)| o == t) {
                    return Err(EstimatorError::BadMeasurement {
                        receiver: rb.receiver,
                        message: format!("FY{tx:02} is listed twice"),
                    });
                }
                bearings.push((t, wrap_angle_rad(b)));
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
        let report = self.solve()?;
        while self.rounds.len() > self.config.window_rounds {
            self.fold_oldest();
        }
        Ok(report)
    }

    fn weight(&self) -> f64 {
        let s = if self.config.bearing_stddev_rad > 0.0 {
            self.config.bearing_stddev_rad
        } else {
            NOISE_FREE_WEIGHTING_RAD
        };
        1.0 / (s * s)
    }

    /// Gauss-Newton over the window from the current estimate.
    fn solve(&mut self) -> Result<SolveReport, EstimatorError> {
        let n = self.prior_vec.len();
        let scale = self.estimate_m.iter().map(|p| p.norm()).fold(1.0, f64::max);
        let mut report = SolveReport {
            iterations: 0,
            last_step_m: 0.0,
            rms_residual_rad: 0.0,
            bearings: self
                .rounds
                .iter()
                .flat_map(|r| &r.groups)
                .map(|g| g.bearings.len())
                .sum(),
        };
        let mut x = self.state_vector();
        for it in 1..=self.config.max_iterations {
            let (h, g, rss) = self.normal_equations(&x, self.weight());
            // Prior: 1/2 x' L x - eta' x.
            let lhs = &self.prior_info + h;
            let rhs = g - (&self.prior_info * &x - &self.prior_vec);
            let chol = lhs.cholesky().ok_or(EstimatorError::Singular)?;
            let step = chol.solve(&rhs);
            x += &step;
            let max_step = (0..n / 2)
                .map(|v| Vector2::new(step[2 * v], step[2 * v + 1]).norm())
                .fold(0.0, f64::max);
            report.iterations = it;
            report.last_step_m = max_step;
            report.rms_residual_rad = if report.bearings > 0 {
                (rss / report.bearings as f64).sqrt()
            } else {
                0.0
            };
            if max_step <= 1e-13 * scale {
                break;
            }
        }
        self.set_state(&x);
        let (h, _, rss) = self.normal_equations(&x, self.weight());
        report.rms_residual_rad = if report.bearings > 0 {
            (rss / report.bearings as f64).sqrt()
        } else {
            0.0
        };
        let info = &self.prior_info + h;
        self.covariance = info.cholesky().ok_or(EstimatorError::Singular)?.inverse();
        Ok(report)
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
        // Per bearing: the columns it touches and their coefficients.
        let mut rows: Vec<Row> = Vec::new();
        for round in rounds {
            for group in &round.groups {
                let p = at(group.receiver, round);
                rows.clear();
                // Heading: the circular mean of (predicted direction - bearing).
                let (mut s, mut c) = (0.0, 0.0);
                let mut directions = Vec::with_capacity(group.bearings.len());
                for &(t, beta) in &group.bearings {
                    let d = at(t, round) - p;
                    let phi = d.y.atan2(d.x);
                    directions.push((t, d, phi, beta));
                    s += (phi - beta).sin();
                    c += (phi - beta).cos();
                }
                let psi = s.atan2(c);
                for &(t, d, phi, beta) in &directions {
                    let r = wrap_angle_rad(beta - (phi - psi));
                    rss += r * r;
                    let d2 = d.norm_squared().max(1e-18);
                    // d phi / d p_receiver = [dy, -dx] / d^2; d phi / d q = -that.
                    let gr = Vector2::new(d.y, -d.x) / d2;
                    let mut cols = [(usize::MAX, 0.0); 4];
                    let mut used = 0;
                    if let Some(v) = self.var[group.receiver] {
                        cols[0] = (2 * v, gr.x);
                        cols[1] = (2 * v + 1, gr.y);
                        used = 2;
                    }
                    if let Some(v) = self.var[t] {
                        cols[used] = (2 * v, -gr.x);
                        cols[used + 1] = (2 * v + 1, -gr.y);
                        used += 2;
                    }
                    rows.push(Row {
                        cols,
                        used,
                        residual: r,
                    });
                }
                // Rows of J_x (the predicted bearing is phi - psi, d/dpsi = -1), then
                // eliminate psi: H -= B B' / C, g -= B b_psi / C with B = -w sum J_x',
                // C = w m, b_psi = -w sum r.
                let m = rows.len() as f64;
                let mut bsum: Vec<f64> = Vec::with_capacity(8);
                let mut touched: Vec<usize> = Vec::with_capacity(8);
                let mut rsum = 0.0;
                for row in &rows {
                    let r = row.residual;
                    rsum += r;
                    for &(ia, va) in &row.cols[..row.used] {
                        g[ia] += w * va * r;
                        for &(ib, vb) in &row.cols[..row.used] {
                            h[(ia, ib)] += w * va * vb;
                        }
                        if let Some(pos) = touched.iter().position(|&c| c == ia) {
                            bsum[pos] += va;
                        } else {
                            touched.push(ia);
                            bsum.push(va);
                        }
                    }
                }
                // B = -w * bsum, C = w m, b_psi = -w rsum.
                for (i, &ci) in touched.iter().enumerate() {
                    g[ci] -= w * bsum[i] * rsum / m;
                    for (j, &cj) in touched.iter().enumerate() {
                        h[(ci, cj)] -= w * bsum[i] * bsum[j] / m;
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
/// round, then the displacements flown after them. Displacements may arrive
/// before their round is pooled (they wait) or after (they apply at once), and
/// each (UAV, round) counts once. The leader and every pooling follower keep
/// one per cluster.
#[derive(Debug, Clone)]
pub struct PooledCluster {
    estimator: ClusterEstimator,
    /// Last round pooled (0 before the first).
    pooled_round: u32,
    /// Displacements of rounds not pooled yet, by (round, UAV).
    pending: std::collections::BTreeMap<(u32, UavId), Vector2<f64>>,
    /// (UAV, round) of the displacements taken, for the last rounds.
    taken: std::collections::BTreeSet<(UavId, u32)>,
}

impl PooledCluster {
    /// Starts with `estimator` and nothing pooled.
    pub fn new(estimator: ClusterEstimator) -> Self {
        Self {
            estimator,
            pooled_round: 0,
            pending: Default::default(),
            taken: Default::default(),
        }
    }

    /// The estimator.
    pub fn estimator(&self) -> &ClusterEstimator {
        &self.estimator
    }

    /// The last round pooled (0 before the first).
    pub fn pooled_round(&self) -> u32 {
        self.pooled_round
    }

    /// Replaces the estimator before the first round is pooled (to weight the
    /// bearings by a noise level learnt from the first measurement).
    pub fn restart(&mut self, estimator: ClusterEstimator) {
        if self.pooled_round == 0 {
            self.estimator = estimator;
        }
    }

    /// `uav` flew `delta_m` after its bearings of `round`.
    pub fn on_move(
        &mut self,
        uav: UavId,
        round: u32,
        delta_m: Vector2<f64>,
    ) -> Result<(), EstimatorError> {
        if !self.taken.insert((uav, round)) {
            return Ok(());
        }
        if round <= self.pooled_round {
            self.estimator.apply_motion(uav, delta_m)
        } else {
            *self
                .pending
                .entry((round, uav))
                .or_insert_with(Vector2::zeros) += delta_m;
            Ok(())
        }
    }

    /// Pools round `round`: the waiting displacements of earlier rounds, its
    /// bearings (none: nothing to add), then its own waiting displacements.
    pub fn pool(
        &mut self,
        round: u32,
        bearings: &[ReceiverBearings],
    ) -> Result<(), EstimatorError> {
        self.apply_pending_before(round)?;
        if !bearings.is_empty() {
            self.estimator.add_round(bearings)?;
        }
        self.pooled_round = round;
        self.apply_pending_before(round.saturating_add(1))?;
        let oldest = round.saturating_sub(MOVES_REMEMBERED_ROUNDS);
        self.taken.retain(|&(_, r)| r >= oldest);
        Ok(())
    }

    fn apply_pending_before(&mut self, round: u32) -> Result<(), EstimatorError> {
        while let Some((&(r, uav), &delta)) = self.pending.first_key_value() {
            if r >= round {
                break;
            }
            self.pending.remove(&(r, uav));
            self.estimator.apply_motion(uav, delta)?;
        }
        Ok(())
    }
}
