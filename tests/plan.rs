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
