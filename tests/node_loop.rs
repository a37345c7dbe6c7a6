//! Test idea: the four nodes' logic wired together by hand, without DDS, in the
//! order the topics carry their messages (assignment, every receiver's bearings
//! to every follower, fixes and targets, setpoints): the Table A1 formation
//! converges, and round by round it is the formation `formation plan` computes
//! for the same configuration and seed (the fake formation draws the same noise,
//! the followers pool the same bearings and draw the same Monte Carlo samples).
//! The same logic runs in the node executables and in `formation demo`.

use formation_keeping::config::PlanConfig;
use formation_keeping::nodes::fake::FakeFormation;
use formation_keeping::nodes::follower::{Follower, FollowerSettings};
use formation_keeping::nodes::leader::{Leader, LeaderError, MAX_RESUMED_ROUND};
use formation_keeping::nodes::tracker::Tracker;
use formation_keeping::simulation::{FormationErrors, Simulation};
use std::collections::BTreeMap;

fn config(noise_deg: f64, seed: u64) -> PlanConfig {
    let mut config = PlanConfig::table_a1().unwrap();
    config.simulation.bearing_noise_deg = noise_deg;
    config.simulation.seed = seed;
    config.target.samples = 100;
    config
}

/// The nodes' logic; the errors of the true positions after each round. Rounds
/// whose bearings are partly lost are pooled on the followers' timeout.
fn run_nodes(config: &PlanConfig, rounds: u32, pooled: bool) -> Vec<FormationErrors> {
    run_nodes_with_cut(config, rounds, pooled, None, false)
}

/// As `run_nodes`; with `cut = Some((uav, rounds))` that UAV's link is down in
/// those rounds (as tests/partition.rs does over DDS): its follower hears
/// nothing (the world still measures its bearings, the others pool them), its
/// answers and setpoints reach nobody. When the link is back it hears the
/// next assignment, which relays the members' moves of the round before (its
/// `member_targets`: a follower takes no target topic); with
/// `resend_missed`, first what the reliable writers still hold for it, as
/// RustDDS resends after a partition (tests/partition.rs): every missed
/// round's assignment and bearings, in order, measured back then.
fn run_nodes_with_cut(
    config: &PlanConfig,
    rounds: u32,
    pooled: bool,
    cut: Option<(u16, std::ops::RangeInclusive<u32>)>,
    resend_missed: bool,
) -> Vec<FormationErrors> {
    run_nodes_sharing(config, rounds, pooled, cut, resend_missed, None).errors
}

/// What `run_nodes_sharing` saw.
struct NodesRun {
    errors: Vec<FormationErrors>,
    /// Every answer, in order: the UAV, round, and the bits of its fix
    /// (position, covariance) and target.
    answers: Vec<Vec<u64>>,
    /// Rounds the followers took solved from `shared`, all together.
    rounds_shared: u32,
}

