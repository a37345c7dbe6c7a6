//! Test idea: the whole system as separate processes, as a user would launch it
//! (one leader, one fake formation, a follower and a trajectory node per ring UAV
//! in its /fyNN namespace, all from the same parameter file), converges on Table
//! A1 over DDS, and under 0.1 deg noise it flies, round by round, the formation
//! `formation plan` computes for the same parameters and seed. The noise-free run
//! flies its setpoints in a travelling world frame; in the noisy one, half the
//! UAVs run their follower and trajectory node composed in one process. The figures come
//! from the fake formation's `/formation/truth` topic. Runs in a private network
//! namespace.

mod dds_peer;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use formation_keeping::config::PlanConfig;
use formation_keeping::ros::qos;
use formation_keeping::simulation::Simulation;
use formation_keeping::wire::{FormationTruth, TrajectorySetpoint};
use futures::StreamExt;
use procs::Procs;
use std::time::Duration;

const DOMAIN: u16 = 27;

/// One system at a time: 20 processes each are enough for 2 cores.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A UAV's largest setpoint jump at a new plan, m, and the new plans seen.
type Jumps = (f64, u32);

/// What a run saw: the truths by round, each watched UAV's [`Jumps`], and each
/// process's "targets taken" shutdown lines (trajectory nodes) and "pooled
/// rounds taken" lines (followers composed with others).
type Run = (
    Vec<FormationTruth>,
    Vec<(u16, Jumps)>,
    Vec<(String, String)>,
);

/// One run of the system: `extra` parameters for every node (and
/// `trajectory_extra` for the trajectory nodes; `composed`: the odd UAVs run
/// their two nodes in `uav_nodes` processes, FY05, FY07 and FY09 all in one),
/// FY03's follower or the leader
/// killed and restarted after a round, until the truth of round `rounds` (or
/// `stop_below_m`) is seen.
#[derive(Clone, Copy, Default)]
struct Scenario<'a> {
    extra: &'a [&'a str],
    trajectory_extra: &'a [&'a str],
    composed: bool,
    restart_leader_after: Option<u32>,
    restart_follower_after: Option<u32>,
    rounds: u32,
    stop_below_m: f64,
}

/// Runs the 20 processes of `s`; returns the truths by round and, for every
/// UAV but FY03, the largest jump of its setpoints when a new plan starts (see
/// [`replan_jump_m`]) and how many new plans it saw.
///
/// If not even round 0's truth arrives (transient local: it would arrive
/// however late the test matched), the system is started once more, with
/// the first attempt's logs printed: RustDDS 0.15 discovery has been seen,
/// rarely, to stall a participant at start with 20 on one host, which is not
/// what this test is about. A second stall fails the test.
///
/// Likewise when a node never comes up: RustDDS 0.15 can deadlock a
/// participant while it creates its endpoints under a discovery burst (seen
/// in CI with a composed `uav_nodes` process: its follower started, its
/// trajectory node never did, and at SIGTERM it needed the shutdown
/// deadline). Every process must log its start lines before the leader
/// starts the rounds; if one does not within 30 s, the attempt is stopped,
/// its logs printed, and the system started again (three attempts at most).
fn run_system(s: Scenario) -> Run {
    for attempt in 1..=3 {
        match run_system_once(s) {
            Ok(run) if !run.0.is_empty() || attempt == 3 => return run,
            Ok(_) => println!(
                "attempt {attempt}: no truth at all (logs above); starting the system once more"
            ),
            Err(not_started) => {
                assert!(attempt < 3, "nodes never started, 3 times: {not_started}");
                println!("attempt {attempt}: {not_started}; starting the system once more");
            }
        }
    }
    unreachable!("the third attempt returns")
}

