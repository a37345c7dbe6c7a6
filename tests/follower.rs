//! The follower's logic: bearings of a round become a fix with its status, and
//! a good fix becomes an endpoint target; bad or early messages are answered
//! with a reason, never a panic.

use formation_keeping::geometry::{table_a1_positions_m, Cluster};
use formation_keeping::nodes::follower::{Follower, FollowerError, FollowerSettings};
use formation_keeping::wire::{
    Bearing, BearingMeasurement, LeaderAssignment, ListenPlan, Point, PositionFix, Time,
};

fn settings() -> FollowerSettings {
    FollowerSettings {
        uav_id: 3,
        trajectory_duration_s: 5.0,
        k1: 0.5,
        k2: 1.0,
        constraint_probability: 0.9,
        samples: 200,
        seed: 1,
        // These tests are of the own-fix mode; the pooled mode has its own below.
        pooled: false,
        ..FollowerSettings::new(3)
    }
}

fn assignment(round: u32) -> LeaderAssignment {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let ids = vec![0u16, 1, 2, 5];
    LeaderAssignment {
        round,
        transmitter_positions: ids
            .iter()
            .map(|&i| Point::from(c.slot(i).unwrap().position_m))
            .collect(),
        plans: vec![ListenPlan {
            receiver_id: 3,
            transmitter_ids: ids.clone(),
        }],
        transmitter_ids: ids,
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        ..LeaderAssignment::default()
    }
}

/// FY03 at its Table A1 position, heading 0.3 rad, hearing FY00, FY01, FY02, FY05
/// at their slots.
fn bearings(round: u32, noise_rad: f64) -> BearingMeasurement {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let me = table_a1_positions_m()[3];
    BearingMeasurement {
        receiver_id: 3,
        round,
        bearing_stddev: noise_rad,
        bearings: [0u16, 1, 2, 5]
            .iter()
            .map(|&id| {
                let d = c.slot(id).unwrap().position_m - me;
                let b = d.y.atan2(d.x) - 0.3;
                Bearing {
                    transmitter_id: id,
                    bearing: b.sin().atan2(b.cos()),
                }
            })
            .collect(),
        ..BearingMeasurement::default()
    }
}

/// `bearings(round, 0)` measured at `at_s`.
fn stamped(round: u32, at_s: f64) -> BearingMeasurement {
    let mut m = bearings(round, 0.0);
    m.header.stamp = Time::from_secs_f64(at_s).unwrap();
    m
}

#[test]
fn noise_free_bearings_give_the_true_fix_and_the_slot_as_target() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut f = Follower::new(settings(), &c).unwrap();
    assert!(f.on_assignment(assignment(1), 100.0).unwrap().is_none());
    let out = f.on_bearings(bearings(1, 0.0), 100.0).unwrap().unwrap();
    let truth = table_a1_positions_m()[3];
    assert_eq!(
        out.fix.status,
        PositionFix::STATUS_OK,
        "{}",
        out.fix.message
    );
    assert!(
        (out.fix.position.x - truth.x).abs() < 1e-9 && (out.fix.position.y - truth.y).abs() < 1e-9
    );
    assert!((out.fix.heading - 0.3).abs() < 1e-9);
    let target = out.target.expect("a good fix gives a target");
    let slot = c.slot(3).unwrap().position_m;
    assert!((target.target.x - slot.x).abs() < 1e-9 && (target.target.y - slot.y).abs() < 1e-9);
    assert!(
        (target.arrival_time.as_secs_f64() - 105.0).abs() < 1e-6,
        "arrives at the predefined time"
    );
    assert!(
        (f.believed_m() - slot).norm() < 1e-9,
        "it believes it will be at its target"
    );
}

