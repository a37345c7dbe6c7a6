//! The RViz marker builder: covariance ellipses have the right axes and
//! orientation (checked by the Mahalanobis distance of every drawn point, not
//! by the formula that drew them), a Table A1 round becomes the markers it
//! should (counts, unique ids, DELETEALL first), and hostile fixes (NaN
//! positions and covariances, asymmetric or indefinite matrices) are skipped
//! with a reason, never a panic or a NaN in the output.

use formation_keeping::config::PlanConfig;
use formation_keeping::nodes::leader::Leader;
use formation_keeping::nodes::viz::{
    build_fix_poses, build_markers, covariance_ellipse, ellipse_points, yaw_quaternion,
    ClusterView, EllipseError, FixView, SkipReason, VizConfig, VizSnapshot, CIRCLE_POINTS,
};
use formation_keeping::wire::{Marker, MarkerArray, Time};
use std::collections::{BTreeMap, BTreeSet};
use std::f64::consts::PI;

/// Row-major `R(theta) diag(l1, l2) R(theta)^T`.
fn rotated(l1: f64, l2: f64, theta: f64) -> [f64; 4] {
    let (s, c) = theta.sin_cos();
    let a = c * c * l1 + s * s * l2;
    let d = s * s * l1 + c * c * l2;
    let b = s * c * (l1 - l2);
    [a, b, b, d]
}

fn mahalanobis2(c: &[f64; 4], dx: f64, dy: f64) -> f64 {
    let det = c[0] * c[3] - c[1] * c[2];
    (c[3] * dx * dx - (c[1] + c[2]) * dx * dy + c[0] * dy * dy) / det
}

#[test]
fn ellipse_axes_are_k_sqrt_eigenvalues_along_the_eigenvectors() {
    let e = covariance_ellipse(&[4.0, 0.0, 0.0, 1.0], 2.0).unwrap();
    assert!((e.semi_major_m - 4.0).abs() < 1e-12, "{e:?}");
    assert!((e.semi_minor_m - 2.0).abs() < 1e-12, "{e:?}");
    assert!(e.angle_rad.abs() < 1e-12, "{e:?}");
    let e = covariance_ellipse(&[1.0, 0.0, 0.0, 9.0], 1.0).unwrap();
    assert!((e.semi_major_m - 3.0).abs() < 1e-12 && (e.semi_minor_m - 1.0).abs() < 1e-12);
    assert!((e.angle_rad - PI / 2.0).abs() < 1e-12, "{e:?}");
    for theta in [0.3, 1.2, -0.7, 2.0, -2.5] {
        let c = rotated(9.0, 0.25, theta);
        let e = covariance_ellipse(&c, 3.0).unwrap();
        assert!((e.semi_major_m - 9.0).abs() < 1e-9, "{theta}: {e:?}");
        assert!((e.semi_minor_m - 1.5).abs() < 1e-9, "{theta}: {e:?}");
        // The axis is a line: theta and theta +- pi are the same.
        let d = (e.angle_rad - theta).rem_euclid(PI);
        assert!(d < 1e-9 || PI - d < 1e-9, "{theta}: {e:?}");
        assert!(e.angle_rad > -PI / 2.0 && e.angle_rad <= PI / 2.0);
    }
}

#[test]
fn every_ellipse_point_is_k_sigma_away() {
    let c = rotated(2.0, 0.5, 0.8);
    let k = 2.5;
    let e = covariance_ellipse(&c, k).unwrap();
    let centre = [100.0, -20.0];
    let points = ellipse_points(centre, &e, 36);
    assert_eq!(points.len(), 37);
    assert_eq!(points[0], points[36], "closed strip");
    for p in &points {
        let m = mahalanobis2(&c, p.x - centre[0], p.y - centre[1]);
        assert!((m - k * k).abs() < 1e-9, "{p:?}: {m}");
        assert_eq!(p.z, 0.0);
    }
    // The first point is on the major axis.
    let (dx, dy) = (points[0].x - centre[0], points[0].y - centre[1]);
    assert!((dx.hypot(dy) - e.semi_major_m).abs() < 1e-9);
}

