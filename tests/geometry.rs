//! Formation geometry: slots, frames, conversions and the CUMCM shapes.

use formation_keeping::geometry::*;
use nalgebra::Vector2;
use std::f64::consts::PI;

#[test]
fn circle_slots_stand_evenly_on_the_radius_from_the_reference() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    assert_eq!(c.centre.id, 0);
    assert_eq!(c.reference().id, 1);
    for (k, s) in c.ring.iter().enumerate() {
        assert_eq!(s.id, k as u16 + 1);
        let p = s.polar();
        assert!((p.rho_m - 100.0).abs() < 1e-12);
        assert!(
            (p.theta_deg() - 40.0 * k as f64).abs() < 1e-9,
            "{}",
            p.theta_deg()
        );
    }
}

#[test]
fn cone_has_fifteen_uavs_fifty_metres_apart_along_every_line() {
    let c = Cluster::cone(0, 1, 50.0).unwrap();
    let slots: Vec<Slot> = c.members().copied().collect();
    assert_eq!(slots.len(), 15);
    let at = |id: u16| slots.iter().find(|s| s.id == id).unwrap().position_m;
    // Rows 1-2-3-4-5 numbered apex first, left to right.
    let rows: [&[u16]; 5] = [
        &[1],
        &[2, 3],
        &[4, 5, 6],
        &[7, 8, 9, 10],
        &[11, 12, 13, 14, 15],
    ];
    for (r, row) in rows.iter().enumerate() {
        for w in row.windows(2) {
            assert!(
                ((at(w[0]) - at(w[1])).norm() - 50.0).abs() < 1e-9,
                "row {r}"
            );
        }
        if r + 1 < rows.len() {
            for (k, &id) in row.iter().enumerate() {
                for &below in &rows[r + 1][k..k + 2] {
                    assert!(
                        ((at(id) - at(below)).norm() - 50.0).abs() < 1e-9,
                        "FY{id:02}-FY{below:02}"
                    );
                }
            }
        }
    }
    // FY05 is the centre of a hexagon of its six neighbours; the apex is on +x.
    assert_eq!(c.centre.id, 5);
    assert_eq!(at(5), Vector2::zeros());
    assert_eq!(c.reference().id, 1);
    assert!(at(1).y.abs() < 1e-12 && at(1).x > 0.0);
    for id in [2, 3, 4, 6, 8, 9] {
        assert!((at(id).norm() - 50.0).abs() < 1e-9, "FY{id:02}");
    }
}

#[test]
fn explicit_slots_are_put_in_the_frame_of_centre_and_reference() {
    let slots = vec![
        Slot {
            id: 10,
            position_m: Vector2::new(5.0, 5.0),
        },
        Slot {
            id: 11,
            position_m: Vector2::new(5.0, 15.0),
        },
        Slot {
            id: 12,
            position_m: Vector2::new(-5.0, 5.0),
        },
        Slot {
            id: 13,
            position_m: Vector2::new(5.0, -5.0),
        },
    ];
    let c = Cluster::from_slots(3, slots, 10, 11).unwrap();
    assert_eq!(c.centre.position_m, Vector2::zeros());
    assert_eq!(c.ring[0].id, 11);
    assert_eq!(c.ring[0].position_m, Vector2::new(10.0, 0.0));
    // Counter-clockwise from the reference: (-5,5) is 90 deg further round than (5,15).
    assert_eq!(
        c.ring.iter().map(|s| s.id).collect::<Vec<_>>(),
        vec![11, 12, 13]
    );
    assert!((c.slot(12).unwrap().position_m - Vector2::new(0.0, 10.0)).norm() < 1e-12);
}

#[test]
fn the_reference_stays_first_even_behind_a_nearer_slot_on_its_axis() {
    let slots = vec![
        Slot {
            id: 0,
            position_m: Vector2::new(0.0, 0.0),
        },
        Slot {
            id: 1,
            position_m: Vector2::new(10.0, 0.0),
        },
        Slot {
            id: 2,
            position_m: Vector2::new(5.0, 0.0),
        },
        Slot {
            id: 3,
            position_m: Vector2::new(0.0, 8.0),
        },
    ];
    let c = Cluster::from_slots(0, slots, 0, 1).unwrap();
    assert_eq!(c.reference().id, 1);
    assert!(c.is_anchor(1) && !c.is_anchor(2));
}

