//! Monte Carlo endpoint targets: the slot when nothing is uncertain, bit-for-bit
//! replay with a seed, and the same answer however the samples are split.

use formation_keeping::fix::{
    solve, Bearing, FixOptions, FixRequest, Observation, Source, Transmitter,
};
use formation_keeping::geometry::{Cluster, Polar};
use formation_keeping::monte_carlo::{
    choose_target, draw_samples, endpoint_target, SampleSource, TargetError, TargetProblem,
};
use nalgebra::{Matrix2, Vector2};

/// FY02 displaced to (98 m, 40.10 deg), hearing FY00, FY01, FY05 (slots), heading 0.4 rad.
fn problem(sigma_rad: f64, transmitter_sigma_m: f64) -> TargetProblem {
    let cluster = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let truth = Polar::from_deg(98.0, 40.10).to_cartesian();
    let heading = 0.4;
    let transmitters: Vec<Transmitter> = [0u16, 1, 5]
        .iter()
        .map(|&id| Transmitter {
            id,
            position_m: cluster.slot(id).unwrap().position_m,
            covariance_m2: if id == 5 {
                Matrix2::identity() * transmitter_sigma_m.powi(2)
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
        prior_m: cluster.slot(2).unwrap().position_m,
        receiver_id: Some(2),
        options: FixOptions {
            bearing_stddev_rad: sigma_rad,
            ..FixOptions::default()
        },
    };
    let fix = solve(&request).unwrap();
    TargetProblem {
        source: SampleSource::Resolve(request),
        fix_m: fix.position_m,
        slot_m: cluster.slot(2).unwrap().position_m,
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        k1: 0.5,
        k2: 1.0,
        constraint_probability: 0.9,
    }
}

fn request_of(p: &TargetProblem) -> &FixRequest {
    match &p.source {
        SampleSource::Resolve(r) => r,
        SampleSource::Gaussian { .. } => unreachable!("these problems re-solve"),
    }
}

#[test]
fn noise_free_target_is_the_slot() {
    let p = problem(0.0, 0.0);
    for samples in [1, 100] {
        let t = endpoint_target(&p, 11, samples).unwrap();
        assert!(
            (t.target_m - p.slot_m).norm() < 1e-9,
            "{:?}",
            t.target_m - p.slot_m
        );
        assert_eq!(t.samples, samples);
        assert_eq!(t.constraint_probability, 1.0);
        assert!(t.constraint_met);
        assert!(t.expected_cost < 1e-9);
        assert!((t.displacement_m - (p.slot_m - p.fix_m)).norm() < 1e-12);
    }
}

#[test]
fn same_seed_gives_the_same_target_bit_for_bit() {
    let p = problem(0.1f64.to_radians(), 0.5);
    let a = endpoint_target(&p, 42, 2000).unwrap();
    let b = endpoint_target(&p, 42, 2000).unwrap();
    assert_eq!(a.target_m.x.to_bits(), b.target_m.x.to_bits());
    assert_eq!(a.target_m.y.to_bits(), b.target_m.y.to_bits());
    assert_eq!(a, b);
    let c = endpoint_target(&p, 43, 2000).unwrap();
    assert_ne!(a.target_m, c.target_m, "another seed draws other samples");
}

#[test]
fn splitting_the_samples_over_two_calls_changes_nothing() {
    let p = problem(0.1f64.to_radians(), 0.5);
    let whole = draw_samples(&p, 9, 0..1000);
    let first = draw_samples(&p, 9, 0..371);
    let second = draw_samples(&p, 9, 371..1000);
    let joined = first.merge(second).unwrap();
    assert_eq!(joined, whole);
    assert_eq!(
        choose_target(&p, &joined).unwrap(),
        choose_target(&p, &whole).unwrap()
    );
    // Ranges that do not join, or other seeds, are refused.
    assert!(draw_samples(&p, 9, 0..10)
        .merge(draw_samples(&p, 9, 11..20))
        .is_err());
    assert!(draw_samples(&p, 9, 0..10)
        .merge(draw_samples(&p, 8, 10..20))
        .is_err());
}

#[test]
fn samples_scatter_like_the_fix_covariance() {
    // The bootstrap offsets should have the covariance the fix reports.
    let p = problem(0.05f64.to_radians(), 0.0);
    let fix = solve(request_of(&p)).unwrap();
    let set = draw_samples(&p, 5, 0..4000);
    let n = set.offsets_m().len() as f64;
    let mean: Vector2<f64> = set.offsets_m().iter().sum::<Vector2<f64>>() / n;
    let cov = set
        .offsets_m()
        .iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix2<f64>>()
        / n;
    let ratio = cov.trace() / fix.covariance_m2.trace();
    assert!(
        (0.9..1.1).contains(&ratio),
        "sample trace / reported trace = {ratio}"
    );
}

#[test]
fn noisy_target_is_near_the_slot_and_reports_cost_and_probability() {
    let p = problem(0.1f64.to_radians(), 0.5);
    let t = endpoint_target(&p, 3, 3000).unwrap();
    let fix = solve(request_of(&p)).unwrap();
    // The target differs from the slot only by the sample scatter's median offset.
    assert!((t.target_m - p.slot_m).norm() < 3.0 * fix.covariance_m2.trace().sqrt() + 0.5);
    assert!((0.0..=1.0).contains(&t.constraint_probability));
    assert!(t.expected_cost > 0.0 && t.expected_cost.is_finite());
    assert_eq!(t.samples + t.failed_samples, 3000);
    // The chosen target is no worse than flying straight to the slot: evaluate the
    // same samples with the slot as the target.
    let set = draw_samples(&p, 3, 0..3000);
    let slot = formation_keeping::geometry::to_polar(p.slot_m);
    let cost_at = |target: Vector2<f64>| {
        set.offsets_m()
            .iter()
            .map(|e| {
                let q = formation_keeping::geometry::to_polar(target + e);
                let dr = (q.rho_m - slot.rho_m).abs();
                let dt = formation_keeping::geometry::wrap_angle_deg(
                    (q.theta_rad - slot.theta_rad).to_degrees(),
                )
                .abs();
                p.distance_weight * dr + p.angle_weight * dt
            })
            .sum::<f64>()
            / set.offsets_m().len() as f64
    };
    assert!(
        (cost_at(t.target_m) - t.expected_cost).abs() < 1e-12,
        "reported cost is the sample mean"
    );
    if t.constraint_met {
        // Feasible targets may cost more than the slot only to meet the constraints.
        assert!(t.constraint_probability >= p.constraint_probability);
    } else {
        assert!(
            t.expected_cost <= cost_at(p.slot_m) + 1e-12,
            "{} vs {}",
            t.expected_cost,
            cost_at(p.slot_m)
        );
    }
}

#[test]
fn out_of_range_parameters_are_named() {
    let mut p = problem(0.0, 0.0);
    p.k1 = 1.5;
    let e = endpoint_target(&p, 0, 10).unwrap_err();
    assert!(
        matches!(e, TargetError::OutOfRange { name: "k1", .. }),
        "{e}"
    );
    let mut p = problem(0.0, 0.0);
    p.slot_m = Vector2::zeros();
    assert!(matches!(
        endpoint_target(&p, 0, 10),
        Err(TargetError::SlotAtCentre { .. })
    ));
}

#[test]
fn gaussian_samples_replay_split_and_scatter_with_their_covariance() {
    let mut p = problem(0.0, 0.0);
    let covariance = Matrix2::new(0.04, 0.01, 0.01, 0.09);
    p.source = SampleSource::Gaussian {
        covariance_m2: covariance,
    };
    let whole = draw_samples(&p, 4, 0..5000);
    let joined = draw_samples(&p, 4, 0..1234)
        .merge(draw_samples(&p, 4, 1234..5000))
        .unwrap();
    assert_eq!(whole, joined);
    let n = whole.offsets_m().len() as f64;
    let cov = whole
        .offsets_m()
        .iter()
        .map(|e| e * e.transpose())
        .sum::<Matrix2<f64>>()
        / n;
    assert!((cov - covariance).abs().max() < 0.01, "{cov}");
    // A zero covariance is a known position: the target is the slot.
    p.source = SampleSource::Gaussian {
        covariance_m2: Matrix2::zeros(),
    };
    let t = endpoint_target(&p, 4, 10).unwrap();
    assert!((t.target_m - p.slot_m).norm() < 1e-9);
}

#[test]
fn a_uav_within_its_uncertainty_of_its_slot_is_sent_to_the_slot_not_away() {
    // Already at the slot, 0.3 m uncertain: no move can halve an unknown deviation
    // with 90 % probability; the target must stay the cost optimum, near the slot.
    let mut p = problem(0.0, 0.0);
    p.fix_m = p.slot_m;
    p.source = SampleSource::Gaussian {
        covariance_m2: Matrix2::identity() * 0.09,
    };
    let t = endpoint_target(&p, 8, 4000).unwrap();
    assert!(!t.constraint_met);
    assert!(
        (t.target_m - p.slot_m).norm() < 0.05,
        "{:?}",
        t.target_m - p.slot_m
    );
}

#[test]
fn unsigned_angle_samples_scatter_like_the_fix_covariance() {
    // Angles that share a transmitter share its noise: resampling them
    // independently would shrink the scatter to 2/3 of the truth here.
    unsigned_angle_samples_scatter(&[(0, 1), (0, 2), (1, 2)], None);
}

/// Test idea: with an anonymous transmitter (FY05, unnamed), the noise of an
/// angle with an anonymous end was taken with sign +1, but angles sharing a
/// transmitter share its noise through the angles' true signs: listed as
/// (FY05, FY00), whose sign is -1, the perturbed angles were no longer
/// consistent and the samples scattered 0.19 of the fix's covariance, an
/// overconfident target. The sign is now that of the identified transmitter.
#[test]
fn unsigned_angle_samples_with_an_anonymous_transmitter_scatter_like_the_fix() {
    unsigned_angle_samples_scatter(&[(2, 0), (0, 1), (1, 2)], Some(2));
    unsigned_angle_samples_scatter(&[(0, 2), (1, 0), (2, 1)], Some(2));
}

/// The angles `pairs` between the bearings of `problem`'s FY00, FY01 and
/// FY05 (indices 0, 1, 2), the one at `anonymous` unnamed: the Monte Carlo
/// samples' scatter is the fix's covariance.
fn unsigned_angle_samples_scatter(pairs: &[(usize, usize)], anonymous: Option<usize>) {
    let p = problem(0.05f64.to_radians(), 0.0);
    let SampleSource::Resolve(signed) = &p.source else {
        unreachable!()
    };
    let Observation::Bearings(b) = &signed.observation else {
        unreachable!()
    };
    let angle = |i: usize, j: usize| {
        let d = b[i].bearing_rad - b[j].bearing_rad;
        d.sin().atan2(d.cos()).abs()
    };
    let id = |i: usize| match b[i].source {
        _ if Some(i) == anonymous => Source::Unknown(0),
        s => s,
    };
    let mut unsigned = signed.clone();
    unsigned.observation = Observation::Angles(
        pairs
            .iter()
            .map(|&(i, j)| formation_keeping::fix::Angle {
                a: id(i),
                b: id(j),
                angle_rad: angle(i, j),
            })
            .collect(),
    );
    let fix = solve(&unsigned).unwrap();
    let q = TargetProblem {
        source: SampleSource::Resolve(unsigned),
        fix_m: fix.position_m,
        ..p
    };
    let set = draw_samples(&q, 6, 0..4000);
    let n = set.offsets_m().len() as f64;
    let mean: Vector2<f64> = set.offsets_m().iter().sum::<Vector2<f64>>() / n;
    let cov = set
        .offsets_m()
        .iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix2<f64>>()
        / n;
    let ratio = cov.trace() / fix.covariance_m2.trace();
    assert!(
        (0.9..1.1).contains(&ratio),
        "{pairs:?}: sample trace / reported trace = {ratio}"
    );
}

#[test]
fn no_target_near_the_chosen_one_is_better() {
    // The search's answer is a local optimum, judged by plain polar coordinates
    // sample by sample: no step along or across the circle, from just above the
    // search's last step up to 10 cm, is feasible where it is not, or cheaper
    // while as feasible.
    let mut gaussian = problem(0.0, 0.0);
    gaussian.source = SampleSource::Gaussian {
        covariance_m2: Matrix2::new(0.25, 0.05, 0.05, 0.16),
    };
    for p in [problem(0.1f64.to_radians(), 0.5), gaussian] {
        let set = draw_samples(&p, 3, 0..3000);
        let t = choose_target(&p, &set).unwrap();
        let slot = formation_keeping::geometry::to_polar(p.slot_m);
        let deviation = |q: Vector2<f64>| {
            let q = formation_keeping::geometry::to_polar(q);
            (
                (q.rho_m - slot.rho_m).abs(),
                formation_keeping::geometry::wrap_angle_deg(
                    (q.theta_rad - slot.theta_rad).to_degrees(),
                )
                .abs(),
            )
        };
        let score = |target: Vector2<f64>| {
            let (mut cost, mut held) = (0.0, 0usize);
            for e in set.offsets_m() {
                let (dr, dt) = deviation(target + e);
                let (dr0, dt0) = deviation(p.fix_m + e);
                cost += p.distance_weight * dr + p.angle_weight * dt;
                held += usize::from(dr <= p.k1 * dr0 && dt <= p.k2 * dt0);
            }
            let n = set.offsets_m().len() as f64;
            (held as f64 / n >= p.constraint_probability, cost / n)
        };
        let (feasible, cost) = score(t.target_m);
        assert_eq!(feasible, t.constraint_met);
        assert!((cost - t.expected_cost).abs() < 1e-12);
        let at = formation_keeping::geometry::to_polar(t.target_m);
        for step_m in [3e-5, 1e-4, 1e-3, 1e-2, 1e-1] {
            for (dr, dt) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                let q = Polar {
                    rho_m: at.rho_m + dr * step_m,
                    theta_rad: at.theta_rad + dt * step_m / slot.rho_m,
                };
                let (f, c) = score(q.to_cartesian());
                let more_feasible = f && !feasible;
                let cheaper = f == feasible && c < cost - 1e-12;
                assert!(
                    !more_feasible && !cheaper,
                    "a step of {step_m} m ({dr}, {dt}) is better: {f} {c} against {feasible} {cost}"
                );
            }
        }
    }
}

/// Test idea: `endpoint_target(p, seed, usize::MAX)` aborted in
/// `Vec::with_capacity` ("capacity overflow") instead of answering with an
/// error; a valid rank-one covariance of 1e200 m^2 overflowed the
/// determinant of the positive semi-definite check and was refused.
#[test]
fn a_sample_count_past_the_bound_and_a_huge_covariance_are_answered() {
    use formation_keeping::monte_carlo::MAX_SAMPLES;
    let p = problem(0.0, 0.0);
    for samples in [usize::MAX, MAX_SAMPLES + 1] {
        let e = endpoint_target(&p, 0, samples).unwrap_err();
        assert!(
            matches!(
                e,
                TargetError::OutOfRange {
                    name: "samples",
                    ..
                }
            ),
            "{e}"
        );
    }
    let mut p = problem(0.0, 0.0);
    p.source = SampleSource::Gaussian {
        covariance_m2: Matrix2::new(1e200, 1e200, 1e200, 1e200),
    };
    let r = endpoint_target(&p, 4, 10);
    assert!(
        matches!(&r, Ok(t) if t.target_m.iter().all(|v| v.is_finite())),
        "{r:?}"
    );
    // Still refused: an indefinite one, at any scale.
    for s in [1.0, 1e200] {
        p.source = SampleSource::Gaussian {
            covariance_m2: Matrix2::new(s, 2.0 * s, 2.0 * s, s),
        };
        let e = endpoint_target(&p, 4, 10).unwrap_err();
        assert!(
            matches!(
                e,
                TargetError::OutOfRange {
                    name: "covariance_m2",
                    ..
                }
            ),
            "{e}"
        );
    }
}
