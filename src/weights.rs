//! Weights by the standard-deviation method and the paper's tendency factors
//! (model sections 2-3, paper eqs. 1, 16, 17; the distance factor of section 4
//! lives with the leader assignment that uses it).
//!
//! Given where each ring UAV is (or is believed to be) and its slot, this module
//! computes the distance and angle weights `P1`, `P2` and the normalised
//! deviation tendency factor `eps` that the leader assignment uses as its cost.
//! It knows nothing about how the positions were obtained.

use crate::geometry::{to_polar, wrap_angle_deg, Cluster, UavId};
use nalgebra::Vector2;
use serde::Serialize;
use thiserror::Error;

/// Errors of the weight computation; each names the offending value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WeightsError {
    /// One position per ring UAV is needed, in ring order.
    #[error("expected {expected} ring positions (one per ring UAV), got {got}")]
    WrongLength {
        /// Ring size.
        expected: usize,
        /// Positions given.
        got: usize,
    },
    /// Positions must be finite.
    #[error("position of FY{id:02} is not finite: ({x}, {y})")]
    NonFinite {
        /// The UAV.
        id: UavId,
        /// x, metres.
        x: f64,
        /// y, metres.
        y: f64,
    },
    /// Positions beyond [`MAX_COORDINATE_M`]: no formation is there, and the
    /// standard deviations overflow (about 1e154 m) to NaN weights.
    #[error("position of FY{id:02} is beyond {max} m: ({x}, {y})")]
    OutOfRange {
        /// The UAV.
        id: UavId,
        /// x, metres.
        x: f64,
        /// y, metres.
        y: f64,
        /// The bound, metres.
        max: f64,
    },
}

/// The largest coordinate a ring position may have, metres: far beyond any
/// formation (a million times the Earth's radius is 6e12 m), far below where
/// the squares of the standard deviations overflow.
pub const MAX_COORDINATE_M: f64 = 1e12;

/// The standard-deviation weights of one cluster.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Weights {
    /// Population standard deviation of the radial positions `d_i`, metres.
    pub sigma_distance_m: f64,
    /// Population standard deviation of the arc lengths `l_i`, metres.
    pub sigma_arc_m: f64,
    /// Distance weight `P1 = sigma1 / (sigma1 + sigma2)`.
    pub distance_weight: f64,
    /// Angle weight `P2 = 1 - P1`.
    pub angle_weight: f64,
}

/// Deviation of one ring UAV from its slot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Deviation {
    /// The UAV.
    pub id: UavId,
    /// `rho_i - rho*_i`, metres.
    pub radial_m: f64,
    /// `wrap(theta_i - theta*_i)`, degrees in (-180, 180].
    pub angular_deg: f64,
}

/// Radial and angular deviations of every ring UAV from its slot, ring order.
pub fn deviations(
    cluster: &Cluster,
    ring_positions_m: &[Vector2<f64>],
) -> Result<Vec<Deviation>, WeightsError> {
    check(cluster, ring_positions_m)?;
    Ok(cluster
        .ring
        .iter()
        .zip(ring_positions_m)
        .map(|(slot, &p)| {
            let now = to_polar(p);
            let want = slot.polar();
            Deviation {
                id: slot.id,
                radial_m: now.rho_m - want.rho_m,
                angular_deg: wrap_angle_deg((now.theta_rad - want.theta_rad).to_degrees()),
            }
        })
        .collect())
}