#[test]
fn several_clusters_get_unique_numbers_and_duplicates_are_refused() {
    let f = Formation::circles(3, 9, 100.0).unwrap();
    assert_eq!(f.uav_count(), 30);
    assert_eq!(f.cluster_of(25).unwrap().cluster_id, 2);
    let a = Cluster::circle(0, 0, 4, 10.0).unwrap();
    let b = Cluster::circle(1, 3, 4, 10.0).unwrap();
    assert_eq!(
        Formation::new(vec![a, b]).unwrap_err(),
        GeometryError::DuplicateId { id: 3 }
    );
    assert!(Formation::cones(2, 50.0).unwrap().cluster_of(30).is_some());
}

#[test]
fn bad_shapes_are_refused_with_the_offending_value() {
    assert_eq!(
        Cluster::circle(0, 0, 2, 100.0).unwrap_err(),
        GeometryError::RingTooSmall { ring_size: 2 }
    );
    let e = Cluster::circle(0, 0, 9, f64::NAN).unwrap_err();
    assert!(e.to_string().contains("radius_m"), "{e}");
    assert!(
        Cluster::circle(0, 65530, 9, 100.0).is_err(),
        "numbers past the wire's range"
    );
    let slots = vec![
        Slot {
            id: 0,
            position_m: Vector2::new(0.0, 0.0),
        },
        Slot {
            id: 1,
            position_m: Vector2::new(1.0, 0.0),
        },
        Slot {
            id: 2,
            position_m: Vector2::new(1.0, 0.0),
        },
        Slot {
            id: 3,
            position_m: Vector2::new(0.0, 1.0),
        },
    ];
    assert!(matches!(
        Cluster::from_slots(0, slots, 0, 1),
        Err(GeometryError::CoincidentSlots { .. })
    ));
}

#[test]
fn polar_and_cartesian_round_trip() {
    for k in 0..100 {
        let p = Polar {
            rho_m: 1.0 + k as f64,
            theta_rad: wrap_angle_rad(0.37 * k as f64),
        };
        let q = to_polar(p.to_cartesian());
        assert!((q.rho_m - p.rho_m).abs() < 1e-12);
        assert!(wrap_angle_rad(q.theta_rad - p.theta_rad).abs() < 1e-12);
    }
    assert!((Polar::from_deg(98.0, 40.10).theta_rad - 40.10 * PI / 180.0).abs() < 1e-15);
}

#[test]
fn wrapped_differences_never_exceed_half_a_turn() {
    for k in -1000..1000 {
        let a = k as f64 * 0.731;
        let w = wrap_angle_deg(a);
        assert!(w > -180.0 && w <= 180.0, "{a} -> {w}");
        assert!(((a - w) / 360.0 - ((a - w) / 360.0).round()).abs() < 1e-9);
        let r = wrap_angle_rad(a);
        assert!(r > -PI && r <= PI);
    }
    assert!((wrap_angle_deg(359.9) + 0.1).abs() < 1e-9);
}

#[test]
fn table_a1_is_the_papers_data() {
    let p = table_a1_positions_m();
    assert_eq!(p.len(), 10);
    assert_eq!(p[0], Vector2::zeros());
    let fy02 = to_polar(p[2]);
    assert!(
        (fy02.rho_m - 98.0).abs() < 1e-12 && (fy02.theta_rad.to_degrees() - 40.10).abs() < 1e-9
    );
}

#[test]
fn behind_centre_pairs_follow_the_slots() {
    // Even circle: the diametric opposite; odd circle: nobody.
    let six = Cluster::circle(0, 0, 6, 100.0).unwrap();
    let pairs = behind_centre_pairs(&six);
    assert_eq!(pairs.len(), 6);
    assert!(pairs.contains(&(1, 4)) && pairs.contains(&(4, 1)));
    assert!(behind_centre_pairs(&Cluster::circle(0, 0, 9, 100.0).unwrap()).is_empty());
    // The cone: FY04 and FY06 stand either side of FY05 on one row.
    let cone = Cluster::cone(0, 1, 50.0).unwrap();
    let pairs = behind_centre_pairs(&cone);
    assert!(
        pairs.contains(&(4, 6)) && pairs.contains(&(6, 4)),
        "{pairs:?}"
    );
    assert!(!pairs.contains(&(4, 14)));
}
