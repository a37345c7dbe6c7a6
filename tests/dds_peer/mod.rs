//! The test's own DDS participant: a context (LOCALHOST discovery unless a test
//! passes its own), one node, and typed topics whose ROS type comes from the
//! message's [`WireType`], so that a test names a topic by namespace, name and
//! QoS only.

#![allow(dead_code)]

use formation_keeping::ros::dds;
use formation_keeping::ros_args::{discovery_from_env, Discovery};
use formation_keeping::wire::WireType;
use ros2_client::dds::rustdds::Topic;
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use serde::Serialize;

/// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`: 127.0.0.1 only.
pub fn localhost() -> Discovery {
    discovery_from_env(Some("LOCALHOST"), None).unwrap()
}

/// A context on one domain and one node in it.
pub struct DdsPeer {
    pub ctx: Context,
    pub node: Node,
}

impl DdsPeer {
    /// Node `/name` on `domain`, LOCALHOST discovery.
    pub fn new(domain: u16, name: &str) -> DdsPeer {
        DdsPeer::with(domain, &localhost(), "/", name)
    }

    /// Node `ns/name` on `domain` with `discovery`.
    pub fn with(domain: u16, discovery: &Discovery, ns: &str, name: &str) -> DdsPeer {
        let (ctx, _) = dds::create_context(domain, discovery).unwrap();
        let node = ctx
            .new_node(NodeName::new(ns, name).unwrap(), NodeOptions::new())
            .unwrap();
        DdsPeer { ctx, node }
    }

    /// Topic `ns/name` of type `T`.
    pub fn topic<T: WireType>(&mut self, ns: &str, name: &str, qos: &QosProfile) -> Topic {
        self.node
            .create_topic(
                &Name::new(ns, name).unwrap(),
                MessageTypeName::new(T::PACKAGE, T::NAME),
                qos,
            )
            .unwrap()
    }

    /// A reader of topic `ns/name`.
    pub fn subscription<T: WireType + 'static>(
        &mut self,
        ns: &str,
        name: &str,
        qos: &QosProfile,
    ) -> Subscription<T> {
        let topic = self.topic::<T>(ns, name, qos);
        self.node.create_subscription::<T>(&topic, None).unwrap()
    }

    /// A writer of topic `ns/name`.
    pub fn publisher<T: WireType + Serialize>(
        &mut self,
        ns: &str,
        name: &str,
        qos: &QosProfile,
    ) -> Publisher<T> {
        let topic = self.topic::<T>(ns, name, qos);
        self.node.create_publisher::<T>(&topic, None).unwrap()
    }

    /// Spins the node on the current tokio runtime (discovery, parameters).
    pub fn spin(&mut self) {
        tokio::spawn(self.node.spinner().unwrap().spin());
    }
}

/// The network namespace's UDP datagrams sent so far (`/proc/net/snmp`, `Udp:` line).
pub fn udp_datagrams_sent() -> u64 {
    let snmp = std::fs::read_to_string("/proc/self/net/snmp").unwrap();
    let mut udp = snmp.lines().filter(|l| l.starts_with("Udp:"));
    let (names, values) = (udp.next().unwrap(), udp.next().unwrap());
    let column = names
        .split_whitespace()
        .position(|n| n == "OutDatagrams")
        .unwrap();
    values
        .split_whitespace()
        .nth(column)
        .unwrap()
        .parse()
        .unwrap()
}
