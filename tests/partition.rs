//! Test idea: a UAV on its own host loses its link to the rest of the formation
//! for several rounds and gets it back. The other UAVs keep their rounds (every
//! round numbered, every other receiver answering it), converge without the cut
//! UAV, and once the link is back the cut UAV rejoins: the reliable writers
//! resend it the missed rounds, which it drops with the reason (their bearings
//! are too old to fly on), it answers the next round, and the whole formation
//! converges (Table A1, noise-free, to 1e-6 m as in tests/system.rs).
//!
//! What it models. Inside the test's private network namespace (tests/netns, so
//! nothing can leave the machine) a bridge `br0` (10.77.0.254/24, the test's own
//! monitor sits on it) joins two further network namespaces, the "hosts", by
//! veth pairs:
//!
//! - the ground host (10.77.0.1): the fake formation (the world: true positions
//!   and every UAV's bearing sensor), the leader, and FY01, FY02, FY04..FY09 as
//!   `uav_nodes` processes;
//! - FY03's host (10.77.0.3): FY03's `uav_nodes` (its follower and its
//!   trajectory node).
//!
//! Every node runs with `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`: RustDDS then
//! uses every interface of its namespace (lo and the veth, nothing else exists
//! there). The cut is `ip link set vh03 down` on the bridge's end of FY03's
//! veth, before the leader's first round ([`CUT_DELAY`]): FY03's node hears nothing (no assignment, none of the bearings the
//! fake formation measures for it, no other UAV's target) and nothing it sends
//! arrives (no fix, no target, no setpoint: the simulated FY03 holds its
//! position). The cut lasts 6 rounds (9 s, within RustDDS's 50 s participant
//! lease, so the participants are not forgotten: reliable writers resend
//! what the cut UAV missed and still holds in its history).

mod dds_peer;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use formation_keeping::config::PlanConfig;
use formation_keeping::ros::qos;
use formation_keeping::ros_args::{Discovery, DiscoveryRange};
use formation_keeping::wire::{FormationTruth, LeaderAssignment, PositionFix};
use futures::StreamExt;
use procs::uav_args;
use std::collections::{BTreeMap, BTreeSet};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 29;
const CUT_UAV: u16 = 3;
/// The link goes down [`CUT_DELAY`] after this round's truth is seen (round
/// 0: the start, before the leader's first round)...
const CUT_AFTER_ROUND: u32 = 0;
/// ... this long after it, once discovery across the bridge has settled and
/// before the leader (started [`LEADER_DELAY_S`] after the ground's nodes)
/// begins. Cutting between rounds matters: the world (the fake formation,
/// which flies each UAV along the setpoints it receives) is on the ground
/// host, so a cut after FY03 answered a round but before its setpoints
/// arrived would also cut its simulated autopilot link, which a real radio
/// partition leaves alone (the trajectory node flies onboard). FY03 would
/// then stand still while the others, who heard its target, take the move as
/// flown (one run showed that: the others ended 1.3 m off).
const CUT_DELAY: Duration = Duration::from_millis(2500);
/// A start that shows no truth by then is a discovery stall: tried again once.
const FIRST_TRUTH_WAIT: Duration = Duration::from_secs(30);
/// Seconds after the ground's other nodes that the leader starts.
const LEADER_DELAY_S: u32 = 5;
/// ... and comes back once this one's is.
const RECONNECT_AFTER_ROUND: u32 = CUT_AFTER_ROUND + 6;

fn ip(args: &str) {
    let status = Command::new("ip")
        .args(args.split_whitespace())
        .status()
        .unwrap();
    assert!(status.success(), "ip {args}");
}

