//! The follower node's logic, without DDS: one UAV turns the bearings it measured
//! in a round into a passive fix (with its covariance and status) and, when the
//! fix is good, into a Monte Carlo endpoint target.
//!
//! It uses what the UAV can know: its bearings, the round's assignment (which
//! transmitters, and where they believe they are), the weights the leader
//! published, and where it believes it is (its last target, which it flew to).
//! Time and randomness are arguments.

use crate::fix::{solve, Bearing, FixOptions, FixRequest, Observation, Source, Transmitter};
use crate::geometry::{Cluster, UavId};
use crate::monte_carlo::{endpoint_target, SampleSource, TargetProblem};
use crate::wire::{
    self, BearingMeasurement, EndpointTarget, Header, LeaderAssignment, Point, PositionFix, Time,
};
use nalgebra::{Matrix2, Vector2};
use thiserror::Error;

/// Combines two independent Gaussian estimates of one position by their
/// information; falls back to the second when either covariance is singular.
fn fuse(
    a_m: Vector2<f64>,
    a_cov: Matrix2<f64>,
    b_m: Vector2<f64>,
    b_cov: Matrix2<f64>,
) -> (Vector2<f64>, Matrix2<f64>) {
    let (Some(ia), Some(ib)) = (a_cov.try_inverse(), b_cov.try_inverse()) else {
        return (b_m, b_cov);
    };
    match (ia + ib).try_inverse() {
        Some(cov) => (cov * (ia * a_m + ib * b_m), cov),
        None => (b_m, b_cov),
    }
}

/// Why a measurement was not used; counted and logged, never fatal.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FollowerError {
    /// The message breaks the wire contract (NaN, lengths, duplicates, ...).
    #[error("invalid message: {0}")]
    Invalid(String),
    /// Bearings meant for another UAV.
    #[error("bearings for FY{got:02} received by FY{expected:02}")]
    WrongReceiver {
        /// This UAV.
        expected: UavId,
        /// The message's.
        got: UavId,
    },
    /// A round already answered or older than the current assignment.
    #[error("round {got} is stale (current round {current})")]
    StaleRound {
        /// Current round.
        current: u32,
        /// The message's.
        got: u32,
    },
    /// No assignment of that round has arrived (yet): kept until it does.
    #[error("no assignment of round {0} yet")]
    NoAssignment(u32),
}

/// Parameters of the follower's computation.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSettings {
    /// This UAV.
    pub uav_id: UavId,
    /// Seconds from the fix to the predefined arrival time.
    pub trajectory_duration_s: f64,
    /// Distance correction coefficient `k1`.
    pub k1: f64,
    /// Angle correction coefficient `k2`.
    pub k2: f64,
    /// Required probability of the constraints.
    pub constraint_probability: f64,
    /// Monte Carlo samples.
    pub samples: usize,
    /// Seed of the Monte Carlo draws (mixed with the round).
    pub seed: u64,
    /// Frame of the published points.
    pub frame_id: String,
}

/// What one round's bearings produced.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerOutput {
    /// The fix, with its status (always published).
    pub fix: PositionFix,
    /// The target, when the fix is usable.
    pub target: Option<EndpointTarget>,
}

/// One UAV's follower state.
#[derive(Debug, Clone)]
pub struct Follower {
    settings: FollowerSettings,
    slot_m: Vector2<f64>,
    believed_m: Vector2<f64>,
    /// Covariance of the believed position, once a fix has been taken (motion is
    /// exact, so flying keeps it).
    believed_cov_m2: Option<Matrix2<f64>>,
    assignment: Option<LeaderAssignment>,
    pending: Option<BearingMeasurement>,
    last_answered: Option<u32>,
}

impl Follower {
    /// A follower for `settings.uav_id`, a member of `cluster`.
    pub fn new(settings: FollowerSettings, cluster: &Cluster) -> Result<Self, String> {
        let slot = cluster.slot(settings.uav_id).ok_or_else(|| {
            format!(
                "FY{:02} is not a member of cluster {}",
                settings.uav_id, cluster.cluster_id
            )
        })?;
        if cluster.centre.id == settings.uav_id {
            return Err(format!(
                "FY{:02} is the cluster centre: an anchor at its slot needs no follower",
                settings.uav_id
            ));
        }
        Ok(Self {
            settings,
            slot_m: slot.position_m,
            believed_m: slot.position_m,
            believed_cov_m2: None,
            assignment: None,
            pending: None,
            last_answered: None,
        })
    }

    /// Where the UAV believes it is.
    pub fn believed_m(&self) -> Vector2<f64> {
        self.believed_m
    }

    /// Takes a round's assignment; answers bearings of that round that arrived first.
    pub fn on_assignment(
        &mut self,
        assignment: LeaderAssignment,
        now_s: f64,
    ) -> Result<Option<FollowerOutput>, FollowerError> {
        assignment
            .validate()
            .map_err(|e| FollowerError::Invalid(e.to_string()))?;
        if let Some(current) = &self.assignment {
            if assignment.round < current.round {
                return Err(FollowerError::StaleRound {
                    current: current.round,
                    got: assignment.round,
                });
            }
        }
        self.assignment = Some(assignment);
        match self.pending.take() {
            Some(m) => self.on_bearings(m, now_s).map(Some),
            None => Ok(None),
        }
    }

