//! Test idea: DDS Security from an SROS2-layout keystore (made by
//! tests/security/make_keystore.sh with openssl) keeps the formation working
//! and keeps everyone else out.
//!
//! 1. The leader, the fake formation and nine composed UAVs, each with its own
//!    enclave and `ROS_SECURITY_STRATEGY=Enforce`, converge on Table A1 as the
//!    unsecured system does; an unsecured participant subscribed to the same
//!    topics all along receives nothing, while the secured monitor receives the
//!    truths.
//! 2. A secured follower is fed assignments and bearings of round 7 by an
//!    unsecured participant and by one with a valid identity but permissions
//!    signed by a rogue CA: it never acts on them (no fix, no target, no log line
//!    about round 7), while the same messages of rounds 1 and 2 from a
//!    participant with valid credentials get their fixes.
//! 3. A participant with valid credentials for another topic set (rt/other) is
//!    refused our topics by RustDDS when it creates them, and can use its own.
//! 4. RustDDS 0.15.1 drops every payload-protected sample whose CDR body is not
//!    a multiple of 4 bytes (docs/security.md); our padded publisher
//!    (`formation_keeping::ros::aligned`) gets the same message through, both ways
//!    between two secured participants, while the unpadded one never arrives.
//!
//! `FORMATION_KEEPING_DDS_LOG=warn` (or `debug`, ...) prints RustDDS's records
//! (the `log` crate) to stderr, with their source lines, in this process and in
//! every node it starts.
//!
//! Each runs in a private network namespace.

mod fy03;
mod netns;
mod procs;

use formation_keeping::geometry::Cluster;
use formation_keeping::ros::aligned::{self, Aligned};
use formation_keeping::ros::dds;
use formation_keeping::ros::qos;
use formation_keeping::ros::security::SecurityPlan;
use formation_keeping::ros_args::discovery_from_env;
use formation_keeping::wire::{
    BearingMeasurement, FormationTruth, LeaderAssignment, PositionFix, WireType,
};
use futures::StreamExt;
use procs::uav_args;
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// One test at a time: security handshakes are heavy for 2 cores.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// RustDDS's diagnostics on stderr at the level `FORMATION_KEEPING_DDS_LOG`
/// names, as the nodes print them (`formation_keeping::ros::dds_log`).
fn dds_log_if_asked() {
    formation_keeping::ros::dds_log::install_from_env().unwrap();
}

/// A padded publisher on `topic`, as the nodes' (`RosNode::publisher`) on a
/// secured participant.
fn padded<T: serde::Serialize>(
    node: &mut Node,
    topic: &ros2_client::dds::rustdds::Topic,
    name: &str,
) -> aligned::Publisher<T> {
    aligned::Publisher::new(
        node.create_publisher::<Aligned<T>>(topic, None).unwrap(),
        true,
        name.to_owned(),
    )
}

/// A fresh keystore for `domain` under the target's temporary directory.
fn keystore(name: &str, domain: u16) -> PathBuf {
    let ks = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("keystore-{name}"));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/security/make_keystore.sh"
    );
    let out = Command::new("bash")
        .arg(script)
        .arg(&ks)
        .arg(domain.to_string())
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "make_keystore.sh: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    ks
}

/// A participant secured with `enclave` of `ks` (`None`: unsecured).
fn context(domain: u16, ks: Option<(&Path, &str)>) -> Result<Context, dds::DdsError> {
    let discovery = discovery_from_env(Some("LOCALHOST"), None).unwrap();
    let plan = match ks {
        None => SecurityPlan::Off,
        Some((ks, enclave)) => SecurityPlan::Enclave {
            enclave: enclave.into(),
            dir: ks.join("enclaves").join(enclave.trim_start_matches('/')),
        },
    };
    dds::create_secured_context(domain, &discovery, &plan).map(|(c, _)| c)
}

fn node(ctx: &Context, name: &str) -> Node {
    ctx.new_node(NodeName::new("/", name).unwrap(), NodeOptions::new())
        .unwrap()
}

