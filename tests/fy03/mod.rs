//! FY03's round on Table A1's circle, as the DDS tests send it: the leader's
//! assignment (FY03 listens to FY00, FY01, FY02 and FY05) and FY03's exact
//! bearings from its Table A1 position to their slots.
#![allow(dead_code)]

use formation_keeping::geometry::{table_a1_positions_m, Cluster};
use formation_keeping::wire::{Bearing, BearingMeasurement, LeaderAssignment, ListenPlan, Point};

/// The transmitters FY03 listens to.
pub const FY03_HEARS: [u16; 4] = [0, 1, 2, 5];

/// Round `round`'s assignment for cluster `c`: `receiver` listens to `ids`.
pub fn assignment(c: &Cluster, round: u32, receiver: u16, ids: &[u16]) -> LeaderAssignment {
    LeaderAssignment {
        round,
        cluster_id: c.cluster_id,
        transmitter_positions: ids
            .iter()
            .map(|&i| Point::from(c.slot(i).unwrap().position_m))
            .collect(),
        plans: vec![ListenPlan {
            receiver_id: receiver,
            transmitter_ids: ids.to_vec(),
        }],
        transmitter_ids: ids.to_vec(),
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        ..LeaderAssignment::default()
    }
}

/// FY03's noise-free bearings of round `round` from its Table A1 position to
/// [`FY03_HEARS`] at their slots of `c`.
pub fn fy03_bearings(c: &Cluster, round: u32) -> BearingMeasurement {
    let me = table_a1_positions_m()[3];
    BearingMeasurement {
        receiver_id: 3,
        round,
        bearing_stddev: 0.0,
        bearings: FY03_HEARS
            .iter()
            .map(|&id| {
                let d = c.slot(id).unwrap().position_m - me;
                Bearing {
                    transmitter_id: id,
                    bearing: d.y.atan2(d.x),
                }
            })
            .collect(),
        ..BearingMeasurement::default()
    }
}