/// Single-quoted for sh.
fn quoted(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// A host: a new network namespace (`unshare -n`) that waits for its `eth0`
/// (the test moves one end of a veth pair into it), takes `address`, and runs
/// `commands` (each one process, started after its delay in seconds, stderr to
/// `log_dir/<name>.log`) until SIGTERM.
fn start_host(address: &str, commands: &[(String, u32, Vec<String>)], log_dir: &str) -> Child {
    // The marker tells the test that the namespace exists (unshare made it
    // before it ran sh), so the veth's end can be moved into it.
    let ready = format!("{log_dir}/{address}.ready");
    let mut script = format!(
        ": > {}\n\
         until ip link show eth0 >/dev/null 2>&1; do sleep 0.05; done\n\
         ip link set lo up && ip addr add {address}/24 dev eth0 && ip link set eth0 up && \
         ip route add 224.0.0.0/4 dev eth0 || exit 3\n",
        quoted(&ready)
    );
    // A marker left by an earlier attempt's host would let the test move the
    // veth's end before this host's namespace exists: into the test's own.
    let _ = std::fs::remove_file(&ready);
    for (name, delay_s, argv) in commands {
        let line: Vec<String> = argv.iter().map(|a| quoted(a)).collect();
        script.push_str(&format!(
            "(sleep {delay_s}; exec {}) >/dev/null 2>{} &\npids=\"$pids $!\"\n",
            line.join(" "),
            quoted(&format!("{log_dir}/{name}.log"))
        ));
    }
    // The subshells exec the nodes, so these are the nodes' pids.
    script.push_str("trap 'kill -TERM $pids 2>/dev/null; wait; exit 0' TERM\nwait\n");
    let host = Command::new("unshare")
        .args(["-n", "--", "sh", "-c", &script])
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut polls = 0;
    while !std::path::Path::new(&ready).exists() {
        polls += 1;
        assert!(polls < 1000, "the host {address} started its shell");
        std::thread::sleep(Duration::from_millis(10));
    }
    host
}

/// Joins `host` to the bridge with the veth pair `bridge_end` / the host's `eth0`.
fn connect(host: &Child, bridge_end: &str) {
    ip(&format!(
        "link add {bridge_end} type veth peer name eth0 netns {}",
        host.id()
    ));
    ip(&format!("link set {bridge_end} master br0 up"));
}

fn uav_nodes(id: u16, params: &str) -> (String, u32, Vec<String>) {
    let mut argv = vec![env!("CARGO_BIN_EXE_uav_nodes").to_string()];
    argv.extend(uav_args(
        id,
        &[
            "trajectory_duration_s:=0.8",
            "pool_timeout_s:=0.6",
            // 0.6 + 0.05 + 0.8 s of flight < the 1.5 s round: an answer that
            // comes later would fly into the next round's measurement.
            "max_answer_delay_s:=0.05",
            "setpoint_rate_hz:=50.0",
        ],
    ));
    argv.extend(["--params-file".to_string(), params.to_string()]);
    (format!("fy{id:02}"), 0, argv)
}

/// What the monitor on the bridge saw.
#[derive(Default)]
struct Seen {
    /// By round, in arrival order.
    truths: Vec<FormationTruth>,
    /// Receivers of each round.
    receivers: BTreeMap<u32, BTreeSet<u16>>,
    /// Who answered each round (a fix).
    answered: BTreeMap<u32, BTreeSet<u16>>,
    /// The fixes that arrived while the link was down, by round.
    answered_while_cut: BTreeMap<u32, BTreeSet<u16>>,
    /// The cut UAV's fixes, in arrival order.
    cut_uav_fixes: Vec<PositionFix>,
    /// The round whose truth came right before the cut, and before the reconnection.
    cut_at: Option<u32>,
    reconnected_at: Option<u32>,
}

fn watch(stop_below_m: f64, last_round: u32) -> Seen {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let subnet = Discovery {
            range: DiscoveryRange::Subnet,
            static_peers: Vec::new(),
            warnings: Vec::new(),
        };
        let mut peer = DdsPeer::with(DOMAIN, &subnet, "/", "partition_test");
        let truths = peer.subscription::<FormationTruth>("/formation", "truth", &qos::TRUTH);
        let fixes = peer.subscription::<PositionFix>("/formation", "fixes", &qos::FIXES);
        let leaders = peer.subscription::<LeaderAssignment>("/formation", "leaders", &qos::LEADERS);
        peer.spin();
        let mut truths = Box::pin(truths.async_stream());
        let mut fixes = Box::pin(fixes.async_stream());
        let mut leaders = Box::pin(leaders.async_stream());
        let mut seen = Seen::default();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
        let no_truth_by = tokio::time::Instant::now() + FIRST_TRUTH_WAIT;
        let mut cut_due: Option<(tokio::time::Instant, u32)> = None;
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => break,
                _ = tokio::time::sleep_until(no_truth_by), if seen.truths.is_empty() => break,
                _ = async {
                    if let Some((due, _)) = cut_due {
                        tokio::time::sleep_until(due).await;
                    }
                }, if cut_due.is_some() => {
                    if let Some((_, round)) = cut_due.take() {
                        ip("link set vh03 down");
                        seen.cut_at = Some(round);
                    }
                }
                Some(Ok((f, _))) = fixes.next() => {
                    seen.answered.entry(f.round).or_default().insert(f.uav_id);
                    if f.uav_id == CUT_UAV {
                        seen.cut_uav_fixes.push(f.clone());
                    }
                    if seen.cut_at.is_some() && seen.reconnected_at.is_none() {
                        seen.answered_while_cut.entry(f.round).or_default().insert(f.uav_id);
                    }
                }
                Some(Ok((a, _))) = leaders.next() => {
                    seen.receivers.insert(a.round, a.plans.iter().map(|p| p.receiver_id).collect());
                }
                Some(Ok((t, _))) = truths.next() => {
                    assert_eq!(t.validate(), Ok(()));
                    if seen.truths.last().is_some_and(|l| l.round >= t.round) {
                        continue;
                    }
                    let round = t.round;
                    let done = seen.reconnected_at.is_some()
                        && (t.max_position_error <= stop_below_m || round >= last_round);
                    seen.truths.push(t);
                    if round == CUT_AFTER_ROUND && seen.cut_at.is_none() && cut_due.is_none() {
                        cut_due = Some((tokio::time::Instant::now() + CUT_DELAY, round));
                    }
                    if round == RECONNECT_AFTER_ROUND && seen.cut_at.is_some() && seen.reconnected_at.is_none() {
                        ip("link set vh03 up");
                        seen.reconnected_at = Some(round);
                    }
                    if done {
                        // The last round's fixes.
                        tokio::time::sleep(Duration::from_secs(1)).await;
                        while let Ok(Some(Ok((f, _)))) = tokio::time::timeout(Duration::from_millis(100), fixes.next()).await {
                            seen.answered.entry(f.round).or_default().insert(f.uav_id);
                        }
                        break;
                    }
                }
            }
        }
        seen
    })
}

