//! The pooled estimator: exact recovery noise-free, efficiency against its own
//! Cramer-Rao bound under noise, exact odometry, and folding of old rounds.

use formation_keeping::cooperative::{
    ClusterEstimator, EstimatorConfig, EstimatorError, PooledCluster, ReceiverBearings,
    SharedRounds, MAX_POSITION_M,
};
use formation_keeping::geometry::{table_a1_positions_m, Cluster, UavId};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn cluster() -> Cluster {
    Cluster::circle(0, 0, 9, 100.0).unwrap()
}

/// Bearings every non-transmitter ring UAV (FY01 excluded: an anchor needs no fix)
/// measures to `transmitters` from `truth`, with random headings and noise.
fn round(
    truth: &[Vector2<f64>],
    transmitters: &[UavId],
    sigma_rad: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<ReceiverBearings> {
    (2..=9u16)
        .filter(|id| !transmitters.contains(id))
        .map(|receiver| {
            let psi: f64 = rng.random_range(-3.0..3.0);
            let p = truth[receiver as usize];
            ReceiverBearings {
                receiver,
                bearings: transmitters
                    .iter()
                    .map(|&t| {
                        let d = truth[t as usize] - p;
                        let n: f64 = rng.sample(StandardNormal);
                        (t, d.y.atan2(d.x) - psi + sigma_rad * n)
                    })
                    .collect(),
            }
        })
        .collect()
}

fn max_error(est: &ClusterEstimator, truth: &[Vector2<f64>]) -> f64 {
    est.estimates_m()
        .iter()
        .zip(truth)
        .map(|(e, t)| (e - t).norm())
        .fold(0.0, f64::max)
}

#[test]
fn one_noise_free_pooled_round_recovers_every_table_a1_position() {
    let truth = table_a1_positions_m();
    let mut est = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // FY00, FY01 and two displaced ring transmitters; the six receivers hear all four.
    let report = est
        .add_round(&round(&truth, &[0, 1, 2, 6], 0.0, &mut rng))
        .unwrap();
    let err = max_error(&est, &truth);
    println!(
        "one pooled round, noise-free: max position error {err:.3e} m after {} iterations",
        report.iterations
    );
    assert!(err < 1e-6, "{err}");
    // Including the two transmitters, which never measured anything themselves.
    for id in [2u16, 6] {
        assert!((est.estimate(id).unwrap().0 - truth[id as usize]).norm() < 1e-6);
    }
}

#[test]
fn displacement_since_a_round_is_carried_exactly() {
    let mut truth = table_a1_positions_m();
    let mut est = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    est.add_round(&round(&truth, &[0, 1, 2, 6], 0.0, &mut rng))
        .unwrap();
    // Everybody but the anchors flies somewhere; the old bearings still count.
    for id in 2..=9u16 {
        let delta = Vector2::new(id as f64 * 0.7 - 3.0, 2.0 - id as f64 * 0.3);
        truth[id as usize] += delta;
        est.apply_motion(id, delta).unwrap();
    }
    assert!(max_error(&est, &truth) < 1e-6);
    est.add_round(&round(&truth, &[0, 1, 4, 8], 0.0, &mut rng))
        .unwrap();
    assert!(max_error(&est, &truth) < 1e-6);
    assert_eq!(
        est.apply_motion(1, Vector2::new(1.0, 0.0)),
        Err(EstimatorError::AnchorMoved { id: 1 })
    );
}

/// Moves that are each finite can add up to where no UAV can be (two of
/// 1.5e308 m make an infinite estimate, and every plan after it fails): the
/// estimator refuses a move that takes an estimate past MAX_POSITION_M, and
/// the pool counts the moves still waiting for the same UAV.
#[test]
fn moves_that_add_up_past_any_formation_are_refused() {
    let mut est = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let far = Vector2::new(0.6 * MAX_POSITION_M, 0.0);
    est.apply_motion(4, far).unwrap();
    let err = est.apply_motion(4, far).unwrap_err();
    assert!(
        matches!(
            err,
            EstimatorError::OutOfRange {
                name: "estimate after the move (with the moves waiting), m",
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        est.estimate(4).unwrap().0.x < MAX_POSITION_M,
        "the refused move is not applied"
    );

    let fresh = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let mut pool = PooledCluster::new(fresh);
    let huge = Vector2::new(1.5e308, 0.0);
    assert!(pool.on_move(3, 1, huge).is_err(), "one move past the bound");
    pool.on_move(3, 1, far).unwrap();
    // The same move again (DDS may deliver it twice) is not counted twice.
    pool.on_move(3, 1, far).unwrap();
    let err = pool.on_move(3, 2, far).unwrap_err();
    assert!(matches!(err, EstimatorError::OutOfRange { .. }), "{err:?}");
    // Another UAV's moves are its own.
    pool.on_move(5, 2, far).unwrap();
    pool.settle();
    for id in [3, 5] {
        let (p, c) = pool.estimator().estimate(id).unwrap();
        assert!(
            p.x.is_finite() && p.x < MAX_POSITION_M,
            "FY{id:02} at {p:?}"
        );
        assert!(c.iter().all(|v| v.is_finite()), "FY{id:02}: {c:?}");
    }
    assert_eq!(pool.dropped_moves(), 0);

    // Moves that each pass with those waiting, but pass the bound on the way
    // when applied in round order (rounds 5, 6, 7: +far, +far, -far): the
    // one past it is dropped, not the round.
    let fresh = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let slot = fresh.estimate(4).unwrap().0;
    let mut pool = PooledCluster::new(fresh);
    for (round, delta) in [(6, far), (7, -far), (5, far)] {
        pool.on_move(4, round, delta).unwrap();
    }
    for round in 1..=8 {
        pool.pool(round, &[]).unwrap();
    }
    assert_eq!(pool.dropped_moves(), 1);
    let at = pool.estimator().estimate(4).unwrap().0;
    assert!((at - slot).norm() < 1e-6, "rounds 5 and 7 applied: {at:?}");
}

#[test]
fn pooled_estimator_attains_its_cramer_rao_bound() {
    // Ten rounds of a rotating schedule at 0.1 deg; the RMS error over many trials
    // must match the bound the estimator itself reports at the truth.
    let truth = table_a1_positions_m();
    let sigma = 0.1f64.to_radians();
    let schedule: [[UavId; 4]; 5] = [
        [0, 1, 2, 6],
        [0, 1, 4, 8],
        [0, 1, 3, 7],
        [0, 1, 5, 9],
        [0, 1, 2, 7],
    ];
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma,
        ..EstimatorConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let trials = 300;
    let mut sum_sq = 0.0;
    let mut bound = 0.0;
    for _ in 0..trials {
        let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
        for r in 0..10 {
            est.add_round(&round(&truth, &schedule[r % 5], sigma, &mut rng))
                .unwrap();
        }
        sum_sq += est
            .estimates_m()
            .iter()
            .zip(&truth)
            .map(|(e, t)| (e - t).norm_squared())
            .sum::<f64>();
        bound = est
            .cramer_rao_bounds(&truth)
            .unwrap()
            .iter()
            .map(|c| c.trace())
            .sum::<f64>();
    }
    let rms = (sum_sq / trials as f64).sqrt();
    let ratio = rms / bound.sqrt();
    println!("pooled estimator, 10 rounds at 0.1 deg: rms {rms:.4} m (all UAVs summed), bound {:.4} m, ratio {ratio:.3}", bound.sqrt());
    assert!((0.93..=1.07).contains(&ratio), "ratio {ratio}");
}

#[test]
fn folding_old_rounds_into_the_prior_keeps_the_estimate() {
    let truth = table_a1_positions_m();
    let sigma = 0.1f64.to_radians();
    let schedule: [[UavId; 4]; 4] = [[0, 1, 2, 6], [0, 1, 4, 8], [0, 1, 3, 7], [0, 1, 5, 9]];
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let rounds: Vec<_> = (0..12)
        .map(|r| round(&truth, &schedule[r % 4], sigma, &mut rng))
        .collect();
    let full = EstimatorConfig {
        bearing_stddev_rad: sigma,
        window_rounds: 64,
        ..EstimatorConfig::default()
    };
    let short = EstimatorConfig {
        window_rounds: 3,
        ..full
    };
    let mut a = ClusterEstimator::new(&cluster(), full).unwrap();
    let mut b = ClusterEstimator::new(&cluster(), short).unwrap();
    for r in &rounds {
        a.add_round(r).unwrap();
        b.add_round(r).unwrap();
    }
    let gap = a
        .estimates_m()
        .iter()
        .zip(b.estimates_m())
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max);
    let sd = a.estimate(5).unwrap().1.trace().sqrt();
    println!("window 3 vs 64: largest estimate difference {gap:.2e} m (1-sigma about {sd:.2e} m)");
    assert!(gap < 0.05 * sd, "{gap} vs sigma {sd}");
}

#[test]
fn bad_measurements_are_refused_by_name() {
    let truth = table_a1_positions_m();
    let mut est = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut r = round(&truth, &[0, 1, 2], 0.0, &mut rng);
    r[0].bearings.push((42, 0.1));
    assert_eq!(
        est.add_round(&r),
        Err(EstimatorError::UnknownUav {
            id: 42,
            cluster_id: 0
        })
    );
    let mut r = round(&truth, &[0, 1, 2], 0.0, &mut rng);
    r[0].bearings[1].1 = f64::NAN;
    assert!(matches!(
        est.add_round(&r),
        Err(EstimatorError::BadMeasurement { .. })
    ));
    let mut r = round(&truth, &[0, 1, 2], 0.0, &mut rng);
    let me = r[0].receiver;
    r[0].bearings.push((me, 0.3));
    assert!(matches!(
        est.add_round(&r),
        Err(EstimatorError::BadMeasurement { .. })
    ));
    assert!(ClusterEstimator::new(
        &cluster(),
        EstimatorConfig {
            initial_stddev_m: 0.0,
            ..EstimatorConfig::default()
        }
    )
    .is_err());
}

/// Everything the estimator would publish: every estimate and covariance.
fn snapshot(est: &ClusterEstimator) -> Vec<(Vector2<f64>, nalgebra::Matrix2<f64>)> {
    est.ids()
        .iter()
        .map(|&id| est.estimate(id).unwrap())
        .collect()
}

#[test]
fn a_round_contradicting_the_window_is_refused_and_changes_nothing() {
    // FY04 flies 5 m but the estimator is not told: round 2's bearings
    // contradict round 1 and the moves between them.
    for sigma_rad in [0.0, 1e-4] {
        let mut truth = table_a1_positions_m();
        let config = EstimatorConfig {
            bearing_stddev_rad: sigma_rad,
            ..EstimatorConfig::default()
        };
        let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        est.add_round(&round(&truth, &[0, 1, 2, 6], sigma_rad, &mut rng))
            .unwrap();
        let before = snapshot(&est);
        truth[4] += Vector2::new(5.0, 0.0);
        let refused = est
            .add_round(&round(&truth, &[0, 1, 3, 7], sigma_rad, &mut rng))
            .unwrap_err();
        match &refused {
            EstimatorError::Inconsistent {
                rms_residual_rad,
                limit_rad,
                sigmas,
            } => {
                assert!(rms_residual_rad > limit_rad, "{refused}");
                assert_eq!(*sigmas, 5.0);
            }
            other => panic!("expected Inconsistent, got {other:?}"),
        }
        assert!(refused.is_refused_round());
        assert!(refused.to_string().contains("contradict"), "{refused}");
        // Bit for bit as before: the round is not in the window either, so
        // a consistent round (told of the move) is taken afterwards.
        assert_eq!(snapshot(&est), before);
        est.apply_motion(4, Vector2::new(5.0, 0.0)).unwrap();
        est.add_round(&round(&truth, &[0, 1, 3, 7], sigma_rad, &mut rng))
            .unwrap();
        assert!(max_error(&est, &truth) < 0.5, "{}", max_error(&est, &truth));
    }
}

#[test]
fn consistent_noisy_rounds_are_never_refused() {
    // 200 rounds at the default check (5 sigmas), noise at the stated level.
    let sigma_rad = 2e-3;
    let truth = table_a1_positions_m();
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma_rad,
        window_rounds: 16,
        ..EstimatorConfig::default()
    };
    let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    let mut worst = 0.0f64;
    for k in 0..200 {
        let report = est
            .add_round(&round(&truth, sets[k % 3], sigma_rad, &mut rng))
            .unwrap();
        worst = worst.max(report.rms_residual_rad / sigma_rad);
    }
    println!("worst window RMS residual over 200 rounds: {worst:.3} sigmas");
    assert!(worst < 1.5, "{worst}");
}

#[test]
fn each_rounds_rise_of_the_cost_is_a_chi_square_on_its_degrees_of_freedom() {
    // Consistent rounds through a window that fills and folds: the rise each
    // round brings averages its degrees of freedom (a wrong prior term, or a
    // cost before the round read at the wrong point, moves the mean off 1),
    // and no round comes near the 25 per degree of freedom that refuses one.
    let sigma_rad = 1e-3;
    let mut truth = table_a1_positions_m();
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma_rad,
        window_rounds: 16,
        ..EstimatorConfig::default()
    };
    let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    let (mut chi_sum, mut dof_sum, mut worst) = (0.0, 0usize, 0.0f64);
    for k in 0..300 {
        let report = est
            .add_round(&round(&truth, sets[k % 3], sigma_rad, &mut rng))
            .unwrap();
        // The first has nothing before it to contradict: not tested alone.
        let dof = if k == 0 { 0 } else { 18 };
        assert_eq!(report.round_dof, dof, "six receivers, four bearings each");
        chi_sum += report.round_chi_square;
        dof_sum += report.round_dof;
        worst = worst.max(report.round_chi_square / report.round_dof as f64);
        // Told moves keep it consistent.
        let id: UavId = 2 + (k % 8) as u16;
        let delta = Vector2::new(0.3, -0.2);
        truth[id as usize] += delta;
        est.apply_motion(id, delta).unwrap();
    }
    let mean = chi_sum / dof_sum as f64;
    println!("round rise per degree of freedom: mean {mean:.3}, worst {worst:.3}");
    assert!((0.85..1.15).contains(&mean), "mean {mean}");
    assert!(worst < 4.0, "worst {worst}");
    // Second rounds, the UAVs drawn from the prior about their slots (the
    // first is not tested alone): the slots' prior, left out of the rise,
    // would add about its 16 unknowns' share of the step (0.13 of the
    // bearings' information here) if it were counted.
    let slots = table_a1_positions_m();
    let c = cluster();
    let (mut chi_sum, mut dof_sum) = (0.0, 0usize);
    for _ in 0..200 {
        let mut truth = slots.clone();
        for (k, p) in truth.iter_mut().enumerate().skip(2) {
            let slot = c.slot(k as UavId).unwrap().position_m;
            let n: [f64; 2] = [rng.sample(StandardNormal), rng.sample(StandardNormal)];
            *p = slot + Vector2::new(n[0], n[1]) * config.initial_stddev_m;
        }
        let mut fresh = ClusterEstimator::new(&c, config).unwrap();
        let first = fresh
            .add_round(&round(&truth, sets[0], sigma_rad, &mut rng))
            .unwrap();
        assert_eq!((first.round_dof, first.round_chi_square), (0, 0.0));
        let report = fresh
            .add_round(&round(&truth, sets[1], sigma_rad, &mut rng))
            .unwrap();
        chi_sum += report.round_chi_square;
        dof_sum += report.round_dof;
    }
    let mean = chi_sum / dof_sum as f64;
    println!("second round's rise per degree of freedom: mean {mean:.3}");
    assert!((0.8..1.2).contains(&mean), "second rounds: mean {mean}");
}

