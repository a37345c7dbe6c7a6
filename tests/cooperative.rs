//! The pooled estimator: exact recovery noise-free, efficiency against its own
//! Cramer-Rao bound under noise, exact odometry, and folding of old rounds.

use formation_keeping::cooperative::{
    ClusterEstimator, EstimatorConfig, EstimatorError, ReceiverBearings,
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