fn topic<T: WireType>(
    node: &mut Node,
    ns: &str,
    name: &str,
    q: &QosProfile,
) -> Result<ros2_client::dds::rustdds::Topic, String> {
    node.create_topic(
        &Name::new(ns, name).unwrap(),
        MessageTypeName::new(T::PACKAGE, T::NAME),
        q,
    )
    .map_err(|e| format!("{e:?}"))
}

/// A node process secured with `enclave`, Enforce.
fn spawn(exe: &str, ks: &Path, enclave: &str, domain: u16, args: &[String]) -> Child {
    Command::new(exe)
        .args(args)
        .args(["--enclave", enclave])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", "Enforce")
        .env("ROS_SECURITY_KEYSTORE", ks)
        .env_remove("ROS_SECURITY_ENCLAVE_OVERRIDE")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Reads `child`'s stderr as it comes, so that a talkative node (as with
/// FORMATION_KEEPING_DDS_LOG) never blocks on a full pipe, which also kept
/// it from stopping; joining gives the text.
fn drain(mut child: Child) -> (Child, std::thread::JoinHandle<String>) {
    let stderr = child.stderr.take();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        if let Some(mut e) = stderr {
            let _ = std::io::Read::read_to_string(&mut e, &mut text);
        }
        text
    });
    (child, reader)
}

/// SIGTERM, then the exit status and what it wrote to stderr.
fn stop(mut child: Child) -> (bool, String) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    let mut err = String::new();
    if let Some(e) = child.stderr.as_mut() {
        let _ = std::io::Read::read_to_string(e, &mut err);
    }
    (status.success(), err)
}