/// Test idea: the round's own test counted the rise of the prior on the
/// slots, so a prior that was wrong (the UAVs 24 sigmas off their slots)
/// refused the first round, and every first round after each fresh start:
/// the estimator never took a round. The slots' prior is left out.
#[test]
fn a_prior_that_is_wrong_refuses_no_round() {
    let truth = table_a1_positions_m();
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    for sigma_rad in [1e-3, 2e-3] {
        let config = EstimatorConfig {
            initial_stddev_m: 0.5,
            bearing_stddev_rad: sigma_rad,
            ..EstimatorConfig::default()
        };
        let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        for k in 0..10 {
            let report = est
                .add_round(&round(&truth, sets[k % 3], sigma_rad, &mut rng))
                .unwrap_or_else(|e| panic!("{sigma_rad} rad, round {k}: {e}"));
            assert!(
                report.round_chi_square <= 25.0 * report.round_dof as f64,
                "{report:?}"
            );
        }
    }
    // A weak first round (two receivers): the second moves the estimate far
    // against the tight prior, whose rise alone would pass the limit.
    let config = EstimatorConfig {
        initial_stddev_m: 0.5,
        bearing_stddev_rad: 1e-3,
        ..EstimatorConfig::default()
    };
    let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let mut weak = round(&truth, sets[0], 1e-3, &mut rng);
    weak.truncate(2);
    est.add_round(&weak).unwrap();
    for k in 1..10 {
        est.add_round(&round(&truth, sets[k % 3], 1e-3, &mut rng))
            .unwrap_or_else(|e| panic!("after a weak first round, round {k}: {e}"));
    }
}

