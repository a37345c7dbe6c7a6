//! Configuration: the built-in data set, ROS 2 parameter files, and the errors
//! that name the parameter, the value and the allowed range.

use formation_keeping::config::{ConfigError, InitialPositions, PlanConfig};

fn yaml(body: &str) -> String {
    format!("/**:\n  ros__parameters:\n{body}")
}

#[test]
fn the_built_in_configuration_is_table_a1() {
    let c = PlanConfig::table_a1().unwrap();
    assert_eq!(c.formation.ring_size, 9);
    assert_eq!(c.formation.radius_m, 100.0);
    assert_eq!(c.assignment.max_ring_transmitters, 3);
    assert_eq!((c.target.k1, c.target.k2), (0.5, 1.0));
    match &c.formation.initial {
        InitialPositions::Explicit { rho_m, theta_deg } => {
            assert_eq!(rho_m[3], 112.0);
            assert_eq!(theta_deg[9], 320.28);
        }
        other => panic!("{other:?}"),
    }
    let f = c.formation.build().unwrap();
    let p = c.formation.initial_positions(&f, 0).unwrap();
    assert!((p[0][2].norm() - 98.0).abs() < 1e-12);
}

#[test]
fn unknown_parameters_are_errors_not_ignored() {
    let e = PlanConfig::from_yaml(&yaml("    formation:\n      radius: 100.0\n"), "t.yaml")
        .unwrap_err();
    assert!(
        matches!(&e, ConfigError::Unknown { name, .. } if name == "formation.radius"),
        "{e}"
    );
}

#[test]
fn use_sim_time_is_a_bool_and_false_since_the_nodes_run_on_the_system_clock() {
    PlanConfig::from_yaml(&yaml("    use_sim_time: false\n"), "t.yaml").unwrap();
    let e = PlanConfig::from_yaml(&yaml("    use_sim_time: true\n"), "t.yaml").unwrap_err();
    assert!(
        matches!(&e, ConfigError::OutOfRange { name, .. } if name == "use_sim_time")
            && e.to_string().contains("/clock"),
        "{e}"
    );
    let e = PlanConfig::from_yaml(&yaml("    use_sim_time: banana\n"), "t.yaml").unwrap_err();
    assert!(
        matches!(&e, ConfigError::WrongType { name, .. } if name == "use_sim_time"),
        "{e}"
    );
}

#[test]
fn out_of_range_values_name_parameter_value_and_range() {
    let e = PlanConfig::from_yaml(&yaml("    target:\n      k1: 1.5\n"), "t.yaml").unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("target.k1") && text.contains("1.5") && text.contains("[0, 1]"),
        "{text}"
    );
    let e =
        PlanConfig::from_yaml(&yaml("    formation:\n      ring_size: 2\n"), "t.yaml").unwrap_err();
    assert!(e.to_string().contains("formation.ring_size"), "{e}");
    let e = PlanConfig::from_yaml(&yaml("    simulation:\n      scheme: magic\n"), "t.yaml")
        .unwrap_err();
    assert!(e.to_string().contains("one of cooperative, paper"), "{e}");
}

#[test]
fn wrong_types_and_wrong_lengths_are_errors() {
    let e = PlanConfig::from_yaml(&yaml("    formation:\n      ring_size: nine\n"), "t.yaml")
        .unwrap_err();
    assert!(matches!(e, ConfigError::WrongType { .. }), "{e}");
    let e = PlanConfig::from_yaml(&yaml("    formation:\n      initial_rho_m: [0.0, 100.0]\n      initial_theta_deg: [0.0, 0.0]\n"), "t.yaml").unwrap_err();
    assert!(e.to_string().contains("exactly 10 values"), "{e}");
}

#[test]
fn anchors_must_start_at_their_slots() {
    let body = "    formation:\n      initial_rho_m: [0.0, 101.0, 100, 100, 100, 100, 100, 100, 100, 100]\n      initial_theta_deg: [0, 0, 40, 80, 120, 160, 200, 240, 280, 320]\n";
    let c = PlanConfig::from_yaml(&yaml(body), "t.yaml").unwrap();
    let f = c.formation.build().unwrap();
    let e = c.formation.initial_positions(&f, 0).unwrap_err();
    assert!(e.to_string().contains("FY01"), "{e}");
}

#[test]
fn random_initial_deviations_replay_with_the_seed() {
    let body = "    formation:\n      initial_radial_stddev_m: 5.0\n      initial_angular_stddev_deg: 2.0\n";
    let c = PlanConfig::from_yaml(&yaml(body), "t.yaml").unwrap();
    let f = c.formation.build().unwrap();
    let a = c.formation.initial_positions(&f, 7).unwrap();
    let b = c.formation.initial_positions(&f, 7).unwrap();
    let other = c.formation.initial_positions(&f, 8).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, other);
    // Anchors stay at their slots.
    assert_eq!(a[0][0], f.clusters[0].centre.position_m);
    assert_eq!(a[0][1], f.clusters[0].ring[0].position_m);
}