#[test]
#[ignore = "RustDDS 0.15.1 security: up to three participant pairs of 13 never authenticate, at random, and some reliable samples arrive seconds late (docs/security.md, session 8); run with --ignored"]
fn secured_nodes_converge_and_an_unsecured_participant_sees_nothing() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("secured_nodes_converge_and_an_unsecured_participant_sees_nothing") {
        return;
    }
    dds_log_if_asked();
    const DOMAIN: u16 = 31;
    let ks = keystore("converge", DOMAIN);
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    let ros = |own: &[&str]| -> Vec<String> {
        ["--ros-args", "--params-file", params]
            .iter()
            .chain(own)
            .map(|s| s.to_string())
            .collect()
    };
    let mut children = vec![drain(spawn(
        env!("CARGO_BIN_EXE_fake_formation_node"),
        &ks,
        "/formation/fake",
        DOMAIN,
        &ros(&[]),
    ))];
    // Milliseconds between process starts (FORMATION_KEEPING_SECURED_STAGGER_MS,
    // default 0): tests whether starting together is what breaks the
    // handshakes (3 s did not help, docs/security.md). The test's own monitor
    // and spy start right after the leader.
    let stagger = Duration::from_millis(
        std::env::var("FORMATION_KEEPING_SECURED_STAGGER_MS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0),
    );
    for id in 1..=9u16 {
        std::thread::sleep(stagger);
        children.push(drain(spawn(
            env!("CARGO_BIN_EXE_uav_nodes"),
            &ks,
            "/formation/uav",
            DOMAIN,
            &[
                uav_args(
                    id,
                    &[
                        "trajectory_duration_s:=0.8",
                        "pool_timeout_s:=1.0",
                        "setpoint_rate_hz:=50.0",
                    ],
                ),
                vec!["--params-file".to_string(), params.to_string()],
            ]
            .concat(),
        )));
    }
    std::thread::sleep(stagger);
    children.push(drain(spawn(
        env!("CARGO_BIN_EXE_leader_assignment_node"),
        &ks,
        "/formation/leader",
        DOMAIN,
        &ros(&["-p", "round_period_s:=2.0"]),
    )));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (truths, overheard) = runtime.block_on(async {
        let monitor_ctx = context(DOMAIN, Some((&ks, "/formation/tester"))).unwrap();
        let mut monitor = node(&monitor_ctx, "monitor");
        let truth_topic =
            topic::<FormationTruth>(&mut monitor, "/formation", "truth", &qos::TRUTH).unwrap();
        let truth_sub = monitor
            .create_subscription::<FormationTruth>(&truth_topic, None)
            .unwrap();
        tokio::spawn(monitor.spinner().unwrap().spin());

        // The eavesdropper: no credentials at all.
        let spy_ctx = context(DOMAIN, None).unwrap();
        let mut spy = node(&spy_ctx, "spy");
        let t = topic::<FormationTruth>(&mut spy, "/formation", "truth", &qos::TRUTH).unwrap();
        let spy_truth = spy.create_subscription::<FormationTruth>(&t, None).unwrap();
        let t =
            topic::<LeaderAssignment>(&mut spy, "/formation", "leaders", &qos::LEADERS).unwrap();
        let spy_leaders = spy
            .create_subscription::<LeaderAssignment>(&t, None)
            .unwrap();
        let t = topic::<BearingMeasurement>(&mut spy, "/fy03", "bearings", &qos::BEARINGS).unwrap();
        let spy_bearings = spy
            .create_subscription::<BearingMeasurement>(&t, None)
            .unwrap();
        tokio::spawn(spy.spinner().unwrap().spin());
        let overheard = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        tokio::spawn(count(spy_truth, overheard.clone()));
        tokio::spawn(count(spy_leaders, overheard.clone()));
        tokio::spawn(count(spy_bearings, overheard.clone()));

        let mut stream = Box::pin(truth_sub.async_stream());
        let mut truths: Vec<FormationTruth> = Vec::new();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(150);
        while tokio::time::Instant::now() < deadline {
            if let Ok(Some(Ok((t, _)))) =
                tokio::time::timeout(Duration::from_millis(500), stream.next()).await
            {
                if truths.last().is_some_and(|l| l.round >= t.round) {
                    continue;
                }
                let done = t.max_position_error <= 1e-6;
                truths.push(t);
                if done {
                    break;
                }
            }
        }
        (truths, overheard.load(std::sync::atomic::Ordering::SeqCst))
    });
    let mut logs = String::new();
    for (c, reader) in children {
        let _ = stop(c);
        logs.push_str(&reader.join().unwrap_or_default());
    }
    let errors: Vec<(u32, f64)> = truths
        .iter()
        .map(|t| (t.round, t.max_position_error))
        .collect();
    println!("secured: max position error at the start of each round: {errors:?}");
    assert!(
        truths.iter().any(|t| t.max_position_error > 10.0),
        "Table A1 starts 12 m off: {errors:?}\n{logs}"
    );
    assert!(
        truths
            .last()
            .is_some_and(|t| t.max_position_error <= 1e-6 && t.uav_ids.len() == 10),
        "the secured formation converged: {errors:?}\n{logs}"
    );
    assert_eq!(
        overheard, 0,
        "the unsecured participant received our samples"
    );
}

