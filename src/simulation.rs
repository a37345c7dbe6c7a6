//! The round-by-round simulation behind `formation plan`.
//!
//! True positions exist only here: they generate the bearings and score the
//! result. Every decision a UAV takes uses what it can know — its bearings, the
//! positions transmitters believe they are at, and its own commanded motion.
//!
//! Motion model (model section 10): a UAV's navigation believes it is at its
//! latest fix; it flies the commanded displacement `target - fix` exactly, so its
//! true position after the move is `true + (target - fix)` and it then believes it
//! is at `target`. Transmitters do not move in their round; the two anchors (the
//! centre and the reference) are at their slots by definition.
//!
//! The `cooperative` scheme (the default) pools every bearing of a cluster in a
//! [`ClusterEstimator`]: each round the deviation factor of every UAV comes from
//! its estimate and covariance (`sqrt(|x - slot|^2 + w trace P)`, see
//! [`crate::cooperative::plan_round`]), so that displaced or uncertain UAVs do not transmit
//! and get corrected; the exact leader assignment picks the round's
//! transmitters (mirror pairs are no ambiguity for signed bearings from numbered
//! transmitters, so that rule is off); every receiver hears every transmitter of
//! the round (listening costs no emission); the pooled estimate is updated with
//! the round's bearings; each receiver flies to its Monte Carlo target drawn from
//! its estimate's covariance. Each receiver also fixes itself alone, its
//! transmitters weighted by their covariances, which the report compares.
//!
//! The `paper` scheme runs the paper faithfully: each round the deviation factors
//! come from the latest positions the formation has (round 1: the initial data set,
//! as the paper computes its Table 2 from Table A1; later rounds: where each UAV
//! believes it is), the exact leader assignment picks transmitters and listen
//! sets, each receiver fixes itself assuming its transmitters are where they
//! believe they are, and flies to its Monte Carlo endpoint target. The model's
//! section 5 explains why this stalls: after one move every UAV believes it is at
//! its slot, so every `eps` is zero and the same transmitters are picked forever.
//!
//! Randomness: every draw derives from the simulation seed, the round, the UAV and
//! what the draw is for, so a seed replays a run bit for bit.

use crate::assignment::{assign, AssignmentProblem, RingUav};
use crate::config::PlanConfig;
use crate::cooperative::{
    plan_round, ClusterEstimator, EstimatorError, ReceiverBearings, RoundPlan,
};
use crate::fix::{solve, Bearing, FixOptions, FixRequest, Observation, Source, Transmitter};
use crate::geometry::{
    behind_centre_pairs, mirror_pairs, to_polar, wrap_angle_deg, wrap_angle_rad, Cluster,
    Formation, UavId,
};
use crate::monte_carlo::{endpoint_target, SampleSource, TargetProblem};
use crate::weights::{deviation_factors, weights};
use nalgebra::{Matrix2, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use thiserror::Error;

/// The index of a member in `members` (centre first, then ring order).
fn member_index(
    members: &[crate::geometry::Slot],
    id: UavId,
    cluster: &Cluster,
) -> Result<usize, SimulationError> {
    members
        .iter()
        .position(|s| s.id == id)
        .ok_or_else(|| SimulationError::Assignment {
            round: 0,
            cluster_id: cluster.cluster_id,
            message: format!("FY{id:02} is not a member"),
        })
}

/// A receiver, whom it heard, and its own fix (or why it has none).
type OwnFix = (UavId, Vec<UavId>, Result<Vector2<f64>, String>);

/// Errors that stop a simulation (a single failed fix does not: it is reported).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimulationError {
    /// The configuration does not describe a formation.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The leader assignment has no solution for a cluster.
    #[error("round {round}, cluster {cluster_id}: {message}")]
    Assignment {
        /// Round.
        round: usize,
        /// Cluster.
        cluster_id: u16,
        /// Why.
        message: String,
    },
    /// The pooled estimator failed.
    #[error("round {round}, cluster {cluster_id}: estimator: {source}")]
    Estimator {
        /// Round.
        round: usize,
        /// Cluster.
        cluster_id: u16,
        /// Why.
        source: EstimatorError,
    },
    /// The scheme is not one this build knows.
    #[error("unknown scheme '{0}'")]
    UnknownScheme(String),
}

