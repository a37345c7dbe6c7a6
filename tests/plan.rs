//! The round-by-round simulation (`formation plan`) on the paper's Table A1,
//! run with the paper's scheme (the cooperative scheme: tests/convergence.rs).

use formation_keeping::config::PlanConfig;
use formation_keeping::simulation::Simulation;

fn run(
    rounds: usize,
    noise_deg: f64,
    seed: u64,
) -> (
    Vec<formation_keeping::simulation::RoundReport>,
    formation_keeping::simulation::PlanSummary,
) {
    let mut c = PlanConfig::table_a1().unwrap();
    c.simulation.rounds = rounds;
    c.simulation.bearing_noise_deg = noise_deg;
    c.simulation.seed = seed;
    c.simulation.scheme = "paper".into();
    let mut sim = Simulation::new(c).unwrap();
    let mut reports = Vec::new();
    let summary = sim.run(|r| reports.push(r.clone())).unwrap();
    (reports, summary)
}

#[test]
fn table_a1_starts_where_the_paper_says() {
    let (_, s) = run(0, 0.0, 0);
    assert!((s.initial.max_radial_error_m - 12.0).abs() < 1e-9);
    assert!((s.initial.max_angular_error_deg - 0.28).abs() < 1e-9);
}

#[test]
fn the_paper_scheme_improves_table_a1_but_stalls_as_the_model_warns() {
    let (reports, s) = run(10, 0.0, 0);
    for r in &reports {
        assert_eq!(r.transmitters[0], 0, "FY00 always transmits");
        assert!(r.transmitters.len() <= 4);
        assert_eq!(
            r.failed_receivers, 0,
            "round {}: {:?}",
            r.round, r.receivers
        );
    }
    println!("paper scheme, Table A1, noise-free: initial rms {:.4} m, final rms {:.4} m, final max radial {:.4} m, max angular {:.4} deg",
        s.initial.rms_position_error_m, s.final_errors.rms_position_error_m, s.final_errors.max_radial_error_m, s.final_errors.max_angular_error_deg);
    assert!(s.final_errors.rms_position_error_m < 0.5 * s.initial.rms_position_error_m);
    // Model section 5: eps from believed positions is all zero after the first move,
    // so the schedule repeats itself from round 2 on.
    for w in reports[1..].windows(2) {
        assert_eq!(w[0].transmitters, w[1].transmitters);
    }
}

#[test]
fn a_seed_replays_a_noisy_run_exactly() {
    let (a, _) = run(4, 0.1, 17);
    let (b, _) = run(4, 0.1, 17);
    let (c, _) = run(4, 0.1, 18);
    // Compare as JSON: a failed receiver's NaN fix error is null there, so replays
    // compare equal even then.
    let json =
        |r: &Vec<formation_keeping::simulation::RoundReport>| serde_json::to_string(r).unwrap();
    assert_eq!(json(&a), json(&b));
    assert_ne!(json(&a), json(&c));
}

/// Test idea: `plan --scheme paper --drop 0.9` gave the run of `--drop 0`
/// byte for byte (the paper scheme never drew the drops), so `--compare`
/// set a lossy cooperative run against a lossless paper one. A receiver
/// whose bearings are lost now neither measures nor moves, with the same
/// draws as the cooperative scheme.
#[test]
fn the_paper_scheme_loses_bearings_as_the_cooperative_one_does() {
    use formation_keeping::simulation::bearings_dropped;
    let lossy = |p: f64| {
        let mut c = PlanConfig::table_a1().unwrap();
        c.simulation.rounds = 3;
        c.simulation.scheme = "paper".into();
        c.simulation.bearing_drop_probability = p;
        let config = c.clone();
        let mut sim = Simulation::new(c).unwrap();
        let mut reports = Vec::new();
        sim.run(|r| reports.push(r.clone())).unwrap();
        (config, reports)
    };
    let (_, whole) = lossy(0.0);
    let (config, dropped) = lossy(0.9);
    // Round 1 starts from the same state: the same receivers, less the lost.
    let mut lost = 0;
    for r in &whole[0].receivers {
        let gone = bearings_dropped(&config, 1, r.uav_id);
        let heard = dropped[0].receivers.iter().any(|x| x.uav_id == r.uav_id);
        assert_eq!(heard, !gone, "round 1 FY{:02}", r.uav_id);
        lost += usize::from(gone);
    }
    assert!(lost > 0);
    // Later rounds: no receiver whose bearings were lost is in the report.
    for d in &dropped {
        for r in &d.receivers {
            assert!(
                !bearings_dropped(&config, d.round, r.uav_id),
                "round {} FY{:02}",
                d.round,
                r.uav_id
            );
        }
    }
    assert_ne!(
        whole.last().unwrap().errors,
        dropped.last().unwrap().errors,
        "the lost receivers did not move"
    );
}