/// Counts every sample `sub` receives, forever.
async fn count<T: serde::de::DeserializeOwned + 'static>(
    sub: ros2_client::Subscription<T>,
    n: std::sync::Arc<std::sync::atomic::AtomicUsize>,
) {
    let mut stream = Box::pin(sub.async_stream());
    while stream.next().await.is_some() {
        n.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Round `round`'s assignment and FY03's exact bearings of it.
fn round_messages(round: u32) -> (LeaderAssignment, BearingMeasurement) {
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    (
        fy03::assignment(&c, round, 3, &fy03::FY03_HEARS),
        fy03::fy03_bearings(&c, round),
    )
}

/// Publishes round 7 on /formation/cluster_00/leaders (the follower's) and
/// /fy03/bearings every 200 ms,
/// forever, from `ctx`.
fn inject(ctx: Context, name: &'static str) {
    let mut n = node(&ctx, name);
    let lt = topic::<LeaderAssignment>(&mut n, "/formation/cluster_00", "leaders", &qos::LEADERS)
        .unwrap();
    let bt = topic::<BearingMeasurement>(&mut n, "/fy03", "bearings", &qos::BEARINGS).unwrap();
    // Padded, so that only the credentials keep them out (not RustDDS 0.15.1's
    // payload bug, see `padded_samples_pass_both_ways_where_unpadded_ones_never_do`).
    let leaders = padded::<LeaderAssignment>(&mut n, &lt, "rt/formation/cluster_00/leaders");
    let bearings = padded::<BearingMeasurement>(&mut n, &bt, "rt/fy03/bearings");
    tokio::spawn(n.spinner().unwrap().spin());
    tokio::spawn(async move {
        let _ctx = ctx;
        let (a, b) = round_messages(7);
        loop {
            let _ = leaders.publish(a.clone());
            tokio::time::sleep(Duration::from_millis(50)).await;
            let _ = bearings.publish(b.clone());
            tokio::time::sleep(Duration::from_millis(150)).await;
        }
    });
}

#[test]
fn a_follower_ignores_bearings_and_assignments_from_intruders() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("a_follower_ignores_bearings_and_assignments_from_intruders") {
        return;
    }
    dds_log_if_asked();
    const DOMAIN: u16 = 32;
    let ks = keystore("inject", DOMAIN);
    let mut follower = spawn(
        env!("CARGO_BIN_EXE_follower_node"),
        &ks,
        "/formation/uav",
        DOMAIN,
        &[
            "--ros-args",
            "-r",
            "__ns:=/fy03",
            "-p",
            "uav_id:=3",
            "-p",
            "pooled:=false",
            "--log-level",
            "debug",
        ]
        .map(String::from),
    );
    // The follower's log, line by line: what it acted on. (Its fixes do not
    // reach us: RustDDS 0.15's secure delivery fails in that direction here,
    // see docs/security.md.)
    let (line_tx, line_rx) = std::sync::mpsc::channel::<String>();
    let stderr = follower.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufRead::lines(std::io::BufReader::new(stderr)).map_while(Result::ok) {
            let _ = line_tx.send(line);
        }
    });
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let log = runtime.block_on(async {
        // The intruders start first, and go on all along.
        inject(context(DOMAIN, None).unwrap(), "unsecured_intruder");
        inject(
            context(DOMAIN, Some((&ks, "/intruder/forged"))).unwrap(),
            "forged_intruder",
        );
        let ctx = context(DOMAIN, Some((&ks, "/formation/tester"))).unwrap();
        let mut n = node(&ctx, "tester");
        let lt =
            topic::<LeaderAssignment>(&mut n, "/formation/cluster_00", "leaders", &qos::LEADERS)
                .unwrap();
        let bt = topic::<BearingMeasurement>(&mut n, "/fy03", "bearings", &qos::BEARINGS).unwrap();
        let leaders = padded::<LeaderAssignment>(&mut n, &lt, "rt/formation/cluster_00/leaders");
        let bearings = padded::<BearingMeasurement>(&mut n, &bt, "rt/fy03/bearings");
        tokio::spawn(n.spinner().unwrap().spin());
        let _ = tokio::time::timeout(
            Duration::from_secs(60),
            bearings.inner().wait_for_subscription(&n),
        )
        .await;
        let mut log = Vec::new();
        for round in 1..=2u32 {
            let (a, b) = round_messages(round);
            leaders.publish(a).unwrap();
            bearings.publish(b).unwrap();
            // Until the follower says it answered this round (or gives up).
            let answered = format!("round {round}: answered");
            while let Ok(line) = line_rx.recv_timeout(Duration::from_secs(30)) {
                let done = line.contains(&answered);
                log.push(line);
                if done {
                    break;
                }
            }
        }
        log
    });
    let (ok, rest) = stop(follower);
    let _ = reader.join();
    let log = format!("{}\n{rest}", log.join("\n"));
    assert!(ok, "{log}");
    assert!(
        log.contains("round 1: answered") && log.contains("round 2: answered"),
        "the follower acted on the valid rounds:\n{log}"
    );
    assert!(
        !log.contains("round 7"),
        "the follower never saw the intruders' round 7:\n{log}"
    );
}

