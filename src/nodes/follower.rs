//! The follower node's logic, without DDS: one UAV turns the bearings of a round
//! into a passive fix (with its covariance and status) and, when the fix is good,
//! into a Monte Carlo endpoint target.
//!
//! Two modes:
//!
//! - **pooled** (the default, the `cooperative` scheme of `formation plan`): the
//!   UAV hears every cluster member's bearings of the round (they are broadcast on
//!   `/fyNN/bearings`) and every member's move (the targets the leader heard,
//!   relayed in its next assignment as `member_targets`: the displacement each
//!   flew), and runs the same [`ClusterEstimator`] as the leader. Its fix is
//!   its pooled estimate, filtered across rounds; its target is a Monte Carlo draw
//!   from that estimate's covariance with the same seed stream as `formation plan`,
//!   so the nodes replay the offline plan. A round is pooled when every receiver
//!   of the assignment has reported, or `pool_timeout_s` after the UAV's own
//!   bearings arrived (lossy links), with what has arrived.
//! - **own** (`pooled: false`): the UAV fixes itself from its own bearings alone,
//!   the transmitters weighted by the covariances the leader publishes, fused
//!   with its previous estimate.
//!
//! It uses what the UAV can know: bearings, the round's assignment (which
//! transmitters, and where they are believed to be), the weights the leader
//! published, and the displacements the UAVs flew. Time and randomness are
//! arguments.

use crate::cooperative::{
    ClusterEstimator, EstimatorConfig, PooledCluster, ReceiverBearings, SharedRounds,
};
use crate::fix::{solve, Bearing, Fix, FixOptions, FixRequest, Observation, Source, Transmitter};
use crate::geometry::{Cluster, UavId};
use crate::monte_carlo::{endpoint_target, SampleSource, TargetProblem};
use crate::simulation::{derive_seed, Draw};
use crate::wire::{
    self, BearingMeasurement, EndpointTarget, Header, LeaderAssignment, Point, PositionFix, Time,
};
use nalgebra::{Matrix2, Vector2};
use std::collections::BTreeMap;
use thiserror::Error;

/// How far ahead of the current round a member's target is taken. A
/// follower also keeps the bearings of at most this many plus one rounds
/// (memory stays bounded; see [`ROUNDS_AHEAD_BELIEVED`]).
pub const ROUNDS_AHEAD_KEPT: u32 = 4;

/// The longest flight a follower plans (`trajectory_duration_s`'s upper bound), s.
pub const MAX_TRAJECTORY_DURATION_S: f64 = 600.0;

/// The longest `pool_timeout_s` a follower takes, s.
pub const MAX_POOL_TIMEOUT_S: f64 = 60.0;

/// The longest `max_answer_delay_s` a follower takes, s.
pub const MAX_ANSWER_DELAY_S: f64 = 3600.0;

/// How far ahead of the current assignment a round's bearings are believed.
/// The leader numbers the formation's rounds, one every `round_period_s` (at
/// least [`crate::nodes::leader_node::MIN_ROUND_PERIOD_S`]), and holds a
/// cluster's next assignment back until its members' planned arrival: at
/// most one flight ([`MAX_TRAJECTORY_DURATION_S`]) after it took their
/// targets, which come at most [`MAX_POOL_TIMEOUT_S`] +
/// [`MAX_ANSWER_DELAY_S`] after the round's bearings. So the round a cluster
/// is sent next skips fewer than (600 + 60 + 3600) s / 0.05 s = 85,200
/// numbers (100,000 leaves room for the targets' way to the leader), and its
/// bearings can arrive before its assignment. Of the rounds believed, the
/// [`ROUNDS_AHEAD_KEPT`] + 1 nearest are kept.
pub const ROUNDS_AHEAD_BELIEVED: u32 = 100_000;