/// As `run_nodes_with_cut`, with every follower pooling through `shared` when
/// given (as followers composed in one process do).
fn run_nodes_sharing(
    config: &PlanConfig,
    rounds: u32,
    pooled: bool,
    cut: Option<(u16, std::ops::RangeInclusive<u32>)>,
    resend_missed: bool,
    shared: Option<formation_keeping::cooperative::SharedRounds>,
) -> NodesRun {
    let mut answers = Vec::new();
    let mut missed: Vec<(
        formation_keeping::wire::LeaderAssignment,
        Vec<formation_keeping::wire::BearingMeasurement>,
    )> = Vec::new();
    let is_cut = |uav: u16, round: u32| {
        cut.as_ref()
            .is_some_and(|(u, r)| *u == uav && r.contains(&round))
    };
    let noise_rad = config.simulation.bearing_noise_deg.to_radians();
    let mut leader = Leader::new(config.clone(), noise_rad, "formation").unwrap();
    let mut fake = FakeFormation::new(config, "formation").unwrap();
    let cluster = fake.formation().clusters[0].clone();
    let mut followers: BTreeMap<u16, Follower> = BTreeMap::new();
    let mut trackers: BTreeMap<u16, Tracker> = BTreeMap::new();
    for s in cluster.ring.iter().filter(|s| !cluster.is_anchor(s.id)) {
        let settings = FollowerSettings {
            trajectory_duration_s: 1.0,
            k1: config.target.k1,
            k2: config.target.k2,
            constraint_probability: config.target.constraint_probability,
            samples: config.target.samples,
            seed: config.simulation.seed,
            pooled,
            initial_stddev_m: config.estimator.initial_stddev_m,
            window_rounds: config.estimator.window_rounds,
            max_residual_sigmas: config.estimator.max_residual_sigmas,
            ..FollowerSettings::new(s.id)
        };
        let mut follower = Follower::new(settings, &cluster).unwrap();
        if let Some(shared) = &shared {
            follower.share_rounds(shared.clone());
        }
        followers.insert(s.id, follower);
        trackers.insert(s.id, Tracker::new(s.id, "formation"));
    }
    let mut errors = Vec::new();
    let mut now = 1000.0;
    for _ in 0..rounds {
        let assignments = leader.next_round(now).unwrap();
        for a in &assignments {
            if let Some((uav, r)) = &cut {
                if a.round == r.end() + 1 {
                    let mut late = Vec::new();
                    for (old, ms) in missed.drain(..) {
                        let f = followers.get_mut(uav).unwrap();
                        if let Ok(Some(out)) = f.on_assignment(old, now) {
                            late.push(out);
                        }
                        for m in ms {
                            if !pooled && m.receiver_id != *uav {
                                continue;
                            }
                            if let Ok(Some(out)) = f.on_bearings(m, now) {
                                late.push(out);
                            }
                        }
                    }
                    for out in late {
                        fake.on_fix(&out.fix);
                        let Some(t) = out.target else { continue };
                        leader.on_target(&t, now).unwrap();
                        // Its arrival time is past: flown if the tracker takes it.
                        let tracker = trackers.get_mut(&t.uav_id).unwrap();
                        if tracker.on_target(&t, now).is_ok() {
                            let end = t.arrival_time.as_secs_f64().max(now) + 1.0;
                            if let Some(sp) = tracker.setpoint(end, t.arrival_time) {
                                fake.on_setpoint(&sp);
                            }
                        }
                    }
                }
            }
            for (&id, f) in followers.iter_mut() {
                if is_cut(id, a.round) {
                    continue;
                }
                assert!(f.on_assignment(a.clone(), now).unwrap().is_none());
            }
            let mut outputs = Vec::new();
            let measured = fake.measure(a, now);
            if let Some((uav, _)) = &cut {
                if resend_missed && is_cut(*uav, a.round) {
                    missed.push((a.clone(), measured.clone()));
                }
            }
            for m in measured {
                leader.on_bearings(&m).unwrap();
                for (&id, f) in followers.iter_mut() {
                    if (!pooled && id != m.receiver_id) || is_cut(id, a.round) {
                        continue;
                    }
                    // A follower answers once every receiver of the round is in.
                    if let Ok(Some(out)) = f.on_bearings(m.clone(), now) {
                        outputs.push(out);
                    }
                }
            }
            // Lost bearings: the followers pool what arrived once they time out.
            for (&id, f) in followers.iter_mut() {
                if is_cut(id, a.round) {
                    continue;
                }
                if let Ok(Some(out)) = f.on_tick(now + 1.0) {
                    outputs.push(out);
                }
            }
            let heard = a
                .plans
                .iter()
                .filter(|p| {
                    !is_cut(p.receiver_id, a.round)
                        && !formation_keeping::simulation::bearings_dropped(
                            config,
                            a.round as usize,
                            p.receiver_id,
                        )
                })
                .count();
            assert_eq!(outputs.len(), heard, "every receiver heard answered");
            for out in outputs {
                fake.on_fix(&out.fix);
                let t = out.target.expect("a target");
                let mut bits = vec![u64::from(t.uav_id), u64::from(t.round)];
                bits.extend(
                    [out.fix.position.x, out.fix.position.y]
                        .iter()
                        .chain(&out.fix.covariance)
                        .chain(&[t.target.x, t.target.y, t.expected_cost])
                        .map(|v| v.to_bits()),
                );
                answers.push(bits);
                // The followers learn it from the leader's next assignment
                // (`member_targets`), as the nodes do.
                leader.on_target(&t, now).unwrap();
                let tracker = trackers.get_mut(&t.uav_id).unwrap();
                tracker.on_target(&t, now).unwrap();
                let arrival = t.arrival_time.as_secs_f64();
                fake.on_setpoint(&tracker.setpoint(arrival, t.arrival_time).unwrap());
            }
        }
        now += 2.0;
        errors.push(fake.errors());
    }
    NodesRun {
        errors,
        answers,
        rounds_shared: followers.values().map(Follower::rounds_shared).sum(),
    }
}

fn run_plan(config: &PlanConfig, rounds: u32) -> Vec<FormationErrors> {
    let mut sim = Simulation::new(config.clone()).unwrap();
    (0..rounds).map(|_| sim.step().unwrap().errors).collect()
}