/// Test idea: a UAV cut off for some rounds gets them resent in order when it
/// rejoins. It answers the first (it has not moved since, so those bearings
/// still show where it is) and flies that target; the later missed rounds'
/// bearings were measured before that move, so answering them would be a
/// second move counted from the same start (the other followers add every
/// target's displacement): they are dropped with the reason. A round measured
/// after the move is answered again, and unstamped bearings are never judged.
#[test]
fn rounds_measured_before_the_last_move_are_not_answered() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    // Late answers allowed: this is the other rule.
    let mut f = Follower::new(
        FollowerSettings {
            max_answer_delay_s: 100.0,
            ..settings()
        },
        &c,
    )
    .unwrap();
    // Rounds 1 and 2 were measured at 10 s and 11.5 s, delivered at 20 s.
    assert!(f.on_assignment(assignment(1), 20.0).unwrap().is_none());
    let out = f.on_bearings(stamped(1, 10.0), 20.0).unwrap().unwrap();
    assert!(out.target.is_some(), "round 1 is answered and flown");
    assert!(f.on_assignment(assignment(2), 20.01).unwrap().is_none());
    assert_eq!(
        f.on_bearings(stamped(2, 11.5), 20.02),
        Err(FollowerError::Superseded {
            round: 2,
            measured_s: 11.5,
            moved_s: 20.0
        })
    );
    // Its resend, or the same round's assignment again, is not answered either.
    assert!(f.on_assignment(assignment(2), 20.03).unwrap().is_none());
    // Round 3, measured after the move began, is answered.
    assert!(f.on_assignment(assignment(3), 21.5).unwrap().is_none());
    let out = f.on_bearings(stamped(3, 21.5), 21.5).unwrap().unwrap();
    assert_eq!((out.fix.round, out.fix.status), (3, PositionFix::STATUS_OK));
    // Unstamped bearings (stamp 0) are answered whatever the clock says.
    assert!(f.on_assignment(assignment(4), 22.0).unwrap().is_none());
    let out = f.on_bearings(bearings(4, 0.0), 22.0).unwrap().unwrap();
    assert_eq!(out.fix.round, 4);
}

/// Test idea: a round whose own bearings are older than `pool_timeout_s` +
/// `max_answer_delay_s` when it could be answered is dropped with the reason
/// (its flight would run into the rounds after it); one within the limit is
/// answered, and so are unstamped bearings.
#[test]
fn rounds_answered_too_late_are_dropped() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    // pool_timeout_s 0.25 + max_answer_delay_s 1.0: 1.25 s.
    let mut f = Follower::new(settings(), &c).unwrap();
    assert!(f.on_assignment(assignment(1), 10.0).unwrap().is_none());
    assert_eq!(
        f.on_bearings(stamped(1, 10.0), 11.5),
        Err(FollowerError::TooLate {
            round: 1,
            age_s: 1.5,
            limit_s: 1.25
        })
    );
    assert!(f.on_assignment(assignment(2), 12.0).unwrap().is_none());
    let out = f.on_bearings(stamped(2, 12.0), 13.2).unwrap().unwrap();
    assert_eq!((out.fix.round, out.fix.status), (2, PositionFix::STATUS_OK));
    let mut late = settings();
    late.max_answer_delay_s = f64::NAN;
    assert!(Follower::new(late, &c)
        .unwrap_err()
        .contains("max_answer_delay_s = NaN"));
}

#[test]
fn bearings_before_their_assignment_are_answered_when_it_arrives() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut f = Follower::new(settings(), &c).unwrap();
    assert_eq!(
        f.on_bearings(bearings(4, 0.0), 0.0),
        Err(FollowerError::NoAssignment(4))
    );
    let out = f
        .on_assignment(assignment(4), 0.0)
        .unwrap()
        .expect("the kept bearings are answered");
    assert_eq!((out.fix.round, out.fix.status), (4, PositionFix::STATUS_OK));
}

#[test]
fn bad_messages_are_refused_with_a_reason() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut f = Follower::new(settings(), &c).unwrap();
    f.on_assignment(assignment(2), 0.0).unwrap();
    let mut nan = bearings(2, 0.0);
    nan.bearings[1].bearing = f64::NAN;
    assert!(
        matches!(f.on_bearings(nan, 0.0), Err(FollowerError::Invalid(m)) if m.contains("bearing"))
    );
    let mut other = bearings(2, 0.0);
    other.receiver_id = 4;
    assert!(matches!(
        f.on_bearings(other, 0.0),
        Err(FollowerError::WrongReceiver { .. })
    ));
    f.on_bearings(bearings(2, 0.0), 0.0).unwrap();
    assert!(
        matches!(
            f.on_bearings(bearings(2, 0.0), 0.0),
            Err(FollowerError::StaleRound { .. })
        ),
        "a round is answered once"
    );
    assert!(matches!(
        f.on_assignment(assignment(1), 0.0),
        Err(FollowerError::StaleRound { .. })
    ));
    let mut broken = assignment(3);
    broken.transmitter_positions.pop();
    assert!(matches!(
        f.on_assignment(broken, 0.0),
        Err(FollowerError::Invalid(_))
    ));
    assert!(
        Follower::new(
            FollowerSettings {
                uav_id: 0,
                ..settings()
            },
            &c
        )
        .is_err(),
        "the centre needs no follower"
    );
    assert!(Follower::new(
        FollowerSettings {
            uav_id: 42,
            ..settings()
        },
        &c
    )
    .is_err());
}