/// Several UAVs' nodes on one secured participant could not hear one another
/// (`a_secured_participant_hears_others_but_not_itself`), and pooled followers
/// read each other: under DDS Security `uav_nodes` refuses a `uav_ids` of more
/// than one UAV at start, before any participant exists, and names why.
#[test]
fn a_secured_uav_nodes_refuses_several_uavs_on_one_participant() {
    let ks = keystore("several", 33);
    let out = procs::output_refused_within(
        Command::new(env!("CARGO_BIN_EXE_uav_nodes"))
            .args([
                "--ros-args",
                "-p",
                "uav_ids:=[5, 7]",
                "--enclave",
                "/formation/uav",
            ])
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_STRATEGY", "Enforce")
            .env("ROS_SECURITY_KEYSTORE", &ks)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env_remove("ROS_SECURITY_ENCLAVE_OVERRIDE"),
        Duration::from_secs(20),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("uav_ids") && err.contains("[5, 7]") && err.contains("DDS Security"),
        "{err}"
    );
}

#[test]
fn credentials_for_other_topics_do_not_open_ours() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("credentials_for_other_topics_do_not_open_ours") {
        return;
    }
    const DOMAIN: u16 = 33;
    let ks = keystore("other", DOMAIN);
    let ctx = context(DOMAIN, Some((&ks, "/intruder/other"))).unwrap();
    let mut n = node(&ctx, "other");
    // Its own topic is allowed (the refusals below are about ours, not all).
    let other = topic::<PositionFix>(&mut n, "/", "other", &qos::FIXES).unwrap();
    n.create_publisher::<PositionFix>(&other, None).unwrap();
    for (ns, name) in [
        ("/fy03", "bearings"),
        ("/formation", "leaders"),
        ("/formation/cluster_00", "leaders"),
        ("/formation", "fixes"),
    ] {
        let refused = topic::<BearingMeasurement>(&mut n, ns, name, &qos::BEARINGS)
            .expect_err("our topics are refused");
        assert!(
            refused.contains("not allowed by security")
                && refused.contains(&format!("rt{ns}/{name}")),
            "{ns}/{name}: {refused}"
        );
    }
    // And the same enclave's identity cannot pose as another domain's member.
    let wrong_domain = context(DOMAIN + 1, Some((&ks, "/intruder/other")));
    assert!(
        matches!(&wrong_domain, Err(dds::DdsError::Participant { message, .. })
            if message.contains("security")),
        "{:?}",
        wrong_domain.err()
    );
}