#[test]
fn the_nodes_logic_converges_table_a1_noise_free_as_formation_plan_does() {
    let config = config(0.0, 0);
    let nodes = run_nodes(&config, 4, true);
    let plan = run_plan(&config, 4);
    let max: Vec<f64> = nodes.iter().map(|e| e.max_position_error_m).collect();
    println!("max position error after each round: {max:?}");
    assert!(*max.last().unwrap() < 1e-6, "{max:?}");
    for (n, p) in nodes.iter().zip(&plan) {
        assert!((n.max_position_error_m - p.max_position_error_m).abs() < 1e-9);
    }
}

#[test]
fn under_noise_the_nodes_logic_replays_formation_plan_on_the_same_seed() {
    for seed in [1u64, 7] {
        let config = config(0.1, seed);
        let nodes = run_nodes(&config, 12, true);
        let plan = run_plan(&config, 12);
        for (round, (n, p)) in nodes.iter().zip(&plan).enumerate() {
            println!(
                "seed {seed} round {}: nodes rms {:.6} max {:.6} m, plan rms {:.6} max {:.6} m",
                round + 1,
                n.rms_position_error_m,
                n.max_position_error_m,
                p.rms_position_error_m,
                p.max_position_error_m
            );
            // Same bearings, same pooled estimate, same samples: the same formation
            // up to rounding.
            assert!(
                (n.rms_position_error_m - p.rms_position_error_m).abs() < 1e-9
                    && (n.max_position_error_m - p.max_position_error_m).abs() < 1e-9,
                "seed {seed} round {}: nodes {n:?} vs plan {p:?}",
                round + 1
            );
        }
        let last = nodes.last().unwrap();
        assert!(last.rms_position_error_m < 0.2, "{last:?}");
    }
}

#[test]
fn followers_fixing_alone_still_converge_under_noise() {
    let config = config(0.1, 1);
    let own = run_nodes(&config, 12, false);
    let pooled = run_nodes(&config, 12, true);
    let own_rms = own.last().unwrap().rms_position_error_m;
    let pooled_rms = pooled.last().unwrap().rms_position_error_m;
    println!("after 12 rounds at 0.1 deg: own fixes rms {own_rms:.4} m, pooled {pooled_rms:.4} m");
    assert!(own_rms < 0.5, "own fixes still converge: {own_rms}");
}

#[test]
fn with_30_percent_of_the_bearings_lost_the_nodes_still_replay_formation_plan() {
    let mut config = config(0.1, 1);
    config.simulation.bearing_drop_probability = 0.3;
    let nodes = run_nodes(&config, 20, true);
    let plan = run_plan(&config, 20);
    for (n, p) in nodes.iter().zip(&plan) {
        assert!((n.rms_position_error_m - p.rms_position_error_m).abs() < 1e-9);
    }
    let lossless = run_plan(&self::config(0.1, 1), 20);
    let rms = |v: &[FormationErrors], r: usize| v[r - 1].rms_position_error_m;
    println!(
        "0.1 deg, seed 1, rms after rounds 5/10/20: lossless {:.3} {:.3} {:.3} m, 30 % lost {:.3} {:.3} {:.3} m",
        rms(&lossless, 5),
        rms(&lossless, 10),
        rms(&lossless, 20),
        rms(&nodes, 5),
        rms(&nodes, 10),
        rms(&nodes, 20)
    );
    assert!(rms(&nodes, 20) < 0.3, "still converges: {:?}", nodes.last());
}

#[test]
fn a_uav_cut_off_for_five_rounds_rejoins_and_flies_as_well_as_without_the_cut() {
    // FY03 hears nothing in rounds 2..=6 while the others fly on; back in round
    // 7 it has missed their moves of rounds 2..5 (transient local kept only
    // the newest target of each). Chaining its round 1 to round 7 without them
    // biased its estimate (0.1 deg noise, mean RMS of rounds 13..16: 2.3 to 4.2
    // times the uncut run's); starting its estimator afresh after the gap, it
    // ends within 1.6 times of it (1.1 to 1.4).
    for seed in [1u64, 2, 3] {
        let config = config(0.1, seed);
        let cut = run_nodes_with_cut(&config, 16, true, Some((3, 2..=6)), false);
        let whole = run_nodes(&config, 16, true);
        let rms = |e: &[FormationErrors]| -> Vec<f64> {
            e.iter().map(|e| e.rms_position_error_m).collect()
        };
        let tail = |e: &[FormationErrors]| rms(&e[12..]).iter().sum::<f64>() / 4.0;
        println!(
            "seed {seed}: cut {:.3?}\n        uncut {:.3?}",
            rms(&cut),
            rms(&whole)
        );
        assert!(
            tail(&cut) < 1.6 * tail(&whole),
            "seed {seed}: rounds 13..16 mean RMS {:.3} m with the cut, {:.3} m without",
            tail(&cut),
            tail(&whole)
        );
    }
}

