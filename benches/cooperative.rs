//! One cooperative estimation round for one 10-UAV cluster: plan the round
//! (`cooperative::plan_round`: deviation factors, weights, leader assignment)
//! and pool its bearings (`ClusterEstimator::add_round`: Gauss-Newton over
//! every window round). Issue 5 wants <= 1 ms median.
//!
//! Driven as src/simulation.rs drives it: Table A1's true positions, the
//! paper's 100 m circle, 0.1 deg bearing noise, default estimator (window of
//! 64 rounds); every receiver of the plan hears every transmitter, with a
//! random heading. The UAVs do not move between rounds here (moving needs the
//! Monte Carlo target, benched on its own), so the window fills with rounds of
//! the rotating schedules the planner picks.
//!
//! Timed: round 1 (fresh estimator, window of one round) and a steady-state
//! round (window already full, so the oldest round is folded into the prior).
//! The estimator is cloned outside the timing; the round's bearings are
//! measured beforehand (they stand for the radio, not for the library).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use formation_keeping::config::AssignmentConfig;
use formation_keeping::cooperative::{
    plan_round, ClusterEstimator, EstimatorConfig, ReceiverBearings, SharedRounds,
};
use formation_keeping::geometry::{table_a1_positions_m, Cluster};
use nalgebra::{Matrix2, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::hint::black_box;

const ASSIGNMENT: AssignmentConfig = AssignmentConfig {
    max_ring_transmitters: 3,
    strong_deviation_threshold: 0.5,
};

struct Setup {
    cluster: Cluster,
    truth: Vec<Vector2<f64>>,
    sigma_rad: f64,
    rng: ChaCha8Rng,
}

fn known(cluster: &Cluster, est: &ClusterEstimator) -> Vec<(Vector2<f64>, Matrix2<f64>)> {
    cluster
        .members()
        .map(|s| est.estimate(s.id).expect("members are known"))
        .collect()
}

impl Setup {
    fn new() -> Self {
        Self {
            cluster: Cluster::circle(0, 0, 9, 100.0).expect("the paper's circle is valid"),
            truth: table_a1_positions_m(),
            sigma_rad: 0.1f64.to_radians(),
            rng: ChaCha8Rng::seed_from_u64(7),
        }
    }

    fn estimator(&self) -> ClusterEstimator {
        ClusterEstimator::new(
            &self.cluster,
            EstimatorConfig {
                bearing_stddev_rad: self.sigma_rad,
                ..EstimatorConfig::default()
            },
        )
        .expect("the default configuration is valid")
    }

    /// The bearings of the round the planner schedules for `est`'s state.
    fn measure(&mut self, est: &ClusterEstimator) -> Vec<ReceiverBearings> {
        let plan = plan_round(&self.cluster, &known(&self.cluster, est), &ASSIGNMENT)
            .expect("Table A1 is servable");
        let a = plan.assignment;
        a.plans
            .iter()
            .map(|p| {
                let psi: f64 = self.rng.random_range(-3.0..3.0);
                let at = self.truth[usize::from(p.receiver_id)];
                ReceiverBearings {
                    receiver: p.receiver_id,
                    bearings: a
                        .transmitter_ids
                        .iter()
                        .map(|&t| {
                            let d = self.truth[usize::from(t)] - at;
                            let n: f64 = self.rng.sample(StandardNormal);
                            (t, d.y.atan2(d.x) - psi + self.sigma_rad * n)
                        })
                        .collect(),
                }
            })
            .collect()
    }
}

/// Plans the round and pools its bearings: the leader's work per round.
fn round(cluster: &Cluster, est: &mut ClusterEstimator, bearings: &[ReceiverBearings]) {
    let plan = plan_round(cluster, &known(cluster, est), &ASSIGNMENT);
    black_box(plan.expect("Table A1 is servable"));
    black_box(est.add_round(bearings).expect("the round is well formed"));
}

fn bench_cooperative(c: &mut Criterion) {
    let mut s = Setup::new();
    let fresh = s.estimator();
    let first = s.measure(&fresh);
    // A full window: 64 rounds added, so the next one folds the oldest.
    let mut full = s.estimator();
    for _ in 0..EstimatorConfig::default().window_rounds {
        let r = s.measure(&full);
        full.add_round(&r).expect("the round is well formed");
    }
    let next = s.measure(&full);
    let cluster = s.cluster.clone();

    let mut group = c.benchmark_group("cooperative");
    group.sample_size(20);
    for (name, est, bearings) in [
        ("round_1", &fresh, &first),
        ("round_65_full_window", &full, &next),
    ] {
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || est.clone(),
                |e| round(&cluster, e, bearings),
                BatchSize::SmallInput,
            )
        });
    }
    // The two halves of the steady-state round apart.
    let k = known(&cluster, &full);
    group.bench_function("plan_round", |b| {
        b.iter(|| plan_round(black_box(&cluster), black_box(&k), &ASSIGNMENT))
    });
    group.bench_function("add_round_full_window", |b| {
        b.iter_batched_ref(
            || full.clone(),
            |e| e.add_round(black_box(&next)),
            BatchSize::SmallInput,
        )
    });
    // The same round taken, solved, from another follower composed in the
    // process: the state and bearings compared bit for bit, the result copied.
    let shared = SharedRounds::default();
    let (solved, reused) = shared.add_round(&mut full.clone(), &next);
    assert!(solved.is_ok() && !reused);
    group.bench_function("add_round_full_window_shared", |b| {
        b.iter_batched_ref(
            || full.clone(),
            |e| {
                let (r, reused) = shared.add_round(e, black_box(&next));
                assert!(reused);
                r
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

criterion_group!(benches, bench_cooperative);
criterion_main!(benches);
