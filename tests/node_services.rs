//! Test idea: a node started with `-p` parameters shows them through the ROS 2
//! parameter services (what `ros2 param list` calls) and logs to `/rosout`
//! (what `ros2 topic echo /rosout` shows). Runs in a private network namespace.

mod dds_peer;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use futures::StreamExt;
use procs::{uav_args, Ended, Procs, STOP_GRACE};
use ros2_client::qos::History;
use ros2_client::rcl_interfaces::{ListParametersRequest, ListParametersResponse};
use ros2_client::{Log, Name, QosProfile, ServiceMapping, ServiceTypeName};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn parameters_are_listed_by_the_parameter_service_and_logs_reach_rosout() {
    if !netns::enter("parameters_are_listed_by_the_parameter_service_and_logs_reach_rosout") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (names, logs) = runtime.block_on(async {
        let mut peer = DdsPeer::new(28, "inspector");
        let rosout = peer
            .node
            .create_subscription::<Log>(&peer.ctx.get_rosout_topic(), None)
            .unwrap();
        let qos = QosProfile::publisher_default().history(History::KeepLast { depth: 1 });
        let client = peer
            .node
            .create_client::<ListParametersRequest, ListParametersResponse>(
                ServiceMapping::Enhanced,
                &Name::new("/fy05/trajectory_node", "list_parameters").unwrap(),
                &ServiceTypeName::new("rcl_interfaces", "ListParameters"),
                qos.clone(),
                qos,
            )
            .unwrap();
        peer.spin();
        let mut child = Command::new(env!("CARGO_BIN_EXE_trajectory_node"))
            .args([
                "--ros-args",
                "-r",
                "__ns:=/fy05",
                "-p",
                "uav_id:=5",
                "-p",
                "setpoint_rate_hz:=20.0",
            ])
            .env("ROS_DOMAIN_ID", "28")
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut logs = Vec::new();
        let mut stream = Box::pin(rosout.async_stream());
        let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
        while tokio::time::Instant::now() < deadline
            && !logs.iter().any(|l: &Log| l.msg.contains("flying FY05"))
        {
            if let Ok(Some(Ok((l, _)))) =
                tokio::time::timeout(Duration::from_millis(500), stream.next()).await
            {
                logs.push(l);
            }
        }
        tokio::time::timeout(Duration::from_secs(10), client.wait_for_service(&peer.node))
            .await
            .expect("the parameter service appears");
        let id = client
            .async_send_request(ListParametersRequest {
                depth: 0,
                prefixes: vec![],
            })
            .await
            .unwrap();
        let response =
            tokio::time::timeout(Duration::from_secs(10), client.async_receive_response(id))
                .await
                .expect("the parameter service answers")
                .unwrap();
        Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap();
        child.wait().unwrap();
        (response.result.names, logs)
    });
    for p in ["uav_id", "setpoint_rate_hz", "frame_id"] {
        assert!(names.iter().any(|n| n == p), "{p} in {names:?}");
    }
    let log = logs
        .iter()
        .find(|l| l.msg.contains("flying FY05"))
        .expect("the start-up log reached /rosout");
    assert_eq!(log.level, 20, "info level");
    // rclcpp's logger name for /fy05/trajectory_node.
    assert_eq!(log.name, "fy05.trajectory_node");
    // Where the line was logged, as rclcpp's macros record it (not the
    // logging helper's own file).
    assert!(
        log.file.ends_with("src/nodes/trajectory_node.rs") && log.line > 0,
        "{}:{}",
        log.file,
        log.line
    );
}

/// A trajectory node with `FORMATION_KEEPING_DDS_LOG=<level>`, stopped by
/// SIGTERM once its stderr has a line containing `until` (or after 20 s): its
/// exit code and stderr.
fn trajectory_node_with_dds_log(
    procs: &mut Procs,
    level: Option<&str>,
    until: &str,
) -> (Option<i32>, String) {
    let mut envs = vec![("ROS_DOMAIN_ID", "29")];
    if let Some(l) = level {
        envs.push(("FORMATION_KEEPING_DDS_LOG", l));
    }
    let args = uav_args(4, &[]);
    let k = procs.spawn(
        "fy04 trajectory",
        env!("CARGO_BIN_EXE_trajectory_node"),
        &args,
        &envs,
    );
    procs.wait_started(&[(k, vec![until])], Duration::from_secs(20));
    let code = match procs.stop_one(k, STOP_GRACE) {
        Ended::Exited(status) => status.code(),
        Ended::Killed => None,
    };
    (code, procs.log(k))
}

#[test]
fn rustdds_records_reach_stderr_at_the_level_asked_and_a_bad_level_is_refused() {
    if !netns::enter("rustdds_records_reach_stderr_at_the_level_asked_and_a_bad_level_is_refused") {
        return;
    }
    // Unset is one of the cases (this process is alone in its namespace).
    std::env::remove_var("FORMATION_KEEPING_DDS_LOG");
    let mut procs = Procs::new("dds_log");
    let (code, err) = trajectory_node_with_dds_log(&mut procs, Some("loud"), "not a log level");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("FORMATION_KEEPING_DDS_LOG=\"loud\" is not a log level: allowed off, error, warn, info, debug, trace"),
        "{err}"
    );
    let (code, err) = trajectory_node_with_dds_log(&mut procs, Some("debug"), "flying FY04");
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("[DEBUG rustdds::"),
        "RustDDS's debug records: {err}"
    );
    let (code, err) = trajectory_node_with_dds_log(&mut procs, None, "flying FY04");
    assert_eq!(code, Some(0), "{err}");
    assert!(
        !err.contains(" rustdds::"),
        "nothing of RustDDS unasked: {err}"
    );
    assert!(
        err.contains("flying FY04"),
        "the node's own lines stay: {err}"
    );
}