#[test]
fn too_few_bearings_are_published_as_an_insufficient_fix() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut f = Follower::new(settings(), &c).unwrap();
    f.on_assignment(assignment(1), 0.0).unwrap();
    let mut two = bearings(1, 0.0);
    two.bearings.truncate(2);
    let out = f.on_bearings(two, 0.0).unwrap().unwrap();
    assert_eq!(out.fix.status, PositionFix::STATUS_INSUFFICIENT);
    assert!(!out.fix.message.is_empty());
    assert!(out.target.is_none());
}

#[test]
fn noisy_bearings_give_a_covariance_and_a_target_near_the_slot() {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut f = Follower::new(settings(), &c).unwrap();
    f.on_assignment(assignment(1), 0.0).unwrap();
    let out = f
        .on_bearings(bearings(1, 0.1f64.to_radians()), 0.0)
        .unwrap()
        .unwrap();
    assert_eq!(out.fix.status, PositionFix::STATUS_OK);
    assert!(out.fix.covariance[0] > 0.0 && out.fix.covariance[3] > 0.0);
    let t = out.target.unwrap();
    let slot = c.slot(3).unwrap().position_m;
    assert!(((t.target.x - slot.x).powi(2) + (t.target.y - slot.y).powi(2)).sqrt() < 2.0);
    assert_eq!(t.samples, 200);
}

/// Round `round` of a two-receiver cluster plan: FY03 and FY04 hear FY00, FY01,
/// FY02, FY05 at their slots.
fn pooled_assignment(round: u32) -> LeaderAssignment {
    let mut a = assignment(round);
    a.plans.push(ListenPlan {
        receiver_id: 4,
        transmitter_ids: a.transmitter_ids.clone(),
    });
    a
}

fn bearings_of(receiver: u16, round: u32) -> BearingMeasurement {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let me = table_a1_positions_m()[receiver as usize];
    let mut m = bearings(round, 0.0);
    m.receiver_id = receiver;
    for b in &mut m.bearings {
        let d = c.slot(b.transmitter_id).unwrap().position_m - me;
        b.bearing = (d.y.atan2(d.x) - 0.3)
            .sin()
            .atan2((d.y.atan2(d.x) - 0.3).cos());
    }
    m
}

/// `out` pooled the bearings of `receivers` receivers.
fn assert_pooled(out: &formation_keeping::nodes::follower::FollowerOutput, receivers: usize) {
    let wanted = format!("pooled {receivers} receivers");
    assert!(out.fix.message.contains(&wanted), "{}", out.fix.message);
}

fn pooled(timeout_s: f64) -> Follower {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let settings = FollowerSettings {
        pool_timeout_s: timeout_s,
        ..FollowerSettings::new(3)
    };
    Follower::new(settings, &c).unwrap()
}

#[test]
fn pooled_followers_wait_for_every_receiver_of_the_round() {
    let mut f = pooled(10.0);
    assert!(f.is_pooled());
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    assert_eq!(
        f.on_bearings(bearings_of(3, 1), 0.0),
        Err(FollowerError::Waiting {
            round: 1,
            missing: 1
        })
    );
    assert_eq!(f.on_tick(1.0), Ok(None), "the timeout has not passed");
    let out = f
        .on_bearings(bearings_of(4, 1), 0.1)
        .unwrap()
        .expect("answered once FY04 is in");
    assert_eq!(
        out.fix.status,
        PositionFix::STATUS_OK,
        "{}",
        out.fix.message
    );
    assert_pooled(&out, 2);
    assert!(out.target.is_some());
    // The round is answered once; its bearings again are stale.
    assert!(matches!(
        f.on_bearings(bearings_of(4, 1), 0.2),
        Err(FollowerError::StaleRound { .. })
    ));
}

#[test]
fn pooled_followers_answer_with_what_arrived_after_the_timeout() {
    let mut f = pooled(0.25);
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    assert!(f.on_bearings(bearings_of(3, 1), 10.0).is_err());
    assert_eq!(f.on_tick(10.2), Ok(None));
    let out = f.on_tick(10.3).unwrap().expect("answered after 0.25 s");
    assert_eq!(out.fix.round, 1);
    assert_pooled(&out, 1);
}

/// Test idea: a cluster held back while its members fly (flights longer than
/// several round periods) is next sent a round whose number skipped the
/// held ones, and the fake formation's or the UAVs' bearings of that round
/// can reach a follower before its assignment does. They wait for it and the
/// round is answered; before, a round more than 4 ahead was refused as too far
/// ahead and the cluster lost it.
#[test]
fn bearings_of_the_round_after_a_long_hold_wait_for_its_assignment() {
    let mut f = pooled(10.0);
    // Round 1 is assigned (its bearings lost on the way); rounds 2 to 8 were
    // held: round 9's bearings come before its assignment.
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    assert_eq!(f.on_bearings(bearings_of(4, 9), 8.0), Ok(None));
    assert_eq!(
        f.on_bearings(bearings_of(3, 9), 8.0),
        Err(FollowerError::NoAssignment(9))
    );
    let out = f
        .on_assignment(pooled_assignment(9), 8.001)
        .unwrap()
        .expect("round 9 answered");
    assert_eq!(out.fix.round, 9);
    assert_eq!(
        out.fix.status,
        PositionFix::STATUS_OK,
        "{}",
        out.fix.message
    );
    assert_pooled(&out, 2);
}