/// `P1`, `P2` by the standard-deviation method (paper eqs. 16-17, corrected).
///
/// `d_i` is the radial deviation `rho_i - rho*_i` and `l_i` the arc-length
/// deviation between UAV i and its previous ring neighbour,
/// `rho*_i * wrap(dtheta_i - dtheta*_i)` (FY01's previous neighbour is FYn). On the
/// paper's circle these differ from its `d_i = rho_i` and
/// `l_i = dtheta_i * pi R / 180` by constants, so their standard deviations are the
/// paper's; the deviation form also serves explicit slot lists. Standard
/// deviations are *population* ones: that is what the paper's figures are.
/// A perfect formation has `sigma1 = sigma2 = 0`; the weights are then `1/2, 1/2`
/// (no evidence for either).
pub fn weights(
    cluster: &Cluster,
    ring_positions_m: &[Vector2<f64>],
) -> Result<Weights, WeightsError> {
    check(cluster, ring_positions_m)?;
    let n = cluster.ring.len();
    let polar_now: Vec<_> = ring_positions_m.iter().map(|&p| to_polar(p)).collect();
    let polar_slot: Vec<_> = cluster.ring.iter().map(|s| s.polar()).collect();
    let d: Vec<f64> = (0..n)
        .map(|i| polar_now[i].rho_m - polar_slot[i].rho_m)
        .collect();
    let l: Vec<f64> = (0..n)
        .map(|i| {
            let prev = (i + n - 1) % n;
            let dtheta = polar_now[i].theta_rad - polar_now[prev].theta_rad;
            let dtheta_slot = polar_slot[i].theta_rad - polar_slot[prev].theta_rad;
            polar_slot[i].rho_m * crate::geometry::wrap_angle_rad(dtheta - dtheta_slot)
        })
        .collect();
    let sigma1 = population_stddev(&d);
    let sigma2 = population_stddev(&l);
    let total = sigma1 + sigma2;
    let p1 = if total > 0.0 { sigma1 / total } else { 0.5 };
    Ok(Weights {
        sigma_distance_m: sigma1,
        sigma_arc_m: sigma2,
        distance_weight: p1,
        angle_weight: 1.0 - p1,
    })
}

/// The normalised deviation tendency factor `eps_i` of every ring UAV (paper eq. 1,
/// Table 2): `e_i = P1 |rho_i - rho*_i| + P2 |wrap(theta_i - theta*_i)|` with the angle
/// in degrees, `eps_i = e_i / max_j e_j`, and all zero for a perfect formation
/// (deviations below [`DEVIATION_FLOOR`] count as zero).
pub fn deviation_factors(
    cluster: &Cluster,
    ring_positions_m: &[Vector2<f64>],
    weights: &Weights,
) -> Result<Vec<f64>, WeightsError> {
    let devs = deviations(cluster, ring_positions_m)?;
    let e: Vec<f64> = devs
        .iter()
        .map(|d| {
            weights.distance_weight * d.radial_m.abs() + weights.angle_weight * d.angular_deg.abs()
        })
        // Below a nanometre (or nano-degree) a deviation is the rounding of the slot's
        // own sine and cosine; normalising it would turn rounding into a ranking.
        .map(|e| if e < DEVIATION_FLOOR { 0.0 } else { e })
        .collect();
    let max = e.iter().copied().fold(0.0_f64, f64::max);
    Ok(if max > 0.0 {
        e.iter().map(|v| v / max).collect()
    } else {
        vec![0.0; e.len()]
    })
}

/// Deviations `e_i` below this are taken as zero (see [`deviation_factors`]).
pub const DEVIATION_FLOOR: f64 = 1e-9;

fn population_stddev(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
}

fn check(cluster: &Cluster, ring_positions_m: &[Vector2<f64>]) -> Result<(), WeightsError> {
    if ring_positions_m.len() != cluster.ring.len() {
        return Err(WeightsError::WrongLength {
            expected: cluster.ring.len(),
            got: ring_positions_m.len(),
        });
    }
    for (slot, p) in cluster.ring.iter().zip(ring_positions_m) {
        if !p.x.is_finite() || !p.y.is_finite() {
            return Err(WeightsError::NonFinite {
                id: slot.id,
                x: p.x,
                y: p.y,
            });
        }
        if p.x.abs() > MAX_COORDINATE_M || p.y.abs() > MAX_COORDINATE_M {
            return Err(WeightsError::OutOfRange {
                id: slot.id,
                x: p.x,
                y: p.y,
                max: MAX_COORDINATE_M,
            });
        }
    }
    Ok(())
}
