//! Test idea: two nodes of this package's DDS context, restricted to loopback by
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, find each other and exchange a
//! message on a topic with the package's QoS — inside a private network
//! namespace, so that nothing could leave the machine even if the restriction
//! were wrong.

mod netns;

use formation_keeping::ros::{dds, qos};
use formation_keeping::ros_args::{discovery_from_env, DiscoveryRange};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};
use serde::{Deserialize, Serialize};
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Probe {
    round: u32,
    value: f64,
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
        let (ctx_a, _) = dds::create_context(17, &discovery).unwrap();
        let (ctx_b, _) = dds::create_context(17, &discovery).unwrap();
        let mut talker = ctx_a
            .new_node(
                NodeName::new("/fy01", "talker").unwrap(),
                NodeOptions::new(),
            )
            .unwrap();
        let mut listener = ctx_b
            .new_node(
                NodeName::new("/fy02", "listener").unwrap(),
                NodeOptions::new(),
            )
            .unwrap();
        let name = Name::new("/formation", "probe").unwrap();
        let type_name = MessageTypeName::new("formation_keeping", "Probe");
        let topic_a = talker
            .create_topic(&name, type_name.clone(), &qos::LEADERS)
            .unwrap();
        let topic_b = listener
            .create_topic(&name, type_name, &qos::LEADERS)
            .unwrap();
        let publisher = talker.create_publisher::<Probe>(&topic_a, None).unwrap();
        let subscription = listener
            .create_subscription::<Probe>(&topic_b, None)
            .unwrap();
        tokio::spawn(talker.spinner().unwrap().spin());
        tokio::spawn(listener.spinner().unwrap().spin());
        // Transient local: published before the reader is matched, still delivered.
        publisher
            .publish(Probe {
                round: 7,
                value: 1.5,
            })
            .unwrap();
        let mut stream = Box::pin(subscription.async_stream());
        let got = tokio::time::timeout(Duration::from_secs(10), stream.next())
            .await
            .expect("a sample arrives within 10 s")
            .expect("the stream is open")
            .expect("the sample decodes");
        assert_eq!(
            got.0,
            Probe {
                round: 7,
                value: 1.5
            }
        );
    });
}