/// Errors of a formation against its slots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FormationErrors {
    /// Largest `|rho - rho*|`, metres.
    pub max_radial_error_m: f64,
    /// Largest `|wrap(theta - theta*)|`, degrees.
    pub max_angular_error_deg: f64,
    /// RMS of `|p - slot|` over every UAV, metres.
    pub rms_position_error_m: f64,
    /// Largest `|p - slot|`, metres.
    pub max_position_error_m: f64,
}

/// What one receiver did in a round.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReceiverReport {
    /// The receiver.
    pub uav_id: UavId,
    /// Its transmitters (centre first).
    pub transmitter_ids: Vec<UavId>,
    /// "ok"; "own fix ..." when it moved on the pooled estimate although its
    /// own fix failed (cooperative scheme); else the fix or target failure
    /// that kept it in place.
    pub status: String,
    /// Whether it moved this round.
    pub moved: bool,
    /// Distance between its fix and its true position, metres (NaN if no fix).
    pub fix_error_m: f64,
}

/// One round of the simulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundReport {
    /// Round number, from 1.
    pub round: usize,
    /// Every transmitter of the round, all clusters.
    pub transmitters: Vec<UavId>,
    /// Sum of the clusters' assignment objectives.
    pub objective: f64,
    /// Errors of the true positions after the round's moves.
    #[serde(flatten)]
    pub errors: FormationErrors,
    /// RMS over every UAV of `|estimate - true position|` after the round, metres.
    pub estimate_rms_error_m: f64,
    /// Cramer-Rao bound on that RMS for the schedule flown so far (cooperative
    /// scheme with noise; null otherwise), metres.
    pub estimate_rms_bound_m: Option<f64>,
    /// Receivers whose fix or target failed this round, so that they stayed
    /// in place (a receiver that moved on the pooled estimate although its own
    /// fix failed is not counted; see [`ReceiverReport::moved`]).
    pub failed_receivers: usize,
    /// Per-receiver detail.
    pub receivers: Vec<ReceiverReport>,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanSummary {
    /// Scheme run.
    pub scheme: String,
    /// Seed.
    pub seed: u64,
    /// Bearing noise, degrees.
    pub bearing_noise_deg: f64,
    /// Rounds run.
    pub rounds: usize,
    /// UAVs simulated.
    pub uavs: usize,
    /// Errors before the first round.
    pub initial: FormationErrors,
    /// Errors after the last round.
    #[serde(rename = "final")]
    pub final_errors: FormationErrors,
    /// RMS estimate error after the last round, metres.
    pub estimate_rms_error_m: f64,
    /// Its Cramer-Rao bound for the schedule flown (null without noise or for the
    /// paper scheme), metres.
    pub estimate_rms_bound_m: Option<f64>,
}

/// The state of a simulated formation.
pub struct Simulation {
    config: PlanConfig,
    formation: Formation,
    /// Per cluster, members centre first then ring order.
    truth_m: Vec<Vec<Vector2<f64>>>,
    belief_m: Vec<Vec<Vector2<f64>>>,
    /// The pooled estimators (cooperative scheme), one per cluster.
    estimators: Vec<ClusterEstimator>,
    round: usize,
    last_bound_m: Option<f64>,
}

/// Purposes of random draws, so that no two draws share a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Draw {
    /// The receiver's unknown heading.
    Heading = 1,
    /// The bearings' noise.
    BearingNoise = 2,
    /// The Monte Carlo target's samples.
    MonteCarlo = 3,
    /// Whether a receiver's bearings of a round are lost.
    Drop = 4,
}