/// Test idea: a round measured while a member was still flying contradicts
/// the window once; restarting from the slots for it threw away the window
/// (the 10-cluster demo with noise ended 7 m off where it ended 2.6 m off
/// before the round's own test). A first refusal by the round's own test
/// leaves the round out and keeps the estimator; a second in a row (the
/// formation is not where the window says) starts afresh.
#[test]
fn a_round_refused_by_its_own_test_is_left_out_once_then_the_pool_starts_afresh() {
    let sigma_rad = 1e-3;
    let mut truth = table_a1_positions_m();
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma_rad,
        ..EstimatorConfig::default()
    };
    let fresh = ClusterEstimator::new(&cluster(), config).unwrap();
    let slots = snapshot(&fresh);
    let mut pool = PooledCluster::new(fresh);
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    let mut r = 0u32;
    let mut next = |pool: &mut PooledCluster, truth: &[Vector2<f64>], rng: &mut ChaCha8Rng| {
        r += 1;
        pool.pool(r, &round(truth, sets[r as usize % 3], sigma_rad, rng))
    };
    for _ in 0..64 {
        next(&mut pool, &truth, &mut rng).unwrap();
    }
    // One round measured with FY04 10 m off (in flight), then back.
    let before = snapshot(pool.estimator());
    let mut flying = truth.clone();
    flying[4] += Vector2::new(10.0, 0.0);
    let refused = next(&mut pool, &flying, &mut rng).unwrap_err();
    assert!(
        matches!(refused, EstimatorError::RoundInconsistent { .. }),
        "{refused:?}"
    );
    assert!(!pool.last_refusal_restarted());
    assert_eq!(pool.refused_rounds(), 1);
    assert_eq!(snapshot(pool.estimator()), before, "the estimator kept");
    next(&mut pool, &truth, &mut rng).unwrap();
    assert!(max_error(pool.estimator(), &truth) < 0.5);
    // FY04 then moves 10 m unannounced for good: refused, left out, then
    // refused again and afresh from the slots.
    truth[4] += Vector2::new(10.0, 0.0);
    next(&mut pool, &truth, &mut rng).unwrap_err();
    assert!(!pool.last_refusal_restarted());
    let again = next(&mut pool, &truth, &mut rng).unwrap_err();
    assert!(again.is_refused_round(), "{again:?}");
    assert!(pool.last_refusal_restarted());
    assert_eq!(pool.refused_rounds(), 3);
    pool.settle();
    assert_eq!(snapshot(pool.estimator()), slots, "afresh from the slots");
}

