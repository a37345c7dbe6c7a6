//! Test idea: the `leader_assignment_node` executable, with a round every
//! 0.5 s, holds the cluster's rounds back while a member flies (FY03's target
//! of the first round arrives 2.5 s later), and its RViz markers of those
//! rounds show the cluster's slots but no transmitters: no round went out.
//! Once FY03 has landed, an assignment goes out again and its markers show
//! its transmitters. Before, the markers drew every round planned, held or
//! not. Runs in a private network namespace on loopback.

mod dds_peer;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use formation_keeping::nodes::trajectory_node::now_s;
use formation_keeping::ros::qos;
use formation_keeping::wire::{EndpointTarget, Header, LeaderAssignment, MarkerArray, Point, Time};
use futures::StreamExt;
use procs::{Procs, STOP_GRACE};
use std::time::{Duration, Instant};

/// Whether a round's markers draw any transmitter.
fn draws_transmitters(m: &MarkerArray) -> bool {
    m.markers
        .iter()
        .any(|k| k.ns == "transmitters" && k.action == 0)
}

#[test]
fn the_markers_of_a_held_round_show_no_transmitters() {
    if !netns::enter("the_markers_of_a_held_round_show_no_transmitters") {
        return;
    }
    let mut procs = Procs::new("leader_node_markers");
    let leader = procs.spawn(
        "leader",
        env!("CARGO_BIN_EXE_leader_assignment_node"),
        &["--ros-args", "-p", "round_period_s:=0.5"].map(String::from),
        &[("ROS_DOMAIN_ID", "31")],
    );
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (held_markers, later) = runtime.block_on(async {
        let mut peer = DdsPeer::new(31, "tester");
        let leaders_sub =
            peer.subscription::<LeaderAssignment>("/formation", "leaders", &qos::leaders(1));
        let markers_sub = peer.subscription::<MarkerArray>("/formation", "markers", &qos::MARKERS);
        let target_pub = peer.publisher::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        peer.spin();
        let mut leaders = Box::pin(leaders_sub.async_stream());
        let mut markers = Box::pin(markers_sub.async_stream());
        let first = tokio::time::timeout(Duration::from_secs(20), leaders.next())
            .await
            .expect("a first round")
            .unwrap()
            .unwrap()
            .0;
        let wait = target_pub.wait_for_subscription(&peer.node);
        tokio::time::timeout(Duration::from_secs(10), wait)
            .await
            .expect("the leader reads FY03's target");
        // FY03 flies its move of that round for 2.5 s.
        let stamp_s = now_s();
        target_pub
            .publish(EndpointTarget {
                header: Header {
                    stamp: Time::from_secs_f64(stamp_s).unwrap(),
                    frame_id: "formation".into(),
                },
                uav_id: 3,
                round: first.round,
                samples: 1,
                target: Point::new(0.5, 0.0, 0.0),
                arrival_time: Time::from_secs_f64(stamp_s + 2.5).unwrap(),
                ..Default::default()
            })
            .unwrap();
        // Let the target reach the leader, then watch 1.5 s of its hold:
        // every round planned then is held back.
        tokio::time::sleep(Duration::from_millis(400)).await;
        while tokio::time::timeout(Duration::from_millis(1), markers.next())
            .await
            .is_ok()
        {}
        let mut held_markers = Vec::new();
        let until = Instant::now() + Duration::from_millis(1500);
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(until.into()) => break,
                m = markers.next() => held_markers.push(m.unwrap().unwrap().0),
                a = leaders.next() => panic!("a round went out while FY03 flew: {a:?}"),
            }
        }
        // After the landing, a round goes out, and its markers draw it.
        let next = tokio::time::timeout(Duration::from_secs(5), leaders.next())
            .await
            .expect("a round after FY03 landed")
            .unwrap()
            .unwrap()
            .0;
        let mut later = Vec::new();
        let until = Instant::now() + Duration::from_millis(1200);
        while let Ok(Some(Ok((m, _)))) = tokio::time::timeout_at(until.into(), markers.next()).await
        {
            later.push(m);
        }
        assert!(
            next.round > first.round + 2,
            "{} after {}",
            next.round,
            first.round
        );
        (held_markers, later)
    });
    let ended = procs.stop_one(leader, STOP_GRACE);
    let log = procs.log(leader);
    assert!(ended.success(), "{log}");
    assert!(log.contains("not sent to cluster 0: FY03 arrives"), "{log}");
    assert!(
        held_markers.len() >= 2,
        "{} markers: {log}",
        held_markers.len()
    );
    let stamp = |m: &MarkerArray| m.markers.first().map(|k| k.header.stamp);
    for m in &held_markers {
        assert!(
            !draws_transmitters(m),
            "a held round drawn, stamp {:?}",
            stamp(m)
        );
        // The cluster's slots are still drawn.
        let slots = m.markers.iter().any(|k| k.ns == "slots");
        assert!(slots, "no slots, stamp {:?}", stamp(m));
    }
    assert!(
        later.iter().any(draws_transmitters),
        "{} markers after the landing, none with transmitters",
        later.len()
    );
}