impl Simulation {
    /// Sets up the formation at its initial positions.
    pub fn new(config: PlanConfig) -> Result<Self, SimulationError> {
        if !crate::config::SCHEMES.contains(&config.simulation.scheme.as_str()) {
            return Err(SimulationError::UnknownScheme(
                config.simulation.scheme.clone(),
            ));
        }
        let formation = config.formation.build()?;
        let truth_m = config
            .formation
            .initial_positions(&formation, config.simulation.seed)?;
        // No UAV knows its deviation: each believes it is at its slot.
        let belief_m = formation
            .clusters
            .iter()
            .map(|c| c.members().map(|s| s.position_m).collect())
            .collect();
        let estimators = if config.simulation.scheme == "cooperative" {
            let ec = config
                .estimator
                .estimator_config(config.simulation.bearing_noise_deg.to_radians());
            formation
                .clusters
                .iter()
                .map(|c| {
                    ClusterEstimator::new(c, ec).map_err(|source| SimulationError::Estimator {
                        round: 0,
                        cluster_id: c.cluster_id,
                        source,
                    })
                })
                .collect::<Result<Vec<_>, _>>()?
        } else {
            Vec::new()
        };
        Ok(Self {
            config,
            formation,
            truth_m,
            belief_m,
            estimators,
            round: 0,
            last_bound_m: None,
        })
    }

    /// The formation flown.
    pub fn formation(&self) -> &Formation {
        &self.formation
    }

    /// True positions, per cluster, centre first then ring order.
    pub fn true_positions_m(&self) -> &[Vec<Vector2<f64>>] {
        &self.truth_m
    }

    /// Errors of the true positions against the slots now.
    pub fn errors(&self) -> FormationErrors {
        formation_errors(&self.formation, &self.truth_m)
    }

    /// RMS over every UAV of `|belief - truth|`, metres.
    pub fn estimate_rms_error_m(&self) -> f64 {
        let mut sum = 0.0;
        let mut count = 0usize;
        for (ci, truth) in self.truth_m.iter().enumerate() {
            let belief: &[Vector2<f64>] = match self.estimators.get(ci) {
                Some(e) => e.estimates_m(),
                None => &self.belief_m[ci],
            };
            for (b, t) in belief.iter().zip(truth) {
                sum += (b - t).norm_squared();
                count += 1;
            }
        }
        if count > 0 {
            (sum / count as f64).sqrt()
        } else {
            0.0
        }
    }

    /// Runs one round of the configured scheme.
    pub fn step(&mut self) -> Result<RoundReport, SimulationError> {
        if self.estimators.is_empty() {
            self.step_paper()
        } else {
            self.step_cooperative()
        }
    }