/// Test idea: bearings of a round far ahead (kept, as those of the round
/// after a long hold are) do not hold back the pool timeout of the round
/// assigned and waiting for a lost receiver: each round's timeout runs from
/// its own first bearings.
#[test]
fn a_round_ahead_does_not_hold_back_the_assigned_rounds_timeout() {
    let mut f = pooled(0.25);
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    assert!(matches!(
        f.on_bearings(bearings_of(3, 1), 10.0),
        Err(FollowerError::Waiting { round: 1, .. })
    ));
    assert_eq!(f.on_bearings(bearings_of(4, 100), 10.1), Ok(None));
    assert_eq!(f.on_tick(10.2), Ok(None));
    let out = f
        .on_tick(10.3)
        .unwrap()
        .expect("answered 0.25 s after its bearings");
    assert_eq!(out.fix.round, 1);
    assert_pooled(&out, 1);
}

/// Test idea: memory stays bounded whatever rounds a peer sends: of the rounds
/// ahead believed (what one held flight can skip), only the nearest 5 are
/// kept. A round further than all of them is refused while they are there, a
/// nearer one takes the farthest's place, and a round beyond what a hold can
/// skip is refused as too far ahead.
#[test]
fn of_the_rounds_ahead_only_the_nearest_are_kept() {
    use formation_keeping::nodes::follower::{
        MAX_ANSWER_DELAY_S, MAX_POOL_TIMEOUT_S, MAX_TRAJECTORY_DURATION_S, ROUNDS_AHEAD_BELIEVED,
        ROUNDS_AHEAD_KEPT,
    };
    use formation_keeping::nodes::leader_node::MIN_ROUND_PERIOD_S;
    // What one held flight can skip, from the round's bearings to the last
    // target the leader takes.
    let held_s = MAX_TRAJECTORY_DURATION_S + MAX_POOL_TIMEOUT_S + MAX_ANSWER_DELAY_S;
    assert!(f64::from(ROUNDS_AHEAD_BELIEVED) >= held_s / MIN_ROUND_PERIOD_S + 1.0);
    assert_eq!(ROUNDS_AHEAD_KEPT, 4);
    let mut f = pooled(10.0);
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    for round in [10, 20, 30, 40, 50] {
        assert_eq!(f.on_bearings(bearings_of(4, round), 0.0), Ok(None));
    }
    let refused = f.on_bearings(bearings_of(4, 60), 0.0);
    assert_eq!(
        refused,
        Err(FollowerError::NoRoom {
            current: 1,
            got: 60,
            nearest: 10,
            farthest: 50
        })
    );
    println!("{}", refused.unwrap_err());
    // Round 5 is nearer: round 50 goes.
    assert_eq!(f.on_bearings(bearings_of(4, 5), 0.0), Ok(None));
    assert!(matches!(
        f.on_bearings(bearings_of(4, 50), 0.0),
        Err(FollowerError::NoRoom {
            nearest: 5,
            farthest: 40,
            ..
        })
    ));
    // Round 40 is still there: its second copy is one.
    assert!(matches!(
        f.on_bearings(bearings_of(4, 40), 0.0),
        Err(FollowerError::Duplicate { uav: 4, round: 40 })
    ));
    let far = 1 + ROUNDS_AHEAD_BELIEVED;
    assert!(matches!(
        f.on_bearings(bearings_of(4, far), 0.0),
        Err(FollowerError::NoRoom { .. })
    ));
    assert_eq!(
        f.on_bearings(bearings_of(4, far + 1), 0.0),
        Err(FollowerError::FarFuture {
            current: 1,
            got: far + 1,
            limit: ROUNDS_AHEAD_BELIEVED
        })
    );
    // The kept round 5 is answered when it is assigned.
    assert_eq!(f.on_assignment(pooled_assignment(5), 1.0), Ok(None));
    let out = f
        .on_bearings(bearings_of(3, 5), 1.0)
        .unwrap()
        .expect("round 5");
    assert_pooled(&out, 2);
}

