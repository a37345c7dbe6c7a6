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
use crate::geometry::{wrap_angle_rad, Formation, UavId};
use crate::simulation::{formation_errors, FormationErrors};
use crate::wire::{
    Bearing, BearingMeasurement, Header, LeaderAssignment, PositionFix, Time, TrajectorySetpoint,
};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::BTreeMap;

/// A simulated formation.
pub struct FakeFormation {
    formation: Formation,
    /// True position per UAV.
    truth_m: BTreeMap<UavId, Vector2<f64>>,
    /// `believed - true` per UAV.
    offset_m: BTreeMap<UavId, Vector2<f64>>,
    /// Where each receiver truly was when it measured, per (UAV, round).
    measured_at: BTreeMap<(UavId, u32), Vector2<f64>>,
    sigma_rad: f64,
    seed: u64,
    frame_id: String,
}

impl FakeFormation {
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
            sigma_rad: config.simulation.bearing_noise_deg.to_radians(),
            seed: config.simulation.seed,
            frame_id: frame_id.to_owned(),
        })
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

    /// The bearings every receiver of `a` measures now (true positions, a random
    /// heading per receiver and round, Gaussian noise).
    pub fn measure(&mut self, a: &LeaderAssignment, now_s: f64) -> Vec<BearingMeasurement> {
        let mut out = Vec::with_capacity(a.plans.len());
        for plan in &a.plans {
            let Some(&me) = self.truth_m.get(&plan.receiver_id) else {
                continue;
            };
            let mut rng = ChaCha12Rng::seed_from_u64(
                self.seed ^ ((a.round as u64) << 20) ^ plan.receiver_id as u64,
            );
            let heading: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let bearings = plan
                .transmitter_ids
                .iter()
                .filter_map(|&t| {
                    let q = self.truth_m.get(&t)?;
                    let d = q - me;
                    let noise: f64 = StandardNormal.sample(&mut rng);
                    Some(Bearing {
                        transmitter_id: t,
                        bearing: wrap_angle_rad(d.y.atan2(d.x) - heading + self.sigma_rad * noise),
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
                bearing_stddev: self.sigma_rad,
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

    /// A UAV tracking its setpoint perfectly is at `setpoint - e`.
    pub fn on_setpoint(&mut self, sp: &TrajectorySetpoint) {
        if !(sp.position.x.is_finite() && sp.position.y.is_finite()) {
            return;
        }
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
        *truth = Vector2::new(sp.position.x, sp.position.y) - e;
    }
}
