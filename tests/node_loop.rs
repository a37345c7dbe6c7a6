//! Test idea: the four nodes' logic wired together by hand, without DDS, in the
//! order the topics carry their messages (assignment, bearings, fix and target,
//! setpoints): the Table A1 formation converges. The same logic runs in the
//! node executables and in `formation demo`.

use formation_keeping::config::PlanConfig;
use formation_keeping::nodes::fake::FakeFormation;
use formation_keeping::nodes::follower::{Follower, FollowerSettings};
use formation_keeping::nodes::leader::Leader;
use formation_keeping::nodes::tracker::Tracker;
use std::collections::BTreeMap;

fn run(noise_deg: f64, rounds: u32) -> Vec<f64> {
    let mut config = PlanConfig::table_a1().unwrap();
    config.simulation.bearing_noise_deg = noise_deg;
    config.target.samples = 100;
    let mut leader = Leader::new(config.clone(), noise_deg.to_radians(), "formation").unwrap();
    let mut fake = FakeFormation::new(&config, "formation").unwrap();
    let cluster = fake.formation().clusters[0].clone();
    let mut followers: BTreeMap<u16, Follower> = BTreeMap::new();
    let mut trackers: BTreeMap<u16, Tracker> = BTreeMap::new();
    for s in cluster.ring.iter() {
        let settings = FollowerSettings {
            uav_id: s.id,
            trajectory_duration_s: 1.0,
            k1: config.target.k1,
            k2: config.target.k2,
            constraint_probability: config.target.constraint_probability,
            samples: config.target.samples,
            seed: 5,
            frame_id: "formation".into(),
        };
        followers.insert(s.id, Follower::new(settings, &cluster).unwrap());
        trackers.insert(s.id, Tracker::new(s.id, "formation"));
    }
    let mut errors = vec![fake.errors().max_position_error_m];
    let mut now = 1000.0;
    for _ in 0..rounds {
        let assignments = leader.next_round(now).unwrap();
        for a in &assignments {
            for f in followers.values_mut() {
                f.on_assignment(a.clone(), now).unwrap();
            }
            for m in fake.measure(a, now) {
                leader.on_bearings(&m).unwrap();
                let out = followers
                    .get_mut(&m.receiver_id)
                    .unwrap()
                    .on_bearings(m, now)
                    .unwrap();
                fake.on_fix(&out.fix);
                if let Some(t) = out.target {
                    leader.on_target(&t).unwrap();
                    let tracker = trackers.get_mut(&t.uav_id).unwrap();
                    tracker.on_target(&t, now).unwrap();
                    let arrival = t.arrival_time.as_secs_f64();
                    fake.on_setpoint(&tracker.setpoint(arrival, t.arrival_time).unwrap());
                }
            }
        }
        now += 2.0;
        errors.push(fake.errors().max_position_error_m);
    }
    errors
}

#[test]
fn the_nodes_logic_converges_table_a1_noise_free() {
    let errors = run(0.0, 6);
    println!("max position error per round: {errors:?}");
    assert!(errors[0] > 10.0);
    assert!(*errors.last().unwrap() < 1e-6, "{errors:?}");
}

#[test]
fn the_nodes_logic_converges_under_noise() {
    let errors = run(0.1, 12);
    println!("max position error per round at 0.1 deg: {errors:?}");
    // Each follower filters its own position across rounds (and weights its
    // transmitters by the leader's pooled covariances): about 0.24 m after 12
    // rounds here, against 0.47 m for single-round fixes.
    assert!(*errors.last().unwrap() < 0.4, "{errors:?}");
}