/// Publishes `fix` on `raw` and `padded` every 100 ms, forever.
fn publish_both(
    raw: ros2_client::Publisher<PositionFix>,
    padded: aligned::Publisher<PositionFix>,
    fix: PositionFix,
) {
    tokio::spawn(async move {
        loop {
            let _ = raw.publish(fix.clone());
            let _ = padded.publish(fix.clone());
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
}

#[test]
fn padded_samples_pass_both_ways_where_unpadded_ones_never_do() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("padded_samples_pass_both_ways_where_unpadded_ones_never_do") {
        return;
    }
    dds_log_if_asked();
    const DOMAIN: u16 = 35;
    // SROS2's default governance: payloads (and submessages) encrypted.
    let ks = keystore("padding", DOMAIN);
    // A CDR body that is not a multiple of 4 bytes (115: the string "ab" ends
    // it): RustDDS pads the encrypted payload and its reader then fails the MAC.
    let fix = PositionFix {
        uav_id: 3,
        message: "ab".into(),
        ..PositionFix::default()
    };
    let body_len = aligned::cdr_body_len_bytes(&fix).unwrap();
    assert_ne!(body_len % 4, 0, "the case that needs padding: {body_len}");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let received = runtime.block_on(async {
        let mut counts = Vec::new();
        let mut keep = Vec::new();
        let mut subs = Vec::new();
        for (me, other) in [("a", "b"), ("b", "a")] {
            let ctx = context(DOMAIN, Some((&ks, "/formation/tester"))).unwrap();
            let mut n = node(&ctx, me);
            // I write <me>_raw and <me>_padded and read the other's.
            let raw_t =
                topic::<PositionFix>(&mut n, "/", &format!("{me}_raw"), &qos::FIXES).unwrap();
            let pad_t =
                topic::<PositionFix>(&mut n, "/", &format!("{me}_padded"), &qos::FIXES).unwrap();
            let raw = n.create_publisher::<PositionFix>(&raw_t, None).unwrap();
            let pad = padded::<PositionFix>(&mut n, &pad_t, &format!("rt/{me}_padded"));
            for kind in ["raw", "padded"] {
                let t = topic::<PositionFix>(&mut n, "/", &format!("{other}_{kind}"), &qos::FIXES)
                    .unwrap();
                subs.push((
                    format!("{other}->{me} {kind}"),
                    n.create_subscription::<PositionFix>(&t, None).unwrap(),
                ));
            }
            tokio::spawn(n.spinner().unwrap().spin());
            publish_both(raw, pad, fix.clone());
            keep.push(ctx);
        }
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<String>();
        for (label, sub) in subs {
            let tx = tx.clone();
            tokio::spawn(async move {
                let mut stream = Box::pin(sub.async_stream());
                while let Some(r) = stream.next().await {
                    if r.is_ok_and(|(f, _)| f.message == "ab") {
                        let _ = tx.send(label.clone());
                    }
                }
            });
        }
        // Until 10 padded samples arrived each way (or 60 s, a failure below).
        let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
        while counts_of(&counts, "padded") < 10 {
            match tokio::time::timeout_at(deadline, rx.recv()).await {
                Ok(Some(label)) => counts.push(label),
                _ => break,
            }
        }
        drop(keep);
        counts
    });
    let n = |label: &str| received.iter().filter(|l| *l == label).count();
    println!(
        "samples received: a->b padded {}, b->a padded {}, a->b raw {}, b->a raw {}",
        n("a->b padded"),
        n("b->a padded"),
        n("a->b raw"),
        n("b->a raw")
    );
    assert!(
        n("a->b padded") >= 10 && n("b->a padded") >= 10,
        "padded samples pass both ways: {received:?}"
    );
    // The upstream bug itself: if this starts failing, RustDDS delivers
    // unaligned protected payloads and `ros::aligned` can go.
    assert_eq!(
        n("a->b raw") + n("b->a raw"),
        0,
        "unpadded protected payloads of {body_len} bytes are dropped by RustDDS 0.15.1"
    );
}

/// The smaller of the two directions' counts of `kind` samples.
fn counts_of(labels: &[String], kind: &str) -> usize {
    ["a->b", "b->a"]
        .iter()
        .map(|d| {
            labels
                .iter()
                .filter(|l| **l == format!("{d} {kind}"))
                .count()
        })
        .min()
        .unwrap_or(0)
}

/// Secured participants in one process, each writing its own topic and
/// reading everyone's, its own included: pairs of two participants deliver,
/// but no participant delivers to itself. That is RustDDS 0.15.1
/// (unsecured, a participant hears itself), and why a secured `uav_nodes`
/// gives its trajectory node a participant of its own: it reads the
/// follower's target. The second assertion fails the day RustDDS fixes it.
/// `FORMATION_KEEPING_SECURED_PARTICIPANTS=N` (default 4) tries more, for
/// `FORMATION_KEEPING_SECURED_SECONDS` (default 15).
#[test]
fn a_secured_participant_hears_others_but_not_itself() {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !netns::enter("a_secured_participant_hears_others_but_not_itself") {
        return;
    }
    dds_log_if_asked();
    const DOMAIN: u16 = 36;
    let n: usize = std::env::var("FORMATION_KEEPING_SECURED_PARTICIPANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    let ks = keystore("pairwise", DOMAIN);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let counts: Vec<Vec<std::sync::Arc<std::sync::atomic::AtomicUsize>>> = (0..n)
        .map(|_| (0..n).map(|_| Default::default()).collect())
        .collect();
    let cell = |from: usize, to: usize| counts[from][to].clone();
    let keep = runtime.block_on(async {
        let mut keep = Vec::new();
        for me in 0..n {
            let ctx = context(DOMAIN, Some((&ks, "/formation/tester"))).unwrap();
            let mut nd = node(&ctx, &format!("p{me}"));
            let mine = topic::<BearingMeasurement>(
                &mut nd,
                &format!("/p{me:02}"),
                "bearings",
                &qos::BEARINGS,
            )
            .unwrap();
            let publisher =
                padded::<BearingMeasurement>(&mut nd, &mine, &format!("rt/p{me:02}/bearings"));
            for from in 0..n {
                let t = topic::<BearingMeasurement>(
                    &mut nd,
                    &format!("/p{from:02}"),
                    "bearings",
                    &qos::BEARINGS,
                )
                .unwrap();
                let sub = nd
                    .create_subscription::<BearingMeasurement>(&t, None)
                    .unwrap();
                let c = cell(from, me);
                tokio::spawn(async move {
                    let mut stream = Box::pin(sub.async_stream());
                    while let Some(r) = stream.next().await {
                        if r.is_ok() {
                            c.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        }
                    }
                });
            }
            tokio::spawn(nd.spinner().unwrap().spin());
            tokio::spawn(async move {
                for round in 0.. {
                    let m = BearingMeasurement {
                        receiver_id: me as u16,
                        round,
                        ..BearingMeasurement::default()
                    };
                    let _ = publisher.publish(m);
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            });
            keep.push(ctx);
        }
        let seconds = std::env::var("FORMATION_KEEPING_SECURED_SECONDS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(15);
        tokio::time::sleep(Duration::from_secs(seconds)).await;
        keep
    });
    // The tasks go first, and the participants are never dropped: with 16 or
    // more participants in one process, dropping them hung three runs (one
    // stock RustDDS 0.15.1, two patched; a discovery thread blocked on its full notification
    // channel while holding the discovery database, which the participant's
    // event loop waits for; the drop joins that thread). The process's exit
    // frees them.
    drop(runtime);
    std::mem::forget(keep);
    let load = |from: usize, to: usize| counts[from][to].load(std::sync::atomic::Ordering::SeqCst);
    println!("samples received, row = writer, column = reader:");
    for from in 0..n {
        let row: Vec<String> = (0..n).map(|to| format!("{:4}", load(from, to))).collect();
        println!("p{from:02}: {}", row.join(" "));
    }
    let pairs = |same: bool| -> Vec<(usize, usize)> {
        (0..n)
            .flat_map(|a| (0..n).map(move |b| (a, b)))
            .filter(|&(a, b)| (a == b) == same)
            .collect()
    };
    // Some pairs of participants never authenticate (another RustDDS 0.15.1
    // failure, random, more often with more participants: none of 6 and 28
    // pairs here, 0 to 5 of 120 with 16 participants, docs/security.md), so
    // this asks most pairs, not all, to deliver.
    let cross = pairs(false);
    let silent: Vec<_> = cross
        .iter()
        .copied()
        .filter(|&(a, b)| load(a, b) == 0)
        .collect();
    if !silent.is_empty() {
        println!("pairs (writer, reader) that never delivered: {silent:?}");
    }
    assert!(
        2 * silent.len() < cross.len(),
        "most pairs of two participants deliver; these never did: {silent:?}"
    );
    let heard_itself: Vec<_> = pairs(true)
        .into_iter()
        .filter(|&(a, b)| load(a, b) > 0)
        .collect();
    assert!(
        heard_itself.is_empty(),
        "secured participants now hear themselves ({heard_itself:?}): RustDDS fixed \
         it, and uav_nodes can share one participant again"
    );
}