#[test]
fn pooled_followers_refuse_what_does_not_belong_to_the_cluster() {
    let mut f = pooled(10.0);
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    let mut stranger = bearings_of(4, 1);
    stranger.receiver_id = 42;
    assert_eq!(
        f.on_bearings(stranger, 0.0),
        Err(FollowerError::UnknownUav(42))
    );
    let mut bad_tx = bearings_of(4, 1);
    bad_tx.bearings[0].transmitter_id = 77;
    assert_eq!(
        f.on_bearings(bad_tx, 0.0),
        Err(FollowerError::UnknownUav(77))
    );
    assert!(matches!(
        f.on_bearings(bearings_of(4, 1_000_000), 0.0),
        Err(FollowerError::FarFuture { .. })
    ));
    assert_eq!(f.on_bearings(bearings_of(4, 1), 0.0), Ok(None));
    assert!(matches!(
        f.on_bearings(bearings_of(4, 1), 0.0),
        Err(FollowerError::Duplicate { uav: 4, round: 1 })
    ));
    let mut t = formation_keeping::wire::EndpointTarget {
        uav_id: 1,
        round: 1,
        samples: 1,
        ..Default::default()
    };
    let r = f.on_target(&t);
    assert!(
        matches!(&r, Err(FollowerError::Estimator(m)) if m.contains("anchor")),
        "the reference never moves: {r:?}"
    );
    t.uav_id = 4;
    t.round = 9_000_000;
    assert!(matches!(
        f.on_target(&t),
        Err(FollowerError::FarFuture { .. })
    ));
    t.round = 1;
    t.target.x = f64::NAN;
    assert!(matches!(f.on_target(&t), Err(FollowerError::Invalid(_))));
}

#[test]
fn a_restarted_follower_takes_earlier_rounds_targets_as_history() {
    let mut f = pooled(10.0);
    let moved = |uav: u16, round: u32| formation_keeping::wire::EndpointTarget {
        uav_id: uav,
        round,
        samples: 1,
        target: Point::new(5.0, 0.0, 0.0),
        ..Default::default()
    };
    // Transient-local targets of a running formation, before any assignment:
    // history, neither applied nor refused (not even as far ahead).
    assert_eq!(f.on_target(&moved(4, 41)), Ok(()));
    f.on_assignment(pooled_assignment(42), 0.0).unwrap();
    assert_eq!(f.on_target(&moved(5, 41)), Ok(()));
    // The assigned round pools the UAVs where the estimator believes them (at
    // their slots), untouched by the history: the noise-free round is exact.
    assert!(f.on_bearings(bearings_of(3, 42), 0.0).is_err());
    let out = f.on_bearings(bearings_of(4, 42), 0.0).unwrap().unwrap();
    assert_eq!(
        out.fix.status,
        PositionFix::STATUS_OK,
        "{}",
        out.fix.message
    );
    // Moves of the rounds it pools are taken.
    assert_eq!(f.on_target(&moved(4, 42)), Ok(()));
}

/// As `bearings_of`, with the receiver `moved_m` away from its Table A1 position.
fn bearings_moved(receiver: u16, round: u32, moved_m: (f64, f64)) -> BearingMeasurement {
    let me =
        table_a1_positions_m()[receiver as usize] + nalgebra::Vector2::new(moved_m.0, moved_m.1);
    bearings_at(receiver, round, me)
}

/// As `bearings_of`, with the receiver at `me`.
fn bearings_at(receiver: u16, round: u32, me: nalgebra::Vector2<f64>) -> BearingMeasurement {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut m = bearings_of(receiver, round);
    for b in &mut m.bearings {
        let d = c.slot(b.transmitter_id).unwrap().position_m - me;
        b.bearing = (d.y.atan2(d.x) - 0.3)
            .sin()
            .atan2((d.y.atan2(d.x) - 0.3).cos());
    }
    m
}

fn member_target(
    uav: u16,
    round: u32,
    moved_m: (f64, f64),
) -> formation_keeping::wire::EndpointTarget {
    formation_keeping::wire::EndpointTarget {
        uav_id: uav,
        round,
        samples: 1,
        start: Point::new(10.0, 20.0, 0.0),
        target: Point::new(10.0 + moved_m.0, 20.0 + moved_m.1, 0.0),
        ..Default::default()
    }
}

/// Where FY03 (the follower, at its Table A1 position) is after flying the
/// answer's move: from its fix to its target.
fn flown_to(out: &formation_keeping::nodes::follower::FollowerOutput) -> nalgebra::Vector2<f64> {
    let t = out.target.as_ref().expect("a target").target;
    let p = out.fix.position;
    table_a1_positions_m()[3] + nalgebra::Vector2::new(t.x - p.x, t.y - p.y)
}