#[test]
fn more_transmitters_than_ring_uavs_and_ring_uavs_at_the_centre_are_refused() {
    let e = PlanConfig::from_yaml(
        &yaml(
            "    formation:\n      ring_size: 3\n    assignment:\n      max_ring_transmitters: 4\n",
        ),
        "t.yaml",
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("assignment.max_ring_transmitters"),
        "{e}"
    );
    let body = "    formation:\n      initial_rho_m: [0.0, 100.0, 0.0, 100, 100, 100, 100, 100, 100, 100]\n      initial_theta_deg: [0, 0, 40, 80, 120, 160, 200, 240, 280, 320]\n";
    let c = PlanConfig::from_yaml(&yaml(body), "t.yaml").unwrap();
    let f = c.formation.build().unwrap();
    let e = c.formation.initial_positions(&f, 0).unwrap_err();
    assert!(e.to_string().contains("initial_rho_m[2]"), "{e}");
}

#[test]
fn the_estimators_consistency_check_is_off_at_0_and_at_least_1_sigma_otherwise() {
    let read = |v: &str| {
        PlanConfig::from_yaml(
            &yaml(&format!("    estimator:\n      max_residual_sigmas: {v}\n")),
            "t.yaml",
        )
    };
    assert_eq!(
        PlanConfig::table_a1()
            .unwrap()
            .estimator
            .max_residual_sigmas,
        5.0
    );
    assert_eq!(
        read("0.0").unwrap().estimator.max_residual_sigmas,
        f64::INFINITY
    );
    assert_eq!(read("3.0").unwrap().estimator.max_residual_sigmas, 3.0);
    let e = read("0.5").unwrap_err().to_string();
    assert!(
        e.contains("estimator.max_residual_sigmas") && e.contains("0 (off) or 1..1e6"),
        "{e}"
    );
    assert!(read("-1.0").is_err());
}

/// Test idea: `max_ring_transmitters: 2` with a threshold below 1 passed the
/// checks, and the leader then failed every round (round 1's receivers are
/// all strongly deviated and listen to 3 ring transmitters): nothing was ever
/// published. It is refused naming both parameters; with a threshold of 1 (no
/// receiver strongly deviated) two transmitters are a program the leader
/// solves.
#[test]
fn two_ring_transmitters_need_a_threshold_of_one() {
    use formation_keeping::nodes::leader::Leader;
    let body = |threshold: f64| {
        yaml(&format!(
            "    assignment:\n      max_ring_transmitters: 2\n      strong_deviation_threshold: {threshold:?}\n"
        ))
    };
    let e = PlanConfig::from_yaml(&body(0.5), "t.yaml").unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("assignment.max_ring_transmitters = 2")
            && text.contains("strong_deviation_threshold = 0.5"),
        "{text}"
    );
    // Why: taken anyway, the leader plans no round.
    let mut refused = PlanConfig::table_a1().unwrap();
    refused.assignment.max_ring_transmitters = 2;
    let mut leader = Leader::new(refused, 0.0, "formation").unwrap();
    let bearings_of = |receiver: u16| formation_keeping::wire::BearingMeasurement {
        receiver_id: receiver,
        round: 0,
        bearings: vec![formation_keeping::wire::Bearing {
            transmitter_id: 0,
            bearing: 0.5,
        }],
        ..Default::default()
    };
    assert_eq!(leader.on_bearings(&bearings_of(2)), Ok(()));
    assert!(leader.next_round(0.0).is_err());
    // Its bearings were pooled: a late one is refused, as it would be once
    // the next round opened (before, it was taken and pooled on the retry,
    // after the moves that followed it).
    assert!(matches!(
        leader.on_bearings(&bearings_of(3)),
        Err(formation_keeping::nodes::leader::LeaderError::WrongRound { .. })
    ));
    // A round not planned keeps its number: the node's error names round 1,
    // and the next try is round 1 again.
    assert_eq!((leader.round(), leader.next_round_number()), (0, 1));
    assert!(leader.next_round(1.5).is_err());
    assert_eq!(leader.next_round_number(), 1);
    // A threshold of 1 is solved, round after round.
    let c = PlanConfig::from_yaml(&body(1.0), "t.yaml").unwrap();
    let mut leader = Leader::new(c, 0.0, "formation").unwrap();
    for round in 0..3 {
        let a = leader.next_round(round as f64 * 1.5).unwrap();
        assert!(a[0].transmitter_ids.len() <= 1 + 1 + 2, "{a:?}");
    }
}