/// One attempt; `Err` names the nodes that never started.
fn run_system_once(s: Scenario) -> Result<Run, String> {
    let Scenario {
        extra,
        trajectory_extra,
        composed,
        restart_leader_after,
        restart_follower_after,
        rounds,
        stop_below_m,
    } = s;
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml").to_string();
    let ros = |own: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec!["--ros-args".into(), "--params-file".into(), params.clone()];
        for p in extra {
            v.push("-p".into());
            v.push((*p).into());
        }
        v.extend(own.iter().map(|s| s.to_string()));
        v
    };
    let domain = DOMAIN.to_string();
    let env = [("ROS_DOMAIN_ID", domain.as_str())];
    let mut procs = Procs::new("system");
    // The lines each process logs once its nodes have started.
    let mut started: Vec<(usize, Vec<&str>)> = Vec::new();
    let k = procs.spawn(
        "fake formation",
        env!("CARGO_BIN_EXE_fake_formation_node"),
        &ros(&[]),
        &env,
    );
    started.push((k, vec!["simulating"]));
    let mut fy03_follower: Option<usize> = None;
    for id in 1..=9u16 {
        let ns = format!("__ns:=/fy{id:02}");
        let uav = format!("uav_id:={id}");
        // Composed: FY01's and FY03's two nodes each in a uav_nodes process of
        // their own, one participant each; FY05's, FY07's and FY09's six in one
        // more (`uav_ids`), on one participant.
        if composed && id % 2 == 1 {
            if id > 5 {
                continue;
            }
            let (name, which) = if id == 5 {
                (
                    "fy05+fy07+fy09 uav_nodes".to_string(),
                    "uav_ids:=[5, 7, 9]".to_string(),
                )
            } else {
                (format!("fy{id:02} uav_nodes"), uav.clone())
            };
            let mut own = vec![
                "-p",
                &which,
                "-p",
                "trajectory_duration_s:=0.8",
                "-p",
                "pool_timeout_s:=0.6",
                "-p",
                "setpoint_rate_hz:=50.0",
            ];
            if id != 5 {
                own.extend(["-r", &ns]);
            }
            let k = procs.spawn(&name, env!("CARGO_BIN_EXE_uav_nodes"), &ros(&own), &env);
            let starts = if id == 5 {
                vec![
                    "following as FY05",
                    "following as FY07",
                    "following as FY09",
                    "flying FY05",
                    "flying FY07",
                    "flying FY09",
                ]
            } else {
                vec!["following as", "flying FY"]
            };
            started.push((k, starts));
            continue;
        }
        // Each UAV arrives well within the 1.5 s round; nothing is lost here, so
        // a follower may wait long for a slow peer's bearings on a loaded machine.
        let args = ros(&[
            "-r",
            &ns,
            "-p",
            &uav,
            "-p",
            "trajectory_duration_s:=0.8",
            "-p",
            "pool_timeout_s:=0.6",
        ]);
        let k = procs.spawn(
            &format!("fy{id:02} follower"),
            env!("CARGO_BIN_EXE_follower_node"),
            &args,
            &env,
        );
        started.push((k, vec!["following as"]));
        if id == 3 {
            fy03_follower = Some(k);
        }
        let mut own = vec!["-r", &ns, "-p", &uav, "-p", "setpoint_rate_hz:=50.0"];
        for p in trajectory_extra {
            own.extend(["-p", p]);
        }
        let k = procs.spawn(
            &format!("fy{id:02} trajectory"),
            env!("CARGO_BIN_EXE_trajectory_node"),
            &ros(&own),
            &env,
        );
        started.push((k, vec!["flying FY"]));
    }
    let not_started = procs.wait_started(&started, Duration::from_secs(30));
    if !not_started.is_empty() {
        let logs = procs.logs();
        procs.stop();
        return Err(format!(
            "never started: {not_started:?}; the nodes said:\n{logs}"
        ));
    }
    // A composed process runs its trajectory nodes on a worker of their own,
    // so a setpoint timer never waits behind a follower's computation.
    for k in 0..procs.len() {
        let p = procs.get_mut(k);
        if p.name.ends_with("uav_nodes") {
            let threads = p.thread_names();
            assert!(
                threads.iter().any(|t| t == "setpoints"),
                "{}: a thread `setpoints` for the trajectory nodes, among {threads:?}",
                p.name
            );
        }
    }
    let leader = procs.spawn(
        "leader",
        env!("CARGO_BIN_EXE_leader_assignment_node"),
        &ros(&["-p", "round_period_s:=1.5"]),
        &env,
    );
    let not_started = procs.wait_started(&[(leader, vec!["leading"])], Duration::from_secs(30));
    if !not_started.is_empty() {
        let logs = procs.logs();
        procs.stop();
        return Err(format!(
            "never started: {not_started:?}; the nodes said:\n{logs}"
        ));
    }
    let mut restarted = false;
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let truths = runtime.block_on(async {
        let mut peer = DdsPeer::new(DOMAIN, "system_test");
        let subscription = peer.subscription::<FormationTruth>("/formation", "truth", &qos::TRUTH);
        // Every other UAV's setpoints, to see whether they jump.
        let watched: Vec<u16> = (1..=9).filter(|&id| id != 3).collect();
        let setpoint_subs: Vec<_> = watched
            .iter()
            .map(|id| {
                peer.subscription::<TrajectorySetpoint>(
                    &format!("/fy{id:02}"),
                    "setpoint",
                    &qos::SETPOINT,
                )
            })
            .collect();
        peer.spin();
        let mut stream = Box::pin(subscription.async_stream());
        let mut setpoints =
            futures::stream::select_all(setpoint_subs.iter().map(|s| Box::pin(s.async_stream())));
        let mut last_setpoint: std::collections::BTreeMap<u16, TrajectorySetpoint> =
            Default::default();
        // UAV -> (largest jump, new plans seen).
        let mut jumps: std::collections::BTreeMap<u16, (f64, u32)> =
            watched.iter().map(|&id| (id, (0.0, 0))).collect();
        let mut truths: Vec<FormationTruth> = Vec::new();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
        while tokio::time::Instant::now() < deadline {
            let received = tokio::select! {
                t = tokio::time::timeout(Duration::from_millis(500), stream.next()) => t,
                Some(Ok((sp, _))) = setpoints.next() => {
                    if let Some(before) = last_setpoint.get(&sp.uav_id) {
                        if before.round != sp.round {
                            let j = jumps.entry(sp.uav_id).or_insert((0.0, 0));
                            *j = (j.0.max(replan_jump_m(before, &sp)), j.1 + 1);
                        }
                    }
                    last_setpoint.insert(sp.uav_id, sp);
                    continue;
                }
            };
            if let Ok(Some(Ok((t, _)))) = received {
                assert_eq!(t.validate(), Ok(()));
                if truths.last().is_some_and(|l| l.round >= t.round) {
                    continue;
                }
                let done = t.round >= rounds || t.max_position_error <= stop_below_m;
                if restart_follower_after == Some(t.round) && !restarted {
                    if let Some(k) = fy03_follower {
                        procs.kill_and_restart(k);
                        restarted = true;
                    }
                }
                if restart_leader_after == Some(t.round) && !restarted {
                    // Killed without warning (SIGKILL), started again at once.
                    procs.kill_and_restart(leader);
                    restarted = true;
                }
                truths.push(t);
                if done {
                    break;
                }
            }
        }
        (truths, jumps)
    });
    let (truths, jumps) = truths;
    if truths.len() < 2 {
        println!(
            "the fake formation reported {} truths; the nodes said:\n{}",
            truths.len(),
            procs.logs()
        );
    }
    // Every node, composed or not, stops on one SIGTERM (within its own
    // shutdown deadline, which is reported when it had to act).
    procs.stop_cleanly();
    println!(
        "stopped by their shutdown deadline: {:?}",
        procs.logged("shutdown did not finish")
    );
    // One line per trajectory node: a process of several UAVs has several.
    let taken = (0..procs.len())
        .flat_map(|k| {
            let name = procs.get_mut(k).name.clone();
            procs
                .log(k)
                .lines()
                .filter(|l| {
                    l.contains("targets taken:")
                        || l.contains("pooled rounds taken, solved")
                        || l.contains("planned paths taken in-process")
                })
                .map(|l| (name.clone(), l.to_string()))
                .collect::<Vec<_>>()
        })
        .collect();
    Ok((truths, jumps.into_iter().collect(), taken))
}