#[test]
fn a_move_never_heard_of_is_refused_by_the_rounds_own_test_through_a_full_window() {
    // 64 rounds fill the window; then FY04 flies 10 m unannounced. The
    // window's RMS, diluted by the 64 rounds before, stays under its limit;
    // the round's own rise of the cost does not.
    let sigma_rad = 1e-3;
    let mut truth = table_a1_positions_m();
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma_rad,
        ..EstimatorConfig::default()
    };
    let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    for k in 0..64 {
        est.add_round(&round(&truth, sets[k % 3], sigma_rad, &mut rng))
            .unwrap();
    }
    let before = snapshot(&est);
    truth[4] += Vector2::new(10.0, 0.0);
    let refused = est
        .add_round(&round(&truth, sets[1], sigma_rad, &mut rng))
        .unwrap_err();
    match &refused {
        EstimatorError::RoundInconsistent {
            chi_square,
            dof,
            limit,
            sigmas,
        } => {
            assert_eq!(*dof, 18);
            assert_eq!(*sigmas, 5.0);
            assert_eq!(*limit, 25.0 * 18.0);
            assert!(chi_square > limit, "{refused}");
        }
        other => panic!("expected RoundInconsistent, got {other:?}"),
    }
    assert!(refused.is_refused_round());
    assert!(refused.to_string().contains("contradict"), "{refused}");
    assert_eq!(snapshot(&est), before);
    // The same round with the check off is taken, and the estimate is
    // pulled off by metres while the window's RMS still passes: what the
    // round's own test stops.
    let mut off = ClusterEstimator::new(
        &cluster(),
        EstimatorConfig {
            max_residual_sigmas: f64::INFINITY,
            ..config
        },
    )
    .unwrap();
    let mut truth = table_a1_positions_m();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for k in 0..64 {
        off.add_round(&round(&truth, sets[k % 3], sigma_rad, &mut rng))
            .unwrap();
    }
    truth[4] += Vector2::new(10.0, 0.0);
    let report = off
        .add_round(&round(&truth, sets[1], sigma_rad, &mut rng))
        .unwrap();
    println!(
        "taken unchecked: window RMS {:.2} sigmas, round rise {:.0} on {} dof",
        report.rms_residual_rad / sigma_rad,
        report.round_chi_square,
        report.round_dof
    );
    assert!(report.rms_residual_rad < 5.0 * sigma_rad, "{report:?}");
    let off_m = max_error(&off, &truth);
    println!("and the estimate is {off_m:.2} m off");
    assert!(off_m > 1.0, "{off_m}");
}