/// How many rounds past the current one a follower believes `silent_s`
/// after it took its last assignment (on the monotonic clock, which no step
/// of the system clock moves): [`ROUNDS_AHEAD_BELIEVED`], plus as many as the
/// formation can number in the silence (one every
/// [`crate::nodes::leader_node::MIN_ROUND_PERIOD_S`] at most), since a
/// follower cut off that long may have missed them. A crafted or corrupted
/// round beyond is refused however long the silence (taken, it would make
/// every real round after it stale for good). A NaN or negative silence is
/// none.
pub fn rounds_believed_ahead(silent_s: f64) -> u32 {
    let numbered = silent_s / crate::nodes::leader_node::MIN_ROUND_PERIOD_S;
    // NaN fails the comparison; the cast saturates at u32::MAX.
    let missed = if numbered >= 1.0 { numbered as u32 } else { 0 };
    ROUNDS_AHEAD_BELIEVED.saturating_add(missed)
}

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
    /// Bearings meant for another UAV (own mode).
    #[error("bearings for FY{got:02} received by FY{expected:02}")]
    WrongReceiver {
        /// This UAV.
        expected: UavId,
        /// The message's.
        got: UavId,
    },
    /// A UAV that is not in this UAV's cluster.
    #[error("FY{0:02} is not in this UAV's cluster")]
    UnknownUav(UavId),
    /// A round already answered or older than the current assignment.
    #[error("round {got} is stale (current round {current})")]
    StaleRound {
        /// Current round.
        current: u32,
        /// The message's.
        got: u32,
    },
    /// A round too far ahead of the current one to be believed.
    #[error("round {got} is too far ahead of round {current} (at most {limit} ahead)")]
    FarFuture {
        /// Current round.
        current: u32,
        /// The message's.
        got: u32,
        /// The rounds ahead believed.
        limit: u32,
    },
    /// Bearings of a round further ahead than every round kept, with no
    /// room left for more.
    #[error(
        "round {got}'s bearings are not kept: {} rounds are, {nearest} to {farthest}, all nearer \
         to round {current}",
        ROUNDS_AHEAD_KEPT + 1
    )]
    NoRoom {
        /// Current round.
        current: u32,
        /// The message's.
        got: u32,
        /// The nearest round kept.
        nearest: u32,
        /// The farthest round kept.
        farthest: u32,
    },
    /// The same receiver's bearings twice in one round.
    #[error("FY{uav:02} already sent bearings for round {round}")]
    Duplicate {
        /// The receiver.
        uav: UavId,
        /// The round.
        round: u32,
    },
    /// This UAV's own bearings of the round were measured before it began
    /// flying its last target: they do not show where it is now, and its
    /// answer (a fix of where it was, a move from there) would be counted on
    /// top of the move it is flying. Happens when a UAV that was cut off gets
    /// the missed rounds resent after it rejoins; the round is dropped.
    #[error(
        "round {round} not answered: this UAV's bearings of it were measured at {measured_s:.3} s, \
         before it began its last move at {moved_s:.3} s (a round missed and resent late)"
    )]
    Superseded {
        /// The round.
        round: u32,
        /// When its own bearings were measured (their stamp), seconds.
        measured_s: f64,
        /// When this UAV published the target it is flying, seconds.
        moved_s: f64,
    },
    /// The round's own bearings are too old to answer: see
    /// `FollowerSettings::max_answer_delay_s`. The round is dropped.
    #[error(
        "round {round} not answered: this UAV's bearings of it are {age_s:.3} s old, more than \
         pool_timeout_s + max_answer_delay_s = {limit_s:.3} s (a round missed and resent late)"
    )]
    TooLate {
        /// The round.
        round: u32,
        /// Seconds since its own bearings were measured.
        age_s: f64,
        /// The limit, seconds.
        limit_s: f64,
    },
    /// No assignment of that round has arrived (yet): kept until it does.
    #[error("no assignment of round {0} yet")]
    NoAssignment(u32),
    /// Kept until the other receivers of the round have reported.
    #[error("round {round}: waiting for {missing} more receivers")]
    Waiting {
        /// The round.
        round: u32,
        /// Receivers not heard yet.
        missing: usize,
    },
    /// The pooled estimator refused a displacement or a round.
    #[error("pooled estimator: {0}")]
    Estimator(String),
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
    /// Seed of the Monte Carlo draws (the same streams as `formation plan`).
    pub seed: u64,
    /// Frame of the published points.
    pub frame_id: String,
    /// Pool the cluster's bearings (see the module docs); `false` fixes alone.
    pub pooled: bool,
    /// Seconds to wait for the other receivers after the own bearings arrived.
    pub pool_timeout_s: f64,
    /// A round answered more than `pool_timeout_s` plus this many seconds
    /// after its own bearings were measured is not answered: its flight would
    /// overlap the rounds after it, which the other UAVs measure and pool
    /// as if it had arrived (a UAV resent missed rounds after a partition).
    pub max_answer_delay_s: f64,
    /// Prior of the pooled estimator about the slots, metres (1-sigma).
    pub initial_stddev_m: f64,
    /// Rounds the pooled estimator solves exactly.
    pub window_rounds: usize,
    /// The pooled estimator's consistency check, in bearing sigmas (see
    /// [`EstimatorConfig::max_residual_sigmas`]).
    pub max_residual_sigmas: f64,
}

impl FollowerSettings {
    /// The pooled estimator's configuration, bearings weighted by
    /// `bearing_stddev_rad`.
    pub fn estimator_config(&self, bearing_stddev_rad: f64) -> EstimatorConfig {
        EstimatorConfig {
            initial_stddev_m: self.initial_stddev_m,
            bearing_stddev_rad,
            window_rounds: self.window_rounds,
            max_residual_sigmas: self.max_residual_sigmas,
            ..EstimatorConfig::default()
        }
    }