/// Test idea: a ring of 1,000 (allowed) with K = 3 made the exact assignment
/// search about 1.7e11 listen sets a round, minutes in which the leader's node
/// handled nothing else. A program past MAX_ASSIGNMENT_SEARCHES is refused
/// with the count and the parameters to lower; the bound sits between a ring
/// of 186 and one of 187 at K = 3.
#[test]
fn an_assignment_too_large_to_solve_exactly_in_time_is_refused() {
    use formation_keeping::config::{assignment_searches, MAX_ASSIGNMENT_SEARCHES};
    let ring = |n: usize, k: usize| {
        PlanConfig::from_yaml(
            &yaml(&format!(
                "    formation:\n      ring_size: {n}\n    assignment:\n      max_ring_transmitters: {k}\n"
            )),
            "t.yaml",
        )
    };
    for (n, k) in [(1000, 3), (187, 3), (100, 10), (88, 4)] {
        let e = ring(n, k).unwrap_err().to_string();
        assert!(
            e.contains(&format!("1 cluster(s), each a ring of {n}"))
                && e.contains("formation.ring_size")
                && e.contains("assignment.max_ring_transmitters"),
            "{e}"
        );
    }
    for (n, k) in [(9, 3), (100, 3), (186, 3), (87, 4), (9, 9)] {
        ring(n, k).unwrap_or_else(|e| panic!("{n}, {k}: {e}"));
    }
    assert_eq!(assignment_searches(9, 3), 84.0 * 9.0);
    assert_eq!(assignment_searches(100, 3), 161_700.0 * 100.0);
    assert!(assignment_searches(186, 3) <= MAX_ASSIGNMENT_SEARCHES);
    assert!(assignment_searches(187, 3) > MAX_ASSIGNMENT_SEARCHES);
    // The leader solves the clusters in turn: 12 rings of 100 pass, 13 do
    // not (session 26 bounded one cluster's, whatever the clusters).
    let clusters = |c: usize, n: usize| {
        PlanConfig::from_yaml(
            &yaml(&format!(
                "    formation:
      clusters: {c}
      ring_size: {n}
    assignment:
      max_ring_transmitters: 3
"
            )),
            "t.yaml",
        )
    };
    clusters(12, 100).unwrap();
    let e = clusters(13, 100).unwrap_err().to_string();
    assert!(
        e.contains("13 cluster(s)") && e.contains("formation.clusters"),
        "{e}"
    );
    clusters(4096, 9).unwrap();
}

/// Test idea: an explicit initial position of 1e200 m overflowed the
/// deviation factors' statistics to NaN, which read as a perfect formation.
/// Positions past where the estimator believes any UAV can be are refused.
#[test]
fn initial_positions_past_the_estimators_range_are_refused() {
    let body = "    formation:\n      initial_rho_m: [0.0, 100.0, 1.0e200, 100, 100, 100, 100, 100, 100, 100]\n      initial_theta_deg: [0, 0, 40, 80, 120, 160, 200, 240, 280, 320]\n";
    let e = PlanConfig::from_yaml(&yaml(body), "t.yaml").unwrap_err();
    assert!(
        e.to_string().contains("formation.initial_rho_m[2]") && e.to_string().contains("1e7"),
        "{e}"
    );
    let body = body.replace("1.0e200", "1.0e7");
    PlanConfig::from_yaml(&yaml(&body), "t.yaml").unwrap();
}

/// Test idea: `uav_id` read -1 as "(not set)" (its internal default) and
/// offered -1 in the allowed range of -2's error. Each error now names what
/// was given, against [0, 65534].
#[test]
fn a_bad_uav_id_is_refused_naming_what_was_given() {
    use formation_keeping::config::ParamReader;
    use formation_keeping::params::{ParamMap, ParamValue};
    let read = |v: Option<ParamValue>| {
        let mut m = ParamMap::new();
        if let Some(v) = v {
            m.insert("uav_id".into(), v);
        }
        ParamReader::new(&m).uav_id().map_err(|e| e.to_string())
    };
    assert_eq!(read(Some(ParamValue::Integer(3))), Ok(3));
    assert_eq!(read(Some(ParamValue::Integer(65534))), Ok(65534));
    let missing = read(None).unwrap_err();
    assert!(
        missing.contains("(not set)") && missing.contains("[0, 65534]"),
        "{missing}"
    );
    for (v, shown) in [(-1, "= -1 "), (-2, "= -2 "), (65535, "= 65535 ")] {
        let e = read(Some(ParamValue::Integer(v))).unwrap_err();
        assert!(e.contains(shown) && e.contains("[0, 65534]"), "{v}: {e}");
        assert!(!e.contains("not set") && !e.contains("[-1"), "{v}: {e}");
    }
    let e = read(Some(ParamValue::Double(3.0))).unwrap_err();
    assert!(e.contains("uav_id") && e.contains("integer"), "{e}");
}