#[test]
fn a_solve_that_does_not_converge_is_refused_and_changes_nothing() {
    // One Gauss-Newton iteration cannot reach a 12 m offset from the slots.
    let truth = table_a1_positions_m();
    let config = EstimatorConfig {
        max_iterations: 1,
        ..EstimatorConfig::default()
    };
    let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
    let before = snapshot(&est);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let refused = est
        .add_round(&round(&truth, &[0, 1, 2, 6], 0.0, &mut rng))
        .unwrap_err();
    assert!(
        matches!(refused, EstimatorError::NotConverged { iterations: 1, last_step_m } if last_step_m > 1e-3),
        "{refused:?}"
    );
    assert!(refused.is_refused_round());
    assert_eq!(snapshot(&est), before);
}

#[test]
fn a_refused_round_restarts_the_pool_from_the_slots_and_drops_its_moves() {
    let mut truth = table_a1_positions_m();
    let fresh = ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap();
    let slots = snapshot(&fresh);
    let mut pool = PooledCluster::new(fresh);
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    pool.pool(1, &round(&truth, &[0, 1, 2, 6], 0.0, &mut rng))
        .unwrap();
    assert!(max_error(pool.estimator(), &truth) < 1e-6);
    // FY05 flies 4 m after round 1 unannounced; round 2 is refused. A move
    // of round 2 that waited, and a late copy of it, are dropped with it.
    truth[5] += Vector2::new(0.0, 4.0);
    pool.on_move(3, 2, Vector2::new(1.0, 0.0)).unwrap();
    let refused = pool
        .pool(2, &round(&truth, &[0, 1, 3, 7], 0.0, &mut rng))
        .unwrap_err();
    assert!(refused.is_refused_round(), "{refused:?}");
    assert_eq!(pool.refused_rounds(), 1);
    assert_eq!(pool.pooled_round(), 2, "the round is taken all the same");
    // Moves wait for the next round: settled, those kept would show.
    pool.settle();
    assert_eq!(snapshot(pool.estimator()), slots, "afresh from the slots");
    pool.on_move(3, 2, Vector2::new(1.0, 0.0)).unwrap();
    pool.on_move(4, 1, Vector2::new(1.0, 0.0)).unwrap();
    pool.settle();
    assert_eq!(
        snapshot(pool.estimator()),
        slots,
        "moves of before are dropped"
    );
    // A move of a later round is taken, and the next round pools again.
    pool.on_move(6, 3, Vector2::new(0.0, -2.0)).unwrap();
    truth[6] += Vector2::new(0.0, -2.0);
    pool.pool(3, &[]).unwrap();
    pool.pool(4, &round(&truth, &[0, 1, 2, 6], 0.0, &mut rng))
        .unwrap();
    let err = (pool.estimator().estimate(6).unwrap().0 - truth[6]).norm();
    assert!(err < 1e-6, "{err}");
}