    /// Defaults for `uav_id` (the CUMCM coefficients, pooled).
    pub fn new(uav_id: UavId) -> Self {
        Self {
            uav_id,
            trajectory_duration_s: 5.0,
            k1: 0.5,
            k2: 1.0,
            constraint_probability: 0.9,
            samples: 1000,
            seed: 0,
            frame_id: "formation".into(),
            pooled: true,
            pool_timeout_s: 0.25,
            max_answer_delay_s: 1.0,
            initial_stddev_m: 10.0,
            window_rounds: 64,
            max_residual_sigmas: crate::cooperative::DEFAULT_MAX_RESIDUAL_SIGMAS,
        }
    }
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
    cluster: Cluster,
    slot_m: Vector2<f64>,
    believed_m: Vector2<f64>,
    /// Covariance of the believed position, once a fix has been taken (motion is
    /// exact, so flying keeps it).
    believed_cov_m2: Option<Matrix2<f64>>,
    assignment: Option<LeaderAssignment>,
    /// Bearings of rounds not answered yet, per round.
    inbox: BTreeMap<u32, RoundInbox>,
    last_answered: Option<u32>,
    /// When the current assignment was taken, seconds.
    assigned_at_monotonic_s: f64,
    /// The monotonic time of the last assignment or bearings taken in.
    heard_at_monotonic_s: f64,
    pool: Option<PooledCluster>,
    /// The round of the first assignment taken.
    first_round: Option<u32>,
    /// Times the pooled estimator started afresh after rounds flown without
    /// this UAV (a lost link).
    estimator_restarts: u32,
    /// Rounds the pooled estimator refused (bearings contradicting the window,
    /// or no convergence): most followed by a fresh start from the slots, a
    /// first by the round's own test only left out.
    refused_rounds: u32,
    /// Why the last of them was refused.
    last_refusal: String,
    /// Rounds after the last pooled one that members' bearings or targets
    /// came from (even refused ones): evidence that those rounds were flown.
    rounds_heard: std::collections::BTreeSet<u32>,
    /// When the last target (a move) was published, seconds.
    moved_at_s: Option<f64>,
    /// The pooled rounds of the cluster's followers in this process, if shared.
    shared_rounds: Option<SharedRounds>,
    /// Rounds taken from `shared_rounds` by estimators since dropped (restarts).
    rounds_shared_before: u32,
    /// [`Follower::dropped_moves`] of the estimators dropped so far.
    dropped_moves_before: u64,
}

/// One round's bearings, as they came in.
#[derive(Debug, Clone, Default)]
struct RoundInbox {
    /// When the round's first bearings arrived: its pool timeout runs from
    /// then, s.
    first_arrived_s: f64,
    /// Per receiver.
    heard: BTreeMap<UavId, BearingMeasurement>,
}