/// How far a new plan's first setpoint `after` is from where the plan before it
/// (its last setpoint `before`, extrapolated with its velocity, acceleration
/// and jerk to `after`'s stamp) would have put the UAV, m.
fn replan_jump_m(before: &TrajectorySetpoint, after: &TrajectorySetpoint) -> f64 {
    let dt = after.header.stamp.as_secs_f64() - before.header.stamp.as_secs_f64();
    let ahead =
        |p: f64, v: f64, a: f64, j: f64| p + v * dt + a * dt * dt / 2.0 + j * dt.powi(3) / 6.0;
    let x = ahead(
        before.position.x,
        before.velocity.x,
        before.acceleration.x,
        before.jerk.x,
    );
    let y = ahead(
        before.position.y,
        before.velocity.y,
        before.acceleration.y,
        before.jerk.y,
    );
    (after.position.x - x).hypot(after.position.y - y)
}

#[test]
fn separate_node_processes_converge_like_formation_plan() {
    // Held while the test runs in its namespace (a child process).
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("separate_node_processes_converge_like_formation_plan") {
        return;
    }
    // The trajectory nodes fly in the world frame of a formation travelling at
    // (4, -3, 0.5) m/s; the fake formation takes their setpoints back with the
    // same world.* parameters.
    let epoch = format!(
        "world.epoch_s:={:.3}",
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
    );
    let world = [
        "world.origin_m:=[500.0, -200.0, 40.0]",
        "world.yaw_deg:=25.0",
        "world.velocity_mps:=[4.0, -3.0, 0.5]",
        epoch.as_str(),
    ];
    let (truths, _, _) = run_system(Scenario {
        extra: &world,
        trajectory_extra: &["frame_id:=world"],
        rounds: 16,
        stop_below_m: 1e-6,
        ..Scenario::default()
    });
    let errors: Vec<(u32, f64)> = truths
        .iter()
        .map(|t| (t.round, t.max_position_error))
        .collect();
    println!("max position error at the start of each round: {errors:?}");
    assert!(truths.len() >= 2, "the fake formation reported: {errors:?}");
    assert!(
        truths.iter().any(|t| t.max_position_error > 10.0),
        "Table A1 starts 12 m off: {errors:?}"
    );
    assert!(
        truths.last().unwrap().max_position_error <= 1e-6,
        "converged like formation plan (<= 1e-6 m): {errors:?}"
    );
    let last = truths.last().unwrap();
    assert_eq!(last.uav_ids, (0..=9).collect::<Vec<u16>>());
}

