//! Minimum separation: a trajectory node checks its plans against the other
//! cluster members' planned paths. A new plan that comes too close is refused
//! (or flown with a status saying so); when two plans made at nearly the same
//! time conflict, exactly one UAV gives way and stops smoothly.

use formation_keeping::nodes::tracker::{
    PeerOutcome, SeparationPolicy, SeparationSettings, Tracker, TrackerError,
};
use formation_keeping::separation::{closest_approach, gives_way, PathError, PeerPath};
use formation_keeping::wire::{
    EndpointTarget, Header, Path, Point, Pose, PoseStamped, Time, TrajectorySetpoint,
};
use proptest::prelude::*;

fn target(
    uav: u16,
    round: u32,
    start: (f64, f64),
    to: (f64, f64),
    arrival_s: f64,
) -> EndpointTarget {
    EndpointTarget {
        uav_id: uav,
        round,
        start: Point::new(start.0, start.1, 0.0),
        target: Point::new(to.0, to.1, 0.0),
        arrival_time: Time::from_secs_f64(arrival_s).unwrap(),
        samples: 1,
        ..EndpointTarget::default()
    }
}

fn guarded(uav: u16, policy: SeparationPolicy) -> Tracker {
    Tracker::new(uav, "formation").with_separation(SeparationSettings {
        min_separation_m: 5.0,
        policy,
        brake_time_s: 2.0,
    })
}

fn path_of(points: &[(f64, f64, f64)], frame: &str, planned_s: f64) -> Path {
    Path {
        header: Header {
            stamp: Time::from_secs_f64(planned_s).unwrap(),
            frame_id: frame.into(),
        },
        poses: points
            .iter()
            .map(|&(t, x, y)| PoseStamped {
                header: Header {
                    stamp: Time::from_secs_f64(t).unwrap(),
                    frame_id: frame.into(),
                },
                pose: Pose {
                    position: Point::new(x, y, 0.0),
                    ..Pose::default()
                },
            })
            .collect(),
    }
}

fn peer(points: &[(f64, f64, f64)]) -> PeerPath {
    PeerPath::from_path(7, &path_of(points, "formation", 0.0), "formation", |_, p| p).unwrap()
}

#[test]
fn the_closest_approach_between_two_samples_is_found_exactly() {
    // The own UAV crosses x = 0 at t = 0.01 s, halfway between two samples
    // (0.02 s apart), 0.5 m from a peer that hovers at (0, 0.5): both samples
    // are 1.118 m away, the closest approach is 0.5 m.
    let hover = peer(&[(0.0, 0.0, 0.5)]);
    let a = closest_approach(|t| [100.0 * t - 1.0, 0.0], 0.0, 0.02, &hover);
    assert!((a.distance_m - 0.5).abs() < 1e-12, "{a:?}");
    assert!((a.time_s - 0.01).abs() < 1e-12, "{a:?}");
    assert_eq!(a.peer, 7);
}

#[test]
fn a_peer_holds_its_end_points_before_and_after_its_path() {
    let p = peer(&[(10.0, 0.0, 10.0), (11.0, 2.0, 4.0), (13.0, 4.0, 1.0)]);
    assert_eq!(p.position_at(0.0), [0.0, 10.0]);
    assert_eq!(p.position_at(10.5), [1.0, 7.0]);
    assert_eq!(p.position_at(12.0), [3.0, 2.5]);
    assert_eq!(p.position_at(99.0), [4.0, 1.0]);
    // Checked until both have ended: the own UAV arrives at (4, 0) at t = 1 and
    // hovers; the peer comes to 1 m of it only when its path ends at t = 13.
    let a = closest_approach(|t| [4.0 * t.min(1.0), 0.0], 0.0, 1.0, &p);
    assert!((a.distance_m - 1.0).abs() < 1e-9, "{a:?}");
    assert!((a.time_s - 13.0).abs() < 0.02, "{a:?}");
}