    /// One round of the cooperative scheme.
    fn step_cooperative(&mut self) -> Result<RoundReport, SimulationError> {
        self.round += 1;
        let round = self.round;
        let sigma_rad = self.config.simulation.bearing_noise_deg.to_radians();
        let mut transmitters = Vec::new();
        let mut receivers = Vec::new();
        let mut objective = 0.0;
        let mut bound_sum = 0.0;
        let mut bound_count = 0usize;
        let mut bound_ok = sigma_rad > 0.0;
        for ci in 0..self.formation.clusters.len() {
            let cluster = self.formation.clusters[ci].clone();
            let members: Vec<_> = cluster.members().copied().collect();
            let cluster_id = cluster.cluster_id;
            let estimator_error = |source| SimulationError::Estimator {
                round,
                cluster_id,
                source,
            };
            // What the formation knows at the start of the round, centre first.
            let known: Vec<(Vector2<f64>, Matrix2<f64>)> = members
                .iter()
                .map(|s| self.estimators[ci].estimate(s.id))
                .collect::<Result<_, _>>()
                .map_err(estimator_error)?;
            let RoundPlan {
                assignment,
                weights: w,
            } = plan_round(&cluster, &known, &self.config.assignment)
                .map_err(|e| self.assignment_error(&cluster, e))?;
            objective += assignment.objective;
            transmitters.extend(assignment.transmitter_ids.iter().copied());
            // Every receiver hears every transmitter of the round, but on a lossy
            // link a receiver's bearings may be lost: nobody pools them and that
            // receiver does not move this round.
            let mut round_bearings = Vec::with_capacity(assignment.plans.len());
            for plan in assignment
                .plans
                .iter()
                .filter(|p| !bearings_dropped(&self.config, round, p.receiver_id))
            {
                let k = member_index(&members, plan.receiver_id, &cluster)?;
                let heard: Vec<UavId> = assignment.transmitter_ids.clone();
                let bearings = self.measure(ci, &cluster, k, &heard, plan.receiver_id)?;
                round_bearings.push(ReceiverBearings {
                    receiver: plan.receiver_id,
                    bearings: heard
                        .iter()
                        .copied()
                        .zip(bearings.iter().map(|b| b.bearing_rad))
                        .collect(),
                });
            }
            // Each receiver's own fix, transmitters weighted by what the formation
            // knows of them (before this round's pooling), for the report.
            let mut own_fixes: Vec<OwnFix> = Vec::with_capacity(round_bearings.len());
            for rb in &round_bearings {
                {
                    let k = member_index(&members, rb.receiver, &cluster)?;
                    let mut transmitters = Vec::with_capacity(rb.bearings.len());
                    for &(id, _) in &rb.bearings {
                        let (x, p) = known[member_index(&members, id, &cluster)?];
                        transmitters.push(Transmitter {
                            id,
                            position_m: x,
                            covariance_m2: p,
                        });
                    }
                    let request = FixRequest {
                        transmitters,
                        observation: Observation::Bearings(
                            rb.bearings
                                .iter()
                                .map(|&(id, b)| Bearing {
                                    source: Source::Known(id),
                                    bearing_rad: b,
                                })
                                .collect(),
                        ),
                        prior_m: self.estimators[ci].estimates_m()[k],
                        receiver_id: Some(rb.receiver),
                        options: FixOptions {
                            bearing_stddev_rad: sigma_rad,
                            ..FixOptions::default()
                        },
                    };
                    let fix = solve(&request)
                        .map(|f| f.position_m)
                        .map_err(|e| format!("{}: {e}", e.status().as_str()));
                    own_fixes.push((rb.receiver, rb.bearings.iter().map(|b| b.0).collect(), fix));
                }
            }
            if !round_bearings.is_empty() {
                self.estimators[ci]
                    .add_round(&round_bearings)
                    .map_err(estimator_error)?;
            }
            // Move every receiver to its target.
            for (receiver, heard, own) in own_fixes {
                let k = member_index(&members, receiver, &cluster)?;
                let (x, p) = self.estimators[ci]
                    .estimate(receiver)
                    .map_err(estimator_error)?;
                let truth = self.truth_m[ci][k];
                let mut moved = false;
                let status = match self.target(members[k].position_m, receiver, x, p, &w) {
                    Ok(target_m) => {
                        moved = true;
                        let delta = target_m - x;
                        self.truth_m[ci][k] += delta;
                        self.estimators[ci]
                            .apply_motion(receiver, delta)
                            .map_err(|source| SimulationError::Estimator {
                                round,
                                cluster_id,
                                source,
                            })?;
                        match &own {
                            Ok(_) => "ok".to_string(),
                            Err(e) => format!("own fix {e}"),
                        }
                    }
                    Err(e) => e,
                };
                receivers.push(ReceiverReport {
                    uav_id: receiver,
                    transmitter_ids: heard,
                    status,
                    moved,
                    fix_error_m: own.map(|f| (f - truth).norm()).unwrap_or(f64::NAN),
                });
            }
            if bound_ok {
                match self.estimators[ci].cramer_rao_bounds(&self.truth_m[ci]) {
                    Some(b) => {
                        bound_sum += b.iter().map(|c| c.trace()).sum::<f64>();
                        bound_count += b.len();
                    }
                    None => bound_ok = false,
                }
            }
        }
        let failed_receivers = receivers.iter().filter(|r| !r.moved).count();
        self.last_bound_m = if bound_ok && bound_count > 0 {
            Some((bound_sum / bound_count as f64).sqrt())
        } else {
            None
        };
        Ok(RoundReport {
            round,
            transmitters,
            objective,
            errors: self.errors(),
            estimate_rms_error_m: self.estimate_rms_error_m(),
            estimate_rms_bound_m: self.last_bound_m,
            failed_receivers,
            receivers,
        })
    }

