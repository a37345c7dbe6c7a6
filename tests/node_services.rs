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
use ros2_client::rcl_interfaces::{
    ListParametersRequest, ListParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{Log, Name, QosProfile, ServiceMapping, ServiceTypeName};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn parameters_are_listed_by_the_parameter_service_and_logs_reach_rosout() {
    if !netns::enter("parameters_are_listed_by_the_parameter_service_and_logs_reach_rosout") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (names, logs, set) = runtime.block_on(async {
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
                qos.clone(),
            )
            .unwrap();
        let setter = peer
            .node
            .create_client::<SetParametersRequest, SetParametersResponse>(
                ServiceMapping::Enhanced,
                &Name::new("/fy05/trajectory_node", "set_parameters").unwrap(),
                &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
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
        // What `ros2 param set` sends: refused, since the node would not
        // apply it.
        tokio::time::timeout(Duration::from_secs(10), setter.wait_for_service(&peer.node))
            .await
            .expect("the set service appears");
        let id = setter
            .async_send_request(SetParametersRequest {
                parameter: vec![
                    ros2_client::Parameter {
                        name: "setpoint_rate_hz".into(),
                        value: ros2_client::ParameterValue::Double(30.0),
                    }
                    .into(),
                    ros2_client::Parameter {
                        name: "uav_id".into(),
                        value: ros2_client::ParameterValue::Integer(6),
                    }
                    .into(),
                ],
            })
            .await
            .unwrap();
        let set = tokio::time::timeout(Duration::from_secs(10), setter.async_receive_response(id))
            .await
            .expect("the set service answers")
            .unwrap();
        Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap();
        child.wait().unwrap();
        (response.result.names, logs, set.results)
    });
    assert_eq!(set.len(), 2, "{set:?}");
    for (r, name) in set.iter().zip(["setpoint_rate_hz", "uav_id"]) {
        assert!(!r.successful, "{name}: {set:?}");
        assert_eq!(
            r.reason,
            formation_keeping::ros::node::read_only_reason("/fy05/trajectory_node", name)
        );
    }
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

/// The log files one trajectory node leaves in `dir`: (name, contents).
fn log_files(dir: &std::path::Path) -> Vec<(String, String)> {
    let mut files: Vec<(String, String)> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .map(|e| {
                    (
                        e.file_name().to_string_lossy().into_owned(),
                        std::fs::read_to_string(e.path()).unwrap_or_default(),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// Starts FY04's trajectory node with `extra` arguments and `envs`, waits
/// for its start line (on stderr, or with `in_files` in a log file there),
/// stops it: its pid, exit code and stderr.
fn trajectory_node_run(
    procs: &mut Procs,
    extra: &[&str],
    envs: &[(&str, &str)],
    in_files: Option<&std::path::Path>,
) -> (u32, Option<i32>, String) {
    let mut args = uav_args(4, &[]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut all = vec![("ROS_DOMAIN_ID", "30")];
    all.extend_from_slice(envs);
    let k = procs.spawn(
        "fy04 trajectory",
        env!("CARGO_BIN_EXE_trajectory_node"),
        &args,
        &all,
    );
    let pid = procs.get_mut(k).child.id();
    match in_files {
        None => {
            let missing = procs.wait_started(&[(k, vec!["flying FY04"])], Duration::from_secs(20));
            assert!(missing.is_empty(), "{}", procs.log(k));
        }
        Some(dir) => {
            let deadline = std::time::Instant::now() + Duration::from_secs(20);
            while !log_files(dir)
                .iter()
                .any(|(_, t)| t.contains("flying FY04"))
            {
                assert!(
                    std::time::Instant::now() < deadline,
                    "no start line in {}: {}",
                    dir.display(),
                    procs.log(k)
                );
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    let code = match procs.stop_one(k, STOP_GRACE) {
        Ended::Exited(status) => status.code(),
        Ended::Killed => None,
    };
    (pid, code, procs.log(k))
}

#[test]
fn a_node_writes_its_lines_to_a_log_file_where_rcl_would() {
    if !netns::enter("a_node_writes_its_lines_to_a_log_file_where_rcl_would") {
        return;
    }
    // Unique on the host: in its pid namespace this test is always pid 1.
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let root = std::env::temp_dir().join(format!("fk-log-files-{stamp}"));
    let _ = std::fs::remove_dir_all(&root);
    let mut procs = Procs::new("log_file");

    // ROS_LOG_DIR, made if missing; the file is named after the executable.
    let dir = root.join("a").join("deeper");
    let (pid, code, err) = trajectory_node_run(
        &mut procs,
        &[],
        &[("ROS_LOG_DIR", dir.to_str().unwrap())],
        None,
    );
    assert_eq!(code, Some(0), "{err}");
    let files = log_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let (name, text) = &files[0];
    let prefix = format!("trajectory_node_{pid}_");
    let ms = name
        .strip_prefix(&prefix)
        .and_then(|r| r.strip_suffix(".log"))
        .unwrap_or_else(|| panic!("{name} is not {prefix}<ms>.log"));
    assert!(
        ms.len() >= 13 && ms.bytes().all(|b| b.is_ascii_digit()),
        "{name}"
    );
    // The console's lines, the last one included (flushed as the node stops).
    let start = text
        .lines()
        .find(|l| l.contains("flying FY04"))
        .unwrap_or_else(|| panic!("the start line in {text}"));
    assert!(start.starts_with("[INFO] ["), "{start}");
    assert!(start.contains("] [fy04.trajectory_node]: "), "{start}");
    assert!(err.contains(start), "the same line on stderr: {err}");
    assert!(
        text.lines()
            .last()
            .is_some_and(|l| l.ends_with("shutting down")),
        "{text}"
    );

    // ROS_HOME/log, and --log-file-name (with a subdirectory, made as spdlog
    // makes it); without stdout logs the file is still written;
    // --log-config-file is ignored, with a warning.
    let home = root.join("b");
    let (pid, code, err) = trajectory_node_run(
        &mut procs,
        &[
            "--log-file-name",
            "flights/fy04_flight",
            "--disable-stdout-logs",
            "--log-config-file",
            "/etc/nothing.conf",
        ],
        &[("ROS_LOG_DIR", ""), ("ROS_HOME", home.to_str().unwrap())],
        Some(&home.join("log").join("flights")),
    );
    assert_eq!(code, Some(0), "{err}");
    let files = log_files(&home.join("log").join("flights"));
    assert_eq!(files.len(), 1, "{files:?}");
    assert!(
        files[0].0.starts_with(&format!("fy04_flight_{pid}_")),
        "{files:?}"
    );
    assert!(files[0].1.contains("flying FY04"), "{files:?}");
    assert!(
        files[0]
            .1
            .contains("--log-config-file /etc/nothing.conf ignored"),
        "{files:?}"
    );
    assert!(!err.contains("flying FY04"), "no stdout logs: {err}");

    // A name that starts with `/` stays under the log directory, as rcl
    // builds the path by text.
    let rooted = root.join("e");
    let (pid, code, err) = trajectory_node_run(
        &mut procs,
        &["--log-file-name", "/sub/fy04"],
        &[("ROS_LOG_DIR", rooted.to_str().unwrap())],
        Some(&rooted.join("sub")),
    );
    assert_eq!(code, Some(0), "{err}");
    let files = log_files(&rooted.join("sub"));
    assert!(
        files.len() == 1 && files[0].0.starts_with(&format!("fy04_{pid}_")),
        "{files:?}"
    );

    // One file for all the nodes of a process.
    let shared = root.join("d");
    let k = procs.spawn(
        "fy04+fy05",
        env!("CARGO_BIN_EXE_uav_nodes"),
        &["--ros-args", "-p", "uav_ids:=[4, 5]"].map(String::from),
        &[
            ("ROS_DOMAIN_ID", "30"),
            ("ROS_LOG_DIR", shared.to_str().unwrap()),
        ],
    );
    let pid = procs.get_mut(k).child.id();
    let missing = procs.wait_started(
        &[(k, vec!["flying FY04", "flying FY05"])],
        Duration::from_secs(20),
    );
    assert!(missing.is_empty(), "{}", procs.log(k));
    assert!(matches!(procs.stop_one(k, STOP_GRACE), Ended::Exited(s) if s.success()));
    let files = log_files(&shared);
    assert_eq!(files.len(), 1, "{files:?}");
    assert!(
        files[0].0.starts_with(&format!("uav_nodes_{pid}_")),
        "{files:?}"
    );
    for node in [
        "fy04.follower_node",
        "fy04.trajectory_node",
        "fy05.follower_node",
        "fy05.trajectory_node",
    ] {
        assert!(
            files[0].1.contains(&format!("] [{node}]: ")),
            "{node}: {files:?}"
        );
    }

    // --disable-external-lib-logs: no file.
    let off = root.join("c");
    let (_, code, err) = trajectory_node_run(
        &mut procs,
        &["--disable-external-lib-logs"],
        &[("ROS_LOG_DIR", off.to_str().unwrap())],
        None,
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(!off.exists(), "{:?}", log_files(&off));

    // A directory that cannot be made (under a regular file): the node says
    // so and runs on.
    std::fs::create_dir_all(&root).unwrap();
    let blocker = root.join("a-file");
    std::fs::write(&blocker, "not a directory").unwrap();
    let (_, code, err) = trajectory_node_run(
        &mut procs,
        &[],
        &[("ROS_LOG_DIR", blocker.join("log").to_str().unwrap())],
        None,
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.lines()
            .any(|l| l.starts_with("[WARN] [")
                && l.contains("no log file: cannot create the log file")),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