#[test]
fn pooled_followers_take_the_other_members_moves_from_the_assignment() {
    // FY04 flies (6, -3) m after round 1; round 2 measures it there (and
    // FY03, the follower, where it flew itself).
    let moved = (6.0, -3.0);
    let run = |relayed: bool, direct: bool| {
        let mut f = pooled(10.0);
        f.on_assignment(pooled_assignment(1), 0.0).unwrap();
        assert!(f.on_bearings(bearings_of(3, 1), 0.0).is_err());
        let first = f.on_bearings(bearings_of(4, 1), 0.0).unwrap().unwrap();
        let fy03 = flown_to(&first);
        if direct {
            f.on_target(&member_target(4, 1, moved)).unwrap();
        }
        let mut a = pooled_assignment(2);
        if relayed {
            // FY03's own target comes back too: its own move is already taken,
            // and this one (a kilometre) would show if it were applied again.
            a.member_targets = vec![
                member_target(4, 1, moved),
                member_target(3, 1, (1000.0, 0.0)),
            ];
            assert_eq!(first.target.unwrap().round, 1);
        }
        assert_eq!(f.on_assignment(a, 1.0), Ok(None));
        assert!(f.on_bearings(bearings_at(3, 2, fy03), 1.0).is_err());
        f.on_bearings(bearings_moved(4, 2, moved), 1.0)
            .unwrap()
            .expect("answered once FY04 is in")
    };
    let answer = |relayed: bool, direct: bool| {
        let out = run(relayed, direct);
        assert_eq!(
            out.fix.status,
            PositionFix::STATUS_OK,
            "{}",
            out.fix.message
        );
        (
            out.fix.position,
            out.fix.covariance,
            out.target.unwrap().target,
        )
    };
    let by_relay = answer(true, false);
    assert_eq!(
        by_relay,
        answer(false, true),
        "the relayed move is the move"
    );
    // Without FY04's move its round-2 bearings contradict round 1: the round
    // is refused (no fix, no move) and the estimator starts afresh.
    let unmoved = run(false, false);
    assert_eq!(unmoved.fix.status, PositionFix::STATUS_NOT_CONVERGED);
    assert!(unmoved.target.is_none());
    assert!(
        unmoved.fix.message.contains("round refused") && unmoved.fix.message.contains("afresh"),
        "{}",
        unmoved.fix.message
    );
}

#[test]
fn pooled_followers_refuse_an_assignment_relaying_a_non_member_or_an_anchor() {
    for (uav, expected) in [
        (42u16, FollowerError::UnknownUav(42)),
        (
            1,
            FollowerError::Estimator("FY01 is an anchor and does not move".into()),
        ),
    ] {
        let mut f = pooled(10.0);
        let mut a = pooled_assignment(2);
        a.member_targets = vec![
            member_target(4, 1, (1.0, 0.0)),
            member_target(uav, 1, (1.0, 0.0)),
        ];
        assert_eq!(f.on_assignment(a, 0.0), Err(expected));
        // Nothing was taken: the round's bearings still wait for an assignment.
        assert_eq!(
            f.on_bearings(bearings_of(3, 2), 0.0),
            Err(FollowerError::NoAssignment(2))
        );
    }
    // A relayed target that breaks the wire contract refuses the assignment
    // as any invalid field does, by name.
    let mut f = pooled(10.0);
    let mut a = pooled_assignment(2);
    a.member_targets = vec![member_target(4, 2, (1.0, 0.0))];
    assert!(
        matches!(f.on_assignment(a, 0.0), Err(FollowerError::Invalid(m)) if m.contains("member_targets[0].round")),
    );
}

#[test]
fn a_move_of_a_round_before_the_estimators_first_is_history_also_later() {
    // A restarted leader relays every member's newest target, however old.
    let old = member_target(4, 41, (7.0, 0.0));
    let run = |relay_old: bool| {
        let mut f = pooled(10.0);
        f.on_assignment(pooled_assignment(42), 0.0).unwrap();
        assert!(f.on_bearings(bearings_of(3, 42), 0.0).is_err());
        let first = f.on_bearings(bearings_of(4, 42), 0.0).unwrap().unwrap();
        let mut a = pooled_assignment(43);
        if relay_old {
            a.member_targets = vec![old.clone()];
        }
        assert_eq!(f.on_assignment(a, 1.0), Ok(None));
        assert!(f
            .on_bearings(bearings_at(3, 43, flown_to(&first)), 1.0)
            .is_err());
        let out = f.on_bearings(bearings_of(4, 43), 1.0).unwrap().unwrap();
        (
            out.fix.position,
            out.fix.covariance,
            out.target.unwrap().target,
        )
    };
    assert_eq!(
        run(true),
        run(false),
        "round 41 was flown before round 42's bearings"
    );
}