#[test]
fn under_noise_the_node_processes_fly_what_formation_plan_computes() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("under_noise_the_node_processes_fly_what_formation_plan_computes") {
        return;
    }
    let rounds = 6;
    let (truths, _, taken) = run_system(Scenario {
        extra: &[
            "simulation.bearing_noise_deg:=0.1",
            "bearing_noise_deg:=0.1",
            "simulation.seed:=3",
        ],
        composed: true,
        rounds: rounds + 1,
        stop_below_m: 0.0,
        ..Scenario::default()
    });
    let mut config = PlanConfig::table_a1().unwrap();
    config.simulation.bearing_noise_deg = 0.1;
    config.simulation.seed = 3;
    let mut sim = Simulation::new(config).unwrap();
    // The truth published when round r + 1 starts is the formation after round r.
    let plan: Vec<_> = (0..rounds).map(|_| sim.step().unwrap().errors).collect();
    let mut compared = 0;
    for t in &truths {
        let Some(p) = (t.round as usize).checked_sub(2).and_then(|r| plan.get(r)) else {
            continue;
        };
        println!(
            "after round {}: nodes rms {:.9} max {:.9} m, formation plan rms {:.9} max {:.9} m",
            t.round - 1,
            t.rms_position_error,
            t.max_position_error,
            p.rms_position_error_m,
            p.max_position_error_m
        );
        assert!(
            (t.rms_position_error - p.rms_position_error_m).abs() < 1e-6
                && (t.max_position_error - p.max_position_error_m).abs() < 1e-6,
            "round {}: nodes {t:?} vs plan {p:?}",
            t.round - 1
        );
        compared += 1;
    }
    assert!(
        compared >= rounds as usize - 1,
        "rounds compared: {compared} of {truths:?}"
    );
    // The composed UAVs planned the targets their followers handed over in the
    // process, and none of the DDS copies (which the figures above would not
    // show: a copy planned milliseconds later starts from almost the same
    // place); the separate trajectory nodes had only DDS.
    println!("{taken:?}");
    // FY05's, FY07's and FY09's followers, composed, solved each pooled round
    // once between them: in a round that all three pooled, two took it solved.
    let (shared, taken): (Vec<_>, Vec<_>) = taken
        .into_iter()
        .partition(|(_, line)| line.contains("pooled rounds taken, solved"));
    assert_eq!(shared.len(), 3, "{shared:?}");
    let rounds_shared: u64 = shared
        .iter()
        .map(|(name, line)| {
            assert!(name.starts_with("fy05+fy07+fy09"), "{name}: {line}");
            line.rsplit(' ')
                .next()
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap()
        })
        .sum();
    // Every compared round matched formation plan, so each follower pooled
    // every receiver's bearings (none timed out with fewer) and the three
    // states stayed equal; the last round may be cut short by the shutdown.
    assert!(
        rounds_shared >= 2 * (compared as u64).saturating_sub(1),
        "{rounds_shared} rounds taken solved in {compared} rounds: {shared:?}"
    );
    // Their trajectory nodes read each other's plans (the default minimum
    // separation's check) in the process: each of the other two planned in
    // at least two rounds.
    let (plans, taken): (Vec<_>, Vec<_>) = taken
        .into_iter()
        .partition(|(_, line)| line.contains("planned paths taken in-process"));
    assert_eq!(plans.len(), 3, "{plans:?}");
    for (name, line) in &plans {
        assert!(name.starts_with("fy05+fy07+fy09"), "{name}: {line}");
        let (peers, paths) = line
            .rsplit_once("peers composed in this process: ")
            .and_then(|(_, rest)| rest.split_once("; planned paths taken in-process: "))
            .unwrap();
        assert_eq!(peers, "2", "{line}");
        assert!(paths.parse::<u64>().unwrap() >= 4, "{line}");
    }
    let counts = |line: &str| -> (u64, u64) {
        let n = |before: &str| {
            line.split(before)
                .next()
                .and_then(|l| l.rsplit(' ').next())
                .and_then(|v| v.parse().ok())
        };
        (
            n(" intra-process").unwrap_or(0),
            n(" over DDS").unwrap_or(0),
        )
    };
    let trajectories = taken
        .iter()
        .filter(|(name, _)| name.ends_with(" trajectory"))
        .count();
    let composed = taken
        .iter()
        .filter(|(name, _)| name.ends_with(" uav_nodes"))
        .count();
    assert_eq!((trajectories, composed), (4, 5), "{taken:?}");
    // The three UAVs of the one `uav_ids` process each flew in their own
    // namespace.
    for id in [5, 7, 9] {
        let node = format!("[fy{id:02}.trajectory_node]");
        let lines = taken
            .iter()
            .filter(|(name, line)| name.starts_with("fy05+fy07+fy09") && line.contains(&node))
            .count();
        assert_eq!(lines, 1, "{node} in {taken:?}");
    }
    // FY01 is the reference anchor: no target, nothing to take.
    for (name, line) in taken.iter().filter(|(name, _)| !name.starts_with("fy01")) {
        let (intra, dds) = counts(line);
        // A UAV gets a target in the rounds it does not transmit.
        if name.ends_with(" uav_nodes") {
            assert!(intra >= 2 && dds == 0, "{name}: {line}");
        } else {
            assert!(intra == 0 && dds >= 2, "{name}: {line}");
        }
    }
}

