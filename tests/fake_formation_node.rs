//! Test idea: a miswired publisher (another layout under our type name) on a
//! setpoint topic sends what the fake formation node cannot decode, at 50 Hz.
//! The node said so once per sample: a warning flood on stderr, `/rosout`
//! and the log file. It now says the 1st, 2nd, 4th, 8th... with the count.
//! Runs in a private network namespace.

mod dds_peer;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use formation_keeping::ros::qos;
use formation_keeping::wire::{Field, WireType};
use procs::{Procs, STOP_GRACE};
use serde::Serialize;
use std::time::{Duration, Instant};

/// One byte, named as our setpoint: no `TrajectorySetpoint` decodes from it.
#[derive(Debug, Serialize)]
struct Junk {
    byte: u8,
}

impl WireType for Junk {
    const PACKAGE: &'static str = "formation_keeping";
    const NAME: &'static str = "TrajectorySetpoint";
    fn fields() -> &'static [Field] {
        &[]
    }
}

#[test]
fn undecodable_setpoints_are_said_with_a_count_not_one_line_each() {
    if !netns::enter("undecodable_setpoints_are_said_with_a_count_not_one_line_each") {
        return;
    }
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    let mut procs = Procs::new("fake_formation_node");
    let k = procs.spawn(
        "fake formation",
        env!("CARGO_BIN_EXE_fake_formation_node"),
        &["--ros-args".into(), "--params-file".into(), params.into()],
        &[("ROS_DOMAIN_ID", "29")],
    );
    let missing = procs.wait_started(&[(k, vec!["simulating"])], Duration::from_secs(60));
    assert!(missing.is_empty(), "not started: {}", procs.logs());
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let sent = runtime.block_on(async {
        let mut peer = DdsPeer::new(29, "miswired");
        let publisher = peer.publisher::<Junk>("/fy03", "setpoint", &qos::SETPOINT);
        peer.spin();
        // Best effort: nothing reaches the node before it matches, so send
        // until it has said the first, then 300 more.
        let deadline = Instant::now() + Duration::from_secs(30);
        let mut after_first = 0;
        let mut sent = 0u32;
        while after_first < 300 && Instant::now() < deadline {
            publisher.publish(Junk { byte: 7 }).unwrap();
            sent += 1;
            if after_first > 0 || procs.log(k).contains("undecodable message") {
                after_first += 1;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
        sent
    });
    let ended = procs.stop_one(k, STOP_GRACE);
    let log = procs.log(k);
    let said: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("undecodable message"))
        .collect();
    assert!(!said.is_empty(), "never said ({sent} sent): {log}");
    // At most 1, 2, 4, ..., 256 said (fewer than 512 sent after the first),
    // each with its count.
    assert!(
        said.len() <= 9,
        "{} lines for {sent} undecodable samples: {}",
        said.len(),
        said.join("\n")
    );
    assert!(said[0].contains("(1 so far)"), "{}", said[0]);
    assert!(
        said.iter().any(|l| l.contains("(64 so far)")),
        "the count goes on: {}",
        said.join("\n")
    );
    assert!(
        matches!(ended, procs::Ended::Exited(s) if s.success()),
        "the node kept running and stopped cleanly: {log}"
    );
}
