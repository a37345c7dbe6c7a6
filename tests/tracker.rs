//! The trajectory node's logic: targets become plans that arrive at the
//! predefined time, and a new target mid-flight never makes the setpoints jump.

use formation_keeping::nodes::tracker::{Tracker, TrackerError};
use formation_keeping::wire::{EndpointTarget, Point, Time};

fn target(round: u32, start: (f64, f64), to: (f64, f64), arrival_s: f64) -> EndpointTarget {
    EndpointTarget {
        uav_id: 3,
        round,
        start: Point::new(start.0, start.1, 0.0),
        target: Point::new(to.0, to.1, 0.0),
        arrival_time: Time::from_secs_f64(arrival_s).unwrap(),
        samples: 1,
        ..EndpointTarget::default()
    }
}

#[test]
fn a_target_is_reached_at_its_arrival_time_at_rest() {
    let mut t = Tracker::new(3, "formation");
    assert!(
        t.setpoint(0.0, Time::default()).is_none(),
        "no plan, no setpoint"
    );
    t.on_target(&target(1, (0.0, 0.0), (3.0, -4.0), 110.0), 100.0)
        .unwrap();
    let start = t.setpoint(100.0, Time::default()).unwrap();
    assert!((start.position.x).abs() < 1e-12 && (start.velocity.x).abs() < 1e-12);
    let end = t.setpoint(110.0, Time::default()).unwrap();
    assert!((end.position.x - 3.0).abs() < 1e-9 && (end.position.y + 4.0).abs() < 1e-9);
    assert!(end.velocity.x.abs() < 1e-9 && end.acceleration.y.abs() < 1e-9);
    assert_eq!(end.round, 1);
    let path = t.path(10.0, Time::default()).unwrap();
    assert_eq!(path.poses.len(), 101);
    assert_eq!(path.header.frame_id, "formation");
}

#[test]
fn retargeting_mid_flight_keeps_velocity_and_acceleration() {
    let mut t = Tracker::new(3, "formation");
    t.on_target(&target(1, (0.0, 0.0), (10.0, 0.0), 10.0), 0.0)
        .unwrap();
    let before = t.setpoint(4.0, Time::default()).unwrap();
    // The new target's start is the latest fix: here where the plan says it is.
    t.on_target(
        &target(2, (before.position.x, before.position.y), (12.0, 5.0), 12.0),
        4.0,
    )
    .unwrap();
    let after = t.setpoint(4.0, Time::default()).unwrap();
    for (a, b) in [
        (before.velocity.x, after.velocity.x),
        (before.velocity.y, after.velocity.y),
        (before.acceleration.x, after.acceleration.x),
        (before.acceleration.y, after.acceleration.y),
    ] {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    assert_eq!(t.round(), Some(2));
}

#[test]
fn bad_targets_are_refused_and_the_running_plan_kept() {
    let mut t = Tracker::new(3, "formation");
    t.on_target(&target(5, (0.0, 0.0), (1.0, 1.0), 10.0), 0.0)
        .unwrap();
    let mut other = target(6, (0.0, 0.0), (1.0, 1.0), 10.0);
    other.uav_id = 4;
    assert!(matches!(
        t.on_target(&other, 1.0),
        Err(TrackerError::WrongUav { .. })
    ));
    assert!(matches!(
        t.on_target(&target(4, (0.0, 0.0), (1.0, 1.0), 10.0), 1.0),
        Err(TrackerError::StaleRound { .. })
    ));
    assert!(matches!(
        t.on_target(&target(6, (0.0, 0.0), (1.0, 1.0), 0.5), 1.0),
        Err(TrackerError::ArrivalInThePast { .. })
    ));
    assert!(matches!(
        t.on_target(&target(6, (f64::NAN, 0.0), (1.0, 1.0), 10.0), 1.0),
        Err(TrackerError::NonFinite { .. })
    ));
    assert_eq!(t.round(), Some(5));
}