/// The processes whose log (`log_dir/<name>.log`) lacks one of the lines it
/// logs once its nodes have started, each named with the lines it lacks.
fn not_started(log_dir: &str) -> Vec<String> {
    let mut expected: Vec<(String, Vec<String>)> = vec![
        ("fake_formation_node".into(), vec!["simulating".into()]),
        ("leader_assignment_node".into(), vec!["leading".into()]),
    ];
    for id in 1..=9u16 {
        expected.push((
            format!("fy{id:02}"),
            vec![
                format!("following as FY{id:02}"),
                format!("flying FY{id:02}"),
            ],
        ));
    }
    expected
        .into_iter()
        .filter_map(|(name, lines)| {
            let log = std::fs::read_to_string(format!("{log_dir}/{name}.log")).unwrap_or_default();
            let texts: Vec<&str> = lines.iter().map(String::as_str).collect();
            let missing = procs::missing_lines(&log, &texts);
            (!missing.is_empty()).then(|| format!("{name} (no {missing:?})"))
        })
        .collect()
}

/// The names of the processes' logs in `log_dir`, sorted.
fn log_names(log_dir: &str) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(log_dir)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".log"))
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// The last lines of every process's log, for a failure message.
fn log_tails(log_dir: &str) -> String {
    log_names(log_dir)
        .iter()
        .map(|name| procs::log_tail(name, std::path::Path::new(&format!("{log_dir}/{name}")), 8))
        .collect()
}

/// Each UAV's distance from its slot in a truth.
fn errors_m(t: &FormationTruth) -> BTreeMap<u16, f64> {
    let formation = PlanConfig::table_a1().unwrap().formation.build().unwrap();
    let cluster = &formation.clusters[0];
    t.uav_ids
        .iter()
        .zip(&t.true_positions)
        .map(|(&id, p)| {
            let slot = cluster.slot(id).unwrap().position_m;
            (id, ((p.x - slot.x).powi(2) + (p.y - slot.y).powi(2)).sqrt())
        })
        .collect()
}

