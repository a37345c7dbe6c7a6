//! The fake formation's logic, without DDS: true positions, the bearings each
//! round's receivers measure, and UAVs that fly their setpoints.
//!
//! Motion model (model section 10): a UAV's navigation believes it is at its
//! latest accepted fix, and setpoints are positions in that believed frame, so a
//! UAV that tracks its setpoints perfectly is at `setpoint - e`, with
//! `e = fix - true position when the bearings of that fix were measured`. Before
//! its first fix a UAV believes it is at its slot. True positions are used only
//! here: to make bearings and to score.

use crate::config::PlanConfig;
use crate::frames::WorldFrame;
use crate::geometry::{wrap_angle_rad, Formation, UavId};
use crate::simulation::{bearings_dropped, draw_rng, formation_errors, Draw, FormationErrors};
use crate::wire::{
    Bearing, BearingMeasurement, FormationTruth, Header, LeaderAssignment, Point, PositionFix,
    Time, TrajectorySetpoint,
};
use nalgebra::Vector2;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::BTreeMap;

/// Rounds for which a measurement waits for its fix.
pub const MEASUREMENTS_KEPT_ROUNDS: u32 = 8;

/// A simulated formation.
pub struct FakeFormation {
    formation: Formation,
    /// True position per UAV.
    truth_m: BTreeMap<UavId, Vector2<f64>>,
    /// `believed - true` per UAV.
    offset_m: BTreeMap<UavId, Vector2<f64>>,
    /// Where each receiver truly was when it measured, per (UAV, round).
    measured_at: BTreeMap<(UavId, u32), Vector2<f64>>,
    /// The plan: seed, noise and losses of the draws.
    config: PlanConfig,
    frame_id: String,
    /// Where the formation frame is, for setpoints published in `world`.
    world: WorldFrame,
    /// The last round measured, per cluster.
    last_round: BTreeMap<u16, u32>,
}

/// Why the fake formation does not measure a round.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RoundRefused {
    /// A cluster this formation does not have.
    #[error("cluster {0} is not in the formation")]
    UnknownCluster(u16),
    /// A first round past any a leader resumes at.
    #[error(
        "round {got} of cluster {cluster_id} is past any round a leader starts at \
         (at most {max}): not measured"
    )]
    FirstTooFar {
        /// The cluster.
        cluster_id: u16,
        /// The round.
        got: u32,
        /// The largest first round taken.
        max: u32,
    },
    /// A round before the last one measured: the fake formation does not go
    /// back (a leader restarted with every UAV process, numbering from 1
    /// again, is not followed; restart the fake formation with it).
    #[error(
        "round {got} of cluster {cluster_id} is before round {last}, the last measured: \
         not measured"
    )]
    Older {
        /// The cluster.
        cluster_id: u16,
        /// The round.
        got: u32,
        /// The last round measured.
        last: u32,
    },
    /// A round too far past the last one measured to be real.
    #[error(
        "round {got} of cluster {cluster_id} is more than {limit} rounds past round {last}: \
         not measured"
    )]
    TooFarAhead {
        /// The cluster.
        cluster_id: u16,
        /// The round.
        got: u32,
        /// The last round measured.
        last: u32,
        /// How far ahead a round is believed.
        limit: u32,
    },
}

impl FakeFormation {
    /// How many clusters the formation has.
    pub fn cluster_count(&self) -> usize {
        self.formation.clusters.len()
    }

    /// The formation of `config` at its initial positions (seeded by its seed).
    pub fn new(config: &PlanConfig, frame_id: &str) -> Result<Self, String> {
        let formation = config.formation.build().map_err(|e| e.to_string())?;
        let initial = config
            .formation
            .initial_positions(&formation, config.simulation.seed)
            .map_err(|e| e.to_string())?;
        let mut truth_m = BTreeMap::new();
        let mut offset_m = BTreeMap::new();
        for (cluster, positions) in formation.clusters.iter().zip(&initial) {
            for (slot, &p) in cluster.members().zip(positions) {
                truth_m.insert(slot.id, p);
                offset_m.insert(slot.id, slot.position_m - p);
            }
        }
        Ok(Self {
            formation,
            truth_m,
            offset_m,
            measured_at: BTreeMap::new(),
            config: config.clone(),
            frame_id: frame_id.to_owned(),
            world: WorldFrame::default(),
            last_round: BTreeMap::new(),
        })
    }

