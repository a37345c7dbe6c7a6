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

/// A plan of hours is drawn more coarsely than 10 Hz: at most the poses a
/// peer's separation check takes (more would be refused, and the check of
/// this UAV dropped), and still from the start to the arrival.
#[test]
fn the_path_of_a_long_plan_stays_within_what_peers_take() {
    use formation_keeping::separation::MAX_PATH_POSES;
    let mut t = Tracker::new(3, "formation");
    for (round, arrival_s, poses) in [(1, 5_100.0, None), (2, 100_100.0, Some(MAX_PATH_POSES))] {
        t.on_target(&target(round, (0.0, 0.0), (3.0, -4.0), arrival_s), 100.0)
            .unwrap();
        let path = t.path(10.0, Time::default()).unwrap();
        match poses {
            // Under the bound: 10 Hz, and the arrival appended.
            None => assert_eq!(path.poses.len(), 50_001),
            Some(max) => assert!(
                (max - 3..=max).contains(&path.poses.len()),
                "{} poses",
                path.poses.len()
            ),
        }
        let (first, last) = (&path.poses[0], &path.poses[path.poses.len() - 1]);
        assert!((first.header.stamp.as_secs_f64() - 100.0).abs() < 1e-6);
        assert!((last.header.stamp.as_secs_f64() - arrival_s).abs() < 1e-6);
        assert!((last.pose.position.x - 3.0).abs() < 1e-6);
    }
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

#[test]
fn world_setpoints_are_the_formation_setpoints_carried_by_the_travel() {
    use formation_keeping::frames::WorldFrame;
    let world = WorldFrame {
        origin_m: [1000.0, -500.0, 30.0],
        yaw_rad: 30f64.to_radians(),
        velocity_mps: [5.0, 2.0, 0.5],
        epoch_s: 100.0,
    };
    let mut f = Tracker::new(3, "formation");
    let mut w = Tracker::in_world(3, world);
    let goal = target(1, (0.0, 0.0), (3.0, -4.0), 110.0);
    f.on_target(&goal, 100.0).unwrap();
    w.on_target(&goal, 100.0).unwrap();
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    for t in [100.0, 103.7, 110.0] {
        let a = f.setpoint(t, Time::from_secs_f64(t).unwrap()).unwrap();
        let b = w.setpoint(t, Time::from_secs_f64(t).unwrap()).unwrap();
        assert_eq!(b.header.frame_id, "world");
        let dt = t - 100.0;
        let px = 1000.0 + 5.0 * dt + c * a.position.x - s * a.position.y;
        let py = -500.0 + 2.0 * dt + s * a.position.x + c * a.position.y;
        assert!((b.position.x - px).abs() < 1e-9 && (b.position.y - py).abs() < 1e-9);
        assert!((b.position.z - (30.0 + 0.5 * dt)).abs() < 1e-12);
        let vx = 5.0 + c * a.velocity.x - s * a.velocity.y;
        let vy = 2.0 + s * a.velocity.x + c * a.velocity.y;
        assert!((b.velocity.x - vx).abs() < 1e-12 && (b.velocity.y - vy).abs() < 1e-12);
        assert!(
            (b.velocity.z - 0.5).abs() < 1e-12,
            "the travel is in the velocity"
        );
        let ax = c * a.acceleration.x - s * a.acceleration.y;
        assert!((b.acceleration.x - ax).abs() < 1e-12);
        let jy = s * a.jerk.x + c * a.jerk.y;
        assert!((b.jerk.y - jy).abs() < 1e-12);
        // And back: the fake formation takes world setpoints into its frame.
        let back = world.position_to_formation(t, [b.position.x, b.position.y, b.position.z]);
        assert!((back[0] - a.position.x).abs() < 1e-9 && (back[1] - a.position.y).abs() < 1e-9);
        assert!(back[2].abs() < 1e-9);
    }
    let path = w.path(10.0, Time::default()).unwrap();
    assert_eq!(path.header.frame_id, "world");
    let last = path.poses.last().unwrap();
    let end = world.position_to_world(110.0, [3.0, -4.0, 0.0]);
    assert!((last.pose.position.x - end[0]).abs() < 1e-9);
}

#[test]
fn world_frame_parameters_are_checked() {
    use formation_keeping::config::ParamReader;
    use formation_keeping::frames::WorldFrame;
    use formation_keeping::params::{ParamMap, ParamValue};
    let read = |pairs: &[(&str, ParamValue)]| {
        let mut m = ParamMap::new();
        for (k, v) in pairs {
            m.insert((*k).to_owned(), v.clone());
        }
        WorldFrame::from_params(&mut ParamReader::new(&m)).map_err(|e| e.to_string())
    };
    assert_eq!(read(&[]), Ok(WorldFrame::default()));
    let e = read(&[("world.origin_m", ParamValue::DoubleArray(vec![1.0, 2.0]))]).unwrap_err();
    assert!(
        e.contains("world.origin_m") && e.contains("three numbers"),
        "{e}"
    );
    let e = read(&[(
        "world.velocity_mps",
        ParamValue::DoubleArray(vec![1.0, 0.0, 0.0]),
    )])
    .unwrap_err();
    assert!(
        e.contains("world.epoch_s"),
        "a travelling formation needs an epoch: {e}"
    );
    let e = read(&[("world.yaw_deg", ParamValue::Double(f64::NAN))]).unwrap_err();
    assert!(e.contains("world.yaw_deg"), "{e}");
    // An origin so far off that positions added to it lose their metres
    // (1e300 + x - 1e300 = 0) is refused; Earth-centred ones are taken.
    let e = read(&[(
        "world.origin_m",
        ParamValue::DoubleArray(vec![1e300, 0.0, 0.0]),
    )])
    .unwrap_err();
    assert!(e.contains("world.origin_m") && e.contains("1e300"), "{e}");
    read(&[(
        "world.origin_m",
        ParamValue::DoubleArray(vec![-2.7e6, 4.3e6, 3.8e6]),
    )])
    .unwrap();
    // Travelling at 1000 m/s since an epoch in 1970: 1.7e12 m off now.
    let old = read(&[
        (
            "world.velocity_mps",
            ParamValue::DoubleArray(vec![1000.0, 0.0, 0.0]),
        ),
        ("world.epoch_s", ParamValue::Double(1.0)),
    ])
    .unwrap();
    let e = old.check_at(1.7e9).unwrap_err().to_string();
    assert!(e.contains("world.epoch_s") && e.contains("e12 m"), "{e}");
    assert!(old.check_at(1.0 + 9e4).is_ok(), "9e7 m after 90,000 s");
    let ok = read(&[
        (
            "world.velocity_mps",
            ParamValue::DoubleArray(vec![1.0, 0.0, 0.0]),
        ),
        ("world.epoch_s", ParamValue::Double(1.7e9)),
    ])
    .unwrap();
    assert_eq!(ok.velocity_mps, [1.0, 0.0, 0.0]);
}

fn limited(policy: formation_keeping::nodes::tracker::LimitPolicy) -> Tracker {
    use formation_keeping::nodes::tracker::SetpointLimits;
    use formation_keeping::trajectory::Limits;
    Tracker::new(3, "formation").with_limits(SetpointLimits {
        limits: Limits {
            max_speed_mps: 2.0,
            max_acceleration_mps2: 1.0,
        },
        policy,
        max_stretch: 4.0,
    })
}

#[test]
fn a_target_beyond_the_limits_is_stretched_to_the_earliest_arrival_within_them() {
    use formation_keeping::nodes::tracker::LimitPolicy;
    use formation_keeping::wire::TrajectorySetpoint;
    // 10 m in 3 s, rest to rest: a quintic peaks at 1.875 d/T = 6.25 m/s and
    // 5.77 d/T^2 = 6.4 m/s^2. Within 2 m/s and 1 m/s^2 it needs
    // T = max(1.875 * 10 / 2, sqrt(5.7735 * 10 / 1)) = max(9.375, 7.598) = 9.375 s
    // (at most 4 x 3 s = 12 s allowed).
    let mut t = limited(LimitPolicy::Stretch);
    t.on_target(&target(1, (0.0, 0.0), (10.0, 0.0), 103.0), 100.0)
        .unwrap();
    let arrival = t.arrival_s().unwrap();
    println!("stretched arrival {:.6} s after the start", arrival - 100.0);
    assert!((arrival - 109.375).abs() < 1e-3, "{arrival}");
    let end = t.setpoint(arrival, Time::default()).unwrap();
    assert!(
        (end.position.x - 10.0).abs() < 1e-9,
        "it still reaches the target"
    );
    assert_eq!(end.status, TrajectorySetpoint::STATUS_STRETCHED);
    let mut peak = 0.0f64;
    let mut k = 0.0;
    while k <= 9.4 {
        let s = t.setpoint(100.0 + k, Time::default()).unwrap();
        peak = peak.max(s.velocity.x.hypot(s.velocity.y));
        k += 0.001;
    }
    assert!(
        peak <= 2.0 + 1e-9 && peak > 1.99,
        "speed peaks at the limit: {peak}"
    );
    // A target within the limits is flown on time.
    let mut t = limited(LimitPolicy::Stretch);
    t.on_target(&target(1, (0.0, 0.0), (1.0, 0.0), 110.0), 100.0)
        .unwrap();
    assert_eq!(t.arrival_s(), Some(110.0));
    assert_eq!(
        t.setpoint(101.0, Time::default()).unwrap().status,
        TrajectorySetpoint::STATUS_ON_TIME
    );
}

#[test]
fn a_target_beyond_the_limits_is_refused_when_asked_or_beyond_the_largest_stretch() {
    use formation_keeping::nodes::tracker::LimitPolicy;
    let mut t = limited(LimitPolicy::Refuse);
    t.on_target(&target(1, (0.0, 0.0), (1.0, 0.0), 110.0), 100.0)
        .unwrap();
    let e = t
        .on_target(&target(2, (1.0, 0.0), (11.0, 0.0), 102.0), 101.0)
        .unwrap_err();
    assert!(
        matches!(
            e,
            TrackerError::BeyondLimits {
                quantity: "speed",
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(t.round(), Some(1), "the running plan is kept");
    // Stretching by at most 4x cannot fit 100 m in 8 s within 2 m/s.
    let mut t = limited(LimitPolicy::Stretch);
    let e = t
        .on_target(&target(1, (0.0, 0.0), (100.0, 0.0), 102.0), 100.0)
        .unwrap_err();
    assert!(e.to_string().contains("even stretched"), "{e}");
    assert!(t.round().is_none());
}

/// Test idea: an arrival 1 ms after now (a re-delivered target just before
/// its arrival) was planned: its first setpoint commanded hundreds of m/s and
/// the next, a period later, was the target itself, a 100 m jump, with the
/// status "on time". With the node's minimum (one setpoint period) it is
/// refused, and the running plan is kept; a little over one period is flown.
#[test]
fn an_arrival_sooner_than_one_setpoint_period_is_refused() {
    let mut t = Tracker::new(3, "formation").with_min_duration(0.02);
    t.on_target(&target(1, (0.0, 0.0), (3.0, -4.0), 110.0), 100.0)
        .unwrap();
    let r = t.on_target(&target(2, (0.0, 0.0), (100.0, 0.0), 100.001), 100.0);
    assert!(
        matches!(r, Err(TrackerError::ArrivalTooSoon { min_s, .. }) if min_s == 0.02),
        "{r:?}"
    );
    assert!(r.unwrap_err().to_string().contains("jump"));
    assert_eq!(t.round(), Some(1), "the running plan is kept");
    t.on_target(&target(2, (0.0, 0.0), (0.1, 0.0), 100.021), 100.0)
        .unwrap();
    assert_eq!(t.round(), Some(2));
}

/// Test idea: the latest ROS time is 2^31 s less a nanosecond; an arrival
/// there is read as a double of exactly 2^31 s, past it. The plan was taken,
/// and its path's last poses, which no `Time` can hold, were stamped with
/// the planning time, so every peer refused the path (not increasing) and
/// kept checking against the old one.
#[test]
fn an_arrival_past_the_last_ros_time_is_refused() {
    let mut t = Tracker::new(3, "formation");
    let mut last = target(1, (0.0, 0.0), (3.0, -4.0), 110.0);
    last.arrival_time = Time {
        sec: i32::MAX,
        nanosec: 999_999_999,
    };
    let r = t.on_target(&last, 1.7e9);
    assert!(
        matches!(r, Err(TrackerError::ArrivalOutOfRange { .. })),
        "{r:?}"
    );
    assert!(t.round().is_none());
    // A second earlier is flown, and its path is one peers take.
    last.arrival_time.sec -= 1;
    t.on_target(&last, 1.7e9).unwrap();
    let path = t.path(10.0, Time::default()).unwrap();
    let stamps: Vec<f64> = path
        .poses
        .iter()
        .map(|p| p.header.stamp.as_secs_f64())
        .collect();
    assert!(stamps.windows(2).all(|w| w[0] < w[1]), "increasing stamps");
}

/// Test idea: the target being flown, delivered again (after other targets
/// pushed it out of the node's filter of copies), was replanned from its
/// start: the setpoint snapped back mid-flight. It is known as the one flown.
#[test]
fn the_target_being_flown_is_not_replanned_when_it_comes_again() {
    let mut t = Tracker::new(3, "formation");
    let a = target(1, (0.0, 0.0), (3.0, -4.0), 110.0);
    t.on_target(&a, 100.0).unwrap();
    assert!(t.flies(&a));
    let mid = t.setpoint(105.0, Time::default()).unwrap();
    assert_eq!(
        t.on_target(&a, 105.0),
        Err(TrackerError::Repeated { round: 1 })
    );
    let again = t.setpoint(105.0, Time::default()).unwrap();
    assert_eq!(mid.position.x, again.position.x, "no snap back");
    // Another target of the same round is still a new plan.
    let b = target(1, (1.5, -2.0), (3.0, -3.0), 110.0);
    assert!(!t.flies(&b));
    t.on_target(&b, 105.0).unwrap();
    assert!(t.flies(&b) && !t.flies(&a));
}

/// Test idea: plans were flown on the system clock, so a step of that clock
/// (chrony's makestep, a GPS time set) moved the setpoint along the plan by
/// the step: 10 s forwards in a 10 s flight put it on the target at once. On
/// the flight clock (the system clock when the plan is made, the monotonic
/// clock from there on) the flight goes on smoothly across the step, and the
/// next plan, made on the stepped system clock, starts with the velocity the
/// UAV has.
#[test]
fn a_step_of_the_system_clock_moves_no_setpoint() {
    use formation_keeping::nodes::tracker::FlightClock;
    let mut t = Tracker::new(3, "formation");
    // Planned at system time 100 s (monotonic 0), to arrive at 110 s.
    let mut clock = FlightClock::new(100.0, 0.0);
    t.on_target(&target(1, (0.0, 0.0), (30.0, 0.0), 110.0), 100.0)
        .unwrap();
    // Monotonic 4.98 and 5.0 s: the system clock is stepped 10 s forwards
    // between the two.
    let before = t.setpoint(clock.now_s(4.98), Time::default()).unwrap();
    let system_s = 115.0;
    assert_eq!(clock.offset_s(system_s, 5.0), 10.0);
    let after = t.setpoint(clock.now_s(5.0), Time::default()).unwrap();
    let moved_m = after.position.x - before.position.x;
    assert!(
        (moved_m - 0.02 * before.velocity.x).abs() < 1e-3,
        "moved {moved_m} m in 20 ms at {} m/s",
        before.velocity.x
    );
    assert!(
        after.position.x < 20.0,
        "not at the target: {}",
        after.position.x
    );
    // The system clock would have put it there.
    let stepped = t.setpoint(system_s, Time::default()).unwrap();
    assert_eq!(stepped.position.x, 30.0);
    // The next target, on the stepped clock (arrival 120 s), is planned from
    // the state the UAV has, at flight time 105 s: mid-flight speed.
    let flown_s = clock.now_s(5.0);
    t.on_target_at(
        &target(2, (after.position.x, 0.0), (40.0, 0.0), 120.0),
        system_s,
        flown_s,
    )
    .unwrap();
    clock.anchor(system_s, 5.0);
    let next = t.setpoint(clock.now_s(5.0), Time::default()).unwrap();
    assert!(
        (next.velocity.x - after.velocity.x).abs() < 1e-9 && after.velocity.x > 1.0,
        "{} against {}",
        next.velocity.x,
        after.velocity.x
    );
    assert!((next.position.x - after.position.x).abs() < 1e-9);
    assert_eq!(clock.now_s(5.0), system_s);
}

/// Test idea: targets are taken in round order, so one target of round
/// u32::MAX made every real target after it stale, and the UAV flew no plan
/// again. A round that far ahead is believed only after the silence the
/// formation needs to number as many rounds.
#[test]
fn a_target_far_ahead_is_refused_while_targets_come() {
    use formation_keeping::nodes::follower::{rounds_believed_ahead, ROUNDS_AHEAD_BELIEVED};
    use formation_keeping::nodes::tracker::ANSWER_SLACK_S;
    let mut t = Tracker::new(3, "formation");
    t.on_target(&target(1, (0.0, 0.0), (3.0, -4.0), 110.0), 100.0)
        .unwrap();
    let r = t.on_target(&target(u32::MAX, (0.0, 0.0), (9.0, 9.0), 111.0), 101.0);
    assert!(
        matches!(r, Err(TrackerError::FarFuture { running: 1, .. })),
        "{r:?}"
    );
    t.on_target(&target(2, (0.0, 0.0), (3.0, -3.0), 112.0), 101.5)
        .unwrap();
    assert_eq!(t.round(), Some(2), "the real rounds go on");
    // 5,000 s later: as many more rounds as a follower believes after its
    // own silence, which began up to ANSWER_SLACK_S before the plan.
    let back_s = 101.5 + 5000.0;
    let limit = rounds_believed_ahead(5000.0 + ANSWER_SLACK_S);
    assert!(limit > ROUNDS_AHEAD_BELIEVED + 100_000, "{limit}");
    for round in [u32::MAX, 2 + limit + 1] {
        let r = t.on_target(&target(round, (0.0, 0.0), (1.0, 1.0), back_s + 5.0), back_s);
        assert!(
            matches!(r, Err(TrackerError::FarFuture { running: 2, limit: l, .. }) if l == limit),
            "{round}: {r:?}"
        );
    }
    // A step of the system clock is no silence: the flight's clock ran 1 s.
    let far = 2 + limit;
    let stepped_s = 101.5 + 1e9;
    let r = t.on_target_at(
        &target(far, (0.0, 0.0), (1.0, 1.0), stepped_s + 5.0),
        stepped_s,
        102.5,
    );
    assert!(matches!(r, Err(TrackerError::FarFuture { .. })), "{r:?}");
    t.on_target(&target(far, (0.0, 0.0), (1.0, 1.0), back_s + 5.0), back_s)
        .unwrap();
    assert_eq!(t.round(), Some(far), "after the silence it is believed");
}

/// Test idea: a target reaching the trajectory node late (the node started
/// mid-flight and took the follower's transient-local target, or the link
/// delayed it) was flown in whatever time was left: a 10 m move planned over
/// 5 s, with 0.1 s left, commanded about 190 m/s. A target with less than
/// half its planned flight left (its stamp to its arrival) is refused, by
/// name; one unstamped (0) cannot tell and is taken.
#[test]
fn a_target_with_most_of_its_flight_gone_is_refused() {
    use formation_keeping::nodes::tracker::MIN_TIME_LEFT_FRACTION;
    let stamped = |made_s: f64| {
        let mut t = target(1, (0.0, 0.0), (10.0, 0.0), 105.0);
        t.header.stamp = Time::from_secs_f64(made_s).unwrap();
        t
    };
    let mut t = Tracker::new(3, "formation");
    let r = t.on_target(&stamped(100.0), 104.9);
    match r {
        Err(TrackerError::TooLate {
            round: 1,
            left_s,
            planned_s,
        }) => {
            assert!((left_s - 0.1).abs() < 1e-9 && planned_s == 5.0);
        }
        other => panic!("{other:?}"),
    }
    assert!(t.round().is_none(), "nothing flown");
    // Just over half left: flown, at most twice the planned speed.
    let at_s = 105.0 - 5.0 * MIN_TIME_LEFT_FRACTION - 1e-6;
    t.on_target(&stamped(100.0), at_s).unwrap();
    assert_eq!(t.round(), Some(1));
    let mid = t.setpoint(0.5 * (at_s + 105.0), Time::default()).unwrap();
    let planned_peak_mps = 1.875 * 10.0 / 5.0;
    assert!(mid.velocity.x <= 2.0 * planned_peak_mps + 1e-6, "{mid:?}");
    // A short flight keeps LATE_BUDGET_S of margin, not half of itself:
    // 0.8 s planned, 0.3 s left (0.5 s late, a slow link or clocks apart).
    let mut short = Tracker::new(3, "formation");
    let mut quick = target(1, (0.0, 0.0), (1.0, 0.0), 100.8);
    quick.header.stamp = Time::from_secs_f64(100.0).unwrap();
    short.on_target(&quick, 100.5).unwrap();
    // But not down to nothing: 21 ms left of 0.8 s is refused however short.
    let mut late = Tracker::new(3, "formation");
    let r = late.on_target(&quick, 100.779);
    assert!(matches!(r, Err(TrackerError::TooLate { .. })), "{r:?}");
    // Unstamped: the planned flight is not known.
    let mut u = Tracker::new(3, "formation");
    u.on_target(&target(1, (0.0, 0.0), (10.0, 0.0), 105.0), 104.9)
        .unwrap();
}

/// Test idea: a target only had to be finite, so one at x = 1e40 m was
/// planned and flown, and PX4's f32 setpoints read infinity. Points beyond
/// MAX_POSITION_M of the formation's centre, where no estimator puts a UAV,
/// are refused by name.
#[test]
fn a_target_beyond_any_formation_is_refused() {
    use formation_keeping::cooperative::MAX_POSITION_M;
    let mut t = Tracker::new(3, "formation");
    for (start, to, field) in [
        ((0.0, 0.0), (1e40, 0.0), "target"),
        ((0.0, -2.0 * MAX_POSITION_M), (0.0, 0.0), "start"),
    ] {
        let r = t.on_target(&target(1, start, to, 110.0), 100.0);
        assert!(
            matches!(r, Err(TrackerError::TooFar { field: f, .. }) if f == field),
            "{r:?}"
        );
    }
    assert!(t.round().is_none());
    t.on_target(&target(1, (0.0, 0.0), (MAX_POSITION_M, 0.0), 110.0), 100.0)
        .unwrap();
}

/// Test idea: a new plan started at the target's start (the fix) whatever
/// the UAV had flown since the fix was made, so a target that came in
/// flight (a stretched flight, a follower answering again) sent the
/// setpoint back by the distance flown, its velocity kept. The plan now
/// starts where the UAV believes it is: the fix moved by what the running
/// plan flew since the target's stamp.
#[test]
fn a_target_made_in_flight_moves_no_setpoint() {
    let mut t = Tracker::new(3, "formation");
    t.on_target(&target(1, (0.0, 0.0), (10.0, 0.0), 110.0), 100.0)
        .unwrap();
    let at_fix = t.setpoint(104.0, Time::default()).unwrap();
    // The fix of round 2 is exact, made at 104 s, taken at 106 s.
    let mut next = target(2, (at_fix.position.x, 0.0), (20.0, 5.0), 114.0);
    next.header.stamp = Time::from_secs_f64(104.0).unwrap();
    let before = t.setpoint(106.0, Time::default()).unwrap();
    t.on_target(&next, 106.0).unwrap();
    let after = t.setpoint(106.0, Time::default()).unwrap();
    assert!(before.position.x - at_fix.position.x > 1.0, "it flew on");
    for (b, a) in [
        (before.position.x, after.position.x),
        (before.position.y, after.position.y),
        (before.velocity.x, after.velocity.x),
    ] {
        assert!((a - b).abs() < 1e-9, "{b} then {a}");
    }
    let end = t.setpoint(114.0, Time::default()).unwrap();
    assert!((end.position.x - 20.0).abs() < 1e-9 && (end.position.y - 5.0).abs() < 1e-9);
}

/// Test idea: the in-flight start moves by what the running plan flew since
/// the target's stamp, which is on the system clock while the running plan
/// is on the flight clock: after a step of the system clock the stamp must
/// be taken back onto the flight clock, or the start moves by the wrong
/// stretch of the plan. A 1000 s step between two targets moves no
/// setpoint; a stamp ahead of now (clocks apart) moves the start by nothing
/// more than now.
#[test]
fn a_target_made_in_flight_after_a_clock_step_moves_no_setpoint() {
    let mut t = Tracker::new(3, "formation");
    t.on_target_at(&target(1, (0.0, 0.0), (10.0, 0.0), 110.0), 100.0, 100.0)
        .unwrap();
    let before = t.setpoint(106.0, Time::default()).unwrap();
    let at_fix = t.setpoint(104.0, Time::default()).unwrap();
    // The system clock stepped 1000 s ahead; the target was made 2 s ago.
    let mut next = target(2, (at_fix.position.x, 0.0), (20.0, 0.0), 1114.0);
    next.header.stamp = Time::from_secs_f64(1104.0).unwrap();
    t.on_target_at(&next, 1106.0, 106.0).unwrap();
    // The trajectory node anchors its flight clock to the system clock here.
    let after = t.setpoint(1106.0, Time::default()).unwrap();
    assert!(
        (after.position.x - before.position.x).abs() < 1e-9,
        "{before:?} then {after:?}"
    );
    // Stamped ahead of now (the follower's clock ahead): as if made now.
    let mut u = Tracker::new(3, "formation");
    u.on_target(&target(1, (0.0, 0.0), (10.0, 0.0), 110.0), 100.0)
        .unwrap();
    let now = u.setpoint(106.0, Time::default()).unwrap();
    let mut ahead = target(2, (now.position.x, 0.0), (20.0, 0.0), 114.0);
    ahead.header.stamp = Time::from_secs_f64(106.5).unwrap();
    u.on_target(&ahead, 106.0).unwrap();
    let then = u.setpoint(106.0, Time::default()).unwrap();
    assert!(
        (then.position.x - now.position.x).abs() < 1e-9,
        "{now:?} then {then:?}"
    );
}