/// Rounds kept in `Follower::rounds_heard` (memory stays bounded).
const ROUNDS_HEARD_KEPT: usize = 64;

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
        if !(settings.pool_timeout_s.is_finite() && settings.pool_timeout_s >= 0.0) {
            return Err(format!(
                "pool_timeout_s = {} is out of range: allowed [0, inf)",
                settings.pool_timeout_s
            ));
        }
        if !(settings.max_answer_delay_s.is_finite() && settings.max_answer_delay_s >= 0.0) {
            return Err(format!(
                "max_answer_delay_s = {} is out of range: allowed [0, inf)",
                settings.max_answer_delay_s
            ));
        }
        // Checks the estimator's parameters now rather than at the first round.
        ClusterEstimator::new(cluster, settings.estimator_config(0.0))
            .map_err(|e| e.to_string())?;
        Ok(Self {
            slot_m: slot.position_m,
            believed_m: slot.position_m,
            cluster: cluster.clone(),
            settings,
            believed_cov_m2: None,
            assignment: None,
            inbox: BTreeMap::new(),
            last_answered: None,
            assigned_at_monotonic_s: 0.0,
            heard_at_monotonic_s: 0.0,
            pool: None,
            first_round: None,
            estimator_restarts: 0,
            refused_rounds: 0,
            last_refusal: String::new(),
            rounds_heard: std::collections::BTreeSet::new(),
            moved_at_s: None,
            shared_rounds: None,
            rounds_shared_before: 0,
            dropped_moves_before: 0,
        })
    }

    /// Pools the rounds through `shared`, which the followers of the cluster
    /// composed in this process hold too: each round is solved once for those
    /// whose estimators agree to the bit (see [`SharedRounds`]). Pooled mode only.
    pub fn share_rounds(&mut self, shared: SharedRounds) {
        if let Some(pool) = self.pool.as_mut() {
            pool.share_rounds(shared.clone());
        }
        self.shared_rounds = Some(shared);
    }

    /// Pooled rounds taken, solved, from another follower in the process
    /// ([`Follower::share_rounds`]).
    pub fn rounds_shared(&self) -> u32 {
        self.rounds_shared_before
            .saturating_add(self.pool.as_ref().map_or(0, |p| p.rounds_shared()))
    }

    /// Members' moves the pooled estimator took but dropped when it applied
    /// them, since they took an estimate out of range on the way (see
    /// [`PooledCluster::dropped_moves`]; crafted targets only).
    pub fn dropped_moves(&self) -> u64 {
        self.dropped_moves_before
            .saturating_add(self.pool.as_ref().map_or(0, |p| p.dropped_moves()))
    }

    /// Times the pooled estimator started afresh because rounds were flown
    /// without this UAV (see [`Follower::on_assignment`]).
    pub fn estimator_restarts(&self) -> u32 {
        self.estimator_restarts
    }

    /// Rounds the pooled estimator refused, most followed by a fresh start
    /// from the slots (see [`PooledCluster::pool`]).
    pub fn refused_rounds(&self) -> u32 {
        self.refused_rounds
    }

    /// Why the last refused round was refused (empty before the first).
    pub fn last_refusal(&self) -> &str {
        &self.last_refusal
    }

    /// Where the UAV believes it is.
    pub fn believed_m(&self) -> Vector2<f64> {
        self.believed_m
    }

    /// Every member of the cluster (the pooled mode subscribes their topics).
    pub fn cluster_ids(&self) -> Vec<UavId> {
        self.cluster.members().map(|s| s.id).collect()
    }

    /// The number of the follower's cluster.
    pub fn cluster_id(&self) -> u16 {
        self.cluster.cluster_id
    }

    /// Whether the follower pools the cluster's bearings.
    pub fn is_pooled(&self) -> bool {
        self.settings.pooled
    }

    fn current_round(&self) -> u32 {
        let a = self.assignment.as_ref().map_or(0, |a| a.round);
        a.max(self.last_answered.unwrap_or(0))
    }

    /// Rounds past the current one believed at `monotonic_s`
    /// ([`rounds_believed_ahead`] of the silence since the last assignment).
    fn rounds_believed_ahead(&self, monotonic_s: f64) -> u32 {
        rounds_believed_ahead(monotonic_s - self.assigned_at_monotonic_s)
    }

    /// Takes a round's assignment; answers bearings of that round that arrived
    /// first. `now_s` is on the ROS clock; the silence before a round far
    /// ahead is timed on it too (see [`Self::on_assignment_at`]).
    pub fn on_assignment(
        &mut self,
        assignment: LeaderAssignment,
        now_s: f64,
    ) -> Result<Option<FollowerOutput>, FollowerError> {
        self.on_assignment_at(assignment, now_s, now_s)
    }

    /// As [`Self::on_assignment`], the silence before a round far ahead
    /// ([`rounds_believed_ahead`]) timed on `monotonic_s`, a clock that the
    /// steps of the system clock leave alone (a flight computer without a
    /// real-time clock boots near 1970, then steps by decades).
    pub fn on_assignment_at(
        &mut self,
        assignment: LeaderAssignment,
        now_s: f64,
        monotonic_s: f64,
    ) -> Result<Option<FollowerOutput>, FollowerError> {
        assignment
            .validate()
            .map_err(|e| FollowerError::Invalid(e.to_string()))?;
        self.heard_at_monotonic_s = monotonic_s;
        if assignment.cluster_id != self.cluster.cluster_id {
            // Another cluster's round: not ours to answer.
            return Ok(None);
        }
        if let Some(current) = &self.assignment {
            if assignment.round < current.round {
                return Err(FollowerError::StaleRound {
                    current: current.round,
                    got: assignment.round,
                });
            }
            // One assignment far ahead (crafted, or corrupted) would make
            // every later real round stale, and the follower would never
            // answer again: refused, as far-future bearings are, unless the
            // follower has been cut off long enough to have missed as many.
            let now = self.current_round();
            let limit = self.rounds_believed_ahead(monotonic_s);
            if assignment.round > now.saturating_add(limit) {
                return Err(FollowerError::FarFuture {
                    current: now,
                    got: assignment.round,
                    limit,
                });
            }
        }
        // The other members' moves the leader relays (pooled mode): checked
        // before anything is taken, so a refused assignment changes nothing.
        // This UAV's own move is its own to record.
        let me = self.settings.uav_id;
        let relayed: Vec<EndpointTarget> = if self.settings.pooled {
            assignment
                .member_targets
                .iter()
                .filter(|t| t.uav_id != me)
                .cloned()
                .collect()
        } else {
            Vec::new()
        };
        for t in &relayed {
            self.check_mover(t.uav_id)?;
        }
        self.first_round.get_or_insert(assignment.round);
        if self.assignment.as_ref().map(|a| a.round) != Some(assignment.round) {
            self.assigned_at_monotonic_s = monotonic_s;
        }
        self.assignment = Some(assignment);
        // Rounds heard before the first assignment could not be told far
        // ahead; those that are now would stay the largest in the set and
        // push out every real round heard (see `heard_round`).
        let believed = self
            .current_round()
            .saturating_add(self.rounds_believed_ahead(monotonic_s));
        self.rounds_heard.retain(|&r| r <= believed);
        // A move the estimator cannot take (a displacement that overflows) is
        // reported, but neither stops the others nor loses the round's answer.
        let mut refused = None;
        for t in &relayed {
            if let Err(e) = self.on_target(t) {
                refused.get_or_insert(e);
            }
        }
        match (self.try_answer(now_s, false), refused) {
            (Ok(None), Some(e)) => Err(e),
            (answer, _) => answer,
        }
    }

    /// Takes a member's bearings of a round (only this UAV's own in own mode).
    /// Returns the round's output once it can be computed.
    pub fn on_bearings(
        &mut self,
        m: BearingMeasurement,
        now_s: f64,
    ) -> Result<Option<FollowerOutput>, FollowerError> {
        self.on_bearings_at(m, now_s, now_s)
    }

    /// As [`Self::on_bearings`], the silence timed on `monotonic_s` (see
    /// [`Self::on_assignment_at`]).
    pub fn on_bearings_at(
        &mut self,
        m: BearingMeasurement,
        now_s: f64,
        monotonic_s: f64,
    ) -> Result<Option<FollowerOutput>, FollowerError> {
        m.validate()
            .map_err(|e| FollowerError::Invalid(e.to_string()))?;
        self.heard_at_monotonic_s = monotonic_s;
        let me = self.settings.uav_id;
        if m.receiver_id != me && !self.settings.pooled {
            return Err(FollowerError::WrongReceiver {
                expected: me,
                got: m.receiver_id,
            });
        }
        if self.cluster.slot(m.receiver_id).is_none() {
            return Err(FollowerError::UnknownUav(m.receiver_id));
        }
        if let Some(b) = m.bearings.iter().find(|b| {
            b.transmitter_id != wire::Bearing::UNKNOWN_ID
                && self.cluster.slot(b.transmitter_id).is_none()
        }) {
            return Err(FollowerError::UnknownUav(b.transmitter_id));
        }
        self.heard_round(m.round);
        let current = self.current_round();
        let answered = self.last_answered.unwrap_or(0);
        let assigned = self.assignment.as_ref().map_or(0, |a| a.round);
        if (self.last_answered.is_some() && m.round <= answered) || m.round < assigned {
            return Err(FollowerError::StaleRound {
                current,
                got: m.round,
            });
        }
        // The same rule as for assignments: bearings of the round a follower
        // cut off comes back to can arrive before its assignment.
        let limit = self.rounds_believed_ahead(monotonic_s);
        if self.assignment.is_some() && m.round > current.saturating_add(limit) {
            return Err(FollowerError::FarFuture {
                current,
                got: m.round,
                limit,
            });
        }
        let round = m.round;
        let receiver = m.receiver_id;
        if self
            .inbox
            .get(&round)
            .is_some_and(|r| r.heard.contains_key(&receiver))
        {
            return Err(FollowerError::Duplicate {
                uav: receiver,
                round,
            });
        }
        // At most ROUNDS_AHEAD_KEPT + 1 rounds: after an assignment the
        // nearest (the next to be assigned), before any the newest (the
        // assignment to come is the latest).
        let full = self.inbox.len() > ROUNDS_AHEAD_KEPT as usize;
        if full && !self.inbox.contains_key(&round) && self.assignment.is_some() {
            if let (Some((&nearest, _)), Some((&farthest, _))) =
                (self.inbox.first_key_value(), self.inbox.last_key_value())
            {
                if round > farthest {
                    return Err(FollowerError::NoRoom {
                        current,
                        got: round,
                        nearest,
                        farthest,
                    });
                }
                self.inbox.pop_last();
            }
        }
        self.inbox
            .entry(round)
            .or_insert_with(|| RoundInbox {
                first_arrived_s: now_s,
                heard: BTreeMap::new(),
            })
            .heard
            .insert(receiver, m);
        while self.inbox.len() > (ROUNDS_AHEAD_KEPT + 1) as usize {
            self.inbox.pop_first();
        }
        match &self.assignment {
            Some(a) if a.round == round => self.try_answer(now_s, false),
            _ if receiver == me => Err(FollowerError::NoAssignment(round)),
            _ => Ok(None),
        }
    }

    /// Takes a member's target: the displacement it flies after its bearings of
    /// that round (pooled mode; ignored in own mode). The node takes them from
    /// the assignments' `member_targets` ([`Self::on_assignment`] calls this).
    pub fn on_target(&mut self, t: &EndpointTarget) -> Result<(), FollowerError> {
        if !self.settings.pooled {
            return Ok(());
        }
        t.validate()
            .map_err(|e| FollowerError::Invalid(e.to_string()))?;
        self.check_mover(t.uav_id)?;
        self.heard_round(t.round);
        // A follower (re)started in a running formation first hears the
        // transient-local targets of rounds flown before it: history its
        // estimator, starting from the slots, never saw. Moves count from the
        // first round it was assigned, also later (a restarted leader relays
        // every member's newest target, however old).
        let first = self.first_round.unwrap_or(u32::MAX);
        if t.round < first {
            return Ok(());
        }
        let current = self.current_round();
        // The moves an assignment relays are of its round or before.
        if t.round > current.saturating_add(ROUNDS_AHEAD_KEPT) {
            return Err(FollowerError::FarFuture {
                current,
                got: t.round,
                limit: ROUNDS_AHEAD_KEPT,
            });
        }
        let delta = Vector2::new(t.target.x - t.start.x, t.target.y - t.start.y);
        self.pool_mut()?
            .on_move(t.uav_id, t.round, delta)
            .map_err(|e| FollowerError::Estimator(e.to_string()))
    }

    /// A member of the cluster that can move (not an anchor).
    fn check_mover(&self, uav: UavId) -> Result<(), FollowerError> {
        if self.cluster.slot(uav).is_none() {
            return Err(FollowerError::UnknownUav(uav));
        }
        if self.cluster.is_anchor(uav) {
            return Err(FollowerError::Estimator(format!(
                "FY{uav:02} is an anchor and does not move"
            )));
        }
        Ok(())
    }

    /// Answers the assigned round once `pool_timeout_s` has passed since its
    /// first bearings arrived, with the receivers heard so far.
    pub fn on_tick(&mut self, now_s: f64) -> Result<Option<FollowerOutput>, FollowerError> {
        let Some(round) = self.assignment.as_ref().map(|a| a.round) else {
            return Ok(None);
        };
        match self.inbox.get(&round) {
            Some(r) if now_s - r.first_arrived_s >= self.settings.pool_timeout_s => {
                self.try_answer(now_s, true)
            }
            _ => Ok(None),
        }
    }

    fn pool_mut(&mut self) -> Result<&mut PooledCluster, FollowerError> {
        if self.pool.is_none() {
            let estimator =
                ClusterEstimator::new(&self.cluster, self.settings.estimator_config(0.0))
                    .map_err(|e| FollowerError::Estimator(e.to_string()))?;
            let mut pool = PooledCluster::new(estimator);
            if let Some(shared) = &self.shared_rounds {
                pool.share_rounds(shared.clone());
            }
            self.pool = Some(pool);
        }
        self.pool
            .as_mut()
            .ok_or_else(|| FollowerError::Estimator("no estimator".into()))
    }

    /// Answers the assignment's round when its bearings are in: every receiver's
    /// (pooled), or what has arrived once `timed_out`. In pooled mode a UAV that
    /// transmits this round pools the others' bearings too, without an answer.
    fn try_answer(
        &mut self,
        now_s: f64,
        timed_out: bool,
    ) -> Result<Option<FollowerOutput>, FollowerError> {
        let Some(a) = self.assignment.clone() else {
            return Ok(None);
        };
        let round = a.round;
        if self.last_answered.is_some_and(|last| round <= last) {
            return Ok(None);
        }
        // Bearings of rounds before the assignment's will never be answered.
        while self
            .inbox
            .first_key_value()
            .is_some_and(|(&r, _)| r < round)
        {
            self.inbox.pop_first();
        }
        let me = self.settings.uav_id;
        let Some(heard) = self.inbox.get(&round).map(|r| &r.heard) else {
            return Ok(None);
        };
        let receives = a.plans.iter().any(|p| p.receiver_id == me);
        let own = heard.get(&me).cloned();
        // Without its own bearings a UAV does not move this round; pooled, it
        // still pools the others' once the wait is over.
        if own.is_none() && (!self.settings.pooled || (receives && !timed_out)) {
            return Ok(None);
        }
        if self.settings.pooled {
            let missing = a
                .plans
                .iter()
                .filter(|p| !heard.contains_key(&p.receiver_id))
                .count();
            if missing > 0 && !timed_out {
                return Err(FollowerError::Waiting { round, missing });
            }
        }
        // The round is taken now, answered or dropped below.
        let heard = self
            .inbox
            .remove(&round)
            .map(|r| r.heard)
            .unwrap_or_default();
        self.last_answered = Some(round);
        // Bearings too old to fly on, or measured before the move this UAV is
        // flying, belong to a round it missed (a stamp of 0 is unset: no
        // check); see `FollowerError::TooLate` and `FollowerError::Superseded`.
        let measured_s = own.as_ref().map_or(0.0, |m| m.header.stamp.as_secs_f64());
        let limit_s = self.settings.pool_timeout_s + self.settings.max_answer_delay_s;
        if measured_s > 0.0 && now_s - measured_s > limit_s {
            return Err(FollowerError::TooLate {
                round,
                age_s: now_s - measured_s,
                limit_s,
            });
        }
        if let Some(moved_s) = self
            .moved_at_s
            .filter(|&t| measured_s > 0.0 && measured_s < t)
        {
            return Err(FollowerError::Superseded {
                round,
                measured_s,
                moved_s,
            });
        }
        if self.settings.pooled {
            self.restart_after_missed_rounds(round);
            // Receivers in the assignment's order, as `formation plan` adds them.
            let mut ordered: Vec<&BearingMeasurement> = a
                .plans
                .iter()
                .filter_map(|p| heard.get(&p.receiver_id))
                .collect();
            for (id, m) in &heard {
                if !a.plans.iter().any(|p| p.receiver_id == *id) {
                    ordered.push(m);
                }
            }
            match own {
                Some(own) => {
                    let out = self.answer_pooled(&own, &ordered, &a, now_s);
                    Ok(Some(self.moving(out, now_s)))
                }
                None => {
                    let stddev = ordered.first().map_or(0.0, |m| m.bearing_stddev);
                    self.pool_round(round, stddev, &ordered).map(|_| None)
                }
            }
        } else {
            match own {
                Some(own) => {
                    let out = self.answer(&own, &a, now_s);
                    Ok(Some(self.moving(out, now_s)))
                }
                None => Ok(None),
            }
        }
    }

    /// Notes when an answer with a target (a move) goes out.
    fn moving(&mut self, out: FollowerOutput, now_s: f64) -> FollowerOutput {
        if out.target.is_some() {
            self.moved_at_s = Some(now_s);
        }
        out
    }

    /// Notes that a member's message of `round` arrived. A round too far
    /// ahead to be believed is not noted, and the set drops its largest
    /// rounds first: the gap check reads the smallest above the last pooled,
    /// which rounds heard ahead (however many, crafted ones included) never
    /// push out.
    fn heard_round(&mut self, round: u32) {
        let pooled = self.pool.as_ref().map_or(0, |p| p.pooled_round());
        let ahead = self.rounds_believed_ahead(self.heard_at_monotonic_s);
        let believed =
            self.assignment.is_none() || round <= self.current_round().saturating_add(ahead);
        if round > pooled && believed {
            self.rounds_heard.insert(round);
        }
        while self.rounds_heard.len() > ROUNDS_HEARD_KEPT {
            self.rounds_heard.pop_last();
        }
    }

    /// A UAV cut off from the formation for some rounds (a lost link) misses
    /// their bearings and the members' moves relayed in their assignments
    /// (transient local keeps only the latest): the displacements flown
    /// meanwhile are lost to it, and chaining its old rounds to new ones with them
    /// missing would bias its estimate. When it pools `round` after a gap in
    /// which members were heard (their bearings or targets of a gap round
    /// arrived late, even if refused as stale; a round the leader skipped
    /// after a restart has none), its estimator starts afresh from the slots,
    /// as a restarted follower's does, and the history is dropped.
    fn restart_after_missed_rounds(&mut self, round: u32) {
        let pooled = self.pool.as_ref().map_or(0, |p| p.pooled_round());
        let gap = pooled.saturating_add(1)..round;
        let missed = pooled > 0 && self.rounds_heard.range(gap).next().is_some();
        self.rounds_heard = self.rounds_heard.split_off(&round);
        if !missed {
            return;
        }
        self.rounds_shared_before = self.rounds_shared();
        self.dropped_moves_before = self.dropped_moves();
        self.pool = None;
        self.first_round = Some(round);
        self.believed_m = self.slot_m;
        self.believed_cov_m2 = None;
        self.estimator_restarts += 1;
    }

    /// The own fix from the own bearings, transmitters weighted by the leader's
    /// covariances (zero when it sends none).
    fn own_fix(
        &self,
        m: &BearingMeasurement,
        a: &LeaderAssignment,
    ) -> Result<Fix, crate::fix::FixError> {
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
        solve(&FixRequest {
            transmitters,
            observation: Observation::Bearings(bearings),
            prior_m: self.believed_m,
            receiver_id: Some(self.settings.uav_id),
            options: FixOptions {
                bearing_stddev_rad: m.bearing_stddev,
                ..FixOptions::default()
            },
        })
    }

    fn blank_fix(&self, round: u32, now_s: f64) -> PositionFix {
        PositionFix {
            header: Header {
                stamp: Time::from_secs_f64(now_s).unwrap_or_default(),
                frame_id: self.settings.frame_id.clone(),
            },
            uav_id: self.settings.uav_id,
            round,
            heading: f64::NAN,
            covariance: [f64::NAN; 4],
            residual_rms: f64::NAN,
            gdop: f64::NAN,
            ..PositionFix::default()
        }
    }

    /// The Monte Carlo target from an estimate, with the seed stream of
    /// `formation plan`.
    fn target(
        &self,
        round: u32,
        position_m: Vector2<f64>,
        covariance_m2: Matrix2<f64>,
        noise_free: bool,
        a: &LeaderAssignment,
        now_s: f64,
    ) -> Result<EndpointTarget, String> {
        let problem = TargetProblem {
            // Noise-free the estimate is exact: nothing to sample.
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
        let seed = derive_seed(
            self.settings.seed,
            round as usize,
            self.settings.uav_id,
            Draw::MonteCarlo,
        );
        let samples = if noise_free { 1 } else { self.settings.samples };
        let t = endpoint_target(&problem, seed, samples).map_err(|e| e.to_string())?;
        Ok(EndpointTarget {
            header: Header {
                stamp: Time::from_secs_f64(now_s).unwrap_or_default(),
                frame_id: self.settings.frame_id.clone(),
            },
            uav_id: self.settings.uav_id,
            round,
            start: Point::from(position_m),
            target: Point::from(t.target_m),
            arrival_time: Time::from_secs_f64(now_s + self.settings.trajectory_duration_s)
                .unwrap_or_default(),
            expected_cost: t.expected_cost,
            constraint_probability: t.constraint_probability,
            samples: t.samples as u32,
        })
    }

    /// Pools the round's bearings with everything before, then fixes and targets
    /// this UAV from the pooled estimate.
    fn answer_pooled(
        &mut self,
        own: &BearingMeasurement,
        heard: &[&BearingMeasurement],
        a: &LeaderAssignment,
        now_s: f64,
    ) -> FollowerOutput {
        let round = own.round;
        let me = self.settings.uav_id;
        let mut fix = self.blank_fix(round, now_s);
        let own_fix = self.own_fix(own, a);
        let pooled = self.pool_round(round, own.bearing_stddev, heard);
        let (position_m, covariance_m2) = match pooled {
            Ok(estimate) => estimate,
            Err(e) => {
                fix.status = PositionFix::STATUS_NOT_CONVERGED;
                fix.message = e.to_string();
                return FollowerOutput { fix, target: None };
            }
        };
        fix.status = PositionFix::STATUS_OK;
        fix.position = Point::from(position_m);
        fix.covariance = wire::matrix2_to_row_major(&covariance_m2);
        fix.transmitter_ids = own.bearings.iter().map(|b| b.transmitter_id).collect();
        // The residual and the GDOP are of what is published, the pooled
        // estimate: the window's residual, and the covariance per radian of
        // the noise it is weighted by. They stay finite when the own fix
        // fails (two bearings, a danger circle), where pooling helps most.
        if let Some(pool) = &self.pool {
            fix.residual_rms = pool.last_rms_residual_rad();
            let sigma_rad = pool.estimator().bearing_weighting_rad();
            fix.gdop = covariance_m2.trace().max(0.0).sqrt() / sigma_rad;
        }
        match &own_fix {
            Ok(f) => {
                fix.heading = f.heading_rad.unwrap_or(f64::NAN);
                fix.message = format!("pooled {} receivers", heard.len());
            }
            Err(e) => {
                fix.message = format!("pooled {} receivers; own fix: {e}", heard.len());
            }
        }
        self.believed_cov_m2 = Some(covariance_m2);
        let noise_free = own.bearing_stddev == 0.0;
        match self.target(round, position_m, covariance_m2, noise_free, a, now_s) {
            Ok(t) => {
                self.believed_m = Vector2::new(t.target.x, t.target.y);
                let delta = self.believed_m - position_m;
                if let Some(pool) = self.pool.as_mut() {
                    if let Err(e) = pool.on_move(me, round, delta) {
                        fix.message = format!("{}; own move: {e}", fix.message);
                    }
                }
                FollowerOutput {
                    fix,
                    target: Some(t),
                }
            }
            Err(e) => {
                fix.message = format!("fix ok, no target: {e}");
                FollowerOutput { fix, target: None }
            }
        }
    }

    /// Adds a round to the pooled estimator, after the motions before it (those
    /// after it wait for the next round); returns this UAV's estimate.
    fn pool_round(
        &mut self,
        round: u32,
        bearing_stddev_rad: f64,
        heard: &[&BearingMeasurement],
    ) -> Result<(Vector2<f64>, Matrix2<f64>), FollowerError> {
        let me = self.settings.uav_id;
        let est_err =
            |e: crate::cooperative::EstimatorError| FollowerError::Estimator(e.to_string());
        let pool = self.pool_mut()?;
        // The estimator weights the bearings by the largest noise the
        // first round's state, as the leader's does.
        let stated_rad = heard
            .iter()
            .map(|m| m.bearing_stddev)
            .fold(bearing_stddev_rad, f64::max);
        pool.reweight(stated_rad).map_err(est_err)?;
        let bearings: Vec<ReceiverBearings> = heard
            .iter()
            .map(|m| ReceiverBearings {
                receiver: m.receiver_id,
                bearings: m
                    .bearings
                    .iter()
                    .filter(|b| b.transmitter_id != wire::Bearing::UNKNOWN_ID)
                    .map(|b| (b.transmitter_id, b.bearing))
                    .collect(),
            })
            .collect();
        // Other UAVs' moves of this round, applied after its bearings, leave this
        // UAV's estimate as it is.
        if let Err(e) = pool.pool(round, &bearings) {
            if !e.is_refused_round() {
                return Err(est_err(e));
            }
            // Refused: the UAV does not move this round. Where the estimator
            // started afresh from the slots, so does what this UAV believes.
            let why = if pool.last_refusal_restarted() {
                self.believed_m = self.slot_m;
                self.believed_cov_m2 = None;
                format!("round {round}: {e}; the estimator starts afresh from the slots")
            } else {
                format!(
                    "round {round}: {e}; the round is left out, the estimator kept (a second \
                     refusal in a row starts it afresh)"
                )
            };
            self.refused_rounds += 1;
            self.last_refusal = why.clone();
            return Err(FollowerError::Estimator(why));
        }
        pool.estimator().estimate(me).map_err(est_err)
    }

    /// Own mode: the fix from the own bearings, fused with the previous estimate.
    fn answer(
        &mut self,
        m: &BearingMeasurement,
        a: &LeaderAssignment,
        now_s: f64,
    ) -> FollowerOutput {
        let mut fix = self.blank_fix(m.round, now_s);
        match self.own_fix(m, a) {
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
                match self.target(m.round, position_m, covariance_m2, noise_free, a, now_s) {
                    Ok(t) => {
                        self.believed_m = Vector2::new(t.target.x, t.target.y);
                        FollowerOutput {
                            fix,
                            target: Some(t),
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