/// Relayed moves that each pass the estimator's bound with those waiting,
/// but pass it on the way when applied in round order (FY04 in rounds 1, 2,
/// 3: +far, +far, -far, relayed as 2, 3, 1): the one past it is dropped,
/// the round is answered, and the follower counts it, once.
#[test]
fn a_relayed_move_dropped_on_the_way_is_counted_and_the_round_answered() {
    let far = 0.6 * formation_keeping::cooperative::MAX_POSITION_M;
    let mut f = pooled(10.0);
    let mut fy03 = table_a1_positions_m()[3];
    let answer = |f: &mut Follower, a: LeaderAssignment, at: nalgebra::Vector2<f64>| {
        let round = a.round;
        let t = f64::from(round);
        assert_eq!(f.on_assignment(a, t), Ok(None));
        assert!(f.on_bearings(bearings_at(3, round, at), t).is_err());
        let out = f
            .on_bearings(bearings_of(4, round), t)
            .unwrap()
            .expect("answered once FY04 is in");
        assert_eq!(
            out.fix.status,
            PositionFix::STATUS_OK,
            "round {round}: {}",
            out.fix.message
        );
        out
    };
    for round in 1..=3 {
        let out = answer(&mut f, pooled_assignment(round), fy03);
        let (t, p) = (out.target.unwrap().target, out.fix.position);
        fy03 += nalgebra::Vector2::new(t.x - p.x, t.y - p.y);
        assert_eq!(f.dropped_moves(), 0);
    }
    let mut a = pooled_assignment(4);
    a.member_targets = vec![
        member_target(4, 2, (far, 0.0)),
        member_target(4, 3, (-far, 0.0)),
        member_target(4, 1, (far, 0.0)),
    ];
    answer(&mut f, a, fy03);
    assert_eq!(f.dropped_moves(), 1);
}

/// Test idea: one assignment numbered far ahead (crafted, or a corrupted
/// sample) was taken as the current one, and every real round after it was
/// refused as stale: the follower never answered again. It is refused as
/// far-future bearings are, and the rounds go on. A follower that heard no
/// assignment for a while believes as many more rounds as the formation can
/// have numbered meanwhile, and no more: u32::MAX stays refused after a
/// silence (session 26 believed anything after 5,000 s), and a step of the
/// system clock is no silence.
#[test]
fn an_assignment_far_ahead_is_refused_and_the_rounds_go_on() {
    use formation_keeping::nodes::follower::{rounds_believed_ahead, ROUNDS_AHEAD_BELIEVED};
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let mut f = Follower::new(settings(), &c).unwrap();
    f.on_assignment(assignment(1), 0.0).unwrap();
    assert!(f.on_bearings(bearings(1, 0.0), 0.0).unwrap().is_some());
    for round in [u32::MAX, 100_002] {
        assert_eq!(
            f.on_assignment(assignment(round), 0.0),
            Err(FollowerError::FarFuture {
                current: 1,
                got: round,
                limit: ROUNDS_AHEAD_BELIEVED
            })
        );
    }
    // The furthest believed is taken.
    let mut g = Follower::new(settings(), &c).unwrap();
    g.on_assignment(assignment(1), 0.0).unwrap();
    assert_eq!(g.on_assignment(assignment(100_001), 0.0), Ok(None));
    // The real next round is answered.
    assert!(f.on_assignment(assignment(2), 1.5).unwrap().is_none());
    let out = f.on_bearings(bearings(2, 0.0), 1.5).unwrap().unwrap();
    assert_eq!((out.fix.round, out.fix.status), (2, PositionFix::STATUS_OK));
    // 5,000 s cut off: the formation numbered at most 100,000 rounds more.
    let silent_s = 5000.0;
    let limit = rounds_believed_ahead(silent_s);
    assert_eq!(limit, ROUNDS_AHEAD_BELIEVED + 100_000);
    assert_eq!(rounds_believed_ahead(f64::NAN), ROUNDS_AHEAD_BELIEVED);
    assert_eq!(rounds_believed_ahead(-1e9), ROUNDS_AHEAD_BELIEVED);
    assert_eq!(rounds_believed_ahead(1e300), u32::MAX);
    let back_s = 1.5 + silent_s;
    for round in [u32::MAX, 2 + limit + 1] {
        assert_eq!(
            f.on_assignment(assignment(round), back_s),
            Err(FollowerError::FarFuture {
                current: 2,
                got: round,
                limit
            })
        );
    }
    let far = 2 + limit;
    // The system clock stepped 1e9 s in the 1 s the monotonic clock ran.
    assert!(matches!(
        f.on_assignment_at(assignment(far), 1.5 + 1e9, 2.5),
        Err(FollowerError::FarFuture { .. })
    ));
    assert!(matches!(
        f.on_bearings_at(bearings(far, 0.0), 1.5 + 1e9, 2.5),
        Err(FollowerError::FarFuture { .. })
    ));
    // Back after the silence, the round's bearings come first and wait for
    // its assignment (kept, as a follower says), which answers them.
    assert_eq!(
        f.on_bearings(bearings(far, 0.0), back_s),
        Err(FollowerError::NoAssignment(far))
    );
    let out = f.on_assignment(assignment(far), back_s).unwrap().unwrap();
    assert_eq!(
        (out.fix.round, out.fix.status),
        (far, PositionFix::STATUS_OK)
    );
}