    /// The bearings receiver `k` of cluster `ci` measures to `heard`, from the true
    /// positions, with a random heading and the configured noise.
    fn measure(
        &self,
        ci: usize,
        cluster: &Cluster,
        k: usize,
        heard: &[UavId],
        receiver: UavId,
    ) -> Result<Vec<Bearing>, SimulationError> {
        let seed = self.config.simulation.seed;
        let sigma_rad = self.config.simulation.bearing_noise_deg.to_radians();
        let truth = self.truth_m[ci][k];
        let heading_rad = {
            let mut rng = draw_rng(seed, self.round, receiver, Draw::Heading);
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)
        };
        let mut noise_rng = draw_rng(seed, self.round, receiver, Draw::BearingNoise);
        heard
            .iter()
            .map(|&id| {
                let j = cluster.members().position(|s| s.id == id).ok_or_else(|| {
                    self.assignment_error(cluster, format!("FY{id:02} is not in the cluster"))
                })?;
                let to = self.truth_m[ci][j] - truth;
                let noise: f64 = StandardNormal.sample(&mut noise_rng);
                Ok(Bearing {
                    source: Source::Known(id),
                    bearing_rad: wrap_angle_rad(to.y.atan2(to.x) - heading_rad + sigma_rad * noise),
                })
            })
            .collect()
    }

    /// The Monte Carlo target of a receiver from its pooled estimate.
    fn target(
        &self,
        slot: Vector2<f64>,
        receiver: UavId,
        x: Vector2<f64>,
        p: Matrix2<f64>,
        w: &crate::weights::Weights,
    ) -> Result<Vector2<f64>, String> {
        let noise_free = self.config.simulation.bearing_noise_deg == 0.0;
        let problem = TargetProblem {
            // Noise-free the estimate is exact; its covariance only reflects the
            // weighting of noise-free bearings.
            source: SampleSource::Gaussian {
                covariance_m2: if noise_free { Matrix2::zeros() } else { p },
            },
            fix_m: x,
            slot_m: slot,
            distance_weight: w.distance_weight,
            angle_weight: w.angle_weight,
            k1: self.config.target.k1,
            k2: self.config.target.k2,
            constraint_probability: self.config.target.constraint_probability,
        };
        let seed = derive_seed(
            self.config.simulation.seed,
            self.round,
            receiver,
            Draw::MonteCarlo,
        );
        let samples = if noise_free {
            1
        } else {
            self.config.target.samples
        };
        endpoint_target(&problem, seed, samples)
            .map(|t| t.target_m)
            .map_err(|e| format!("target: {e}"))
    }

    /// One round of the paper's scheme.
    fn step_paper(&mut self) -> Result<RoundReport, SimulationError> {
        self.round += 1;
        let round = self.round;
        let mut transmitters = Vec::new();
        let mut receivers = Vec::new();
        let mut objective = 0.0;
        for ci in 0..self.formation.clusters.len() {
            let cluster = self.formation.clusters[ci].clone();
            // Round 1: the paper's Table 2 comes from the data set itself; afterwards
            // the formation only has what its UAVs believe.
            let basis: Vec<Vector2<f64>> = if round == 1 {
                self.truth_m[ci][1..].to_vec()
            } else {
                self.belief_m[ci][1..].to_vec()
            };
            let w = weights(&cluster, &basis).map_err(|e| self.assignment_error(&cluster, e))?;
            let eps = deviation_factors(&cluster, &basis, &w)
                .map_err(|e| self.assignment_error(&cluster, e))?;
            let reference = cluster.reference().id;
            let ring = cluster
                .ring
                .iter()
                .zip(&eps)
                .map(|(s, &e)| {
                    if s.id == reference {
                        RingUav::anchor(s.id, e)
                    } else {
                        RingUav::new(s.id, e)
                    }
                })
                .collect();
            let problem = AssignmentProblem {
                max_ring_transmitters: self.config.assignment.max_ring_transmitters,
                strong_deviation_threshold: self.config.assignment.strong_deviation_threshold,
                behind_centre: Some(behind_centre_pairs(&cluster)),
                mirror_pairs: Some(mirror_pairs(&cluster)),
                ..AssignmentProblem::new(cluster.cluster_id, cluster.centre.id, ring)
            };
            let assignment = assign(&problem).map_err(|e| self.assignment_error(&cluster, e))?;
            objective += assignment.objective;
            transmitters.extend(assignment.transmitter_ids.iter().copied());
            // Transmitters stand still this round: every receiver measures the same
            // snapshot, then all receivers move.
            // On a lossy link a receiver's bearings may be lost, as in the
            // cooperative scheme (the same draws): it does not move this round.
            let mut moves = Vec::new();
            for plan in assignment
                .plans
                .iter()
                .filter(|p| !bearings_dropped(&self.config, round, p.receiver_id))
            {
                let report = self.receive(
                    ci,
                    &cluster,
                    plan.receiver_id,
                    &plan.transmitter_ids,
                    w.distance_weight,
                    w.angle_weight,
                );
                match report {
                    Ok((k, fix_m, target_m, fix_error_m)) => {
                        moves.push((k, fix_m, target_m));
                        receivers.push(ReceiverReport {
                            uav_id: plan.receiver_id,
                            transmitter_ids: plan.transmitter_ids.clone(),
                            status: "ok".into(),
                            moved: true,
                            fix_error_m,
                        });
                    }
                    Err(status) => receivers.push(ReceiverReport {
                        uav_id: plan.receiver_id,
                        transmitter_ids: plan.transmitter_ids.clone(),
                        status,
                        moved: false,
                        fix_error_m: f64::NAN,
                    }),
                }
            }
            for (k, fix_m, target_m) in moves {
                self.truth_m[ci][k] += target_m - fix_m;
                self.belief_m[ci][k] = target_m;
            }
        }
        let failed_receivers = receivers.iter().filter(|r| !r.moved).count();
        Ok(RoundReport {
            round,
            transmitters,
            objective,
            errors: self.errors(),
            estimate_rms_error_m: self.estimate_rms_error_m(),
            estimate_rms_bound_m: None,
            failed_receivers,
            receivers,
        })
    }

    /// The configuration run.
    pub fn config(&self) -> &PlanConfig {
        &self.config
    }

    /// The summary of the run so far, given the errors before the first round.
    pub fn summary(&self, initial: FormationErrors) -> PlanSummary {
        PlanSummary {
            scheme: self.config.simulation.scheme.clone(),
            seed: self.config.simulation.seed,
            bearing_noise_deg: self.config.simulation.bearing_noise_deg,
            rounds: self.round,
            uavs: self.formation.uav_count(),
            initial,
            final_errors: self.errors(),
            estimate_rms_error_m: self.estimate_rms_error_m(),
            estimate_rms_bound_m: self.last_bound_m,
        }
    }

    /// Runs every configured round, calling `on_round` after each, and summarises.
    pub fn run(
        &mut self,
        mut on_round: impl FnMut(&RoundReport),
    ) -> Result<PlanSummary, SimulationError> {
        let initial = self.errors();
        for _ in 0..self.config.simulation.rounds {
            let report = self.step()?;
            on_round(&report);
        }
        Ok(self.summary(initial))
    }

    /// One receiver's measurement, fix and target: `(member index, fix, target,
    /// fix error)`, or the status that kept it in place.
    fn receive(
        &self,
        ci: usize,
        cluster: &Cluster,
        receiver: UavId,
        transmitter_ids: &[UavId],
        distance_weight: f64,
        angle_weight: f64,
    ) -> Result<(usize, Vector2<f64>, Vector2<f64>, f64), String> {
        let index_of = |id: UavId| cluster.members().position(|s| s.id == id);
        let k = index_of(receiver).ok_or_else(|| format!("FY{receiver:02} is not in cluster"))?;
        let sigma_rad = self.config.simulation.bearing_noise_deg.to_radians();
        let truth = self.truth_m[ci][k];
        let bearings = self
            .measure(ci, cluster, k, transmitter_ids, receiver)
            .map_err(|e| e.to_string())?;
        let transmitters = transmitter_ids
            .iter()
            .map(|&id| {
                let j = index_of(id).ok_or_else(|| format!("FY{id:02} is not in cluster"))?;
                Ok(Transmitter {
                    id,
                    position_m: self.belief_m[ci][j],
                    covariance_m2: Matrix2::zeros(),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let request = FixRequest {
            transmitters,
            observation: Observation::Bearings(bearings),
            prior_m: self.belief_m[ci][k],
            receiver_id: Some(receiver),
            options: FixOptions {
                bearing_stddev_rad: sigma_rad,
                ..FixOptions::default()
            },
        };
        let fix = solve(&request).map_err(|e| format!("{}: {e}", e.status().as_str()))?;
        let slot = cluster
            .members()
            .nth(k)
            .map(|s| s.position_m)
            .ok_or_else(|| format!("FY{receiver:02} has no slot"))?;
        let problem = TargetProblem {
            source: SampleSource::Resolve(request),
            fix_m: fix.position_m,
            slot_m: slot,
            distance_weight,
            angle_weight,
            k1: self.config.target.k1,
            k2: self.config.target.k2,
            constraint_probability: self.config.target.constraint_probability,
        };
        let mc_seed = derive_seed(
            self.config.simulation.seed,
            self.round,
            receiver,
            Draw::MonteCarlo,
        );
        // Noise-free every sample is the fix itself: one sample says all.
        let samples = if sigma_rad == 0.0 {
            1
        } else {
            self.config.target.samples
        };
        let target =
            endpoint_target(&problem, mc_seed, samples).map_err(|e| format!("target: {e}"))?;
        Ok((
            k,
            fix.position_m,
            target.target_m,
            (fix.position_m - truth).norm(),
        ))
    }

    fn assignment_error(&self, cluster: &Cluster, e: impl std::fmt::Display) -> SimulationError {
        SimulationError::Assignment {
            round: self.round,
            cluster_id: cluster.cluster_id,
            message: e.to_string(),
        }
    }
}

/// Errors of `positions_m` (per cluster, centre first then ring order) against the slots.
pub fn formation_errors(
    formation: &Formation,
    positions_m: &[Vec<Vector2<f64>>],
) -> FormationErrors {
    let mut max_radial: f64 = 0.0;
    let mut max_angular: f64 = 0.0;
    let mut max_position: f64 = 0.0;
    let mut sum_sq = 0.0;
    let mut count = 0usize;
    for (cluster, positions) in formation.clusters.iter().zip(positions_m) {
        for (slot, &p) in cluster.members().zip(positions) {
            let d = (p - slot.position_m).norm();
            sum_sq += d * d;
            count += 1;
            max_position = max_position.max(d);
            if slot.id != cluster.centre.id {
                let now = to_polar(p);
                let want = slot.polar();
                max_radial = max_radial.max((now.rho_m - want.rho_m).abs());
                max_angular = max_angular
                    .max(wrap_angle_deg((now.theta_rad - want.theta_rad).to_degrees()).abs());
            }
        }
    }
    FormationErrors {
        max_radial_error_m: max_radial,
        max_angular_error_deg: max_angular,
        rms_position_error_m: if count > 0 {
            (sum_sq / count as f64).sqrt()
        } else {
            0.0
        },
        max_position_error_m: max_position,
    }
}

/// A seed for one draw: SplitMix64 over (seed, round, UAV, purpose), so streams
/// never collide and each is reproducible on its own.
pub fn derive_seed(seed: u64, round: usize, uav: UavId, draw: Draw) -> u64 {
    let mut x = seed;
    for v in [round as u64, uav as u64, draw as u64] {
        x = splitmix64(x ^ splitmix64(v));
    }
    x
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Whether receiver `uav`'s bearings of `round` are lost, for the configured
/// drop probability (the fake formation node draws the same).
pub fn bearings_dropped(config: &PlanConfig, round: usize, uav: UavId) -> bool {
    let p = config.simulation.bearing_drop_probability;
    p > 0.0 && draw_rng(config.simulation.seed, round, uav, Draw::Drop).random::<f64>() < p
}

/// The generator of one draw (see [`derive_seed`]); the fake formation node uses
/// the same streams, so a node run replays `formation plan` on the same seed.
pub fn draw_rng(seed: u64, round: usize, uav: UavId, draw: Draw) -> ChaCha12Rng {
    ChaCha12Rng::seed_from_u64(derive_seed(seed, round, uav, draw))
}