#[test]
fn a_uav_cut_off_and_reconnected_rejoins_while_the_others_keep_their_rounds() {
    if !netns::enter("a_uav_cut_off_and_reconnected_rejoins_while_the_others_keep_their_rounds") {
        return;
    }
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    let logs = std::env::temp_dir().join(format!("partition-test-{}", std::process::id()));
    std::fs::create_dir_all(&logs).unwrap();
    let log_dir = logs.to_str().unwrap();

    ip("link add br0 type bridge");
    // Multicast flooded to every port (no IGMP querier here to teach snooping).
    ip("link set br0 type bridge mcast_snooping 0");
    ip("addr add 10.77.0.254/24 dev br0");
    ip("link set br0 up");

    let ros = |exe: &str, own: &[&str]| -> Vec<String> {
        let mut v = vec![
            exe.to_string(),
            "--ros-args".into(),
            "--params-file".into(),
            params.into(),
        ];
        v.extend(own.iter().map(|s| s.to_string()));
        v
    };
    let mut ground_commands = vec![(
        "fake_formation_node".to_string(),
        0,
        ros(env!("CARGO_BIN_EXE_fake_formation_node"), &[]),
    )];
    for id in (1..=9u16).filter(|&id| id != CUT_UAV) {
        ground_commands.push(uav_nodes(id, params));
    }
    // Last, once discovery across the bridge has settled and FY03 is cut
    // off (the cut UAV's host is up before the ground's).
    ground_commands.push((
        "leader_assignment_node".to_string(),
        LEADER_DELAY_S,
        ros(
            env!("CARGO_BIN_EXE_leader_assignment_node"),
            &["-p", "round_period_s:=1.5"],
        ),
    ));
    // Another attempt (three at most) only if this one saw no truth at all, or
    // a process never logged its start lines: the RustDDS 0.15 participant
    // stall and endpoint deadlock at start (docs/reliability.md), not the
    // partition. A UAV whose node never started would never answer.
    let mut attempt = 0;
    let seen = loop {
        attempt += 1;
        for end in ["vh03", "vh00"] {
            // Left by the first attempt's hosts until their namespaces are gone.
            let _ = Command::new("ip").args(["link", "del", end]).status();
        }
        // An earlier attempt's logs must not be read as this one's.
        for name in log_names(log_dir) {
            let _ = std::fs::remove_file(format!("{log_dir}/{name}"));
        }
        let uav_host = start_host("10.77.0.3", &[uav_nodes(CUT_UAV, params)], log_dir);
        connect(&uav_host, "vh03");
        let ground = start_host("10.77.0.1", &ground_commands, log_dir);
        connect(&ground, "vh00");

        let seen = watch(1e-6, RECONNECT_AFTER_ROUND + 12);

        for host in [&uav_host, &ground] {
            let _ = Command::new("kill")
                .args(["-TERM", &host.id().to_string()])
                .status();
        }
        for mut host in [uav_host, ground] {
            let _ = host.wait();
        }
        let stalled = not_started(log_dir);
        if (!seen.truths.is_empty() && stalled.is_empty()) || attempt == 3 {
            assert!(
                stalled.is_empty(),
                "processes never started, 3 times: {stalled:?}\n{}",
                log_tails(log_dir)
            );
            break seen;
        }
        if seen.truths.is_empty() {
            println!(
                "attempt {attempt}: no truth within {FIRST_TRUTH_WAIT:?}; starting the hosts again"
            );
        } else {
            println!(
                "attempt {attempt}: never started: {stalled:?}; starting the hosts again\n{}",
                log_tails(log_dir)
            );
        }
    };
    let fy03_log = std::fs::read_to_string(logs.join("fy03.log")).unwrap_or_default();
    let rounds: Vec<(u32, f64)> = seen
        .truths
        .iter()
        .map(|t| (t.round, t.max_position_error))
        .collect();
    let answered = |r: u32| seen.answered.get(&r).cloned().unwrap_or_default();
    println!("rounds and max error seen: {rounds:?}");
    for f in &seen.cut_uav_fixes {
        println!(
            "FY03's fix of round {}: status {} at ({:.6}, {:.6}), covariance {:?}: {}",
            f.round, f.status, f.position.x, f.position.y, f.covariance, f.message
        );
    }
    for (r, who) in &seen.answered {
        println!(
            "round {r}: receivers {:?}, answered {who:?}",
            seen.receivers.get(r)
        );
    }
    let cut_at = seen.cut_at.expect("the link was cut");
    let reconnected_at = seen
        .reconnected_at
        .unwrap_or_else(|| panic!("the link came back: {rounds:?}"));

    // The others keep their rounds: every round numbered, none skipped...
    assert!(
        rounds.windows(2).all(|w| w[1].0 == w[0].0 + 1),
        "no round skipped: {rounds:?}"
    );
    // ... and in every round while FY03 was cut off (the one after the cut may
    // still have reached it, and the link is back during the reconnection's
    // round), every other receiver answered; FY03 did not.
    let cut_rounds: Vec<u32> = (cut_at + 2..reconnected_at).collect();
    for &r in &cut_rounds {
        let receivers = seen.receivers.get(&r).cloned().unwrap_or_default();
        let others: BTreeSet<u16> = receivers
            .iter()
            .copied()
            .filter(|&id| id != CUT_UAV)
            .collect();
        assert!(
            !others.is_empty(),
            "round {r} has receivers: {:?}",
            seen.receivers
        );
        assert!(
            others.is_subset(&answered(r)),
            "round {r}: every other receiver answered ({others:?} vs {:?}); the logs:\n{}",
            answered(r),
            log_tails(log_dir)
        );
        assert!(
            !seen
                .answered_while_cut
                .get(&r)
                .is_some_and(|who| who.contains(&CUT_UAV)),
            "round {r}: FY03 was cut off and cannot have answered ({:?})",
            seen.answered_while_cut.get(&r)
        );
    }
    // Without FY03 the others converged while it was cut off; FY03 itself did
    // not move (nothing it commanded arrived).
    let at_reconnection = seen
        .truths
        .iter()
        .find(|t| t.round == reconnected_at)
        .unwrap();
    let before_cut = errors_m(&seen.truths[0]);
    let during = errors_m(at_reconnection);
    println!("errors at the start: {before_cut:?}\nerrors at reconnection: {during:?}");
    assert!(
        during
            .iter()
            .filter(|(&id, _)| id != CUT_UAV)
            .all(|(_, &e)| e <= 1e-6),
        "the others converged during the cut: {during:?}"
    );
    assert!(
        during[&CUT_UAV] > 1.0,
        "FY03 (12 m off at the start) did not move while cut off: {during:?}"
    );
    // Back: FY03 answers again and the whole formation converges.
    assert!(
        seen.answered
            .iter()
            .any(|(&r, who)| r > reconnected_at && who.contains(&CUT_UAV)),
        "FY03 answered a round after the reconnection; its log:\n{fy03_log}"
    );
    // The missed rounds resent after the reconnection: it answered at most
    // the first (it had not moved since), never a later one measured before
    // that move (the others would count a second move from the same start).
    let late: Vec<u32> = seen
        .answered
        .iter()
        .filter(|(&r, who)| r <= reconnected_at && who.contains(&CUT_UAV))
        .map(|(&r, _)| r)
        .collect();
    println!("FY03's late answers of missed rounds: {late:?}");
    assert!(
        late.len() <= 1,
        "FY03 answered at most one missed round late: {late:?}; its log:\n{fy03_log}"
    );
    // The missed rounds it was resent (their bearings measured long before)
    // were dropped with the reason, not flown into the rounds after them.
    assert!(
        fy03_log.contains("not answered: this UAV's bearings of it are"),
        "FY03 dropped the missed rounds it was resent; its log:\n{fy03_log}"
    );
    let last = seen.truths.last().unwrap();
    assert!(
        last.max_position_error <= 1e-6,
        "the formation converged, FY03 included: {rounds:?}; FY03's log:\n{fy03_log}"
    );
    let _ = std::fs::remove_dir_all(&logs);
}
