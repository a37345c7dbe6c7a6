//! Test idea: two nodes of this package's DDS context, restricted to loopback by
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, find each other and exchange a
//! message on a topic with the package's QoS — inside a private network
//! namespace, so that nothing could leave the machine even if the restriction
//! were wrong.

mod dds_peer;
mod netns;

use dds_peer::DdsPeer;
use formation_keeping::ros::{dds, qos};
use formation_keeping::ros_args::{discovery_from_env, DiscoveryRange};
use formation_keeping::wire::{Field, WireType};
use futures::StreamExt;
use serde::{Deserialize, Serialize};
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Probe {
    round: u32,
    value: f64,
}

impl WireType for Probe {
    const PACKAGE: &'static str = "formation_keeping";
    const NAME: &'static str = "Probe";
    fn fields() -> &'static [Field] {
        &[
            Field {
                name: "round",
                ros_type: "uint32",
            },
            Field {
                name: "value",
                ros_type: "float64",
            },
        ]
    }
}

#[test]
fn localhost_discovery_is_restricted_to_loopback() {
    let d = discovery_from_env(Some("LOCALHOST"), None).unwrap();
    let notes = dds::plan_networks(&d);
    assert_eq!(
        notes.only_networks,
        Some(vec!["127.0.0.1".parse().unwrap()])
    );
    let off = dds::plan_networks(&discovery_from_env(Some("OFF"), None).unwrap());
    assert_eq!(
        off.only_networks, notes.only_networks,
        "OFF never widens the range"
    );
    assert!(!off.warnings.is_empty());
    let subnet = dds::plan_networks(&discovery_from_env(Some("SUBNET"), Some("10.0.0.1")).unwrap());
    assert_eq!(subnet.only_networks, None);
    assert!(subnet
        .warnings
        .iter()
        .any(|w| w.contains("ROS_STATIC_PEERS")));
    assert_eq!(d.range, DiscoveryRange::Localhost);
}

#[test]
fn two_nodes_talk_over_loopback_in_a_private_namespace() {
    if !netns::enter("two_nodes_talk_over_loopback_in_a_private_namespace") {
        return;
    }
    let discovery = discovery_from_env(
        std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .ok()
            .as_deref(),
        None,
    )
    .unwrap();
    assert_eq!(discovery.range, DiscoveryRange::Localhost);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut talker = DdsPeer::with(17, &discovery, "/fy01", "talker");
        let mut listener = DdsPeer::with(17, &discovery, "/fy02", "listener");
        let publisher = talker.publisher::<Probe>("/formation", "probe", &qos::LEADERS);
        let subscription = listener.subscription::<Probe>("/formation", "probe", &qos::LEADERS);
        talker.spin();
        listener.spin();
        // Transient local: published before the reader is matched, still delivered.
        publisher
            .publish(Probe {
                round: 7,
                value: 1.5,
            })
            .unwrap();
        assert_eq!(
            first_sample(&subscription).await,
            Probe {
                round: 7,
                value: 1.5
            }
        );
    });
}

/// Open file descriptors of this process.
fn open_fds() -> usize {
    std::fs::read_dir("/proc/self/fd")
        .expect("/proc/self/fd lists this process's descriptors")
        .count()
}

#[test]
fn endpoints_hold_no_file_descriptors_of_their_own() {
    // RustDDS 0.15.1 made a socket pair for every DataReader's and DataWriter's
    // poll channel (four descriptors a reader, two a writer): the one-process
    // 100-UAV demo stopped at the descriptor limit. The vendored copy makes it
    // only for a caller that registers the channel with a poll; the async API
    // never does.
    if !netns::enter("endpoints_hold_no_file_descriptors_of_their_own") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut peer = DdsPeer::with(18, &localhost_discovery(), "/fy01", "many");
        peer.spin();
        let before = open_fds();
        let mut kept = Vec::new();
        for k in 0..50 {
            let name = format!("probe{k}");
            kept.push((
                peer.publisher::<Probe>("/formation", &name, &qos::LEADERS),
                peer.subscription::<Probe>("/formation", &name, &qos::LEADERS),
            ));
        }
        let grown = open_fds().saturating_sub(before);
        println!("100 endpoints (50 writers, 50 readers) added {grown} descriptors");
        // Before: 300. Now none, but leave room for what the runtime opens.
        assert!(grown < 10, "100 endpoints added {grown} descriptors");
        // And they work: a sample on the last topic arrives.
        let (publisher, subscription) = kept.last().unwrap();
        publisher
            .publish(Probe {
                round: 1,
                value: 2.0,
            })
            .unwrap();
        assert_eq!(first_sample(subscription).await.round, 1);
    });
}

fn localhost_discovery() -> formation_keeping::ros_args::Discovery {
    discovery_from_env(Some("LOCALHOST"), None).unwrap()
}

/// The first sample `subscription` receives, within 10 s.
async fn first_sample(subscription: &ros2_client::Subscription<Probe>) -> Probe {
    let mut stream = Box::pin(subscription.async_stream());
    tokio::time::timeout(Duration::from_secs(10), stream.next())
        .await
        .expect("a sample arrives within 10 s")
        .expect("the stream is open")
        .expect("the sample decodes")
        .0
}
