//! Minimum-jerk quintic trajectory (`trajectory::plan`). Issue 5 wants 10,
//! 100, 1,000 and 10,000 segments growing linearly, 1,000 segments in <= 1 ms,
//! and one setpoint sampled in <= 50 ns.
//!
//! Waypoints are 2-D (as the tracker plans them), one second apart, on a
//! wavy loop of about 100 m, starting and ending at rest.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use formation_keeping::trajectory::{plan, plan_from_state, State, TrajectoryRequest};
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

criterion_group!(benches, bench_plan, bench_sample);
criterion_main!(benches);