/// Test idea: as tests/partition.rs over DDS, the cut UAV is resent the
/// missed rounds (assignments and bearings, measured back then) when it
/// rejoins. It answers the first and drops the rest (measured before that
/// move); noise-free, the formation still converges.
#[test]
fn a_uav_resent_its_missed_rounds_on_rejoining_still_converges() {
    let config = config(0.0, 0);
    let cut = run_nodes_with_cut(&config, 16, true, Some((3, 1..=6)), true);
    let max: Vec<f64> = cut.iter().map(|e| e.max_position_error_m).collect();
    println!("max position error after each round: {max:?}");
    assert!(
        max.iter().all(|e| e.is_finite() && *e < 20.0),
        "never flies off: {max:?}"
    );
    assert!(
        *max.last().unwrap() < 1e-6,
        "converges after rejoining: {max:?}"
    );
}

#[test]
fn a_restarted_leader_goes_on_from_the_rounds_the_uavs_flew() {
    let config = config(0.0, 0);
    let mut leader = Leader::new(config.clone(), 0.0, "formation").unwrap();
    // Transient-local targets of the previous leader's rounds arrive first.
    for (uav, round) in [(3u16, 6u32), (4, 7), (5, 7)] {
        let t = formation_keeping::wire::EndpointTarget {
            uav_id: uav,
            round,
            samples: 1,
            ..Default::default()
        };
        leader.on_target(&t, 99.0).unwrap();
    }
    assert_eq!(leader.next_round_number(), 9);
    let a = leader.next_round(100.0).unwrap();
    assert_eq!(leader.next_round_number(), 10);
    assert_eq!(
        a[0].round, 9,
        "after round 7, skipping 8 (maybe published, unanswered)"
    );
    // Its first assignment relays them: followers that ran through the
    // restart still learn the moves of the last rounds. Relayed once.
    let relayed: Vec<(u16, u32)> = a[0]
        .member_targets
        .iter()
        .map(|t| (t.uav_id, t.round))
        .collect();
    assert_eq!(relayed, [(3, 6), (4, 7), (5, 7)]);
    assert_eq!(a[0].validate(), Ok(()));
    let next = leader.next_round(101.5).unwrap();
    assert_eq!(next[0].round, 10);
    assert!(next[0].member_targets.is_empty());
    // A leader that starts with nothing to resume numbers from 1.
    let mut fresh = Leader::new(config.clone(), 0.0, "formation").unwrap();
    assert_eq!(fresh.next_round(0.0).unwrap()[0].round, 1);
    // A stale or crafted target of a round near u32::MAX is not resumed
    // after (nor relayed): the rounds would have no numbers left.
    let mut restarted = Leader::new(config, 0.0, "formation").unwrap();
    for (round, taken) in [
        (u32::MAX, false),
        (MAX_RESUMED_ROUND + 1, false),
        (MAX_RESUMED_ROUND, true),
    ] {
        let t = formation_keeping::wire::EndpointTarget {
            uav_id: 3,
            round,
            samples: 1,
            ..Default::default()
        };
        let outcome = restarted.on_target(&t, 99.0);
        assert_eq!(outcome.is_ok(), taken, "round {round}: {outcome:?}");
        if !taken {
            assert_eq!(
                outcome,
                Err(LeaderError::ResumeTooFar {
                    got: round,
                    max: MAX_RESUMED_ROUND
                })
            );
        }
    }
    let a = restarted.next_round(100.0).unwrap();
    assert_eq!(a[0].round, MAX_RESUMED_ROUND + 2);
    let relayed: Vec<u32> = a[0].member_targets.iter().map(|t| t.round).collect();
    assert_eq!(relayed, [MAX_RESUMED_ROUND]);
}

/// A target whose move the leader's estimator refuses (here 2e7 m, past
/// where any UAV can be) is refused with the reason and not relayed to the
/// cluster in the next assignment.
#[test]
fn a_move_the_leader_refuses_is_not_relayed() {
    let mut leader = Leader::new(config(0.0, 0), 0.0, "formation").unwrap();
    assert_eq!(leader.next_round(100.0).unwrap()[0].round, 1);
    let t = formation_keeping::wire::EndpointTarget {
        uav_id: 5,
        round: 1,
        samples: 1,
        target: formation_keeping::wire::Point::new(2e7, 0.0, 0.0),
        ..Default::default()
    };
    let refused = leader.on_target(&t, 100.5);
    assert!(
        matches!(&refused, Err(LeaderError::Cluster { message, .. }) if message.contains("MAX_POSITION_M")),
        "{refused:?}"
    );
    let a = leader.next_round(101.5).unwrap();
    assert_eq!(a[0].round, 2);
    assert!(a[0].member_targets.is_empty(), "{:?}", a[0].member_targets);
}