/// One round's bearings and the displacements flown after them.
type FlownRound = (Vec<ReceiverBearings>, Vec<(UavId, Vector2<f64>)>);

/// Rounds of a cluster flying toward its slots, for the pools below: each
/// round's bearings (its transmitters rotate) and the displacements its
/// receivers fly after them.
fn flown_rounds(seed: u64, rounds: u32) -> Vec<FlownRound> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut truth = table_a1_positions_m();
    (1..=rounds)
        .map(|r| {
            let t = [0, 1, 2 + (r as u16 % 8)];
            let bearings = round(&truth, &t, 0.1f64.to_radians(), &mut rng);
            let moves: Vec<(UavId, Vector2<f64>)> = bearings
                .iter()
                .map(|rb| {
                    let d = Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
                    (rb.receiver, d)
                })
                .collect();
            for &(uav, d) in &moves {
                truth[uav as usize] += d;
            }
            (bearings, moves)
        })
        .collect()
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    /// Two followers learn a round's moves in different orders (each its own
    /// first, as it answers; the others from the next assignment, in its
    /// order; some before the round is pooled): their estimators stay equal
    /// to the bit. Added in arrival order, the prior's mean would be summed in
    /// different orders and round differently.
    #[test]
    fn the_moves_order_leaves_no_bit_of_the_estimate(
        seed in 0u64..1_000,
        own_a in 0usize..6,
        own_b in 0usize..6,
        early in 0usize..6,
    ) {
        let rounds = flown_rounds(seed, 8);
        let estimator = ClusterEstimator::new(
            &cluster(),
            // A short window: folded rounds make the prior's information
            // dense, and a move then shifts every entry of its mean.
            EstimatorConfig {
                bearing_stddev_rad: 0.1f64.to_radians(),
                window_rounds: 2,
                ..Default::default()
            },
        )
        .unwrap();
        let mut a = PooledCluster::new(estimator.clone());
        let mut b = PooledCluster::new(estimator);
        for (r, (bearings, moves)) in rounds.iter().enumerate() {
            let round = r as u32 + 1;
            let own = |k: usize| moves[k % moves.len()];
            // B heard one member's move before the round's bearings came in.
            let first = own(early);
            b.on_move(first.0, round, first.1).unwrap();
            a.pool(round, bearings).unwrap();
            b.pool(round, bearings).unwrap();
            let (oa, ob) = (own(own_a), own(own_b));
            a.on_move(oa.0, round, oa.1).unwrap();
            b.on_move(ob.0, round, ob.1).unwrap();
            for &(uav, d) in moves {
                a.on_move(uav, round, d).unwrap();
            }
            for &(uav, d) in moves.iter().rev() {
                b.on_move(uav, round, d).unwrap();
            }
            a.settle();
            b.settle();
            proptest::prop_assert!(
                a.estimator().same_bits(b.estimator()),
                "round {round}: the estimators differ"
            );
        }
    }
}

/// An estimator at the slots, weighting 0.1 deg bearings, and the first of
/// `flown_rounds(seed, _)`.
fn fresh_and_first_round(seed: u64) -> (ClusterEstimator, Vec<ReceiverBearings>) {
    let config = EstimatorConfig {
        bearing_stddev_rad: 0.1f64.to_radians(),
        ..Default::default()
    };
    let fresh = ClusterEstimator::new(&cluster(), config).unwrap();
    let (bearings, _) = flown_rounds(seed, 1).swap_remove(0);
    (fresh, bearings)
}

