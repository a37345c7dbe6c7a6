//! Test idea: `formation topics` lists what another participant publishes, with
//! its ROS type, and `formation echo` prints its messages as YAML — the tools a
//! machine without ROS uses instead of `ros2 topic list -t` and `ros2 topic echo`.
//! Runs in a private network namespace.

mod dds_peer;
mod netns;

use dds_peer::DdsPeer;
use formation_keeping::nodes::echo::{ros_type_of_dds, topic_type};
use formation_keeping::ros::qos;
use formation_keeping::wire::{LeaderAssignment, ListenPlan, Point, TrajectorySetpoint};
use std::process::Command;
use std::time::Duration;

#[test]
fn our_topic_names_tell_their_types() {
    assert_eq!(
        topic_type("/formation/leaders").unwrap().0,
        "formation_keeping/msg/LeaderAssignment"
    );
    assert_eq!(
        topic_type("/formation/cluster_03/leaders").unwrap().0,
        "formation_keeping/msg/LeaderAssignment"
    );
    assert!(topic_type("/elsewhere/cluster_03/leaders").is_none());
    assert_eq!(
        topic_type("/fy07/setpoint").unwrap().0,
        "formation_keeping/msg/TrajectorySetpoint"
    );
    assert_eq!(
        topic_type("/fy07/planned_path").unwrap().0,
        "nav_msgs/msg/Path"
    );
    assert!(topic_type("/chatter").is_none());
    assert_eq!(
        ros_type_of_dds("formation_keeping::msg::dds_::PositionFix_"),
        "formation_keeping/msg/PositionFix"
    );
}

#[test]
fn topics_and_echo_show_a_published_assignment() {
    if !netns::enter("topics_and_echo_show_a_published_assignment") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (topics, echo) = runtime.block_on(async {
        let mut peer = DdsPeer::new(26, "publisher");
        let publisher = peer.publisher::<LeaderAssignment>("/formation", "leaders", &qos::LEADERS);
        peer.spin();
        publisher
            .publish(LeaderAssignment {
                round: 42,
                transmitter_ids: vec![0, 1],
                transmitter_positions: vec![Point::new(0.0, 0.0, 0.0), Point::new(100.0, 0.0, 0.0)],
                plans: vec![ListenPlan {
                    receiver_id: 3,
                    transmitter_ids: vec![0, 1],
                }],
                ..LeaderAssignment::default()
            })
            .unwrap();
        let run = |args: Vec<&'static str>| {
            tokio::task::spawn_blocking(move || {
                Command::new(env!("CARGO_BIN_EXE_formation"))
                    .args(args)
                    .env("ROS_DOMAIN_ID", "26")
                    .output()
                    .unwrap()
            })
        };
        let topics = run(vec!["topics", "--wait-s", "2"]);
        let echo = run(vec![
            "echo",
            "/formation/leaders",
            "--count",
            "1",
            "--timeout-s",
            "10",
        ]);
        let (topics, echo) = (topics.await.unwrap(), echo.await.unwrap());
        tokio::time::sleep(Duration::from_millis(10)).await;
        (topics, echo)
    });
    let listed = String::from_utf8_lossy(&topics.stdout);
    assert!(
        topics.status.success(),
        "{}",
        String::from_utf8_lossy(&topics.stderr)
    );
    // ROS names, as `ros2 topic list -t` shows them: no DDS prefix, and
    // neither services nor DDS-only topics.
    assert!(
        listed
            .lines()
            .any(|l| l == "/formation/leaders [formation_keeping/msg/LeaderAssignment]"),
        "{listed}"
    );
    assert!(
        listed.lines().all(|l| l.starts_with('/')),
        "only ROS topic names: {listed}"
    );
    assert!(!listed.contains("ros_discovery_info"), "{listed}");
    let printed = String::from_utf8_lossy(&echo.stdout);
    assert!(
        echo.status.success(),
        "{}",
        String::from_utf8_lossy(&echo.stderr)
    );
    assert!(printed.contains("round: 42"), "{printed}");
    assert!(printed.contains("receiver_id: 3"), "{printed}");
    assert!(printed.trim_end().ends_with("---"), "{printed}");
}

#[test]
fn echo_with_a_type_hears_a_best_effort_stream_on_a_topic_of_no_known_name() {
    if !netns::enter("echo_with_a_type_hears_a_best_effort_stream_on_a_topic_of_no_known_name") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let echo = runtime.block_on(async {
        let mut peer = DdsPeer::new(27, "publisher");
        // A remapped setpoint stream: best effort, as every setpoint topic.
        let publisher = peer.publisher::<TrajectorySetpoint>("/uav3", "sp", &qos::SETPOINT);
        peer.spin();
        let echo = tokio::task::spawn_blocking(|| {
            Command::new(env!("CARGO_BIN_EXE_formation"))
                .args([
                    "echo",
                    "/uav3/sp",
                    "--type",
                    "formation_keeping/msg/TrajectorySetpoint",
                    "--count",
                    "1",
                    "--timeout-s",
                    "10",
                ])
                .env("ROS_DOMAIN_ID", "27")
                .output()
                .unwrap()
        });
        // Best effort keeps no history for a late reader: a stream, as at 50 Hz.
        while !echo.is_finished() {
            publisher
                .publish(TrajectorySetpoint {
                    uav_id: 3,
                    round: 7,
                    ..TrajectorySetpoint::default()
                })
                .unwrap();
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        echo.await.unwrap()
    });
    let printed = String::from_utf8_lossy(&echo.stdout);
    assert!(
        echo.status.success(),
        "{}",
        String::from_utf8_lossy(&echo.stderr)
    );
    // A reliable reader (the fallback before) never matched this writer: no
    // sample within the timeout.
    assert!(printed.contains("uav_id: 3"), "nothing heard: {printed:?}");
    assert!(printed.contains("round: 7"), "{printed}");
}