#[test]
fn a_plan_crossing_a_peers_path_is_refused_and_the_running_plan_kept() {
    // FY01 flies west to east through the origin, arriving at t = 10 s.
    let mut fy01 = guarded(1, SeparationPolicy::Hold);
    fy01.on_target(&target(1, 1, (-20.0, 0.0), (20.0, 0.0), 10.0), 0.0)
        .unwrap();
    let fy01_path = fy01.path(10.0, Time::from_secs_f64(0.0).unwrap()).unwrap();

    let mut fy02 = guarded(2, SeparationPolicy::Hold);
    // FY02 hovers at (0, -20) with a plan of its own.
    fy02.on_target(&target(2, 1, (0.0, -20.0), (0.0, -20.0), 1.0), 0.0)
        .unwrap();
    assert_eq!(
        fy02.on_peer_path(1, &fy01_path, 0.5).unwrap(),
        PeerOutcome::Clear,
        "20 m apart at the closest"
    );
    // South to north through the origin at the same time: refused.
    let err = fy02
        .on_target(&target(2, 2, (0.0, -20.0), (0.0, 20.0), 10.5), 0.5)
        .unwrap_err();
    match err {
        TrackerError::SeparationConflict {
            peer,
            distance_m,
            time_s,
            min_m,
        } => {
            assert_eq!(peer, 1);
            // FY01 is at the origin at 5 s, FY02 at 5.5 s: 2.65 m apart at the closest.
            assert!(distance_m < 3.0, "{distance_m}");
            assert!((4.5..6.5).contains(&time_s), "{time_s}");
            assert_eq!(min_m, 5.0);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(fy02.round(), Some(1), "the running plan is kept");
    let sp = fy02.setpoint(5.0, Time::default()).unwrap();
    assert!((sp.position.y + 20.0).abs() < 1e-9, "{sp:?}");
    // Passing north of the origin 10 m clear of FY01 is fine.
    fy02.on_target(&target(2, 2, (0.0, -20.0), (0.0, -10.0), 10.5), 0.5)
        .unwrap();
    assert_eq!(fy02.status(), Some(TrajectorySetpoint::STATUS_ON_TIME));
}

#[test]
fn with_policy_report_the_conflicting_plan_is_flown_and_flagged() {
    let mut fy01 = guarded(1, SeparationPolicy::Hold);
    fy01.on_target(&target(1, 1, (-20.0, 0.0), (20.0, 0.0), 10.0), 0.0)
        .unwrap();
    let mut fy02 = guarded(2, SeparationPolicy::Report);
    fy02.on_peer_path(1, &fy01.path(10.0, Time::default()).unwrap(), 0.0)
        .unwrap();
    fy02.on_target(&target(2, 2, (0.0, -20.0), (0.0, 20.0), 10.0), 0.0)
        .unwrap();
    let sp = fy02.setpoint(1.0, Time::default()).unwrap();
    assert_eq!(sp.status, TrajectorySetpoint::STATUS_SEPARATION_CONFLICT);
    assert_eq!(sp.round, 2);
}

#[test]
fn of_two_conflicting_plans_the_later_gives_way_and_stops_smoothly() {
    // Both plan before hearing the other's path (a race): FY02 at t = 0,
    // FY01 at t = 0.1.
    let mut fy01 = guarded(1, SeparationPolicy::Hold);
    let mut fy02 = guarded(2, SeparationPolicy::Hold);
    fy02.on_target(&target(2, 1, (0.0, -20.0), (0.0, 20.0), 10.0), 0.0)
        .unwrap();
    fy01.on_target(&target(1, 1, (-20.0, 0.0), (20.0, 0.0), 10.1), 0.1)
        .unwrap();
    let path01 = fy01.path(10.0, Time::from_secs_f64(0.1).unwrap()).unwrap();
    let path02 = fy02.path(10.0, Time::from_secs_f64(0.0).unwrap()).unwrap();
    // Each hears the other's path at t = 1.
    let out02 = fy02.on_peer_path(1, &path01, 1.0).unwrap();
    let before = fy01.setpoint(1.0, Time::default()).unwrap();
    let out01 = fy01.on_peer_path(2, &path02, 1.0).unwrap();
    assert!(
        matches!(out02, PeerOutcome::Conflict(a) if a.peer == 1 && a.distance_m < 1.0),
        "FY02 planned first and flies on, flagged: {out02:?}"
    );
    assert!(
        matches!(out01, PeerOutcome::Stopping(a) if a.peer == 2),
        "FY01 planned later and gives way: {out01:?}"
    );
    // FY01's stop: no jump in position, velocity or acceleration at the switch,
    // at rest 2 s later, and never more than half the braking distance past it.
    let after = fy01.setpoint(1.0, Time::default()).unwrap();
    for (a, b) in [
        (before.position.x, after.position.x),
        (before.velocity.x, after.velocity.x),
        (before.acceleration.x, after.acceleration.x),
    ] {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    assert_eq!(after.status, TrajectorySetpoint::STATUS_SEPARATION_HOLD);
    let rest = fy01.setpoint(3.0, Time::default()).unwrap();
    assert!(rest.velocity.x.abs() < 1e-9 && rest.velocity.y.abs() < 1e-9);
    let expected_x = before.position.x + 0.5 * before.velocity.x * 2.0;
    assert!((rest.position.x - expected_x).abs() < 1e-9, "{rest:?}");
    assert!(
        rest.position.x < -5.0,
        "stopped short of FY02's path: {rest:?}"
    );
    let later = fy01.setpoint(30.0, Time::default()).unwrap();
    assert!((later.position.x - rest.position.x).abs() < 1e-9, "held");
    assert_eq!(fy01.round(), Some(1));
    // The rule is antisymmetric: exactly one of two gives way, also on a tie.
    let p = |uav, at: f64| {
        PeerPath::from_path(uav, &path_of(&[(0.0, 0.0, 0.0)], "f", at), "f", |_, p| p).unwrap()
    };
    assert!(gives_way(1, 0.1, &p(2, 0.0)) && !gives_way(2, 0.0, &p(1, 0.1)));
    assert!(gives_way(2, 0.0, &p(1, 0.0)) && !gives_way(1, 0.0, &p(2, 0.0)));
}

#[test]
fn bad_peer_paths_are_refused_with_the_reason() {
    let mut t = guarded(3, SeparationPolicy::Hold);
    let cases: Vec<(Path, &str)> = vec![
        (path_of(&[], "formation", 0.0), "has no poses"),
        (
            path_of(&[(0.0, 0.0, 0.0), (0.0, 1.0, 0.0)], "formation", 0.0),
            "poses[1] at 0 s is not after",
        ),
        (
            path_of(&[(0.0, 0.0, 0.0), (1.0, f64::NAN, 0.0)], "formation", 0.0),
            "poses[1] position (NaN, 0) is not finite",
        ),
        (
            path_of(&[(0.0, f64::INFINITY, 0.0)], "formation", 0.0),
            "is not finite",
        ),
        (
            path_of(&[(0.0, 0.0, 0.0)], "world", 0.0),
            "in frame 'world'",
        ),
        (
            {
                let mut p = path_of(&[(0.0, 0.0, 0.0)], "formation", 0.0);
                p.header.stamp.nanosec = 1_000_000_000;
                p
            },
            "header: stamp.nanosec",
        ),
        (
            {
                let mut p = path_of(&[(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)], "formation", 0.0);
                p.poses[1].header.stamp.nanosec = u32::MAX;
                p
            },
            "poses[1].header: stamp.nanosec",
        ),
    ];
    for (path, reason) in cases {
        let e = t.on_peer_path(4, &path, 0.0).unwrap_err();
        assert!(e.to_string().contains(reason), "{e} lacks {reason}");
    }
    let long = Path {
        poses: vec![PoseStamped::default(); 100_001],
        ..path_of(&[], "formation", 0.0)
    };
    assert!(matches!(
        t.on_peer_path(4, &long, 0.0),
        Err(PathError::TooLong { count: 100_001, .. })
    ));
}

proptest! {
    /// Whatever a peer sends, the check neither panics nor returns NaN, and a
    /// finite path's closest approach is never more than the distance at the
    /// start.
    #[test]
    fn any_peer_path_is_checked_without_panic(
        poses in prop::collection::vec((-1e3f64..1e3, -1e6f64..1e6, -1e6f64..1e6), 1..40),
        own_x in -1e3f64..1e3,
    ) {
        let mut t = guarded(3, SeparationPolicy::Hold);
        t.on_target(&target(3, 1, (own_x, 0.0), (0.0, 0.0), 20.0), 0.0).unwrap();
        let mut sorted = poses.clone();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        let shifted: Vec<_> = sorted.iter().map(|&(t, x, y)| (t + 2000.0, x, y)).collect();
        match t.on_peer_path(4, &path_of(&shifted, "formation", 0.0), 1.0) {
            Ok(_) => {
                let p = PeerPath::from_path(4, &path_of(&shifted, "formation", 0.0), "formation", |_, p| p).unwrap();
                let a = closest_approach(|s| [own_x * (1.0 - s / 20.0).max(0.0), 0.0], 1.0, 20.0, &p);
                prop_assert!(a.distance_m.is_finite());
                let s0 = p.position_at(1.0);
                let d0 = (own_x * (1.0 - 1.0 / 20.0) - s0[0]).hypot(s0[1]);
                prop_assert!(a.distance_m <= d0 + 1e-9);
            }
            Err(PathError::NotIncreasing { .. }) => {}
            Err(e) => prop_assert!(false, "{}", e),
        }
        // Raw, unsorted poses never panic either.
        let raw: Vec<_> = poses.iter().map(|&(t, x, y)| (t + 2000.0, x, y)).collect();
        let _ = t.on_peer_path(5, &path_of(&raw, "formation", 0.0), 1.0);
    }
}

/// Test idea: the own plan was sampled over the span until both plans end,
/// so a peer path whose last pose lay hours ahead (a clock ahead, or a long
/// hover) stepped the samples across the own manoeuvre: a 5 s move crossing
/// the peer's track read 1.6 m (10 h ahead) and 3.1 m (24 h ahead) at closest
/// for a true 0. The own plan is now sampled over its flight only, and the
/// peer's later poses are checked exactly.
#[test]
fn a_peer_path_ending_hours_later_does_not_coarsen_the_check() {
    // The peer flies along y = 0 at 10 m/s from x = -25 at t = 0 (at x = 0 at
    // t = 2.5 s), then hovers at x = 50 until its last pose, `end_s`.
    // The own UAV crosses y = 0 at x = 0, at t = 2.5 s (a min-jerk move from
    // y = -10 to y = 10 in 5 s is at y = 0 halfway).
    let own = |t: f64| {
        let s = (t / 5.0).clamp(0.0, 1.0);
        let h = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        [0.0, -10.0 + 20.0 * h]
    };
    for end_s in [10.0, 36_000.0, 86_400.0, 2.0e9] {
        let p = peer(&[(0.0, -25.0, 0.0), (7.5, 50.0, 0.0), (end_s, 50.0, 0.0)]);
        let a = closest_approach(own, 0.0, 5.0, &p);
        assert!(a.distance_m < 1e-9, "last pose at {end_s} s: {a:?}");
        assert!((a.time_s - 2.5).abs() < 1e-9, "{a:?}");
    }
    // After the own plan, the peer's pose intervals are exact: it comes back
    // along y = 1 and passes the own UAV, hovering at (0, 10), 9 m off at
    // t = 100 s.
    let p = peer(&[
        (0.0, 50.0, 1.0),
        (99.0, 50.0, 1.0),
        (101.0, -50.0, 1.0),
        (86_400.0, -50.0, 1.0),
    ]);
    let a = closest_approach(own, 0.0, 5.0, &p);
    assert!((a.distance_m - 9.0).abs() < 1e-9, "{a:?}");
    assert!((a.time_s - 100.0).abs() < 1e-9, "{a:?}");
}

/// Test idea: a stop for separation is a new plan, and the silence before a
/// round far ahead was counted from the latest plan, so a stop shortened it
/// (the trajectory node then refused a round its follower believed, and the
/// follower's target was lost). It now counts from the last target's plan.
#[test]
fn a_separation_stop_does_not_shorten_the_silence_before_a_far_round() {
    use formation_keeping::nodes::follower::rounds_believed_ahead;
    use formation_keeping::nodes::tracker::ANSWER_SLACK_S;
    let mut t = guarded(1, SeparationPolicy::Hold);
    // A slow flight across x, planned at 0.1 s.
    t.on_target(&target(1, 1, (-20.0, 0.0), (20.0, 0.0), 20_000.1), 0.1)
        .unwrap();
    // 10,000 s later, near x = 0, a path planned earlier (0 s) hovers 0.5 m off
    // the line 2 m ahead: the UAV gives way.
    let stop_s = 10_000.1;
    let hover = path_of(&[(0.0, 2.0, 0.5)], "formation", 0.0);
    let out = t.on_peer_path(2, &hover, stop_s).unwrap();
    assert!(matches!(out, PeerOutcome::Stopping(_)), "{out:?}");
    // The round the follower believes after that silence is taken.
    let far = 1 + rounds_believed_ahead(stop_s - 0.1 - 1.0 + ANSWER_SLACK_S);
    assert!(
        far > 1 + rounds_believed_ahead(ANSWER_SLACK_S),
        "the test tells the two counts apart"
    );
    // FY02 has moved off since.
    let away = path_of(&[(0.0, 100.0, 100.0)], "formation", stop_s);
    t.on_peer_path(2, &away, stop_s).unwrap();
    t.on_target(
        &target(1, far, (0.0, 0.0), (0.0, -10.0), stop_s + 10.0),
        stop_s,
    )
    .unwrap();
    assert_eq!(t.round(), Some(far));
}

/// Test idea: the separation check knew only the members that publish a
/// planned path, and the anchors (FY00 at the centre, FY01 the reference)
/// never fly, so publish none: a plan straight through FY00 was flown. A
/// trajectory node now keeps clear of the anchors at their slots, until a
/// path of theirs replaces that.
#[test]
fn a_plan_through_an_anchor_is_refused() {
    use formation_keeping::nodes::trajectory_node::cluster_peers;
    use formation_keeping::params::{read_params_yaml, ParamMap, ParamValue};
    let mut map = ParamMap::new();
    read_params_yaml(
        formation_keeping::config::TABLE_A1_YAML,
        "table_a1",
        "/trajectory_node",
        &mut map,
    )
    .unwrap();
    map.insert("uav_id".into(), ParamValue::Integer(3));
    let (peers, anchors) = cluster_peers(&map, 3).unwrap();
    assert_eq!(peers, [0, 1, 2, 4, 5, 6, 7, 8, 9]);
    let at: Vec<(u16, [f64; 2])> = anchors
        .iter()
        .map(|a| (a.uav_id, a.position_at(1e9)))
        .collect();
    assert_eq!(at.len(), 2);
    assert_eq!(at[0], (0, [0.0, 0.0]));
    assert_eq!(at[1].0, 1);
    assert!(
        (at[1].1[0] - 100.0).abs() < 1e-9 && at[1].1[1].abs() < 1e-9,
        "{at:?}"
    );
    let mut t = guarded(3, SeparationPolicy::Hold);
    for a in anchors {
        t = t.with_peer(a);
    }
    let r = t.on_target(&target(3, 1, (-10.0, 1.0), (10.0, 1.0), 10.0), 0.0);
    assert!(
        matches!(r, Err(TrackerError::SeparationConflict { peer: 0, .. })),
        "{r:?}"
    );
    // A path FY00 publishes (it flies after all) replaces its slot.
    let away = path_of(&[(0.0, 50.0, 50.0)], "formation", 0.0);
    t.on_peer_path(0, &away, 0.0).unwrap();
    t.on_target(&target(3, 1, (-10.0, 1.0), (10.0, 1.0), 10.0), 0.0)
        .unwrap();
}

/// Test idea: of two conflicting plans the later gave way, but its stop can
/// still be in the earlier one's way: B, hovering on A's line, plans just
/// after A and brakes almost where it was; A, the earlier, only flagged the
/// conflict and flew on through B at rest, and B, holding, did nothing more.
/// A plan that conflicts with where a peer rests after its path (stopped or
/// hovering: nothing left to give way with) gives way too.
#[test]
fn the_earlier_plan_stops_too_when_the_later_ones_stop_is_in_its_way() {
    let mut a = guarded(2, SeparationPolicy::Hold);
    let mut b = guarded(3, SeparationPolicy::Hold);
    a.on_target(&target(2, 1, (0.0, -20.0), (0.0, 30.0), 10.0), 0.0)
        .unwrap();
    b.on_target(&target(3, 1, (0.0, 0.0), (0.0, 20.0), 5.05), 0.05)
        .unwrap();
    let path_a = a.path(10.0, Time::from_secs_f64(0.0).unwrap()).unwrap();
    let out_b = b.on_peer_path(2, &path_a, 0.1).unwrap();
    assert!(
        matches!(out_b, PeerOutcome::Stopping(_)),
        "B gives way: {out_b:?}"
    );
    let rest_b = b.setpoint(3.0, Time::default()).unwrap();
    assert!(
        rest_b.position.y.abs() < 1.0,
        "B rests on A's line: {rest_b:?}"
    );
    // B's braking path, stamped when it stopped, reaches A.
    let braking = b.path(10.0, Time::from_secs_f64(0.1).unwrap()).unwrap();
    let out_a = a.on_peer_path(3, &braking, 0.2).unwrap();
    assert!(
        matches!(out_a, PeerOutcome::Stopping(x) if x.peer == 3),
        "A stops short of B at rest: {out_a:?}"
    );
    let rest_a = a.setpoint(5.0, Time::default()).unwrap();
    let gap_m = (rest_b.position.y - rest_a.position.y).abs();
    assert!(gap_m > 5.0, "{gap_m} m between them at rest");
}

proptest! {
    /// Test idea: the check's own property test could not fail (the closest
    /// approach was compared with the distance at the start, where the
    /// search starts), and its peer poses all came after the own flight.
    /// Here the peer moves during it: the closest approach found is the
    /// distance at the time it names, and no instant sampled densely over
    /// the whole span comes closer.
    #[test]
    fn no_instant_comes_closer_than_the_closest_approach_found(
        poses in prop::collection::vec((0f64..30.0, -200f64..200.0, -200f64..200.0), 1..12),
        own_x in -200f64..200.0,
    ) {
        let mut sorted = poses.clone();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        sorted.dedup_by(|a, b| a.0 <= b.0 + 1e-6);
        let p = PeerPath::from_path(4, &path_of(&sorted, "formation", 0.0), "formation", |_, p| p).unwrap();
        // The own UAV flies in a straight line to the origin from 1 s to 20 s.
        let own = |s: f64| [own_x * (1.0 - (s - 1.0) / 19.0).clamp(0.0, 1.0), 0.0];
        let a = closest_approach(own, 1.0, 20.0, &p);
        let distance_at = |t: f64| {
            let (o, q) = (own(t), p.position_at(t));
            (o[0] - q[0]).hypot(o[1] - q[1])
        };
        let tol = 1e-9 * 1e3;
        prop_assert!((distance_at(a.time_s) - a.distance_m).abs() < tol, "{a:?}");
        let end = p.end_s().max(20.0) + 1.0;
        let n = 20_000;
        for k in 0..=n {
            let t = 1.0 + (end - 1.0) * k as f64 / n as f64;
            prop_assert!(a.distance_m <= distance_at(t) + tol, "{} m at {t} s, found {a:?}", distance_at(t));
        }
    }
}

/// Test idea: a plan was refused when it came within the minimum anywhere,
/// its start too, so a UAV already too close to a peer (both stopped, or
/// started so) had every plan refused, one moving it away too, for good. A
/// plan now conflicts only where it comes closer than it starts.
#[test]
fn a_uav_too_close_already_may_move_away_but_not_closer() {
    let mut t = guarded(3, SeparationPolicy::Hold).with_peer(PeerPath::stationary(0, [0.0, 0.0]));
    // 1 m from FY00 (the minimum is 5 m), moving off along x.
    t.on_target(&target(3, 1, (1.0, 0.0), (10.0, 0.0), 10.0), 0.0)
        .unwrap();
    let rest = t.setpoint(10.0, Time::default()).unwrap();
    assert_eq!(rest.status, TrajectorySetpoint::STATUS_ON_TIME);
    // From 10 m, back towards it: refused.
    let r = t.on_target(&target(3, 2, (10.0, 0.0), (3.0, 0.0), 20.0), 10.0);
    assert!(
        matches!(r, Err(TrackerError::SeparationConflict { peer: 0, .. })),
        "{r:?}"
    );
    // From 1 m, past it to the other side (closer on the way): refused.
    let mut u = guarded(3, SeparationPolicy::Hold).with_peer(PeerPath::stationary(0, [0.0, 0.0]));
    let r = u.on_target(&target(3, 1, (1.0, 0.0), (-10.0, 0.0), 10.0), 0.0);
    assert!(
        matches!(r, Err(TrackerError::SeparationConflict { peer: 0, .. })),
        "{r:?}"
    );
}

/// Test idea: a plan conflicted only where it came closer than it started,
/// so two UAVs 1 m apart (the minimum 5 m) that opened to 10 m and came back
/// to 2 m passed. A plan now conflicts where it comes inside the minimum
/// closer than the farthest the two have been before.
#[test]
fn opening_the_distance_and_coming_back_inside_the_minimum_conflicts() {
    let mut t = guarded(3, SeparationPolicy::Hold);
    // FY02 leaves from 1 m off, to 10 m, and comes back to 2 m.
    let back = path_of(
        &[(0.0, 1.0, 0.0), (2.0, 10.0, 0.0), (4.0, 2.0, 0.0)],
        "formation",
        0.0,
    );
    t.on_peer_path(2, &back, 0.0).unwrap();
    // FY03 holds at the origin.
    let r = t.on_target(&target(3, 1, (0.0, 0.0), (0.0, 0.0), 6.0), 0.0);
    assert!(
        matches!(r, Err(TrackerError::SeparationConflict { peer: 2, distance_m, .. }) if (distance_m - 2.0).abs() < 1e-9),
        "{r:?}"
    );
    // Leaving for good is no conflict.
    let away = path_of(&[(0.0, 1.0, 0.0), (2.0, 10.0, 0.0)], "formation", 0.0);
    t.on_peer_path(2, &away, 0.0).unwrap();
    t.on_target(&target(3, 1, (0.0, 0.0), (0.0, 0.0), 6.0), 0.0)
        .unwrap();
}
