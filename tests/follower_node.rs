//! Test idea: the `follower_node` executable, in namespace /fy03, takes the
//! round's assignment (transient local, published before it starts listening)
//! and its bearings from another participant, survives a message with a NaN
//! bearing, and publishes the exact fix and the slot as its target. Runs in a
//! private network namespace on loopback.

mod netns;

use formation_keeping::geometry::{table_a1_positions_m, Cluster};
use formation_keeping::ros::{dds, qos};
use formation_keeping::ros_args::discovery_from_env;
use formation_keeping::wire::{
    Bearing, BearingMeasurement, EndpointTarget, LeaderAssignment, ListenPlan, Point, PositionFix,
    WireType,
};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn the_follower_fixes_itself_and_targets_its_slot_over_dds() {
    if !netns::enter("the_follower_fixes_itself_and_targets_its_slot_over_dds") {
        return;
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_follower_node"))
        // Alone in its cluster, it fixes itself from its own bearings (pooling is
        // tested with the whole system in tests/system.rs).
        .args([
            "--ros-args",
            "-r",
            "__ns:=/fy03",
            "-p",
            "uav_id:=3",
            "-p",
            "pooled:=false",
        ])
        .env("ROS_DOMAIN_ID", "24")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let c = Cluster::circle(0, 0, 9, 100.0).unwrap();
    let ids = vec![0u16, 1, 2, 5];
    let me = table_a1_positions_m()[3];
    let good = BearingMeasurement {
        receiver_id: 3,
        round: 1,
        bearing_stddev: 0.0,
        bearings: ids
            .iter()
            .map(|&id| {
                let d = c.slot(id).unwrap().position_m - me;
                Bearing {
                    transmitter_id: id,
                    bearing: d.y.atan2(d.x),
                }
            })
            .collect(),
        ..BearingMeasurement::default()
    };
    let mut bad = good.clone();
    bad.bearings[0].bearing = f64::NAN;
    let assignment = LeaderAssignment {
        round: 1,
        transmitter_positions: ids
            .iter()
            .map(|&i| Point::from(c.slot(i).unwrap().position_m))
            .collect(),
        plans: vec![ListenPlan {
            receiver_id: 3,
            transmitter_ids: ids.clone(),
        }],
        transmitter_ids: ids,
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        ..LeaderAssignment::default()
    };
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (fix, target) = runtime.block_on(async {
        let (ctx, _) =
            dds::create_context(24, &discovery_from_env(Some("LOCALHOST"), None).unwrap()).unwrap();
        let mut node = ctx
            .new_node(NodeName::new("/", "tester").unwrap(), NodeOptions::new())
            .unwrap();
        let topic = |node: &mut ros2_client::Node, ns: &str, name: &str, pkg: &str, ty: &str, q| {
            node.create_topic(
                &Name::new(ns, name).unwrap(),
                MessageTypeName::new(pkg, ty),
                q,
            )
            .unwrap()
        };
        let leaders = topic(
            &mut node,
            "/formation",
            "leaders",
            LeaderAssignment::PACKAGE,
            LeaderAssignment::NAME,
            &qos::LEADERS,
        );
        let bearings = topic(
            &mut node,
            "/fy03",
            "bearings",
            BearingMeasurement::PACKAGE,
            BearingMeasurement::NAME,
            &qos::BEARINGS,
        );
        let fixes = topic(
            &mut node,
            "/formation",
            "fixes",
            PositionFix::PACKAGE,
            PositionFix::NAME,
            &qos::FIXES,
        );
        let targets = topic(
            &mut node,
            "/fy03",
            "target",
            EndpointTarget::PACKAGE,
            EndpointTarget::NAME,
            &qos::TARGET,
        );
        let leader_pub = node
            .create_publisher::<LeaderAssignment>(&leaders, None)
            .unwrap();
        let bearing_pub = node
            .create_publisher::<BearingMeasurement>(&bearings, None)
            .unwrap();
        let fix_sub = node
            .create_subscription::<PositionFix>(&fixes, None)
            .unwrap();
        let target_sub = node
            .create_subscription::<EndpointTarget>(&targets, None)
            .unwrap();
        leader_pub.publish(assignment).unwrap();
        tokio::spawn(node.spinner().unwrap().spin());
        let wait = bearing_pub.wait_for_subscription(&node);
        tokio::time::timeout(Duration::from_secs(10), wait)
            .await
            .expect("the follower subscribes to its bearings");
        // Give the transient-local assignment time to reach the follower too.
        tokio::time::sleep(Duration::from_millis(300)).await;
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
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(
        err.contains("refused") && err.contains("NaN"),
        "the bad message is logged with its reason: {err}"
    );
}