    /// Takes this UAV's bearings of a round.
    pub fn on_bearings(
        &mut self,
        m: BearingMeasurement,
        now_s: f64,
    ) -> Result<FollowerOutput, FollowerError> {
        m.validate()
            .map_err(|e| FollowerError::Invalid(e.to_string()))?;
        if m.receiver_id != self.settings.uav_id {
            return Err(FollowerError::WrongReceiver {
                expected: self.settings.uav_id,
                got: m.receiver_id,
            });
        }
        if let Some(last) = self.last_answered {
            if m.round <= last {
                return Err(FollowerError::StaleRound {
                    current: last,
                    got: m.round,
                });
            }
        }
        let assignment = match &self.assignment {
            Some(a) if a.round == m.round => a.clone(),
            Some(a) if a.round > m.round => {
                return Err(FollowerError::StaleRound {
                    current: a.round,
                    got: m.round,
                })
            }
            _ => {
                let round = m.round;
                self.pending = Some(m);
                return Err(FollowerError::NoAssignment(round));
            }
        };
        self.last_answered = Some(m.round);
        Ok(self.answer(&m, &assignment, now_s))
    }

    fn answer(
        &mut self,
        m: &BearingMeasurement,
        a: &LeaderAssignment,
        now_s: f64,
    ) -> FollowerOutput {
        // Transmitters weighted by how well the formation knows where they are
        // (zero when the leader sends no covariances).
        let transmitters: Vec<Transmitter> = a
            .transmitter_ids
            .iter()
            .zip(&a.transmitter_positions)
            .enumerate()
            .map(|(k, (&id, p))| Transmitter {
                id,
                position_m: Vector2::new(p.x, p.y),
                covariance_m2: a
                    .transmitter_covariances
                    .get(4 * k..4 * k + 4)
                    .and_then(|c| <&[f64; 4]>::try_from(c).ok())
                    .map(wire::row_major_to_matrix2)
                    .unwrap_or_else(Matrix2::zeros),
            })
            .collect();
        let bearings = m
            .bearings
            .iter()
            .enumerate()
            .map(|(k, b)| Bearing {
                source: if b.transmitter_id == wire::Bearing::UNKNOWN_ID {
                    Source::Unknown(k as u16)
                } else {
                    Source::Known(b.transmitter_id)
                },
                bearing_rad: b.bearing,
            })
            .collect();
        let request = FixRequest {
            transmitters,
            observation: Observation::Bearings(bearings),
            prior_m: self.believed_m,
            receiver_id: Some(self.settings.uav_id),
            options: FixOptions {
                bearing_stddev_rad: m.bearing_stddev,
                ..FixOptions::default()
            },
        };
        let header = Header {
            stamp: Time::from_secs_f64(now_s).unwrap_or_default(),
            frame_id: self.settings.frame_id.clone(),
        };
        let mut fix = PositionFix {
            header: header.clone(),
            uav_id: self.settings.uav_id,
            round: m.round,
            heading: f64::NAN,
            covariance: [f64::NAN; 4],
            residual_rms: f64::NAN,
            gdop: f64::NAN,
            ..PositionFix::default()
        };
        match solve(&request) {
            Err(e) => {
                fix.status = e.status() as u8;
                fix.message = e.to_string();
                FollowerOutput { fix, target: None }
            }
            Ok(f) => {
                // Filter across rounds: the new fix and what the UAV already knew
                // of its position (its last estimate, flown exactly to the believed
                // position) are independent measurements; combine them by their
                // information. Noise-free, the fix alone is exact.
                let noise_free = m.bearing_stddev == 0.0;
                let (position_m, covariance_m2) = match self.believed_cov_m2 {
                    Some(prior) if !noise_free => {
                        fuse(self.believed_m, prior, f.position_m, f.covariance_m2)
                    }
                    _ => (f.position_m, f.covariance_m2),
                };
                self.believed_cov_m2 = Some(covariance_m2);
                fix.status = PositionFix::STATUS_OK;
                fix.position = Point::from(position_m);
                fix.heading = f.heading_rad.unwrap_or(f64::NAN);
                fix.covariance = wire::matrix2_to_row_major(&covariance_m2);
                fix.residual_rms = f.rms_residual_rad;
                fix.gdop = f.gdop;
                fix.transmitter_ids = f.transmitter_ids.clone();
                // Noise-free bearings leave nothing to sample: the target is the
                // cost optimum of the fix itself (the slot). Otherwise re-solve the
                // fix with fresh noise and transmitter errors.
                let problem = TargetProblem {
                    source: SampleSource::Gaussian {
                        covariance_m2: if noise_free {
                            Matrix2::zeros()
                        } else {
                            covariance_m2
                        },
                    },
                    fix_m: position_m,
                    slot_m: self.slot_m,
                    distance_weight: a.distance_weight,
                    angle_weight: a.angle_weight,
                    k1: self.settings.k1,
                    k2: self.settings.k2,
                    constraint_probability: self.settings.constraint_probability,
                };
                let seed =
                    self.settings.seed ^ ((m.round as u64) << 16) ^ self.settings.uav_id as u64;
                let samples = if m.bearing_stddev == 0.0 {
                    1
                } else {
                    self.settings.samples
                };
                match endpoint_target(&problem, seed, samples) {
                    Ok(t) => {
                        self.believed_m = t.target_m;
                        let target = EndpointTarget {
                            header,
                            uav_id: self.settings.uav_id,
                            round: m.round,
                            start: Point::from(position_m),
                            target: Point::from(t.target_m),
                            arrival_time: Time::from_secs_f64(
                                now_s + self.settings.trajectory_duration_s,
                            )
                            .unwrap_or_default(),
                            expected_cost: t.expected_cost,
                            constraint_probability: t.constraint_probability,
                            samples: t.samples as u32,
                        };
                        FollowerOutput {
                            fix,
                            target: Some(target),
                        }
                    }
                    Err(e) => {
                        fix.message = format!("fix ok, no target: {e}");
                        FollowerOutput { fix, target: None }
                    }
                }
            }
        }
    }
}
