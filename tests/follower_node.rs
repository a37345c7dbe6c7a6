//! Test idea: the `follower_node` executable, in namespace /fy03, takes the
//! round's assignment (transient local, published before it starts listening)
//! and its bearings from another participant, survives a message with a NaN
//! bearing, and publishes the exact fix and the slot as its target. Runs in a
//! private network namespace on loopback.

mod dds_peer;
mod fy03;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use formation_keeping::geometry::{table_a1_positions_m, Cluster};
use formation_keeping::ros::qos;
use formation_keeping::wire::{
    BearingMeasurement, EndpointTarget, LeaderAssignment, PositionFix, TrajectorySetpoint,
};
use futures::StreamExt;
use fy03::{assignment, fy03_bearings, FY03_HEARS};
use procs::{uav_args, Procs, STOP_GRACE};
use std::time::Duration;

/// Waits until the follower reads `bearings`, then gives the transient-local
/// assignment published before it time to reach the follower too.
async fn until_the_follower_listens(
    peer: &DdsPeer,
    bearings: &ros2_client::Publisher<BearingMeasurement>,
) {
    let wait = bearings.wait_for_subscription(&peer.node);
    tokio::time::timeout(Duration::from_secs(10), wait)
        .await
        .expect("the follower subscribes to its bearings");
    tokio::time::sleep(Duration::from_millis(300)).await;
}

#[test]
fn the_follower_fixes_itself_and_targets_its_slot_over_dds() {
    if !netns::enter("the_follower_fixes_itself_and_targets_its_slot_over_dds") {
        return;
    }
    let mut procs = Procs::new("follower_node");
    // Alone in its cluster, it fixes itself from its own bearings (pooling is
    // tested with the whole system in tests/system.rs).
    let follower = procs.spawn(
        "fy03 follower",
        env!("CARGO_BIN_EXE_follower_node"),
        &uav_args(3, &["pooled:=false"]),
        &[("ROS_DOMAIN_ID", "24")],
    );
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let me = table_a1_positions_m()[3];
    let good = fy03_bearings(&c, 1);
    let mut bad = good.clone();
    bad.bearings[0].bearing = f64::NAN;
    let assignment = assignment(&c, 1, 3, &FY03_HEARS);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (fix, target) = runtime.block_on(async {
        let mut peer = DdsPeer::new(24, "tester");
        let leader_pub =
            peer.publisher::<LeaderAssignment>("/formation/cluster_00", "leaders", &qos::LEADERS);
        let bearing_pub = peer.publisher::<BearingMeasurement>("/fy03", "bearings", &qos::BEARINGS);
        let fix_sub = peer.subscription::<PositionFix>("/formation", "fixes", &qos::FIXES);
        let target_sub = peer.subscription::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        leader_pub.publish(assignment).unwrap();
        peer.spin();
        until_the_follower_listens(&peer, &bearing_pub).await;
        bearing_pub.publish(bad).unwrap();
        bearing_pub.publish(good).unwrap();
        let mut fix_stream = Box::pin(fix_sub.async_stream());
        let mut target_stream = Box::pin(target_sub.async_stream());
        let fix = tokio::time::timeout(Duration::from_secs(10), fix_stream.next())
            .await
            .expect("a fix arrives")
            .unwrap()
            .unwrap()
            .0;
        let target = tokio::time::timeout(Duration::from_secs(10), target_stream.next())
            .await
            .expect("a target arrives")
            .unwrap()
            .unwrap()
            .0;
        (fix, target)
    });
    assert_eq!(
        (fix.uav_id, fix.round, fix.status),
        (3, 1, PositionFix::STATUS_OK),
        "{}",
        fix.message
    );
    assert!((fix.position.x - me.x).abs() < 1e-9 && (fix.position.y - me.y).abs() < 1e-9);
    let slot = c.slot(3).unwrap().position_m;
    assert!((target.target.x - slot.x).abs() < 1e-9 && (target.target.y - slot.y).abs() < 1e-9);
    let ended = procs.stop_one(follower, STOP_GRACE);
    let err = procs.log(follower);
    assert!(ended.success(), "{err}");
    assert!(
        err.contains("refused") && err.contains("NaN"),
        "the bad message is logged with its reason: {err}"
    );
}