/// Moves that each pass the leader's bound with those waiting, but pass it on
/// the way when applied in round order (rounds 1, 2, 3: +far, +far, -far,
/// heard as 2, 3, 1): the one past it is dropped, the round planned, and the
/// node is told once.
#[test]
fn a_move_the_leader_drops_on_the_way_is_reported_once() {
    let mut leader = Leader::new(config(0.0, 0), 0.0, "formation").unwrap();
    for round in 1..=3 {
        assert_eq!(
            leader.next_round(100.0 + f64::from(round)).unwrap()[0].round,
            round
        );
    }
    let far = 0.6 * formation_keeping::cooperative::MAX_POSITION_M;
    let target = |round: u32, dx: f64| formation_keeping::wire::EndpointTarget {
        uav_id: 5,
        round,
        samples: 1,
        target: formation_keeping::wire::Point::new(dx, 0.0, 0.0),
        ..Default::default()
    };
    for (round, dx) in [(2, far), (3, -far), (1, far)] {
        leader.on_target(&target(round, dx), 103.5).unwrap();
    }
    assert!(leader.take_refusals().is_empty());
    let a = leader.next_round(104.0).unwrap();
    assert_eq!(a[0].round, 4, "the round is planned");
    let told = leader.take_refusals();
    assert_eq!(told.len(), 1, "{told:?}");
    assert!(
        told[0].contains("1 move(s) dropped") && told[0].contains("(1 so far)"),
        "{told:?}"
    );
    leader.next_round(105.0).unwrap();
    assert!(leader.take_refusals().is_empty(), "told once");
}

#[test]
fn the_leader_relays_each_members_target_once_in_its_next_assignment() {
    let config = config(0.0, 0);
    let mut leader = Leader::new(config, 0.0, "formation").unwrap();
    assert_eq!(leader.next_round(100.0).unwrap()[0].round, 1);
    let target = |uav: u16, round: u32| formation_keeping::wire::EndpointTarget {
        uav_id: uav,
        round,
        samples: 1,
        target: formation_keeping::wire::Point::new(0.5, 0.0, 0.0),
        ..Default::default()
    };
    for (uav, round) in [(5u16, 1u32), (3, 1), (5, 1)] {
        // The second (5, 1) is DDS delivering it again.
        leader.on_target(&target(uav, round), 100.5).unwrap();
    }
    // A round not planned yet, and an anchor (the reference FY01), move nothing.
    assert!(leader.on_target(&target(4, 2), 100.5).is_err());
    assert!(leader.on_target(&target(1, 1), 100.5).is_err());
    let a = leader.next_round(101.5).unwrap();
    let relayed: Vec<(u16, u32)> = a[0]
        .member_targets
        .iter()
        .map(|t| (t.uav_id, t.round))
        .collect();
    assert_eq!(relayed, [(5, 1), (3, 1)], "in arrival order, once each");
    assert_eq!(a[0].validate(), Ok(()));
    // Relayed once: the round after carries only what came since.
    leader.on_target(&target(4, 2), 102.0).unwrap();
    let mut b = leader.next_round(103.0).unwrap();
    assert_eq!(b[0].member_targets.len(), 1);
    assert_eq!(
        (b[0].member_targets[0].uav_id, b[0].member_targets[0].round),
        (4, 2)
    );
    // Published later than planned (the node's stagger), an assignment takes
    // the targets heard since, once each, and the next round does not repeat
    // them.
    leader.on_target(&target(3, 2), 103.5).unwrap();
    leader.on_target(&target(4, 2), 103.5).unwrap();
    leader.top_up_relay(&mut b[0]);
    let relayed: Vec<(u16, u32)> = b[0]
        .member_targets
        .iter()
        .map(|t| (t.uav_id, t.round))
        .collect();
    assert_eq!(relayed, [(4, 2), (3, 2)]);
    assert_eq!(b[0].validate(), Ok(()));
    let c = leader.next_round(104.5).unwrap();
    assert!(c[0].member_targets.is_empty(), "{:?}", c[0].member_targets);
}