#[test]
fn a_round_solved_once_is_taken_only_by_an_estimator_equal_to_the_bit() {
    let (fresh, bearings) = fresh_and_first_round(3);
    let bearings = &bearings;
    let shared = SharedRounds::default();
    let mut alone = fresh.clone();
    let solved = alone.add_round(bearings).unwrap();
    let mut first = fresh.clone();
    assert_eq!(shared.add_round(&mut first, bearings), (Ok(solved), false));
    let mut second = fresh.clone();
    assert_eq!(shared.add_round(&mut second, bearings), (Ok(solved), true));
    assert!(second.same_bits(&alone) && first.same_bits(&alone));
    // A move too small to change a bit leaves the state the same; one of a
    // few ulps of the position (1e-13 m at about 100 m) does not: solved afresh.
    let mut unmoved = fresh.clone();
    unmoved.apply_motion(3, Vector2::new(1e-300, 0.0)).unwrap();
    assert!(unmoved.same_bits(&fresh));
    let mut moved = fresh.clone();
    moved.apply_motion(3, Vector2::new(1e-13, 0.0)).unwrap();
    assert!(!moved.same_bits(&fresh));
    let mut expected = moved.clone();
    let expected_report = expected.add_round(bearings).unwrap();
    assert_eq!(
        shared.add_round(&mut moved, bearings),
        (Ok(expected_report), false)
    );
    assert!(moved.same_bits(&expected));
    // One bit of the bearings apart (-0 for +0, whose sine differs in sign).
    let mut flipped = bearings.clone();
    flipped[0].bearings[0].1 = 0.0;
    let mut negated = flipped.clone();
    negated[0].bearings[0].1 = -0.0;
    let mut plus = fresh.clone();
    assert!(!shared.add_round(&mut plus, &flipped).1);
    let mut minus = fresh.clone();
    assert!(!shared.add_round(&mut minus, &negated).1);
    // And a refusal is shared as a refusal, the estimator left as it was.
    let bad = vec![ReceiverBearings {
        receiver: 4,
        bearings: vec![(0, f64::NAN), (1, 0.5)],
    }];
    let mut x = fresh.clone();
    let mut y = fresh.clone();
    let refused = shared.add_round(&mut x, &bad);
    assert!(matches!(
        refused,
        (Err(EstimatorError::BadMeasurement { .. }), false)
    ));
    assert_eq!(shared.add_round(&mut y, &bad), (refused.0, true));
    assert!(y.same_bits(&fresh));
}

