//! Leader assignment (`assignment::assign`, `assign_many`). Issue 5 wants one
//! cluster of 9 ring UAVs with K = 3 in <= 20 us, 1,000 clusters in <= 20 ms
//! growing linearly with the number of clusters, and a statement of how one
//! cluster's cost grows with the ring size (n = 9, 30, 100).
//!
//! Problems are built as in tests/assignment.rs: the Table A1 deviation
//! factors (FY01 the anchor), K = 3, threshold 0.5, every receiver served,
//! mirror pairs excluded (the contest's unsigned-angle rule); and the
//! signed-bearing variant the cooperative planner uses (mirror rule off).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use formation_keeping::assignment::{assign, assign_many, AssignmentProblem, Coverage, RingUav};
use formation_keeping::UavId;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Table A1's deviation factors, FY01..FY09 (tests/assignment.rs).
const TABLE_A1_EPS: [f64; 9] = [
    0.0, 0.1669, 0.9997, 0.4173, 0.1671, 0.9988, 0.4164, 0.1673, 1.0000,
];

/// One cluster: centre `first_id`, ring `first_id + 1 ..`, FY01's counterpart the anchor.
fn problem(cluster_id: u16, first_id: UavId, eps: &[f64]) -> AssignmentProblem {
    let ring = eps
        .iter()
        .enumerate()
        .map(|(i, &e)| {
            let id = first_id + 1 + i as UavId;
            if i == 0 {
                RingUav::anchor(id, e)
            } else {
                RingUav::new(id, e)
            }
        })
        .collect();
    AssignmentProblem::new(cluster_id, first_id, ring)
}

fn table_a1() -> AssignmentProblem {
    problem(1, 0, &TABLE_A1_EPS)
}

/// `count` clusters of ten, Table A1's deviations each scaled by a random
/// factor in [0.9, 1.1] (seeded), which keeps every receiver on the same side
/// of the 0.5 threshold, so every cluster stays servable with K = 3.
fn clusters(count: usize) -> Vec<AssignmentProblem> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    (0..count)
        .map(|k| {
            let eps: Vec<f64> = TABLE_A1_EPS
                .iter()
                .map(|e| e * rng.random_range(0.9..1.1))
                .collect();
            problem(k as u16, (10 * k) as UavId, &eps)
        })
        .collect()
}

/// One ring of `n` with seeded uniform deviations in [0, 1], normalised so
/// the largest is 1 (as the cooperative planner normalises them). Serve as
/// many as possible: on large rings three transmitters cannot always serve
/// every strongly deviated receiver, and the search is the same either way.
fn ring_of(n: usize) -> AssignmentProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let mut eps: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
    let max = eps.iter().copied().fold(0.0, f64::max);
    eps.iter_mut().for_each(|e| *e /= max);
    AssignmentProblem {
        coverage: Coverage::ServeMost,
        ..problem(0, 0, &eps)
    }
}

fn bench_one_cluster(c: &mut Criterion) {
    let mut group = c.benchmark_group("assignment");
    let p = table_a1();
    assign(&p).expect("Table A1 is servable with K = 3");
    group.bench_function("table_a1_k3", |b| b.iter(|| assign(black_box(&p))));
    let signed = AssignmentProblem {
        exclude_mirror_pairs: false,
        ..table_a1()
    };
    assign(&signed).expect("Table A1 is servable with K = 3");
    group.bench_function("table_a1_k3_signed", |b| {
        b.iter(|| assign(black_box(&signed)))
    });
    group.finish();
}

fn bench_clusters(c: &mut Criterion) {
    let mut group = c.benchmark_group("assign_many");
    group.sample_size(20);
    for count in [1usize, 10, 100, 1000] {
        let problems = clusters(count);
        assert!(
            assign_many(&problems).iter().all(Result::is_ok),
            "every cluster is servable"
        );
        group.throughput(Throughput::Elements(count as u64));
        group.bench_with_input(BenchmarkId::from_parameter(count), &problems, |b, ps| {
            b.iter(|| assign_many(black_box(ps)))
        });
    }
    group.finish();
}

fn bench_ring_size(c: &mut Criterion) {
    let mut group = c.benchmark_group("assign_ring");
    group.sample_size(10);
    for n in [9usize, 30, 100] {
        let p = ring_of(n);
        let a = assign(&p).expect("ServeMost always has a schedule");
        println!(
            "ring of {n}: {} ring transmitters, {} receivers served, {} unserved",
            a.ring_transmitter_count(),
            a.plans.len(),
            a.unserved_ids.len()
        );
        group.bench_with_input(BenchmarkId::from_parameter(n), &p, |b, p| {
            b.iter(|| assign(black_box(p)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_one_cluster, bench_clusters, bench_ring_size);
criterion_main!(benches);
