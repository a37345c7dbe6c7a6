//! Minimum-jerk quintic trajectory (`trajectory::plan`). Issue 5 wants 10,
//! 100, 1,000 and 10,000 segments growing linearly, 1,000 segments in <= 1 ms,
//! and one setpoint sampled in <= 50 ns.
//!
//! Waypoints are 2-D (as the tracker plans them), one second apart, on a
//! wavy loop of about 100 m, starting and ending at rest.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use formation_keeping::nodes::tracker::{SeparationPolicy, SeparationSettings, Tracker};
use formation_keeping::trajectory::{plan, plan_from_state, State, TrajectoryRequest};
use formation_keeping::wire::{EndpointTarget, Point, Time};
use std::hint::black_box;

fn request(segments: usize) -> TrajectoryRequest {
    let waypoints_m = (0..=segments)
        .map(|i| {
            let s = i as f64 * 0.37;
            vec![100.0 * s.cos() + 3.0 * (5.0 * s).sin(), 100.0 * s.sin()]
        })
        .collect();
    TrajectoryRequest {
        times_s: (0..=segments).map(|i| i as f64).collect(),
        waypoints_m,
        start_velocity_mps: vec![0.0, 0.0],
        end_velocity_mps: vec![0.0, 0.0],
    }
}

/// The tracker's request: one segment from where the UAV is to its target.
fn tracker_request() -> TrajectoryRequest {
    TrajectoryRequest {
        times_s: vec![12.0, 17.0],
        waypoints_m: vec![vec![75.02, 63.20], vec![76.60, 64.28]],
        start_velocity_mps: vec![0.1, -0.05],
        end_velocity_mps: vec![0.0, 0.0],
    }
}

fn bench_plan(c: &mut Criterion) {
    let mut group = c.benchmark_group("trajectory_plan");
    group.sample_size(20);
    for segments in [10usize, 100, 1000, 10_000] {
        let r = request(segments);
        plan(&r).expect("the request is valid");
        group.throughput(Throughput::Elements(segments as u64));
        group.bench_with_input(BenchmarkId::from_parameter(segments), &r, |b, r| {
            b.iter(|| plan(black_box(r)))
        });
    }
    group.finish();
    let r = tracker_request();
    let start_acceleration = [0.02, 0.01];
    plan_from_state(&r, &start_acceleration).expect("the request is valid");
    c.bench_function("trajectory_plan_tracker_1_segment", |b| {
        b.iter(|| plan_from_state(black_box(&r), black_box(&start_acceleration)))
    });
}

fn bench_sample(c: &mut Criterion) {
    let mut group = c.benchmark_group("trajectory_sample");
    for segments in [1usize, 10, 1000] {
        let traj = if segments == 1 {
            plan_from_state(&tracker_request(), &[0.02, 0.01]).expect("the request is valid")
        } else {
            plan(&request(segments)).expect("the request is valid")
        };
        let (t0, t1) = (traj.start_time_s(), traj.arrival_time_s());
        // Walk the trajectory at a step unrelated to the knots, so the lookup
        // and the branch predictor see changing segments, not one time.
        let step = (t1 - t0) / 997.0;
        let mut out = State::zeros(traj.dimension());
        let mut t = t0;
        group.bench_function(format!("evaluate_into_{segments}seg"), |b| {
            b.iter(|| {
                t += step;
                if t >= t1 {
                    t = t0;
                }
                traj.evaluate_into(black_box(t), &mut out);
                black_box(&out);
            })
        });
        let mut t = t0;
        group.bench_function(format!("state_at_{segments}seg"), |b| {
            b.iter(|| {
                t += step;
                if t >= t1 {
                    t = t0;
                }
                traj.state_at(black_box(t))
            })
        });
    }
    group.finish();
}

/// A UAV's round as its trajectory node plans it: a target 0.8 s
/// ahead, with and without the minimum-separation check against the latest
/// paths of 9 other UAVs (10 on a 100 m ring; each path 0.8 s at 10 Hz, as
/// published).
fn bench_tracker(c: &mut Criterion) {
    let now_s = 1_000.0;
    let target = |uav: u16, angle_deg: f64| {
        let (s, c) = angle_deg.to_radians().sin_cos();
        EndpointTarget {
            uav_id: uav,
            round: 1,
            start: Point::new(100.0 * c, 100.0 * s, 0.0),
            target: Point::new(100.5 * c, 100.5 * s, 0.0),
            arrival_time: Time::from_secs_f64(now_s + 0.8).expect("a time"),
            samples: 1000,
            ..EndpointTarget::default()
        }
    };
    let settings = SeparationSettings {
        min_separation_m: 2.0,
        policy: SeparationPolicy::Hold,
        brake_time_s: 0.5,
    };
    let mut checking = Tracker::new(1, "formation").with_separation(settings);
    for peer in 2..=10u16 {
        let mut t = Tracker::new(peer, "formation");
        t.on_target(&target(peer, 36.0 * f64::from(peer - 1)), now_s)
            .expect("a valid target");
        let path = t
            .path(10.0, Time::from_secs_f64(now_s).expect("a time"))
            .expect("a plan");
        checking
            .on_peer_path(peer, &path, now_s)
            .expect("a valid path");
    }
    let mut alone = Tracker::new(1, "formation");
    let own = target(1, 0.0);
    for (name, tracker) in [
        ("trajectory_tracker_target", &mut alone),
        (
            "trajectory_tracker_target_separation_9_peers",
            &mut checking,
        ),
    ] {
        // Two targets of the round in turn: the same one again is refused
        // at once as repeated (`TrackerError::Repeated`), planning nothing.
        let other = EndpointTarget {
            target: Point::new(own.target.x, own.target.y + 0.01, 0.0),
            ..own.clone()
        };
        tracker.on_target(&own, now_s).expect("clear of the peers");
        tracker
            .on_target(&other, now_s)
            .expect("clear of the peers");
        let mut flip = false;
        c.bench_function(name, |b| {
            b.iter(|| {
                flip = !flip;
                let t = if flip { &own } else { &other };
                tracker
                    .on_target(black_box(t), black_box(now_s))
                    .expect("planned")
            })
        });
    }
}

criterion_group!(benches, bench_plan, bench_sample, bench_tracker);
criterion_main!(benches);