#[test]
fn a_round_one_clusters_estimator_refuses_leaves_the_other_clusters_planned() {
    let mut config = config(0.0, 0);
    config.formation.clusters = 2;
    let mut leader = Leader::new(config.clone(), 0.0, "formation").unwrap();
    let mut fake = FakeFormation::new(&config, "formation").unwrap();
    let first = leader.next_round(1000.0).unwrap();
    assert_eq!(first.len(), 2);
    for a in &first {
        for (k, mut m) in fake.measure(a, 1000.0).into_iter().enumerate() {
            // One bearing of the second cluster's first receiver is 0.05 rad
            // off: four bearings to four transmitters leave it a residual.
            if a.cluster_id == first[1].cluster_id && k == 0 {
                m.bearings[1].bearing += 0.05;
            }
            leader.on_bearings(&m).unwrap();
        }
    }
    let next = leader.next_round(1001.5).unwrap();
    assert_eq!(next.len(), 2, "both clusters planned");
    let refusals = leader.take_refusals();
    assert_eq!(refusals.len(), 1, "{refusals:?}");
    assert!(
        refusals[0].starts_with(&format!("cluster {} round 1:", first[1].cluster_id))
            && refusals[0].contains("round refused")
            && refusals[0].contains("afresh"),
        "{}",
        refusals[0]
    );
    assert!(leader.take_refusals().is_empty(), "taken once");
    // The first cluster pooled its round: it believes its ring transmitters
    // where they are (off their slots); the second starts afresh, at the slots.
    let at_slots = |a: &formation_keeping::wire::LeaderAssignment, ci: usize| {
        let cluster = &fake.formation().clusters[ci];
        a.transmitter_ids
            .iter()
            .zip(&a.transmitter_positions)
            .filter(|(id, _)| !cluster.is_anchor(**id))
            .map(|(id, p)| {
                let slot = cluster.slot(*id).unwrap().position_m;
                (p.x - slot.x).hypot(p.y - slot.y)
            })
            .fold(0.0, f64::max)
    };
    assert!(
        at_slots(&next[0], 0) > 1.0,
        "{:?}",
        next[0].transmitter_positions
    );
    assert_eq!(
        at_slots(&next[1], 1),
        0.0,
        "{:?}",
        next[1].transmitter_positions
    );
}

#[test]
fn a_cluster_still_flying_is_sent_no_round_until_its_members_arrive() {
    // The defaults fly 5 s (trajectory_duration_s) and start a round every 2 s
    // (round_period_s): the next round's bearings would be measured in flight,
    // while the estimators take every move as flown. The leader holds the
    // cluster's assignment back until the latest planned arrival instead.
    use formation_keeping::wire::{EndpointTarget, Header, Point, Time};
    let mut leader = Leader::new(config(0.0, 0), 0.0, "formation").unwrap();
    let first = leader.next_round(1000.0).unwrap().remove(0);
    assert!(leader.release(first, 1000.0).is_ok(), "nobody flies yet");
    let target = |uav: u16, stamp_s: f64, flight_s: f64| EndpointTarget {
        header: Header {
            stamp: Time::from_secs_f64(stamp_s).unwrap(),
            frame_id: "formation".into(),
        },
        uav_id: uav,
        round: 1,
        samples: 1,
        target: Point::new(0.5, 0.0, 0.0),
        arrival_time: Time::from_secs_f64(stamp_s + flight_s).unwrap(),
        ..Default::default()
    };
    leader.on_target(&target(3, 1000.1, 5.0), 1000.102).unwrap();
    leader.on_target(&target(5, 1000.1, 1.0), 1000.102).unwrap();
    assert_eq!(leader.flying_at(0, 1002.0).map(|(uav, _)| uav), Some(3));
    assert_eq!(leader.flying_at(0, 1005.2), None);
    // Round 2 at 1002 s: held back, FY03 lands at 1005.1 s.
    let second = leader.next_round(1002.0).unwrap().remove(0);
    assert_eq!(second.member_targets.len(), 2);
    let held = leader.release(second, 1002.0).unwrap_err();
    assert_eq!((held.cluster_id, held.round, held.uav_id), (0, 2, 3));
    assert!((held.wait_s - 3.1).abs() < 1e-6, "{held:?}");
    println!("{held}");
    // Round 3 at 1004 s: still flying.
    let third = leader.next_round(1004.0).unwrap().remove(0);
    assert!(leader.release(third, 1004.0).is_err());
    // Round 4 at 1006 s goes out, and relays the moves the held rounds did
    // not deliver, once each.
    let fourth = leader.next_round(1006.0).unwrap().remove(0);
    let fourth = leader.release(fourth, 1006.0).unwrap();
    assert_eq!(fourth.round, 4);
    let relayed: Vec<(u16, u32)> = fourth
        .member_targets
        .iter()
        .map(|t| (t.uav_id, t.round))
        .collect();
    assert_eq!(relayed, [(3, 1), (5, 1)]);
    assert_eq!(fourth.validate(), Ok(()));
    // A clock an hour ahead, or a crafted stamp, holds the cluster one
    // flight at most (arrival - stamp), and never more than the longest a
    // follower plans (600 s).
    leader.on_target(&target(4, 4600.0, 2.0), 1006.1).unwrap();
    assert_eq!(leader.flying_at(0, 1008.0).map(|(uav, _)| uav), Some(4));
    assert_eq!(leader.flying_at(0, 1008.2), None);
    leader.on_target(&target(6, 1e9, 1e6), 1008.2).unwrap();
    assert!(leader.flying_at(0, 1008.2 + 599.0).is_some());
    assert_eq!(leader.flying_at(0, 1008.2 + 600.1), None);
    // A target long flown (a restarted leader's history) holds nothing.
    let mut restarted = Leader::new(config(0.0, 0), 0.0, "formation").unwrap();
    restarted
        .on_target(&target(3, 1000.1, 5.0), 2000.0)
        .unwrap();
    assert_eq!(restarted.flying_at(0, 2000.0), None);
}

