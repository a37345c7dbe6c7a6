//! The leader-assignment node's logic, without DDS: it pools every bearing the
//! receivers publish (per cluster, in a [`ClusterEstimator`]), learns each UAV's
//! commanded displacement from the targets they publish, and plans each round
//! with [`plan_round`].
//!
//! Bearings of round `r` are added to the estimator when round `r + 1` is
//! planned; a target of round `r` (the move flown after those bearings) is
//! applied after them, so the estimator always sees measurements and motion in
//! the order they happened. Time is an argument.

use crate::config::PlanConfig;
use crate::cooperative::{plan_round, ClusterEstimator, PooledCluster, ReceiverBearings};
use crate::geometry::{Cluster, UavId};
use crate::nodes::follower::MAX_TRAJECTORY_DURATION_S as MAX_FLIGHT_S;
use crate::wire::{
    BearingMeasurement, EndpointTarget, Header, LeaderAssignment, ListenPlan, Point, Time,
    MAX_PLANS,
};
use nalgebra::{Matrix2, Vector2};
use thiserror::Error;

/// The newest round a restarted leader resumes after: half the numbering,
/// which rounds of 0.05 s (the shortest) take 3.4 years of flight to reach,
/// and which leaves as much again to go on.
pub const MAX_RESUMED_ROUND: u32 = u32::MAX / 2;

/// Why a message was not used; counted and logged, never fatal.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LeaderError {
    /// The message breaks the wire contract.
    #[error("invalid message: {0}")]
    Invalid(String),
    /// A UAV that is in none of this leader's clusters.
    #[error("FY{0:02} is not in any cluster of this leader")]
    UnknownUav(UavId),
    /// Bearings of a round other than the current one.
    #[error("bearings of round {got} while round {current} is open")]
    WrongRound {
        /// Current round.
        current: u32,
        /// The message's.
        got: u32,
    },
    /// A target, heard before this leader's first round, of a round it will
    /// not resume after.
    #[error(
        "target of round {got} refused before this leader's first round: it resumes \
         only after rounds up to {max} (MAX_RESUMED_ROUND), to leave later rounds room"
    )]
    ResumeTooFar {
        /// The target's round.
        got: u32,
        /// [`MAX_RESUMED_ROUND`].
        max: u32,
    },
    /// The same receiver's bearings twice in one round.
    #[error("FY{uav:02} already sent bearings for round {round}")]
    Duplicate {
        /// The receiver.
        uav: UavId,
        /// The round.
        round: u32,
    },
    /// The estimator or the assignment failed for a cluster.
    #[error("cluster {cluster_id}: {message}")]
    Cluster {
        /// The cluster.
        cluster_id: u16,
        /// Why.
        message: String,
    },
}

struct ClusterState {
    cluster: Cluster,
    /// The estimator, fed bearings then moves in order.
    pool: PooledCluster,
    /// Bearings of the open round.
    bearings: Vec<ReceiverBearings>,
    /// Targets taken since the last assignment, to relay in the next one.
    relay: Vec<EndpointTarget>,
    /// The member whose planned arrival is the latest, and when (s): until
    /// then the cluster is flying, and bearings measured meanwhile would not
    /// match the moves the estimator is told of.
    last_arrival: Option<(UavId, f64)>,
    /// The estimator's dropped moves ([`PooledCluster::dropped_moves`])
    /// already reported.
    dropped_reported: u64,
    /// The largest bearing noise the open round's bearings state, radians.
    stated_stddev_rad: f64,
}

/// An assignment held back because its cluster is still flying.
#[derive(Debug, Clone, PartialEq, Error)]
#[error(
    "round {round} not sent to cluster {cluster_id}: FY{uav_id:02} arrives at its target \
     {wait_s:.3} s from now, and bearings measured in flight would contradict the moves \
     (keep trajectory_duration_s below round_period_s)"
)]
pub struct HeldBack {
    /// The cluster.
    pub cluster_id: u16,
    /// The round it skips.
    pub round: u32,
    /// The member still flying the longest.
    pub uav_id: UavId,
    /// Until its planned arrival, s.
    pub wait_s: f64,
}

