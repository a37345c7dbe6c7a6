//! Monte Carlo endpoint target (`monte_carlo::endpoint_target`) with 10,000
//! samples: issue 5 wants <= 10 ms median. The problem is the tests' one:
//! FY02 displaced to (98 m, 40.10 deg), hearing FY00, FY01 and FY05 (FY05's
//! position uncertain by 0.5 m), 0.1 deg bearing noise. Both sample sources:
//! the Gaussian about the estimate (what the follower node uses) and the
//! parametric bootstrap that re-solves the fix for every sample (the paper's
//! scheme). Drawing and choosing are also timed apart, to show which dominates.

use criterion::{criterion_group, criterion_main, Criterion};
use formation_keeping::fix::{
    solve, Bearing, FixOptions, FixRequest, Observation, Source, Transmitter,
};
use formation_keeping::geometry::{Cluster, Polar};
use formation_keeping::monte_carlo::{
    choose_target, draw_samples, endpoint_target, SampleSource, TargetProblem,
};
use nalgebra::Matrix2;
use std::hint::black_box;

const SAMPLES: usize = 10_000;
const SEED: u64 = 42;

/// The tests' problem, with the given sample source ("resolve" or "gaussian").
fn problem(gaussian: bool) -> TargetProblem {
    let cluster = Cluster::circle(0, 0, 9, 100.0).expect("the paper's circle is valid");
    let slot = |id| cluster.slot(id).expect("FY00..FY09 are members").position_m;
    let truth = Polar::from_deg(98.0, 40.10).to_cartesian();
    let heading = 0.4;
    let transmitters: Vec<Transmitter> = [0u16, 1, 5]
        .iter()
        .map(|&id| Transmitter {
            id,
            position_m: slot(id),
            covariance_m2: if id == 5 {
                Matrix2::identity() * 0.25
            } else {
                Matrix2::zeros()
            },
        })
        .collect();
    let bearings = transmitters
        .iter()
        .map(|t| {
            let d = t.position_m - truth;
            let b = d.y.atan2(d.x) - heading;
            Bearing {
                source: Source::Known(t.id),
                bearing_rad: b.sin().atan2(b.cos()),
            }
        })
        .collect();
    let request = FixRequest {
        transmitters,
        observation: Observation::Bearings(bearings),
        prior_m: slot(2),
        receiver_id: Some(2),
        options: FixOptions {
            bearing_stddev_rad: 0.1f64.to_radians(),
            ..FixOptions::default()
        },
    };
    let fix = solve(&request).expect("the Table A1 fix is well posed");
    TargetProblem {
        source: if gaussian {
            SampleSource::Gaussian {
                covariance_m2: fix.covariance_m2,
            }
        } else {
            SampleSource::Resolve(request)
        },
        fix_m: fix.position_m,
        slot_m: slot(2),
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        k1: 0.5,
        k2: 1.0,
        constraint_probability: 0.9,
    }
}

fn bench_monte_carlo(c: &mut Criterion) {
    let mut group = c.benchmark_group("monte_carlo");
    // Each iteration is milliseconds: ten samples of a few iterations each
    // keep the run short and the median stable.
    group.sample_size(10);
    for (name, gaussian) in [("gaussian", true), ("resolve", false)] {
        let p = problem(gaussian);
        let t = endpoint_target(&p, SEED, SAMPLES).expect("the target exists");
        assert_eq!(t.samples, SAMPLES, "every sample solves");
        group.bench_function(format!("endpoint_target_{name}_10k"), |b| {
            b.iter(|| endpoint_target(black_box(&p), SEED, SAMPLES))
        });
        group.bench_function(format!("draw_samples_{name}_10k"), |b| {
            b.iter(|| draw_samples(black_box(&p), SEED, 0..SAMPLES as u64))
        });
        let set = draw_samples(&p, SEED, 0..SAMPLES as u64);
        group.bench_function(format!("choose_target_{name}_10k"), |b| {
            b.iter(|| choose_target(black_box(&p), black_box(&set)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_monte_carlo);
criterion_main!(benches);