/// Test idea: with two clusters the leader publishes each assignment on
/// `/formation/leaders` and on its cluster's `/formation/cluster_NN/leaders`.
/// A follower of cluster 0 that starts after round 1 of both clusters was
/// published reads its own cluster's topic only: it gets cluster 0's
/// assignment (transient local), answers the round, and never receives
/// cluster 1's. A second follower remapped to the formation-wide topic (`-r
/// /formation/cluster_00/leaders:=/formation/leaders`) receives both and
/// still answers: that topic's history keeps one per cluster, so cluster 1's,
/// published last, does not push out cluster 0's (with keep last 1 it did,
/// and the follower sat the round out). Another reader is matched before the
/// round is published, as the fake formation and the other followers are in a
/// running formation: RustDDS 0.15 evicts nothing from a durable writer's
/// history while no reader is matched (nor before its next history trim),
/// which would hide the depth.
#[test]
fn a_late_follower_reads_its_own_clusters_assignment_and_no_other() {
    if !netns::enter("a_late_follower_reads_its_own_clusters_assignment_and_no_other") {
        return;
    }
    let mut procs = Procs::new("follower_node_two_clusters");
    let c0 = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let c1 = Cluster::circle(1, 10, 9, 100.0).unwrap();
    let (a0, a1) = (
        assignment(&c0, 1, 3, &FY03_HEARS),
        assignment(&c1, 1, 13, &[10, 11, 12, 15]),
    );
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (own, remapped, targets) = runtime.block_on(async {
        let mut peer = DdsPeer::new(26, "tester");
        let mut other = DdsPeer::new(26, "other_reader");
        let all_pub = peer.publisher::<LeaderAssignment>("/formation", "leaders", &qos::leaders(2));
        let c0_pub =
            peer.publisher::<LeaderAssignment>("/formation/cluster_00", "leaders", &qos::LEADERS);
        let c1_pub =
            peer.publisher::<LeaderAssignment>("/formation/cluster_01", "leaders", &qos::LEADERS);
        let _other_sub =
            other.subscription::<LeaderAssignment>("/formation", "leaders", &qos::leaders(2));
        let bearing_pub = peer.publisher::<BearingMeasurement>("/fy03", "bearings", &qos::BEARINGS);
        let own_sub = peer.subscription::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        let remapped_sub =
            peer.subscription::<EndpointTarget>("/fy03", "target_remapped", &qos::TARGET);
        peer.spin();
        other.spin();
        tokio::time::timeout(
            Duration::from_secs(10),
            all_pub.wait_for_subscription(&peer.node),
        )
        .await
        .expect("the other reader matches the assignments");
        // As the leader does: cluster 0, then cluster 1, each on its own
        // topic first; then the followers start.
        c0_pub.publish(a0.clone()).unwrap();
        all_pub.publish(a0).unwrap();
        c1_pub.publish(a1.clone()).unwrap();
        all_pub.publish(a1).unwrap();
        // RustDDS trims a writer's history to its depth (of what every matched
        // reader acknowledged) every 6 s (`cache_cleaning_period`), not at each
        // write: a follower that joins before that still gets both. Wait past it.
        tokio::time::sleep(Duration::from_secs(7)).await;
        let own = procs.spawn(
            "fy03 follower",
            env!("CARGO_BIN_EXE_follower_node"),
            &uav_args(3, &["pooled:=false", "formation.clusters:=2"]),
            &[("ROS_DOMAIN_ID", "26")],
        );
        let mut args = uav_args(3, &["pooled:=false", "formation.clusters:=2"]);
        args.extend(
            [
                "-r",
                "__node:=remapped_follower",
                "-r",
                "/formation/cluster_00/leaders:=/formation/leaders",
                "-r",
                "target:=target_remapped",
            ]
            .map(String::from),
        );
        let remapped = procs.spawn(
            "fy03 follower on /formation/leaders",
            env!("CARGO_BIN_EXE_follower_node"),
            &args,
            &[("ROS_DOMAIN_ID", "26")],
        );
        tokio::time::timeout(Duration::from_secs(10), async {
            while bearing_pub.get_subscription_count(&peer.node) < 2 {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
        .await
        .expect("both followers subscribe to the bearings");
        tokio::time::sleep(Duration::from_millis(300)).await;
        bearing_pub.publish(fy03_bearings(&c0, 1)).unwrap();
        let mut targets = Vec::new();
        for sub in [&own_sub, &remapped_sub] {
            let mut stream = Box::pin(sub.async_stream());
            targets.push(
                tokio::time::timeout(Duration::from_secs(10), stream.next())
                    .await
                    .ok()
                    .flatten()
                    .and_then(Result::ok)
                    .map(|t| t.0),
            );
        }
        (own, remapped, targets)
    });
    let own_ended = procs.stop_one(own, STOP_GRACE);
    let remapped_ended = procs.stop_one(remapped, STOP_GRACE);
    let (own_log, remapped_log) = (procs.log(own), procs.log(remapped));
    let slot = c0.slot(3).unwrap().position_m;
    for (target, log) in targets.iter().zip([&own_log, &remapped_log]) {
        let target = target
            .as_ref()
            .unwrap_or_else(|| panic!("no target for round 1; the follower's log:\n{log}"));
        assert_eq!((target.uav_id, target.round), (3, 1));
        assert!((target.target.x - slot.x).abs() < 1e-9 && (target.target.y - slot.y).abs() < 1e-9);
    }
    assert!(own_ended.success(), "{own_log}");
    assert!(remapped_ended.success(), "{remapped_log}");
    // The shutdown lines count what each follower received, by the topic it
    // subscribed (before remapping).
    assert!(
        own_log.contains("samples received: /formation/cluster_00/leaders=1 /fy03/bearings=1"),
        "{own_log}"
    );
    assert!(
        remapped_log.contains("samples received: /formation/cluster_00/leaders=2 /fy03/bearings=1"),
        "{remapped_log}"
    );
}

/// Test idea: `uav_nodes` composes FY03's follower and trajectory node; the
/// trajectory node plans the follower's target handed over in the process
/// and drops the DDS copy, and with
/// `-p trajectory_node:use_intra_process_comms:=false` it plans the DDS copy
/// instead. Its shutdown line says which.
#[test]
fn composed_nodes_hand_the_target_over_in_the_process_unless_told_not_to() {
    if !netns::enter("composed_nodes_hand_the_target_over_in_the_process_unless_told_not_to") {
        return;
    }
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    for (domain, switch, expected) in [
        (24u16, None, "targets taken: 1 intra-process, 0 over DDS;"),
        (
            25,
            Some("trajectory_node:use_intra_process_comms:=false"),
            "targets taken: 0 intra-process, 1 over DDS;",
        ),
    ] {
        let mut procs = Procs::new("uav_nodes");
        let mut params = vec!["pooled:=false"];
        params.extend(switch);
        let domain_text = domain.to_string();
        let uav = procs.spawn(
            "fy03 uav_nodes",
            env!("CARGO_BIN_EXE_uav_nodes"),
            &uav_args(3, &params),
            &[("ROS_DOMAIN_ID", domain_text.as_str())],
        );
        let runtime = tokio::runtime::Runtime::new().unwrap();
        let setpoint = runtime.block_on(async {
            let mut peer = DdsPeer::new(domain, "tester");
            let leader_pub = peer.publisher::<LeaderAssignment>(
                "/formation/cluster_00",
                "leaders",
                &qos::LEADERS,
            );
            let bearing_pub =
                peer.publisher::<BearingMeasurement>("/fy03", "bearings", &qos::BEARINGS);
            let setpoint_sub =
                peer.subscription::<TrajectorySetpoint>("/fy03", "setpoint", &qos::SETPOINT);
            leader_pub
                .publish(assignment(&c, 1, 3, &FY03_HEARS))
                .unwrap();
            peer.spin();
            until_the_follower_listens(&peer, &bearing_pub).await;
            bearing_pub.publish(fy03_bearings(&c, 1)).unwrap();
            let mut stream = Box::pin(setpoint_sub.async_stream());
            tokio::time::timeout(Duration::from_secs(10), stream.next())
                .await
                .expect("a setpoint of the plan arrives")
                .unwrap()
                .unwrap()
                .0
        });
        assert_eq!((setpoint.uav_id, setpoint.round), (3, 1));
        let ended = procs.stop_one(uav, STOP_GRACE);
        let err = procs.log(uav);
        assert!(ended.success(), "{err}");
        assert!(err.contains(expected), "{switch:?}: {err}");
    }
}

/// Test idea: a node whose start never finishes (RustDDS 0.15's deadlock while
/// creating endpoints under a discovery burst, stood in for by a start stalled
/// with the test hook) exits with status 1 and a FATAL line naming it once its
/// start timeout has passed, for a supervisor to start it again, instead of
/// hanging; a node that starts in time runs on past it; and a process whose
/// nodes are stuck starting on every tokio worker (two UAVs' nodes in one
/// `uav_nodes`) still stops on SIGTERM, by its shutdown deadline, because the
/// signal is awaited on a thread of its own.
#[test]
fn a_node_that_cannot_finish_starting_exits_and_one_that_starts_runs_on() {
    if !netns::enter("a_node_that_cannot_finish_starting_exits_and_one_that_starts_runs_on") {
        return;
    }
    let mut procs = Procs::new("start_timeout");
    // The node that starts gets 10 s, so that a slow machine does not fail it.
    let env = |stall: bool| {
        let mut v = vec![("ROS_DOMAIN_ID", "26")];
        if stall {
            v.push(("FORMATION_KEEPING_START_TIMEOUT_S", "1"));
            v.push(("FORMATION_KEEPING_TEST_STALL_START_S", "60"));
        } else {
            v.push(("FORMATION_KEEPING_START_TIMEOUT_S", "10"));
        }
        v
    };
    let spawned = std::time::Instant::now();
    let follower = env!("CARGO_BIN_EXE_follower_node");
    let stalled = procs.spawn(
        "fy03 follower",
        follower,
        &uav_args(3, &["pooled:=false"]),
        &env(true),
    );
    let healthy = procs.spawn(
        "fy04 follower",
        follower,
        &uav_args(4, &["pooled:=false"]),
        &env(false),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = procs.get_mut(stalled).child.try_wait().unwrap() {
            break Some(status);
        }
        if std::time::Instant::now() > deadline {
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let log = procs.log(stalled);
    assert_eq!(status.and_then(|s| s.code()), Some(1), "{log}");
    assert!(
        log.lines().any(|l| {
            // rcutils' console format: [SEVERITY] [seconds.nanoseconds] [logger]: message
            let Some(rest) = l.strip_prefix("[FATAL] [") else {
                return false;
            };
            let Some((time, rest)) = rest.split_once("] ") else {
                return false;
            };
            let Some((s, ns)) = time.split_once('.') else {
                return false;
            };
            s.parse::<u64>().is_ok()
                && ns.len() == 9
                && ns.bytes().all(|b| b.is_ascii_digit())
                && rest.starts_with("[fy03.follower_node]: did not finish starting within 1 s")
        }),
        "{log}"
    );
    // Well past its own 10 s: started, and still running.
    std::thread::sleep(Duration::from_secs(12).saturating_sub(spawned.elapsed()));
    assert!(
        procs.get_mut(healthy).child.try_wait().unwrap().is_none(),
        "{}",
        procs.log(healthy)
    );
    assert!(procs.log(healthy).contains("following as FY04"));
    let ended = procs.stop_one(healthy, STOP_GRACE);
    assert!(ended.success(), "{}", procs.log(healthy));

    let stuck = procs.spawn(
        "fy03+fy04 uav_nodes",
        env!("CARGO_BIN_EXE_uav_nodes"),
        &[
            "--ros-args".to_string(),
            "-p".into(),
            "uav_ids:=[3, 4]".into(),
            "-p".into(),
            "pooled:=false".into(),
        ],
        &[
            ("ROS_DOMAIN_ID", "26"),
            ("FORMATION_KEEPING_TEST_STALL_START_S", "60"),
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    let ended = procs.stop_one(stuck, Duration::from_secs(15));
    let log = procs.log(stuck);
    assert!(ended.success(), "{ended:?}: {log}");
    assert!(log.contains("shutdown did not finish"), "{log}");

    // One node stopped while it starts: the signal handlers were only
    // installed once its loop began, so SIGTERM killed it (no status, its
    // queued log lines lost), where an rclcpp node stops cleanly.
    let starting = procs.spawn(
        "fy05 follower",
        follower,
        &uav_args(5, &["pooled:=false"]),
        &[
            ("ROS_DOMAIN_ID", "26"),
            ("FORMATION_KEEPING_TEST_STALL_START_S", "60"),
        ],
    );
    std::thread::sleep(Duration::from_secs(1));
    let ended = procs.stop_one(starting, Duration::from_secs(15));
    let log = procs.log(starting);
    assert!(ended.success(), "{ended:?}: {log}");

    // The same for uav_nodes stopped while it makes its shared participant:
    // its handlers came only with its nodes' start.
    let composing = procs.spawn(
        "fy06+fy07 uav_nodes",
        env!("CARGO_BIN_EXE_uav_nodes"),
        &[
            "--ros-args".to_string(),
            "-p".into(),
            "uav_ids:=[6, 7]".into(),
            "-p".into(),
            "pooled:=false".into(),
        ],
        &[
            ("ROS_DOMAIN_ID", "26"),
            ("FORMATION_KEEPING_TEST_STALL_CONTEXT_S", "60"),
        ],
    );
    std::thread::sleep(Duration::from_secs(1));
    let ended = procs.stop_one(composing, Duration::from_secs(15));
    let log = procs.log(composing);
    assert!(ended.success(), "{ended:?}: {log}");
}

/// Test idea: the follower refused `frame_id: world`, a trajectory node's
/// setting, so a shared `/**` section with it, or `uav_nodes -p
/// frame_id:=world`, stopped the follower from starting. Its fixes and
/// targets are in the formation frame whatever the setpoints' frame; it
/// takes the shared name and leaves it to the trajectory node.
#[test]
fn a_shared_world_frame_id_leaves_the_follower_in_the_formation_frame() {
    use formation_keeping::nodes::follower_node::FollowerParams;
    use formation_keeping::params::{ParamMap, ParamValue};
    let mut map = ParamMap::new();
    map.insert("uav_id".into(), ParamValue::Integer(3));
    map.insert("frame_id".into(), ParamValue::String("world".into()));
    let p = FollowerParams::from_params(&map, 0).unwrap();
    assert_eq!(p.uav_id, 3);
}
