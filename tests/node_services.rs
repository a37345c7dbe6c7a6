//! Test idea: a node started with `-p` parameters shows them through the ROS 2
//! parameter services (what `ros2 param list` calls) and logs to `/rosout`
//! (what `ros2 topic echo /rosout` shows). Runs in a private network namespace.

mod dds_peer;
mod netns;

use dds_peer::DdsPeer;
use futures::StreamExt;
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
    assert!(log.name.contains("trajectory_node"), "{}", log.name);
}

/// A trajectory node with `FORMATION_KEEPING_DDS_LOG=<level>`, stopped by
/// SIGTERM once it has logged its start (or after 20 s): its exit code and
/// stderr.
fn trajectory_node_with_dds_log(level: Option<&str>) -> (Option<i32>, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_trajectory_node"));
    cmd.args(["--ros-args", "-r", "__ns:=/fy04", "-p", "uav_id:=4"])
        .env("ROS_DOMAIN_ID", "29")
        .env_remove("FORMATION_KEEPING_DDS_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(l) = level {
        cmd.env("FORMATION_KEEPING_DDS_LOG", l);
    }
    let mut child = cmd.spawn().unwrap();
    let stderr = child.stderr.take().unwrap();
    let text = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let reader = {
        let text = text.clone();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                let mut t = text.lock().unwrap();
                t.push_str(&line);
                t.push('\n');
            }
        })
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while std::time::Instant::now() < deadline
        && child.try_wait().unwrap().is_none()
        && !text.lock().unwrap().contains("flying FY04")
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    if child.try_wait().unwrap().is_none() {
        let _ = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
    }
    let status = child.wait().unwrap();
    reader.join().unwrap();
    let err = text.lock().unwrap().clone();
    (status.code(), err)
}

#[test]
fn rustdds_records_reach_stderr_at_the_level_asked_and_a_bad_level_is_refused() {
    if !netns::enter("rustdds_records_reach_stderr_at_the_level_asked_and_a_bad_level_is_refused") {
        return;
    }
    let (code, err) = trajectory_node_with_dds_log(Some("loud"));
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("FORMATION_KEEPING_DDS_LOG=\"loud\" is not a log level: allowed off, error, warn, info, debug, trace"),
        "{err}"
    );
    let (code, err) = trajectory_node_with_dds_log(Some("debug"));
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("[DEBUG rustdds::"),
        "RustDDS's debug records: {err}"
    );
    let (code, err) = trajectory_node_with_dds_log(None);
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