    /// Whether to measure round `round` of cluster `cluster_id`: each
    /// cluster's rounds once and in order (`Ok(false)` for the round measured
    /// last: transient local delivers the latest again; an error for an
    /// older one, so that a leader numbering from 1 again is not ignored
    /// without a word), and none too far ahead to be real. A crafted round near `u32::MAX` taken as
    /// the last would make every real round after it older: the cluster
    /// would never be measured again.
    pub fn admit_round(&mut self, cluster_id: u16, round: u32) -> Result<bool, RoundRefused> {
        use crate::nodes::follower::ROUNDS_AHEAD_BELIEVED;
        use crate::nodes::leader::MAX_RESUMED_ROUND;
        if !self
            .formation
            .clusters
            .iter()
            .any(|c| c.cluster_id == cluster_id)
        {
            return Err(RoundRefused::UnknownCluster(cluster_id));
        }
        match self.last_round.get(&cluster_id) {
            Some(&last) if round == last => return Ok(false),
            Some(&last) if round < last => {
                return Err(RoundRefused::Older {
                    cluster_id,
                    got: round,
                    last,
                })
            }
            Some(&last) if round - last > ROUNDS_AHEAD_BELIEVED => {
                return Err(RoundRefused::TooFarAhead {
                    cluster_id,
                    got: round,
                    last,
                    limit: ROUNDS_AHEAD_BELIEVED,
                })
            }
            // A leader resuming after MAX_RESUMED_ROUND skips one number.
            None if round > MAX_RESUMED_ROUND.saturating_add(2) => {
                return Err(RoundRefused::FirstTooFar {
                    cluster_id,
                    got: round,
                    max: MAX_RESUMED_ROUND.saturating_add(2),
                })
            }
            _ => {}
        }
        self.last_round.insert(cluster_id, round);
        Ok(true)
    }

    /// Setpoints in the `world` frame are taken back into the formation frame
    /// with `world` (the same `world.*` parameters as the trajectory nodes).
    pub fn with_world(mut self, world: WorldFrame) -> Self {
        self.world = world;
        self
    }

    /// The formation flown.
    pub fn formation(&self) -> &Formation {
        &self.formation
    }

    /// Every UAV's number.
    pub fn uav_ids(&self) -> Vec<UavId> {
        self.truth_m.keys().copied().collect()
    }

    /// Errors of the true positions against the slots.
    pub fn errors(&self) -> FormationErrors {
        let positions: Vec<Vec<Vector2<f64>>> = self
            .formation
            .clusters
            .iter()
            .map(|c| {
                c.members()
                    .map(|s| self.truth_m.get(&s.id).copied().unwrap_or(s.position_m))
                    .collect()
            })
            .collect();
        formation_errors(&self.formation, &positions)
    }

    /// The ground truth as a message: every UAV's true position and the errors.
    pub fn truth(&self, round: u32, now_s: f64) -> FormationTruth {
        let e = self.errors();
        FormationTruth {
            header: Header {
                stamp: Time::from_secs_f64(now_s).unwrap_or_default(),
                frame_id: self.frame_id.clone(),
            },
            round,
            uav_ids: self.truth_m.keys().copied().collect(),
            true_positions: self.truth_m.values().map(|&p| Point::from(p)).collect(),
            max_radial_error: e.max_radial_error_m,
            max_angular_error: e.max_angular_error_deg.to_radians(),
            rms_position_error: e.rms_position_error_m,
            max_position_error: e.max_position_error_m,
        }
    }