/// Test idea: in pooled mode the fix is the pooled estimate, and so are its
/// residual and GDOP. When the UAV's own bearings give no fix of their own
/// (two here), they were left NaN in a fix marked OK, which the package's own
/// `validate` (and so the leader) refuses; the residual is now the pooled
/// window's, and the GDOP is sqrt(trace(covariance)) per radian of the noise
/// the estimator weights by, as PositionFix.msg defines it.
#[test]
fn a_pooled_fix_without_an_own_fix_is_a_valid_message() {
    let noise_rad = 1e-3;
    let mut f = pooled(10.0);
    f.on_assignment(pooled_assignment(1), 0.0).unwrap();
    let mut two = bearings_of(3, 1);
    two.bearings.truncate(2);
    two.bearing_stddev = noise_rad;
    let mut fy04 = bearings_of(4, 1);
    fy04.bearing_stddev = noise_rad;
    assert!(f.on_bearings(two, 0.0).is_err());
    let out = f.on_bearings(fy04, 0.0).unwrap().unwrap();
    assert_eq!(
        out.fix.status,
        PositionFix::STATUS_OK,
        "{}",
        out.fix.message
    );
    assert!(out.fix.message.contains("own fix"), "{}", out.fix.message);
    assert_eq!(out.fix.validate(), Ok(()));
    // Noise-free bearings (stated 1 mrad): the window fits them but for the
    // prior's pull towards the slots.
    assert!(
        out.fix.residual_rms > 0.0 && out.fix.residual_rms < 0.05 * noise_rad,
        "{}",
        out.fix.residual_rms
    );
    let c = out.fix.covariance;
    let gdop = (c[0] + c[3]).sqrt() / noise_rad;
    assert!(
        (out.fix.gdop - gdop).abs() <= 1e-12 * gdop && gdop > 0.0,
        "{} against {gdop}",
        out.fix.gdop
    );
}

/// Test idea: the follower notes the rounds it hears to see a lost link (a
/// gap of rounds heard from the others but not pooled), keeping the 64
/// largest. Far-future rounds were noted before they were refused, so 64 of
/// them stayed for good and every real round was dropped at once: a gap then
/// went unseen and the estimator chained across it. They are not noted now.
#[test]
fn far_future_rounds_do_not_hide_a_gap_of_missed_rounds() {
    let restarts = |crafted: bool| {
        let mut f = pooled(10.0);
        let mut fy03 = table_a1_positions_m()[3];
        for round in [1, 2] {
            f.on_assignment(pooled_assignment(round), round as f64)
                .unwrap();
            assert!(f
                .on_bearings(bearings_at(3, round, fy03), round as f64)
                .is_err());
            let out = f
                .on_bearings(bearings_of(4, round), round as f64)
                .unwrap()
                .expect("answered");
            assert_eq!(
                out.fix.status,
                PositionFix::STATUS_OK,
                "{}",
                out.fix.message
            );
            fy03 = flown_to(&out);
        }
        if crafted {
            for round in u32::MAX - 63..=u32::MAX {
                assert!(matches!(
                    f.on_bearings(bearings_of(4, round), 3.0),
                    Err(FollowerError::FarFuture { .. })
                ));
            }
        }
        // FY03 is cut off for rounds 3 and 4; one of FY04's bearings of
        // round 3 reaches it late.
        assert_eq!(f.on_bearings(bearings_of(4, 3), 5.0), Ok(None));
        f.on_assignment(pooled_assignment(5), 5.0).unwrap();
        assert!(f.on_bearings(bearings_at(3, 5, fy03), 5.0).is_err());
        let out = f.on_bearings(bearings_of(4, 5), 5.0).unwrap().unwrap();
        assert_eq!(
            out.fix.status,
            PositionFix::STATUS_OK,
            "{}",
            out.fix.message
        );
        f.estimator_restarts()
    };
    assert_eq!(restarts(false), 1, "the gap is seen");
    assert_eq!(restarts(true), 1, "and still seen after the crafted rounds");
}