#[test]
fn degenerate_and_hostile_covariances() {
    // Zero: a point. Rank one: a segment. Both finite.
    let e = covariance_ellipse(&[0.0; 4], 3.0).unwrap();
    assert_eq!((e.semi_major_m, e.semi_minor_m), (0.0, 0.0));
    assert!(ellipse_points([1.0, 2.0], &e, 8)
        .iter()
        .all(|p| p.x == 1.0 && p.y == 2.0));
    let e = covariance_ellipse(&[1.0, 1.0, 1.0, 1.0], 1.0).unwrap();
    assert!((e.semi_major_m - 2f64.sqrt()).abs() < 1e-12 && e.semi_minor_m.abs() < 1e-6);
    assert!((e.angle_rad - PI / 4.0).abs() < 1e-12);
    // Rounding below zero counts as zero.
    assert!(covariance_ellipse(&[1.0, 1.0, 1.0, 1.0 - 1e-12], 1.0).is_ok());
    assert!(matches!(
        covariance_ellipse(&[f64::NAN, 0.0, 0.0, 1.0], 1.0),
        Err(EllipseError::NonFinite { index: 0, .. })
    ));
    assert!(matches!(
        covariance_ellipse(&[1.0, 0.0, 0.0, f64::INFINITY], 1.0),
        Err(EllipseError::NonFinite { index: 3, .. })
    ));
    assert!(matches!(
        covariance_ellipse(&[1.0, 0.5, 0.0, 1.0], 1.0),
        Err(EllipseError::Asymmetric { .. })
    ));
    let err = covariance_ellipse(&[1.0, 2.0, 2.0, 1.0], 1.0).unwrap_err();
    match err {
        EllipseError::NotPositiveSemiDefinite { eigenvalue, .. } => {
            assert!((eigenvalue + 1.0).abs() < 1e-12)
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        covariance_ellipse(&[1.0, 0.0, 0.0, 1.0], 0.0),
        Err(EllipseError::BadSigma(_))
    ));
    assert!(err.to_string().contains("eigenvalue -1"), "{err}");
}

/// Table A1's cluster and the leader's first round.
fn table_a1_snapshot() -> (VizSnapshot, formation_keeping::wire::LeaderAssignment) {
    let config = PlanConfig::table_a1().unwrap();
    let cluster = config.formation.build().unwrap().clusters[0].clone();
    let mut leader = Leader::new(config, 0.0, "formation").unwrap();
    let assignment = leader.next_round(1_700_000_000.0).unwrap().remove(0);
    let snapshot = VizSnapshot {
        frame_id: "formation".into(),
        stamp: Time { sec: 7, nanosec: 8 },
        clusters: vec![ClusterView::new(&cluster, Some(&assignment))],
        fixes: BTreeMap::new(),
    };
    (snapshot, assignment)
}

fn all_finite(a: &MarkerArray) -> bool {
    a.markers.iter().all(|m| {
        let p = &m.pose;
        [
            p.position.x,
            p.position.y,
            p.position.z,
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            p.orientation.w,
            m.scale.x,
            m.scale.y,
            m.scale.z,
        ]
        .iter()
        .all(|v| v.is_finite())
            && m.points
                .iter()
                .all(|q| q.x.is_finite() && q.y.is_finite() && q.z.is_finite())
    })
}

fn by_ns<'a>(a: &'a MarkerArray, ns: &str) -> Vec<&'a Marker> {
    a.markers.iter().filter(|m| m.ns == ns).collect()
}