#[test]
fn a_leader_killed_and_restarted_goes_on_without_reusing_a_round() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("a_leader_killed_and_restarted_goes_on_without_reusing_a_round") {
        return;
    }
    // Killed once round 1's bearings are out: round 2 comes from the new leader.
    let (truths, _, _) = run_system(Scenario {
        restart_leader_after: Some(1),
        rounds: 16,
        stop_below_m: 1e-6,
        ..Scenario::default()
    });
    let rounds: Vec<(u32, f64)> = truths
        .iter()
        .map(|t| (t.round, t.max_position_error))
        .collect();
    println!("rounds and max error seen: {rounds:?}");
    assert!(
        rounds.windows(2).all(|w| w[1].0 > w[0].0),
        "round numbers only grow: {rounds:?}"
    );
    assert!(
        rounds.iter().any(|&(r, _)| r >= 3),
        "the new leader went on after the old one's round 1: {rounds:?}"
    );
    assert!(
        truths.last().unwrap().max_position_error <= 1e-6,
        "and the formation converged: {rounds:?}"
    );
}

#[test]
fn a_follower_killed_and_restarted_rejoins_the_formation() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("a_follower_killed_and_restarted_rejoins_the_formation") {
        return;
    }
    // FY03's follower is killed (SIGKILL) once round 1's bearings are out and
    // started again: it takes the current round from the transient-local
    // assignment, the earlier targets as history, and pools from then on.
    // Eight rounds, converged or not, so that every UAV re-plans a few times.
    let (truths, jumps, _) = run_system(Scenario {
        restart_follower_after: Some(1),
        rounds: 8,
        stop_below_m: 0.0,
        ..Scenario::default()
    });
    let rounds: Vec<(u32, f64)> = truths
        .iter()
        .map(|t| (t.round, t.max_position_error))
        .collect();
    println!("rounds and max error seen: {rounds:?}");
    println!("largest setpoint jump at a new plan, by UAV (m): {jumps:?}");
    assert!(rounds.windows(2).all(|w| w[1].0 > w[0].0), "{rounds:?}");
    // The other UAVs' setpoints do not jump: a new plan starts at the UAV's
    // fix, which noise free is where the UAV is (1e-8 m); a restarted follower
    // that disturbed the others' pooling would show here as metres. FY01 (the
    // reference) never moves and FY02 and FY07 mostly transmit, so at least
    // five of the eight are seen re-planning more than once.
    assert_eq!(jumps.len(), 8, "{jumps:?}");
    assert!(
        jumps.iter().all(|&(_, (j, _))| j <= 1e-6),
        "the other UAVs' setpoints jumped: {jumps:?}"
    );
    assert!(
        jumps.iter().filter(|&&(_, (_, plans))| plans >= 2).count() >= 5,
        "too few new plans seen: {jumps:?}"
    );
    assert!(
        truths.last().unwrap().max_position_error <= 1e-6,
        "the formation converged, FY03 included: {rounds:?}"
    );
}