#[test]
fn followers_pooling_each_round_once_between_them_answer_as_each_alone_to_the_bit() {
    // Composed in one process, a cluster's followers solve each pooled round
    // once (`SharedRounds`): one solves it, the others take its result. That
    // is only right if each would have solved it to the same bits: they apply
    // the members' moves in one order, whatever order they learnt them in (a
    // receiver its own at once, the others' from the next assignment).
    for (noise_deg, loss) in [(0.1, 0.0), (0.5, 0.3)] {
        let mut config = config(noise_deg, 7);
        config.simulation.bearing_drop_probability = loss;
        // Rounds folded into the prior from round 5 on: its information is
        // dense then, and a move shifts every entry of its mean, so the order
        // the moves are applied in shows in the last bits.
        config.estimator.window_rounds = 4;
        let rounds = 12;
        let alone = run_nodes_sharing(&config, rounds, true, None, false, None);
        let shared = formation_keeping::cooperative::SharedRounds::default();
        let together = run_nodes_sharing(&config, rounds, true, None, false, Some(shared));
        assert_eq!(alone.rounds_shared, 0);
        assert!(!alone.answers.is_empty());
        assert_eq!(
            together.answers, alone.answers,
            "noise {noise_deg} deg, loss {loss}: every fix and target to the bit"
        );
        assert_eq!(
            format!("{:?}", together.errors),
            format!("{:?}", alone.errors)
        );
        // Table A1's cluster has 8 followers (the centre and the reference
        // are anchors); each pools every round, and 7 of them take it solved.
        assert_eq!(
            together.rounds_shared,
            7 * rounds,
            "noise {noise_deg} deg, loss {loss}: one solve per round"
        );
    }
    // A UAV cut off for rounds 2..=6 restarts its estimator from the slots
    // when it rejoins: its state is its own from then on, and it solves its
    // rounds itself, while the others still share theirs.
    let mut config = config(0.1, 1);
    config.estimator.window_rounds = 4;
    let cut = || Some((3, 2..=6));
    let alone = run_nodes_sharing(&config, 12, true, cut(), false, None);
    let shared = formation_keeping::cooperative::SharedRounds::default();
    let together = run_nodes_sharing(&config, 12, true, cut(), false, Some(shared));
    assert_eq!(together.answers, alone.answers, "with a cut: to the bit");
    // Round 1: 7 of the 8 take it. Rounds 2-6: 6 of the 7 others (FY03
    // hears nothing). Rounds 7-12: 6 of the 7 others again, FY03 solving its
    // own.
    assert_eq!(together.rounds_shared, 7 + 11 * 6);
}

/// Test idea: the fake formation merged every UAV's setpoint topic into one
/// stream and moved whichever UAV a setpoint named, so a setpoint of FY04 on
/// FY03's topic (a miswired or hostile publisher) moved FY04; an invalid stamp
/// or an unknown frame (read as the formation frame) was taken too. Each is
/// refused with the reason, and the truth is unchanged.
#[test]
fn the_fake_formation_moves_a_uav_only_by_its_own_valid_setpoints() {
    use formation_keeping::wire::{Point, TrajectorySetpoint};
    let config = config(0.0, 0);
    let mut fake = FakeFormation::new(&config, "formation").unwrap();
    let truth = |f: &FakeFormation| f.truth(0, 0.0).true_positions;
    let before = truth(&fake);
    let mut sp = TrajectorySetpoint {
        uav_id: 4,
        position: Point::new(500.0, 500.0, 0.0),
        ..Default::default()
    };
    sp.header.frame_id = "formation".into();
    let e = fake.on_setpoint_from(3, &sp).unwrap_err();
    assert!(e.contains("FY04 on FY03's topic"), "{e}");
    let mut bad_stamp = sp.clone();
    bad_stamp.header.stamp.nanosec = 1_000_000_000;
    assert!(fake.on_setpoint_from(4, &bad_stamp).is_err());
    let mut map = sp.clone();
    map.header.frame_id = "map".into();
    let e = fake.on_setpoint_from(4, &map).unwrap_err();
    assert!(e.contains("'map'"), "{e}");
    assert_eq!(truth(&fake), before, "nothing moved");
    // Its own valid setpoint moves it.
    fake.on_setpoint_from(4, &sp).unwrap();
    assert_ne!(truth(&fake), before);
}