#[test]
fn a_table_a1_round_becomes_its_markers() {
    let (mut snapshot, assignment) = table_a1_snapshot();
    // Two receivers' fixes, one with a rotated covariance.
    let (r0, r1) = (
        assignment.plans[0].receiver_id,
        assignment.plans[1].receiver_id,
    );
    assert!(r0 < r1);
    for (uav, x, y, c) in [
        (r0, 19.4, 110.3, [0.04, 0.0, 0.0, 0.01]),
        (r1, -52.1, 91.2, rotated(0.09, 0.01, 1.0)),
    ] {
        snapshot.fixes.insert(
            uav,
            FixView {
                uav_id: uav,
                position_m: [x, y],
                covariance: c,
                heading_rad: 0.3,
            },
        );
    }
    let out = build_markers(&snapshot, &VizConfig::default());
    assert!(out.skipped.is_empty(), "{:?}", out.skipped);
    let a = &out.markers;
    assert_eq!(
        a.markers[0].action,
        Marker::DELETEALL,
        "stale markers go first"
    );
    assert!(a.markers[1..].iter().all(|m| m.action == Marker::ADD));
    let ids: BTreeSet<(String, i32)> = a.markers[1..]
        .iter()
        .map(|m| (m.ns.clone(), m.id))
        .collect();
    assert_eq!(ids.len(), a.markers.len() - 1, "(ns, id) unique");
    assert!(all_finite(a));
    assert!(a
        .markers
        .iter()
        .all(|m| m.header.frame_id == "formation" && m.header.stamp == snapshot.stamp));

    let slots = by_ns(a, "slots");
    assert_eq!(slots.len(), 1);
    assert_eq!(slots[0].r#type, Marker::SPHERE_LIST);
    assert_eq!(slots[0].points.len(), 10, "FY00..FY09");
    let circle = by_ns(a, "circle");
    assert_eq!(circle[0].r#type, Marker::LINE_STRIP);
    assert_eq!(circle[0].points.len(), CIRCLE_POINTS + 1);
    assert!(circle[0]
        .points
        .iter()
        .all(|p| (p.x.hypot(p.y) - 100.0).abs() < 1e-9));

    let transmitters = by_ns(a, "transmitters");
    assert_eq!(transmitters.len(), assignment.transmitter_ids.len());
    for (m, (id, p)) in transmitters.iter().zip(
        assignment
            .transmitter_ids
            .iter()
            .zip(&assignment.transmitter_positions),
    ) {
        assert_eq!((m.id, m.r#type), (i32::from(*id), Marker::SPHERE));
        assert_eq!((m.pose.position.x, m.pose.position.y), (p.x, p.y));
        assert!(m.scale.x > slots[0].scale.x, "highlighted: larger");
        assert_ne!(m.color, slots[0].color, "highlighted: another colour");
    }

    let bearings = by_ns(a, "bearings");
    assert_eq!(bearings[0].r#type, Marker::LINE_LIST);
    let pairs: usize = assignment
        .plans
        .iter()
        .map(|p| p.transmitter_ids.len())
        .sum();
    assert!(pairs > 0);
    assert_eq!(bearings[0].points.len(), 2 * pairs);
    // The first receiver's lines end at its fix, not at its slot; they start
    // at the transmitters.
    let before = 0;
    let line_end = &bearings[0].points[2 * before + 1];
    assert_eq!((line_end.x, line_end.y), (19.4, 110.3));
    let line_start = &bearings[0].points[2 * before];
    assert_eq!(
        (line_start.x, line_start.y),
        (
            assignment.transmitter_positions[0].x,
            assignment.transmitter_positions[0].y
        )
    );

    let fixes = by_ns(a, "fixes");
    assert_eq!(fixes[0].points.len(), 2);
    let ellipses = by_ns(a, "fix_ellipses");
    assert_eq!(ellipses.len(), 2);
    assert_eq!(
        ellipses.iter().map(|m| m.id).collect::<Vec<_>>(),
        vec![i32::from(r0), i32::from(r1)]
    );
    let fy04 = &snapshot.fixes[&r1];
    for p in &ellipses[1].points {
        let m = mahalanobis2(
            &fy04.covariance,
            p.x - fy04.position_m[0],
            p.y - fy04.position_m[1],
        );
        assert!((m - 9.0).abs() < 1e-6, "3 sigma: {m}");
    }
    assert_eq!(
        ellipses[0].points.len(),
        VizConfig::default().ellipse_points + 1
    );

    let poses = build_fix_poses(&snapshot);
    assert_eq!(poses.poses.len(), 2);
    assert_eq!(poses.poses[0].orientation, yaw_quaternion(0.3));
    assert!((poses.poses[0].orientation.z - 0.15f64.sin()).abs() < 1e-12);
}

#[test]
fn hostile_fixes_are_skipped_with_a_reason_and_nothing_is_nan() {
    let (mut snapshot, _) = table_a1_snapshot();
    let fix = |uav: u16, p: [f64; 2], c: [f64; 4], h: f64| FixView {
        uav_id: uav,
        position_m: p,
        covariance: c,
        heading_rad: h,
    };
    for f in [
        fix(2, [98.0, 1.0], [f64::NAN; 4], f64::NAN),
        fix(3, [f64::NAN, 110.0], [0.01, 0.0, 0.0, 0.01], 0.0),
        fix(4, [-50.0, 90.0], [1.0, 3.0, 3.0, 1.0], f64::INFINITY),
        fix(5, [-90.0, 30.0], [1.0, 0.0, 1.0, 1.0], 0.0),
        fix(6, [f64::INFINITY, 0.0], [f64::NAN; 4], 0.0),
        fix(7, [-50.0, -90.0], [0.0; 4], 0.1),
    ] {
        snapshot.fixes.insert(f.uav_id, f);
    }
    let out = build_markers(&snapshot, &VizConfig::default());
    assert!(all_finite(&out.markers));
    // Every point of every marker is finite, also in the bearing lines of
    // FY03 (its fix has NaN: the lines end at its slot instead).
    let reasons: Vec<String> = out.skipped.iter().map(ToString::to_string).collect();
    assert_eq!(out.skipped.len(), 5, "{reasons:?}");
    assert!(out
        .skipped
        .iter()
        .any(|s| matches!(s, SkipReason::Position { uav: 3, .. })));
    assert!(out
        .skipped
        .iter()
        .any(|s| matches!(s, SkipReason::Position { uav: 6, .. })));
    for (uav, what) in [(2, "not finite"), (4, "eigenvalue"), (5, "not symmetric")] {
        assert!(
            reasons
                .iter()
                .any(|r| r.starts_with(&format!("FY{uav:02}")) && r.contains(what)),
            "FY{uav:02} {what}: {reasons:?}"
        );
    }
    let fixes = by_ns(&out.markers, "fixes");
    assert_eq!(fixes[0].points.len(), 4, "FY02, FY04, FY05, FY07 drawn");
    let ellipses = by_ns(&out.markers, "fix_ellipses");
    assert_eq!(
        ellipses.iter().map(|m| m.id).collect::<Vec<_>>(),
        vec![7],
        "only the zero covariance has an ellipse (a point)"
    );
    let poses = build_fix_poses(&snapshot);
    assert_eq!(poses.poses.len(), 4);
    assert!(poses.poses.iter().all(|p| {
        let q = p.orientation;
        [q.x, q.y, q.z, q.w].iter().all(|v| v.is_finite())
    }));
    // NaN heading: identity.
    assert_eq!(poses.poses[0].orientation, yaw_quaternion(f64::NAN));
    assert_eq!(poses.poses[0].orientation.w, 1.0);
}

#[test]
fn a_leader_before_its_first_round_draws_slots_only() {
    let config = PlanConfig::table_a1().unwrap();
    let cluster = config.formation.build().unwrap().clusters[0].clone();
    let snapshot = VizSnapshot {
        frame_id: "formation".into(),
        stamp: Time::default(),
        clusters: vec![ClusterView::new(&cluster, None)],
        fixes: BTreeMap::new(),
    };
    let out = build_markers(&snapshot, &VizConfig::default());
    assert!(by_ns(&out.markers, "transmitters").is_empty());
    assert!(by_ns(&out.markers, "bearings")[0].points.is_empty());
    assert_eq!(by_ns(&out.markers, "slots")[0].points.len(), 10);
}

/// Test idea: the eigenvalues were taken of the covariance as given, and the
/// sum of two entries near f64::MAX (a fix the wire check passes) overflowed:
/// the ellipse's half-axes were infinite and its points NaN, which RViz
/// refuses. They are taken in units of the largest entry.
#[test]
fn an_ellipse_of_entries_near_the_largest_double_is_finite() {
    use formation_keeping::nodes::viz::{covariance_ellipse, ellipse_points};
    let e = covariance_ellipse(&[f64::MAX, 0.0, 0.0, f64::MAX], 2.0).unwrap();
    assert!(
        (e.semi_major_m / (2.0 * f64::MAX.sqrt()) - 1.0).abs() < 1e-12,
        "{e:?}"
    );
    assert!(ellipse_points([1.0, 2.0], &e, 16)
        .iter()
        .all(|p| p.x.is_finite() && p.y.is_finite()));
    // Ordinary ones as before: 2 sigma of variances 4 and 1, rotated.
    let e = covariance_ellipse(&[2.5, 1.5, 1.5, 2.5], 2.0).unwrap();
    assert!((e.semi_major_m - 4.0).abs() < 1e-12 && (e.semi_minor_m - 2.0).abs() < 1e-12);
    assert!((e.angle_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
}