/// The leader of one or more clusters.
pub struct Leader {
    config: PlanConfig,
    frame_id: String,
    clusters: Vec<ClusterState>,
    round: u32,
    /// Whether the open round's bearings were pooled already (planning the
    /// next round failed after, and the number is kept for the retry).
    round_closed: bool,
    /// The bearing noise assumed when the bearings state none, radians.
    assumed_stddev_rad: f64,
    /// The newest round seen in the UAVs' targets before this leader planned
    /// any: a restarted leader goes on from there, never reusing a number.
    resume_after: u32,
    /// Rounds the clusters' estimators refused since the node last took them.
    refusals: Vec<String>,
}

impl Leader {
    /// A leader for every cluster of the configured formation. Each
    /// cluster's estimator weights the bearings by the noise its first
    /// round's bearings state (`bearing_stddev`, the largest of them), as a
    /// follower's does; `bearing_stddev_rad` where they state none (0).
    pub fn new(
        config: PlanConfig,
        bearing_stddev_rad: f64,
        frame_id: &str,
    ) -> Result<Self, String> {
        let formation = config.formation.build().map_err(|e| e.to_string())?;
        let ec = config.estimator.estimator_config(bearing_stddev_rad);
        let clusters = formation
            .clusters
            .iter()
            .map(|c| {
                Ok(ClusterState {
                    cluster: c.clone(),
                    pool: PooledCluster::new(
                        ClusterEstimator::new(c, ec).map_err(|e| e.to_string())?,
                    ),
                    bearings: Vec::new(),
                    relay: Vec::new(),
                    last_arrival: None,
                    dropped_reported: 0,
                    stated_stddev_rad: 0.0,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(Self {
            config,
            frame_id: frame_id.to_owned(),
            clusters,
            round: 0,
            round_closed: false,
            assumed_stddev_rad: bearing_stddev_rad,
            resume_after: 0,
            refusals: Vec::new(),
        })
    }

    /// The rounds the clusters' estimators refused and the moves they dropped
    /// since the last call (see [`PooledCluster::pool`] and
    /// [`PooledCluster::dropped_moves`]), one line each, for the node to log.
    pub fn take_refusals(&mut self) -> Vec<String> {
        std::mem::take(&mut self.refusals)
    }

    /// The member of `cluster_id` still flying to its target at `at_s`, with its
    /// planned arrival (s), if any: the latest arrival of the targets taken.
    /// A round's bearings measured before it would contradict the moves the
    /// estimators chain the rounds with (they take every move as flown), so
    /// the node holds that cluster's assignment back. With
    /// `trajectory_duration_s` below `round_period_s`, as the launch notes
    /// ask, this never happens; with the defaults' 5 s flights and 2 s
    /// rounds, or a target planned late, it does.
    pub fn flying_at(&self, cluster_id: u16, at_s: f64) -> Option<(UavId, f64)> {
        self.clusters
            .iter()
            .find(|c| c.cluster.cluster_id == cluster_id)
            .and_then(|c| c.last_arrival)
            .filter(|&(_, arrival_s)| arrival_s > at_s)
    }

    /// The last round planned (0 before the first).
    pub fn round(&self) -> u32 {
        self.round
    }

    /// The number the next round planned will have: the one after the last,
    /// or, for a leader resuming the rounds of a previous one, two after the
    /// last it heard of (one number is skipped: the previous leader may have
    /// published a round that no target answered yet).
    pub fn next_round_number(&self) -> u32 {
        let last = if self.round == 0 && self.resume_after > 0 {
            self.resume_after.saturating_add(1)
        } else {
            self.round
        };
        last.saturating_add(1)
    }

    /// The clusters this leader runs.
    pub fn clusters(&self) -> impl Iterator<Item = &Cluster> {
        self.clusters.iter().map(|c| &c.cluster)
    }

    /// Every member of every cluster (for subscribing to their topics).
    pub fn uav_ids(&self) -> Vec<UavId> {
        self.clusters
            .iter()
            .flat_map(|c| c.cluster.members().map(|s| s.id).collect::<Vec<_>>())
            .collect()
    }

    fn cluster_index(&self, uav: UavId) -> Result<usize, LeaderError> {
        self.clusters
            .iter()
            .position(|c| c.cluster.slot(uav).is_some())
            .ok_or(LeaderError::UnknownUav(uav))
    }

    /// Takes one receiver's bearings of the open round.
    pub fn on_bearings(&mut self, m: &BearingMeasurement) -> Result<(), LeaderError> {
        m.validate()
            .map_err(|e| LeaderError::Invalid(e.to_string()))?;
        // A round a failed planning closed keeps its number, but its
        // bearings were pooled (with the moves after them): a late one is
        // refused, as it would be once the next round opens.
        if m.round != self.round || self.round_closed {
            return Err(LeaderError::WrongRound {
                current: self.round,
                got: m.round,
            });
        }
        let ci = self.cluster_index(m.receiver_id)?;
        let state = &mut self.clusters[ci];
        if state.bearings.iter().any(|b| b.receiver == m.receiver_id) {
            return Err(LeaderError::Duplicate {
                uav: m.receiver_id,
                round: m.round,
            });
        }
        for b in &m.bearings {
            if state.cluster.slot(b.transmitter_id).is_none() {
                return Err(LeaderError::UnknownUav(b.transmitter_id));
            }
        }
        state.stated_stddev_rad = state.stated_stddev_rad.max(m.bearing_stddev);
        state.bearings.push(ReceiverBearings {
            receiver: m.receiver_id,
            bearings: m
                .bearings
                .iter()
                .map(|b| (b.transmitter_id, b.bearing))
                .collect(),
        });
        Ok(())
    }

    /// Takes a UAV's target: the displacement it flies, once per UAV and round;
    /// relayed to the cluster in the next assignment (`member_targets`).
    pub fn on_target(&mut self, t: &EndpointTarget, now_s: f64) -> Result<(), LeaderError> {
        t.validate()
            .map_err(|e| LeaderError::Invalid(e.to_string()))?;
        let ci = self.cluster_index(t.uav_id)?;
        if self.clusters[ci].cluster.is_anchor(t.uav_id) {
            return Err(LeaderError::Cluster {
                cluster_id: self.clusters[ci].cluster.cluster_id,
                message: format!("FY{:02} is an anchor and does not move", t.uav_id),
            });
        }
        // A target of a round not planned yet answers nothing (a restarted
        // leader, at round 0, takes every round as history below).
        if self.round > 0 && t.round > self.round {
            return Err(LeaderError::WrongRound {
                current: self.round,
                got: t.round,
            });
        }
        // A restarted leader resumes after the newest round it hears of: one
        // stale or crafted sample of a round near u32::MAX would leave the
        // numbering nowhere to go (every later round the same number).
        if self.round == 0 && t.round > MAX_RESUMED_ROUND {
            return Err(LeaderError::ResumeTooFar {
                got: t.round,
                max: MAX_RESUMED_ROUND,
            });
        }
        if self.round > 0 {
            // A move the estimator refuses is neither relayed nor waited for.
            let delta = Vector2::new(t.target.x - t.start.x, t.target.y - t.start.y);
            let state = &mut self.clusters[ci];
            state
                .pool
                .on_move(t.uav_id, t.round, delta)
                .map_err(|e| LeaderError::Cluster {
                    cluster_id: state.cluster.cluster_id,
                    message: e.to_string(),
                })?;
        }
        self.relay(ci, t);
        // In this leader's clock: what remains of the flight when the target
        // is taken (nothing for one long flown, as a restarted leader's
        // history), at most the flight planned (arrival - stamp, at most the
        // longest a follower plans), so that a member's clock offset or a
        // crafted stamp holds the cluster no longer than one flight.
        let arrival_s = t.arrival_time.as_secs_f64();
        let flight_s = (arrival_s - t.header.stamp.as_secs_f64()).clamp(0.0, MAX_FLIGHT_S);
        let arrival_s = now_s + (arrival_s - now_s).clamp(0.0, flight_s);
        let state = &mut self.clusters[ci];
        if state.last_arrival.is_none_or(|(_, a)| arrival_s > a) {
            state.last_arrival = Some((t.uav_id, arrival_s));
        }
        if self.round == 0 {
            // Before this leader's first round, a target is from a round another
            // (an earlier run of this) leader planned, already flown: resume the
            // numbering after it; its displacement is history this estimator,
            // starting from the slots, never saw.
            self.resume_after = self.resume_after.max(t.round);
        }
        Ok(())
    }

    /// Keeps `t` for the cluster's next assignment: once per UAV and round
    /// (DDS may deliver a target again), the newest [`MAX_PLANS`] at most.
    fn relay(&mut self, ci: usize, t: &EndpointTarget) {
        let relay = &mut self.clusters[ci].relay;
        if relay
            .iter()
            .any(|r| r.uav_id == t.uav_id && r.round == t.round)
        {
            return;
        }
        if relay.len() == MAX_PLANS {
            relay.remove(0);
        }
        relay.push(t.clone());
    }

    /// Closes the open round (pooling its bearings, then its moves) and plans the
    /// next; returns one assignment per cluster, stamped `now_s`.
    pub fn next_round(&mut self, now_s: f64) -> Result<Vec<LeaderAssignment>, LeaderError> {
        self.round_closed = true;
        for state in &mut self.clusters {
            let bearings = std::mem::take(&mut state.bearings);
            let stated_rad = std::mem::take(&mut state.stated_stddev_rad);
            if !bearings.is_empty() {
                // Weighted as the followers weight them: by the largest noise
                // the first round's bearings state; else the one configured.
                let weighting_rad = if stated_rad > 0.0 {
                    stated_rad
                } else {
                    self.assumed_stddev_rad
                };
                state
                    .pool
                    .reweight(weighting_rad)
                    .map_err(|e| LeaderError::Cluster {
                        cluster_id: state.cluster.cluster_id,
                        message: e.to_string(),
                    })?;
            }
            match state.pool.pool(self.round, &bearings) {
                Ok(()) => {}
                // The estimator started afresh, or left the round out; the
                // cluster is planned from it.
                Err(e) if e.is_refused_round() => self.refusals.push(format!(
                    "cluster {} round {}: {e}; {}",
                    state.cluster.cluster_id,
                    self.round,
                    if state.pool.last_refusal_restarted() {
                        "its estimator starts afresh from the slots"
                    } else {
                        "the round is left out, its estimator kept"
                    }
                )),
                Err(e) => {
                    return Err(LeaderError::Cluster {
                        cluster_id: state.cluster.cluster_id,
                        message: e.to_string(),
                    })
                }
            }
            // The round's moves, heard since its bearings: the plan is made
            // from where the members are now.
            state.pool.settle();
            let dropped = state.pool.dropped_moves();
            if dropped > state.dropped_reported {
                self.refusals.push(format!(
                    "cluster {} round {}: {} move(s) dropped, each taking an estimate \
                     out of range when applied in round order ({dropped} so far)",
                    state.cluster.cluster_id,
                    self.round,
                    dropped - state.dropped_reported
                ));
                state.dropped_reported = dropped;
            }
        }
        // Taken once the round is planned: a round that fails keeps its
        // number for the next try (and the error names it).
        let round = self.next_round_number();
        let stamp = Time::from_secs_f64(now_s).unwrap_or_default();
        let mut out = Vec::with_capacity(self.clusters.len());
        for state in &self.clusters {
            let cluster_error = |message: String| LeaderError::Cluster {
                cluster_id: state.cluster.cluster_id,
                message,
            };
            let known: Vec<(Vector2<f64>, Matrix2<f64>)> = state
                .cluster
                .members()
                .map(|s| state.pool.estimator().estimate(s.id))
                .collect::<Result<_, _>>()
                .map_err(|e| cluster_error(e.to_string()))?;
            let plan = plan_round(&state.cluster, &known, &self.config.assignment)
                .map_err(|e| cluster_error(e.to_string()))?;
            let a = &plan.assignment;
            let positions = a
                .transmitter_ids
                .iter()
                .map(|&id| {
                    state
                        .pool
                        .estimator()
                        .estimate(id)
                        .map(|(x, _)| Point::from(x))
                        .map_err(|e| cluster_error(e.to_string()))
                })
                .collect::<Result<Vec<_>, _>>()?;
            out.push(LeaderAssignment {
                header: Header {
                    stamp,
                    frame_id: self.frame_id.clone(),
                },
                round,
                cluster_id: state.cluster.cluster_id,
                transmitter_ids: a.transmitter_ids.clone(),
                transmitter_positions: positions,
                // Every receiver hears every transmitter of the round: listening
                // costs no emission, and the pooled estimate uses all of it.
                plans: a
                    .plans
                    .iter()
                    .map(|p| ListenPlan {
                        receiver_id: p.receiver_id,
                        transmitter_ids: a.transmitter_ids.clone(),
                    })
                    .collect(),
                distance_weight: plan.weights.distance_weight,
                angle_weight: plan.weights.angle_weight,
                objective: a.objective,
                // Noise-free, the estimator's covariance only reflects how noise-free
                // bearings are weighted, not what is known: send none.
                transmitter_covariances: if state.pool.estimator().config().bearing_stddev_rad
                    == 0.0
                {
                    Vec::new()
                } else {
                    a.transmitter_ids
                        .iter()
                        .map(|&id| {
                            state
                                .pool
                                .estimator()
                                .estimate(id)
                                .map(|(_, p)| crate::wire::matrix2_to_row_major(&p))
                                .map_err(|e| cluster_error(e.to_string()))
                        })
                        .collect::<Result<Vec<_>, _>>()?
                        .concat()
                },
                // Filled below, once every cluster is planned.
                member_targets: Vec::new(),
            });
        }
        // Nothing can fail from here: a round that is not planned keeps its
        // relays for the next.
        for (state, a) in self.clusters.iter_mut().zip(&mut out) {
            a.member_targets = std::mem::take(&mut state.relay);
        }
        self.round = round;
        self.round_closed = false;
        Ok(out)
    }

    /// `a` if it may go out at `at_s`, or why not: a member of its cluster is
    /// still flying to its target ([`Leader::flying_at`]). The assignment is
    /// then dropped (its cluster skips this round, as after a lost link) and
    /// the members' targets it relayed go back to the cluster's relay, for the
    /// next assignment to carry.
    pub fn release(
        &mut self,
        a: LeaderAssignment,
        at_s: f64,
    ) -> Result<LeaderAssignment, HeldBack> {
        let Some((uav_id, arrival_s)) = self.flying_at(a.cluster_id, at_s) else {
            return Ok(a);
        };
        if let Some(ci) = self
            .clusters
            .iter()
            .position(|c| c.cluster.cluster_id == a.cluster_id)
        {
            // The held targets first (older), then those taken since.
            let since = std::mem::take(&mut self.clusters[ci].relay);
            for t in a.member_targets.iter().chain(&since) {
                self.relay(ci, t);
            }
        }
        Err(HeldBack {
            cluster_id: a.cluster_id,
            round: a.round,
            uav_id,
            wait_s: arrival_s - at_s,
        })
    }

    /// Adds to `a` (an assignment of this leader, about to be published later
    /// than it was planned, as the node's stagger does) the targets of its
    /// cluster heard since it was planned, of rounds before its own, so that
    /// each target goes out in the first assignment published after it
    /// arrived. A target `a` already lists is not listed twice.
    pub fn top_up_relay(&mut self, a: &mut LeaderAssignment) {
        let Some(state) = self
            .clusters
            .iter_mut()
            .find(|c| c.cluster.cluster_id == a.cluster_id)
        else {
            return;
        };
        let (now, later): (Vec<EndpointTarget>, Vec<EndpointTarget>) =
            std::mem::take(&mut state.relay)
                .into_iter()
                .partition(|t| t.round < a.round);
        state.relay = later;
        for t in now {
            let listed = a
                .member_targets
                .iter()
                .any(|m| m.uav_id == t.uav_id && m.round == t.round);
            if !listed && a.member_targets.len() < MAX_PLANS {
                a.member_targets.push(t);
            }
        }
    }
}