#[test]
fn followers_solving_the_same_round_at_once_solve_it_once() {
    // Eight threads, as a cluster's followers on the workers of one process,
    // pool the same round into the same full window at the same moment: one
    // solves it (about 0.3 ms), the others wait for it and take its result.
    // Without the wait, most would find nothing solved yet and solve it too.
    let truth = table_a1_positions_m();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let config = EstimatorConfig {
        bearing_stddev_rad: 0.1f64.to_radians(),
        ..Default::default()
    };
    let mut full = ClusterEstimator::new(&cluster(), config).unwrap();
    for r in 0..config.window_rounds {
        let t = [0, 1, 2 + (r as u16 % 8)];
        full.add_round(&round(&truth, &t, 0.1f64.to_radians(), &mut rng))
            .unwrap();
    }
    let next = round(&truth, &[0, 1, 4], 0.1f64.to_radians(), &mut rng);
    let mut alone = full.clone();
    let expected = alone.add_round(&next).unwrap();
    for attempt in 0..5 {
        let shared = SharedRounds::default();
        let start = std::sync::Barrier::new(8);
        let taken: Vec<bool> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    s.spawn(|| {
                        let mut mine = full.clone();
                        start.wait();
                        let (result, taken) = shared.add_round(&mut mine, &next);
                        assert_eq!(result, Ok(expected));
                        assert!(mine.same_bits(&alone));
                        taken
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let solved = taken.iter().filter(|t| !**t).count();
        assert_eq!(solved, 1, "attempt {attempt}: {taken:?}");
    }
}

#[test]
fn a_round_taken_again_stays_kept_while_others_solve_their_own() {
    // Followers whose states left the others' solve their own rounds; the
    // round the others keep taking is not pushed out by them.
    let (fresh, bearings) = fresh_and_first_round(9);
    let bearings = &bearings;
    let shared = SharedRounds::default();
    assert!(!shared.add_round(&mut fresh.clone(), bearings).1);
    // Five others' states, each its own: each solves, and the first round,
    // taken again meanwhile, stays (the last taken is kept first).
    for k in 1..=5u32 {
        let mut own = fresh.clone();
        own.apply_motion(3, Vector2::new(1e-3 * f64::from(k), 0.0))
            .unwrap();
        assert!(!shared.add_round(&mut own, bearings).1);
        assert!(
            shared.add_round(&mut fresh.clone(), bearings).1,
            "after {k}"
        );
    }
}

/// Test idea: the round's own test refused a rise above `sigmas`² per degree
/// of freedom, so at the lowest setting allowed, 1 sigma, the limit was the
/// chi-square's mean and about half of all consistent rounds were refused
/// (two in a row restart the estimator). Its limit is now at least
/// MIN_ROUND_TEST_SIGMAS² per degree of freedom.
#[test]
fn at_the_lowest_check_level_consistent_rounds_pass_the_rounds_own_test() {
    use formation_keeping::cooperative::MIN_ROUND_TEST_SIGMAS;
    let sigma_rad = 1e-3;
    let mut truth = table_a1_positions_m();
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma_rad,
        window_rounds: 16,
        max_residual_sigmas: 1.0,
        ..EstimatorConfig::default()
    };
    let mut est = ClusterEstimator::new(&cluster(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    let (mut own, mut above_mean) = (0, 0);
    for k in 0..100 {
        match est.add_round(&round(&truth, sets[k % 3], sigma_rad, &mut rng)) {
            Ok(report) => {
                if report.round_chi_square > report.round_dof as f64 && report.round_dof > 0 {
                    above_mean += 1;
                }
            }
            Err(EstimatorError::RoundInconsistent { sigmas, .. }) => {
                assert_eq!(sigmas, MIN_ROUND_TEST_SIGMAS);
                own += 1;
            }
            Err(_) => {}
        }
        let id: UavId = 2 + (k % 8) as u16;
        let delta = Vector2::new(0.3, -0.2);
        truth[id as usize] += delta;
        est.apply_motion(id, delta).unwrap();
    }
    println!("rounds above the chi-square's mean: {above_mean}; refused by the own test: {own}");
    assert!(above_mean > 20, "the limit at 1 sigma would refuse these");
    assert_eq!(own, 0);
}

/// Test idea: a held refusal (a round left out by its own test) was ended by
/// any round taken, also one in which every receiver heard one transmitter:
/// such a round has no degree of freedom and tests nothing, yet the next
/// contradicting round was left out again instead of starting afresh. Only
/// a round the own test judged ends it now.
#[test]
fn a_round_that_tests_nothing_does_not_end_a_held_refusal() {
    let sigma_rad = 1e-3;
    let mut truth = table_a1_positions_m();
    let config = EstimatorConfig {
        bearing_stddev_rad: sigma_rad,
        ..EstimatorConfig::default()
    };
    let mut pool = PooledCluster::new(ClusterEstimator::new(&cluster(), config).unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let sets: [&[UavId]; 3] = [&[0, 1, 2, 6], &[0, 1, 4, 8], &[0, 1, 3, 7]];
    // A full window, which dilutes the contradiction below the window's test.
    for r in 1..=64u32 {
        pool.pool(r, &round(&truth, sets[r as usize % 3], sigma_rad, &mut rng))
            .unwrap();
    }
    // FY04 moves 10 m unannounced: left out once.
    truth[4] += Vector2::new(10.0, 0.0);
    let first = pool.pool(65, &round(&truth, sets[2], sigma_rad, &mut rng));
    assert!(
        matches!(first, Err(EstimatorError::RoundInconsistent { .. })),
        "{first:?}"
    );
    assert!(!pool.last_refusal_restarted());
    // A round of single bearings: taken, testing nothing.
    let mut single = round(&truth, sets[0], sigma_rad, &mut rng);
    for rb in &mut single {
        rb.bearings.truncate(1);
    }
    pool.pool(66, &single).unwrap();
    // The next contradicting round is the second in a row: afresh.
    let again = pool.pool(67, &round(&truth, sets[1], sigma_rad, &mut rng));
    assert!(
        matches!(again, Err(EstimatorError::RoundInconsistent { .. })),
        "{again:?}"
    );
    assert!(pool.last_refusal_restarted());
}

/// Test idea: the estimator could learn the bearings' noise (from the first
/// round's stated noise) only while it had taken no move either, so a
/// cluster whose first bearings were lost but whose moves came kept the
/// noise-free weighting for good (every round refused). It is reweighted
/// while no bearings are pooled, the moves kept.
#[test]
fn a_move_before_any_bearings_keeps_the_noise_learnable() {
    let mut pool =
        PooledCluster::new(ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap());
    let (slot, _) = pool.estimator().estimate(3).unwrap();
    pool.on_move(3, 0, Vector2::new(1.5, -0.5)).unwrap();
    pool.settle();
    assert_eq!(pool.reweight(2e-3), Ok(true));
    assert_eq!(pool.estimator().config().bearing_stddev_rad, 2e-3);
    let (moved, _) = pool.estimator().estimate(3).unwrap();
    assert_eq!(moved - slot, Vector2::new(1.5, -0.5), "the move kept");
    // Once bearings are pooled, the weighting stays.
    let truth = table_a1_positions_m();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let _ = pool.pool(1, &round(&truth, &[0, 1, 2, 6], 2e-3, &mut rng));
    assert_eq!(pool.reweight(1e-3), Ok(false));
    assert_eq!(pool.estimator().config().bearing_stddev_rad, 2e-3);
    assert!(pool.reweight(f64::NAN).is_err(), "refused, pooled or not");
    let mut fresh =
        PooledCluster::new(ClusterEstimator::new(&cluster(), EstimatorConfig::default()).unwrap());
    assert!(fresh.reweight(f64::NAN).is_err());
}