/// Test idea: a leader of two clusters publishes cluster 1's assignment of a
/// round `cluster_stagger_fraction / 2` of the round period after cluster
/// 0's (stamped when it goes out), and with the fraction at 0 both at once
/// (the same stamp). Each cluster's round is then a burst of its own.
#[test]
fn the_leader_spreads_the_clusters_rounds_over_the_period() {
    if !netns::enter("the_leader_spreads_the_clusters_rounds_over_the_period") {
        return;
    }
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    for (domain, fraction) in [(44u16, "0.6"), (45, "0.0")] {
        let mut procs = Procs::new("leader_stagger");
        let domain_text = domain.to_string();
        let args: Vec<String> = [
            "--ros-args",
            "--params-file",
            params,
            "-p",
            "formation.clusters:=2",
            "-p",
            "round_period_s:=1.0",
            "-p",
            &format!("cluster_stagger_fraction:={fraction}"),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let leader = procs.spawn(
            "leader",
            env!("CARGO_BIN_EXE_leader_assignment_node"),
            &args,
            &[("ROS_DOMAIN_ID", domain_text.as_str())],
        );
        let runtime = tokio::runtime::Runtime::new().unwrap();
        let seen = runtime.block_on(async {
            let mut peer = DdsPeer::new(domain, "tester");
            let sub = peer.subscription::<formation_keeping::wire::LeaderAssignment>(
                "/formation",
                "leaders",
                &qos::leaders(2),
            );
            peer.spin();
            let mut stream = Box::pin(sub.async_stream());
            let mut seen = Vec::new();
            // Rounds 2 and 3 whole (round 1 may be half history by the time
            // this reader matches).
            while seen.iter().filter(|(r, _, _)| *r >= 2).count() < 4 {
                match tokio::time::timeout(Duration::from_secs(15), stream.next()).await {
                    Ok(Some(Ok((a, _)))) => {
                        seen.push((a.round, a.cluster_id, a.header.stamp.as_secs_f64()))
                    }
                    other => panic!("no assignment: {other:?}"),
                }
            }
            seen
        });
        let ended = procs.stop_one(leader, procs::STOP_GRACE);
        assert!(ended.success(), "{}", procs.log(leader));
        for round in [2u32, 3] {
            let stamp = |cluster: u16| {
                seen.iter()
                    .find(|(r, c, _)| *r == round && *c == cluster)
                    .map(|(_, _, s)| *s)
                    .unwrap_or_else(|| panic!("round {round} cluster {cluster}: {seen:?}"))
            };
            let (first, second) = (stamp(0), stamp(1));
            if fraction == "0.0" {
                assert_eq!(first, second, "planned and published together: {seen:?}");
            } else {
                // 0.6 x 1 s / 2 clusters after the round started (its timer
                // never fires early; cluster 0 was stamped when planned, just
                // after the start).
                assert!(second - first >= 0.25, "{seen:?}");
            }
        }
    }
}
