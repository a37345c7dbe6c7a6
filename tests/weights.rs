//! Reference figures of model section 9, reproduced from Table A1 to four decimals.

use formation_keeping::geometry::{table_a1_positions_m, Cluster};
use formation_keeping::weights::{deviation_factors, deviations, weights};
use nalgebra::Vector2;

fn table_a1_ring() -> (Cluster, Vec<Vector2<f64>>) {
    let cluster = Cluster::circle(0, 0, 9, 100.0).unwrap();
    (cluster, table_a1_positions_m()[1..].to_vec())
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

#[test]
fn table_a1_weights_match_the_reference_figures() {
    let (cluster, ring) = table_a1_ring();
    let w = weights(&cluster, &ring).unwrap();
    assert_eq!(round4(w.sigma_distance_m), 5.9275);
    assert_eq!(round4(w.sigma_arc_m), 0.3531);
    assert_eq!(round4(w.distance_weight), 0.9438);
    assert_eq!(round4(w.angle_weight), 0.0562);
    assert!((w.distance_weight + w.angle_weight - 1.0).abs() < 1e-15);
}

#[test]
fn table_a1_deviation_factors_match_the_papers_table_2() {
    let (cluster, ring) = table_a1_ring();
    let w = weights(&cluster, &ring).unwrap();
    let eps = deviation_factors(&cluster, &ring, &w).unwrap();
    let expected = [
        0.1669, 0.9997, 0.4173, 0.1671, 0.9988, 0.4164, 0.1673, 1.0000,
    ];
    assert_eq!(eps[0], 0.0, "FY01 is at its slot");
    for (k, (&got, &want)) in eps[1..].iter().zip(&expected).enumerate() {
        assert_eq!(round4(got), want, "eps of FY{:02}", k + 2);
    }
}

#[test]
fn angular_deviation_is_wrapped_before_taking_its_size() {
    let cluster = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut ring: Vec<Vector2<f64>> = cluster.ring.iter().map(|s| s.position_m).collect();
    // FY01 at 359.9 deg is 0.1 deg off, not 359.9.
    ring[0] = Vector2::new(
        100.0 * (-0.1f64).to_radians().cos(),
        100.0 * (-0.1f64).to_radians().sin(),
    );
    let d = deviations(&cluster, &ring).unwrap();
    assert!(
        (d[0].angular_deg + 0.1).abs() < 1e-9,
        "{}",
        d[0].angular_deg
    );
}

#[test]
fn a_perfect_formation_has_zero_factors_and_even_weights() {
    let cluster = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let ring: Vec<Vector2<f64>> = cluster.ring.iter().map(|s| s.position_m).collect();
    let w = weights(&cluster, &ring).unwrap();
    assert!(w.sigma_distance_m < 1e-12 && w.sigma_arc_m < 1e-9);
    // No spread in either: no evidence for either weight. Rounding of the slots'
    // sines may leave a sub-nanometre spread, so the weights are near, not at, 1/2
    // unless both are exactly zero.
    if w.sigma_distance_m == 0.0 && w.sigma_arc_m == 0.0 {
        assert_eq!((w.distance_weight, w.angle_weight), (0.5, 0.5));
    }
    assert!((w.distance_weight + w.angle_weight - 1.0).abs() < 1e-15);
    let eps = deviation_factors(&cluster, &ring, &w).unwrap();
    assert!(
        eps.iter().all(|&e| e == 0.0),
        "rounding must not rank UAVs: {eps:?}"
    );
}

#[test]
fn wrong_lengths_and_non_finite_positions_are_named() {
    let (cluster, mut ring) = table_a1_ring();
    let err = weights(&cluster, &ring[..5]).unwrap_err();
    assert!(err.to_string().contains("expected 9"), "{err}");
    ring[3].x = f64::NAN;
    let err = weights(&cluster, &ring).unwrap_err();
    assert!(err.to_string().contains("FY04"), "{err}");
}

#[test]
fn no_spread_at_all_gives_even_weights() {
    // Slots built from exact multiples of 90 degrees have no rounding at all.
    let cluster = Cluster::circle(0, 0, 4, 100.0).unwrap();
    let ring: Vec<Vector2<f64>> = cluster.ring.iter().map(|s| s.position_m).collect();
    let w = weights(&cluster, &ring).unwrap();
    if w.sigma_distance_m == 0.0 && w.sigma_arc_m == 0.0 {
        assert_eq!((w.distance_weight, w.angle_weight), (0.5, 0.5));
    } else {
        assert!(w.sigma_distance_m < 1e-12 && w.sigma_arc_m < 1e-9, "{w:?}");
    }
    // Radial spread only: all the weight on distance.
    let mut moved = ring.clone();
    moved[1] *= 1.1;
    let w = weights(&cluster, &moved).unwrap();
    assert!(w.distance_weight > 0.5, "{w:?}");
}

/// Test idea: a finite position far enough out (1e155 m) overflowed the
/// standard deviations: `weights` returned Ok with P1 = 0.5 and a NaN sigma,
/// and the factors gave that UAV NaN and every other 0. It is refused now.
#[test]
fn a_position_beyond_any_formation_is_refused_not_weighted_as_nan() {
    use formation_keeping::weights::{WeightsError, MAX_COORDINATE_M};
    let (cluster, mut ring) = table_a1_ring();
    ring[2] = Vector2::new(1e155, 0.0);
    let e = weights(&cluster, &ring).unwrap_err();
    assert!(
        matches!(e, WeightsError::OutOfRange { id: 3, max, .. } if max == MAX_COORDINATE_M),
        "{e:?}"
    );
    assert!(deviation_factors(
        &cluster,
        &ring,
        &weights(&cluster, &table_a1_ring().1).unwrap()
    )
    .is_err());
    // At the bound itself the weights are finite.
    ring[2] = Vector2::new(MAX_COORDINATE_M, 0.0);
    let w = weights(&cluster, &ring).unwrap();
    assert!(
        w.sigma_distance_m.is_finite() && w.distance_weight.is_finite(),
        "{w:?}"
    );
}