/// Test idea: one assignment numbered near u32::MAX (crafted, or a stale
/// leader's) became the cluster's last round in the fake formation, and
/// every real round after it was older: the cluster was never measured
/// again, without a word. Such a round is refused with the reason.
#[test]
fn the_fake_formation_refuses_rounds_too_far_ahead() {
    use formation_keeping::nodes::fake::RoundRefused;
    use formation_keeping::nodes::follower::ROUNDS_AHEAD_BELIEVED;
    let config = config(0.0, 0);
    let mut fake = FakeFormation::new(&config, "formation").unwrap();
    assert!(matches!(
        fake.admit_round(0, u32::MAX),
        Err(RoundRefused::FirstTooFar { .. })
    ));
    assert_eq!(fake.admit_round(0, 1), Ok(true));
    assert_eq!(fake.admit_round(0, 1), Ok(false), "once");
    assert!(matches!(
        fake.admit_round(0, u32::MAX),
        Err(RoundRefused::TooFarAhead { last: 1, .. })
    ));
    assert_eq!(fake.admit_round(0, 2), Ok(true), "the real rounds go on");
    // An older round (a leader numbering from 1 again) is said, not dropped.
    assert_eq!(
        fake.admit_round(0, 1),
        Err(RoundRefused::Older {
            cluster_id: 0,
            got: 1,
            last: 2
        })
    );
    assert_eq!(fake.admit_round(0, 2), Ok(false), "the last again: once");
    assert_eq!(fake.admit_round(0, 2 + ROUNDS_AHEAD_BELIEVED), Ok(true));
    assert_eq!(fake.admit_round(7, 1), Err(RoundRefused::UnknownCluster(7)));
    // A leader resuming after MAX_RESUMED_ROUND: its first round is taken.
    let mut resumed = FakeFormation::new(&config, "formation").unwrap();
    assert_eq!(resumed.admit_round(0, MAX_RESUMED_ROUND + 2), Ok(true));
}

/// Test idea: the fake formation's truth names every UAV, but the message's
/// check allowed 256: the truth of 30 clusters of 10 (300 UAVs) was refused
/// by every reader that checks it.
#[test]
fn the_truth_of_a_large_formation_passes_its_own_check() {
    let mut config = config(0.0, 0);
    config.formation.clusters = 30;
    let fake = FakeFormation::new(&config, "formation").unwrap();
    let truth = fake.truth(0, 1.0e9);
    assert_eq!(truth.uav_ids.len(), 300);
    assert_eq!(truth.validate(), Ok(()));
}

/// Test idea: the leader weighted the pooled bearings by its own
/// `bearing_noise_deg` alone, 0 unless set, while the followers weight them
/// by the noise the bearings state: with noisy bearings and the parameter
/// left out, it took them as noise-free, refused every round as
/// inconsistent and sent no transmitter covariances. It now weights them as
/// the followers do, and plans as a leader told the noise would.
#[test]
fn a_leader_weights_the_bearings_by_the_noise_they_state() {
    let config = config(0.5, 3);
    let noise_rad = 0.5f64.to_radians();
    let mut told = Leader::new(config.clone(), noise_rad, "formation").unwrap();
    let mut untold = Leader::new(config.clone(), 0.0, "formation").unwrap();
    let mut fake = FakeFormation::new(&config, "formation").unwrap();
    let mut now = 1000.0;
    let mut a_told = told.next_round(now).unwrap();
    let mut a_untold = untold.next_round(now).unwrap();
    for round in 1..=6 {
        // Before any bearings it knows no noise: the first assignment
        // carries no covariances; the rest are the same.
        if round > 1 {
            assert_eq!(a_told, a_untold, "round {round}");
        }
        let measured = fake.measure(&a_told[0], now);
        assert!(measured.iter().all(|m| m.bearing_stddev == noise_rad));
        for m in &measured {
            told.on_bearings(m).unwrap();
            untold.on_bearings(m).unwrap();
        }
        now += 1.5;
        a_told = told.next_round(now).unwrap();
        a_untold = untold.next_round(now).unwrap();
        assert_eq!(untold.take_refusals(), Vec::<String>::new());
    }
    assert_eq!(a_told, a_untold);
    assert_eq!(
        a_untold[0].transmitter_covariances.len(),
        4 * a_untold[0].transmitter_ids.len()
    );
}