    /// The bearings every receiver of `a` measures now (true positions, a random
    /// heading per receiver and round, Gaussian noise).
    pub fn measure(&mut self, a: &LeaderAssignment, now_s: f64) -> Vec<BearingMeasurement> {
        let seed = self.config.simulation.seed;
        let sigma_rad = self.config.simulation.bearing_noise_deg.to_radians();
        let mut out = Vec::with_capacity(a.plans.len());
        // Fixes of rounds long past will not come: keep the memory bounded.
        let oldest = a.round.saturating_sub(MEASUREMENTS_KEPT_ROUNDS);
        self.measured_at.retain(|&(_, r), _| r >= oldest);
        for plan in &a.plans {
            let Some(&me) = self.truth_m.get(&plan.receiver_id) else {
                continue;
            };
            // A lossy link: the same draw as `formation plan`.
            if bearings_dropped(&self.config, a.round as usize, plan.receiver_id) {
                continue;
            }
            // The same streams as `formation plan` (simulation::draw_rng), so a run
            // of the nodes replays the offline plan on the same seed.
            let round = a.round as usize;
            let heading: f64 = draw_rng(seed, round, plan.receiver_id, Draw::Heading)
                .random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let mut rng = draw_rng(seed, round, plan.receiver_id, Draw::BearingNoise);
            let bearings = plan
                .transmitter_ids
                .iter()
                .filter_map(|&t| {
                    let q = self.truth_m.get(&t)?;
                    let d = q - me;
                    let noise: f64 = StandardNormal.sample(&mut rng);
                    Some(Bearing {
                        transmitter_id: t,
                        bearing: wrap_angle_rad(d.y.atan2(d.x) - heading + sigma_rad * noise),
                    })
                })
                .collect();
            self.measured_at.insert((plan.receiver_id, a.round), me);
            out.push(BearingMeasurement {
                header: Header {
                    stamp: Time::from_secs_f64(now_s).unwrap_or_default(),
                    frame_id: self.frame_id.clone(),
                },
                receiver_id: plan.receiver_id,
                round: a.round,
                bearings,
                bearing_stddev: sigma_rad,
            });
        }
        out
    }

    /// An accepted fix corrects the UAV's navigation: `e = fix - true at measurement`.
    pub fn on_fix(&mut self, fix: &PositionFix) {
        if fix.status != PositionFix::STATUS_OK
            || !(fix.position.x.is_finite() && fix.position.y.is_finite())
        {
            return;
        }
        if let Some(at) = self.measured_at.remove(&(fix.uav_id, fix.round)) {
            self.offset_m.insert(
                fix.uav_id,
                Vector2::new(fix.position.x, fix.position.y) - at,
            );
        }
    }

    /// As [`Self::on_setpoint`], for a setpoint that came on `topic_uav`'s
    /// setpoint topic: one of another UAV, an invalid one, or one in a frame
    /// this formation does not know is refused with the reason (it would
    /// have moved that UAV, or read another frame as the formation's).
    pub fn on_setpoint_from(
        &mut self,
        topic_uav: UavId,
        sp: &TrajectorySetpoint,
    ) -> Result<(), String> {
        if sp.uav_id != topic_uav {
            return Err(format!(
                "a setpoint of FY{:02} on FY{topic_uav:02}'s topic",
                sp.uav_id
            ));
        }
        sp.validate().map_err(|e| e.to_string())?;
        let frame = sp.header.frame_id.as_str();
        if frame != self.frame_id && frame != "world" {
            return Err(format!(
                "FY{topic_uav:02}'s setpoint is in frame '{frame}', neither '{}' nor 'world'",
                self.frame_id
            ));
        }
        self.on_setpoint(sp);
        Ok(())
    }

    /// A UAV tracking its setpoint perfectly is at `setpoint - e`.
    pub fn on_setpoint(&mut self, sp: &TrajectorySetpoint) {
        if !(sp.position.x.is_finite() && sp.position.y.is_finite()) {
            return;
        }
        let position = match sp.header.frame_id.as_str() {
            "world" => {
                let p = self.world.position_to_formation(
                    sp.header.stamp.as_secs_f64(),
                    [sp.position.x, sp.position.y, sp.position.z],
                );
                Vector2::new(p[0], p[1])
            }
            _ => Vector2::new(sp.position.x, sp.position.y),
        };
        let (Some(e), Some(truth)) = (
            self.offset_m.get(&sp.uav_id).copied(),
            self.truth_m.get_mut(&sp.uav_id),
        ) else {
            return;
        };
        // Anchors are at their slots by definition: they never fly.
        if self
            .formation
            .clusters
            .iter()
            .any(|c| c.is_anchor(sp.uav_id))
        {
            return;
        }
        *truth = position - e;
    }
}
