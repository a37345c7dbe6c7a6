//! Test idea: the `trajectory_node` executable, started as a ROS user starts it
//! (`--ros-args -r __ns:=/fy03 -p uav_id:=3`), receives an endpoint target from
//! another DDS participant and streams setpoints that start where the target's
//! start is and arrive at the target at the predefined time; SIGTERM stops it
//! cleanly. Runs in a private network namespace on loopback.

mod dds_peer;
mod netns;
mod procs;

use dds_peer::DdsPeer;
use formation_keeping::ros::qos;
use formation_keeping::wire::{EndpointTarget, Point, Time, TrajectorySetpoint};
use futures::StreamExt;
use procs::{uav_args, Ended, Procs, STOP_GRACE};
use std::process::Command;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// A `trajectory_node` for FY`uav` in `/fyNN` on `domain`, with the `-p`
/// parameters `params` after its `uav_id`; its index in `procs`.
fn trajectory_node(procs: &mut Procs, uav: u16, domain: &str, params: &[&str]) -> usize {
    procs.spawn(
        &format!("fy{uav:02} trajectory"),
        env!("CARGO_BIN_EXE_trajectory_node"),
        &uav_args(uav, params),
        &[("ROS_DOMAIN_ID", domain)],
    )
}

/// SIGTERM to node `k`: it must exit within `grace`, with success; its stderr.
fn stop(procs: &mut Procs, k: usize, grace: Duration) -> String {
    let ended = procs.stop_one(k, grace);
    let err = procs.log(k);
    let Ended::Exited(status) = ended else {
        panic!("the node did not stop on SIGTERM: {err}");
    };
    assert!(status.success(), "exit {status:?}: {err}");
    err
}

/// FY`uav`'s target of `round`: from `from` to `to`, arriving at `arrival` (s).
fn target(uav: u16, round: u32, from: (f64, f64), to: (f64, f64), arrival: f64) -> EndpointTarget {
    EndpointTarget {
        uav_id: uav,
        round,
        start: Point::new(from.0, from.1, 0.0),
        target: Point::new(to.0, to.1, 0.0),
        arrival_time: Time::from_secs_f64(arrival).unwrap(),
        samples: 1,
        ..EndpointTarget::default()
    }
}

#[test]
fn a_missing_uav_id_is_refused_before_anything_starts() {
    let out = Command::new(env!("CARGO_BIN_EXE_trajectory_node"))
        .args(["--ros-args", "-p", "setpoint_rate_hz:=20.0"])
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("uav_id"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_trajectory_node"))
        .args([
            "--ros-args",
            "-p",
            "uav_id:=3",
            "-p",
            "setpoint_rate_hz:=0.0",
        ])
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("setpoint_rate_hz"));
}

#[test]
fn setpoints_fly_the_target_and_arrive_on_time() {
    if !netns::enter("setpoints_fly_the_target_and_arrive_on_time") {
        return;
    }
    let mut procs = Procs::new("trajectory_node");
    let node = trajectory_node(&mut procs, 3, "23", &["setpoint_rate_hz:=50.0"]);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let samples = runtime.block_on(async {
        let mut peer = DdsPeer::new(23, "tester");
        let publisher = peer.publisher::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        let subscription =
            peer.subscription::<TrajectorySetpoint>("/fy03", "setpoint", &qos::SETPOINT);
        peer.spin();
        // Discovery takes a moment; the target is transient local, so it waits.
        tokio::time::sleep(Duration::from_millis(500)).await;
        let arrival = now_s() + 2.0;
        // 20 m and more from the anchors (FY00 at the centre, FY01 at (100, 0)),
        // which every plan keeps clear of.
        let sent = target(3, 1, (21.0, 22.0), (24.0, 18.0), arrival);
        publisher.publish(sent.clone()).unwrap();
        let mut stream = Box::pin(subscription.async_stream());
        let mut samples = Vec::new();
        let mut copy_sent = false;
        let deadline = tokio::time::Instant::now() + Duration::from_secs(6);
        while tokio::time::Instant::now() < deadline {
            // Halfway, the same target again (as DDS delivers a sample again to
            // a reader matched anew): planning it again would restart the
            // flight from the target's start point.
            if !copy_sent && now_s() > arrival - 1.0 {
                publisher.publish(sent.clone()).unwrap();
                copy_sent = true;
            }
            match tokio::time::timeout(Duration::from_millis(500), stream.next()).await {
                Ok(Some(Ok((sp, _)))) => {
                    samples.push((now_s(), sp));
                    if now_s() > arrival + 0.5 {
                        break;
                    }
                }
                _ => continue,
            }
        }
        (arrival, samples)
    });
    let (arrival, samples) = samples;
    // One plan flown smoothly: at 50 Hz the UAV (at most about 5 m/s here)
    // moves about 0.1 m per setpoint, a few lost best-effort setpoints make a
    // step of some tenths; a restart would jump back 2.5 m or more.
    let largest_step_m = samples
        .windows(2)
        .map(|w| {
            let (a, b) = (&w[0].1.position, &w[1].1.position);
            (b.x - a.x).hypot(b.y - a.y)
        })
        .fold(0.0, f64::max);
    assert!(largest_step_m < 1.0, "a setpoint jumped {largest_step_m} m");
    assert!(
        samples.len() > 50,
        "setpoints at 50 Hz for 2 s: got {}",
        samples.len()
    );
    let first = &samples[0].1;
    assert_eq!((first.uav_id, first.round), (3, 1));
    assert!(
        (first.position.x - 21.0).abs() < 0.2 && (first.position.y - 22.0).abs() < 0.2,
        "{first:?}"
    );
    let last = &samples.last().unwrap().1;
    assert!(samples.last().unwrap().0 > arrival);
    assert!(
        (last.position.x - 24.0).abs() < 1e-9 && (last.position.y - 18.0).abs() < 1e-9,
        "{last:?}"
    );
    assert!(last.velocity.x.abs() < 1e-9 && last.velocity.y.abs() < 1e-9);
    // SIGTERM stops the node cleanly.
    let err = stop(&mut procs, node, Duration::from_secs(5));
    assert!(err.contains("shutting down"), "{err}");
    assert!(
        err.contains("targets taken: 0 intra-process, 1 over DDS;") && !err.contains("; 0 copies"),
        "one target planned, its copy dropped: {err}"
    );
}

/// `uav_nodes`' switches (the in-process hand-off of the target, the pooled
/// rounds shared between composed followers) are booleans; anything else
/// stops it at start, naming the parameter.
#[test]
fn uav_nodes_refuses_a_container_switch_that_is_not_a_boolean() {
    for switch in ["use_intra_process_comms", "share_pooled_rounds"] {
        let out = Command::new(env!("CARGO_BIN_EXE_uav_nodes"))
            .args(uav_args(3, &[&format!("{switch}:=3")]))
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{switch}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(switch) && err.contains("bool"), "{err}");
    }
}

/// `uav_ids` names the UAVs a composing `uav_nodes` runs: each wrong form is
/// refused at start (exit 2) with the parameter, the value and why, before any
/// DDS participant exists: a namespace above the UAVs' (their topics are
/// absolute), and a UAV whose own parameters are wrong (FY05's section of a
/// parameter file, which must match `/fy05/follower_node` as it would for a
/// node of its own, gives it a negative trajectory duration).
#[test]
fn uav_nodes_refuses_a_uav_list_it_cannot_run() {
    let file = std::env::temp_dir().join(format!("uav_ids_{}.yaml", std::process::id()));
    std::fs::write(
        &file,
        "/fy05/follower_node:\n  ros__parameters:\n    trajectory_duration_s: -1.0\n",
    )
    .unwrap();
    let file = file.display().to_string();
    for (args, expected) in [
        (
            &["-p", "uav_ids:=[5, 7]", "-p", "uav_id:=3"][..],
            "both given",
        ),
        (&["-p", "uav_ids:=[]"], "non-empty"),
        (&["-p", "uav_ids:=[5, 7, 5]"], "5 is listed twice"),
        (&["-p", "uav_ids:=[5, -1]"], "-1 is not"),
        (&["-p", "uav_ids:=5"], "integer[]"),
        (
            &[
                "-p",
                "follower_node:uav_ids:=[5]",
                "-p",
                "trajectory_node:uav_ids:=[7]",
            ],
            "differs between follower_node",
        ),
        (
            &["-p", "uav_ids:=[5]", "-r", "__ns:=/sim"],
            "namespace '/sim'",
        ),
        (&["-p", "uav_ids:=[7, 5]", "--params-file", &file], "FY05: "),
    ] {
        let mut argv = vec!["--ros-args".to_string()];
        argv.extend(args.iter().map(|a| a.to_string()));
        let out = procs::output_refused_within(
            Command::new(env!("CARGO_BIN_EXE_uav_nodes"))
                .args(&argv)
                .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            Duration::from_secs(20),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(expected), "{args:?}: {err}");
        if !expected.starts_with("FY05") {
            assert!(err.contains("uav_ids"), "{args:?}: {err}");
        } else {
            assert!(err.contains("trajectory_duration_s"), "{args:?}: {err}");
        }
    }
}

/// The setpoints a stream delivers until `until_s`.
async fn collect<S, E>(stream: &mut S, until_s: f64) -> Vec<TrajectorySetpoint>
where
    S: futures::Stream<Item = Result<(TrajectorySetpoint, E), ros2_client::ReadError>> + Unpin,
{
    let mut seen = Vec::new();
    while now_s() < until_s {
        if let Ok(Some(Ok((sp, _)))) =
            tokio::time::timeout(Duration::from_millis(200), stream.next()).await
        {
            seen.push(sp);
        }
    }
    seen
}

/// FY02 hovers at (-50, -70) while FY01 flies west to east through (-50,
/// -50); FY02 is then sent south to north through that point (crossing
/// FY01's plan), then to (-50, -60), clear of it. All of it 58 m or more
/// from FY00 at the centre, which never flies and is kept clear of too. FY02's setpoints after each of the
/// last two targets, read by a peer on `domain`.
fn cross_fy01s_plan(domain: u16) -> (Vec<TrajectorySetpoint>, Vec<TrajectorySetpoint>) {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut peer = DdsPeer::new(domain, "tester");
        let to01 = peer.publisher::<EndpointTarget>("/fy01", "target", &qos::TARGET);
        let to02 = peer.publisher::<EndpointTarget>("/fy02", "target", &qos::TARGET);
        let setpoints =
            peer.subscription::<TrajectorySetpoint>("/fy02", "setpoint", &qos::SETPOINT);
        peer.spin();
        let mut stream = Box::pin(setpoints.async_stream());
        // Both nodes and their paths' subscriptions discover each other first.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        to02.publish(target(2, 1, (-50.0, -70.0), (-50.0, -70.0), now_s() + 0.5))
            .unwrap();
        let t0 = now_s();
        to01.publish(target(1, 1, (-70.0, -50.0), (-30.0, -50.0), t0 + 6.0))
            .unwrap();
        tokio::time::sleep(Duration::from_millis(1000)).await;
        // South to north through (-50, -50) while FY01 passes it: refused.
        to02.publish(target(2, 2, (-50.0, -70.0), (-50.0, -30.0), t0 + 6.0))
            .unwrap();
        let held = collect(&mut stream, now_s() + 1.5).await;
        // Clear of FY01's path (10 m at the closest): taken.
        to02.publish(target(2, 3, (-50.0, -70.0), (-50.0, -60.0), now_s() + 1.0))
            .unwrap();
        let moved = collect(&mut stream, now_s() + 2.0).await;
        (held, moved)
    })
}

/// FY02 refused the crossing target (its log `err02` naming FY01 and the
/// distance), kept flying its running plan, and flew the clear one.
fn assert_fy02_gave_way(held: &[TrajectorySetpoint], moved: &[TrajectorySetpoint], err02: &str) {
    assert!(held.len() > 20, "FY02 kept streaming: {}", held.len());
    assert!(
        held.iter()
            .all(|sp| sp.round == 1 && (sp.position.y + 70.0).abs() < 1e-6),
        "FY02 held its running plan: {:?}",
        held.last()
    );
    assert!(
        err02.contains("target refused")
            && err02.contains("from FY01's")
            && err02.contains("closer than the minimum separation 5.000 m"),
        "{err02}"
    );
    let last = moved.last().expect("setpoints after the clear target");
    assert_eq!(last.round, 3);
    assert!((last.position.y + 60.0).abs() < 1e-6, "{last:?}");
}

/// Two trajectory nodes of one cluster: FY02's target would cross FY01's
/// planned path as FY01 flies it, so FY02 refuses it (logging the distance)
/// and keeps flying its running plan; a target clear of FY01 is then taken.
#[test]
fn a_plan_crossing_another_uavs_plan_is_not_flown() {
    if !netns::enter("a_plan_crossing_another_uavs_plan_is_not_flown") {
        return;
    }
    let mut procs = Procs::new("trajectory_node-separation");
    let fy01 = trajectory_node(&mut procs, 1, "24", &["safety.min_separation_m:=5.0"]);
    let fy02 = trajectory_node(&mut procs, 2, "24", &["safety.min_separation_m:=5.0"]);
    let (held, moved) = cross_fy01s_plan(24);
    let _ = stop(&mut procs, fy01, STOP_GRACE);
    let err02 = stop(&mut procs, fy02, STOP_GRACE);
    assert_fy02_gave_way(&held, &moved, &err02);
    assert!(err02.contains("/fy01/planned_path="), "{err02}");
}

/// Test idea: the trajectory nodes of one `uav_nodes` (`uav_ids:=[1, 2]`)
/// read each other's plans in the process, not over DDS: FY02 gives way to
/// FY01's plan as a node of its own does, its shutdown line counts no
/// `/fy01/planned_path` received over DDS, and it counts FY01's plans taken
/// in-process (FY01's first, the one it flies through (-50, -50), and none
/// it did not post). With `use_intra_process_comms:=false` the same comes
/// over DDS, and nothing in-process.
#[test]
fn composed_trajectory_nodes_check_each_others_plans_in_the_process() {
    if !netns::enter("composed_trajectory_nodes_check_each_others_plans_in_the_process") {
        return;
    }
    for (intra, domain) in [(true, 25u16), (false, 26)] {
        let mut procs = Procs::new(&format!("uav_nodes-separation-{intra}"));
        let both = procs.spawn(
            "fy01+fy02",
            env!("CARGO_BIN_EXE_uav_nodes"),
            &[
                "--ros-args",
                "-p",
                "uav_ids:=[1, 2]",
                "-p",
                "safety.min_separation_m:=5.0",
                "-p",
                &format!("use_intra_process_comms:={intra}"),
            ]
            .map(String::from),
            &[("ROS_DOMAIN_ID", &domain.to_string())],
        );
        let (held, moved) = cross_fy01s_plan(domain);
        let log = stop(&mut procs, both, STOP_GRACE);
        let fy02: String = log
            .lines()
            .filter(|l| l.contains("[fy02.trajectory_node]"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_fy02_gave_way(&held, &moved, &fy02);
        let in_process = fy02
            .lines()
            .find(|l| l.contains("planned paths taken in-process"))
            .map(|l| l.to_string());
        if intra {
            assert!(!fy02.contains("/fy01/planned_path="), "{fy02}");
            // FY01 planned once: its plan, and nothing else, was taken.
            let line = in_process.expect("the in-process line");
            assert!(
                line.ends_with(
                    "peers composed in this process: 1; planned paths taken in-process: 1"
                ),
                "{line}"
            );
        } else {
            assert!(fy02.contains("/fy01/planned_path=1"), "{fy02}");
            assert_eq!(in_process, None, "{fy02}");
        }
    }
}

/// Test idea: with `px4.enabled:=true` and `pose_setpoint.enabled:=true` the
/// node also streams PX4's `TrajectorySetpoint` on
/// `/fy03/fmu/in/trajectory_setpoint` (NED: x and y swapped, z negated; the yaw
/// of the motion, from north clockwise; `yawspeed` NaN: not controlled), the
/// `OffboardControlMode` heartbeat on `/fy03/fmu/in/offboard_control_mode`
/// (position control) and a `PoseStamped` on `/fy03/setpoint_pose`, all
/// timestamped with the ROS clock.
#[test]
fn px4_and_pose_setpoints_come_out_in_ned_with_nan_where_not_controlled() {
    use formation_keeping::wire::px4::{OffboardControlMode, TrajectorySetpoint as Px4Setpoint};
    use formation_keeping::wire::PoseStamped;
    if !netns::enter("px4_and_pose_setpoints_come_out_in_ned_with_nan_where_not_controlled") {
        return;
    }
    let mut procs = Procs::new("trajectory_node-px4");
    let node = trajectory_node(
        &mut procs,
        3,
        "24",
        &[
            "setpoint_rate_hz:=50.0",
            "px4.enabled:=true",
            "pose_setpoint.enabled:=true",
        ],
    );
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (started, arrival, px4, modes, poses) = runtime.block_on(async {
        let mut peer = DdsPeer::new(24, "px4_tester");
        let publisher = peer.publisher::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        let px4_sub = peer.subscription::<Px4Setpoint>(
            "/fy03/fmu/in",
            "trajectory_setpoint",
            &qos::PX4_INPUT,
        );
        let mode_sub = peer.subscription::<OffboardControlMode>(
            "/fy03/fmu/in",
            "offboard_control_mode",
            &qos::PX4_INPUT,
        );
        let pose_sub =
            peer.subscription::<PoseStamped>("/fy03", "setpoint_pose", &qos::SETPOINT_POSE);
        peer.spin();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let started = now_s();
        let arrival = started + 2.0;
        publisher
            .publish(target(3, 1, (21.0, 22.0), (24.0, 18.0), arrival))
            .unwrap();
        let mut px4_stream = Box::pin(px4_sub.async_stream());
        let mut mode_stream = Box::pin(mode_sub.async_stream());
        let mut pose_stream = Box::pin(pose_sub.async_stream());
        let (mut px4, mut modes, mut poses) = (Vec::new(), Vec::new(), Vec::new());
        let deadline = tokio::time::Instant::now() + Duration::from_secs(6);
        while tokio::time::Instant::now() < deadline && now_s() < arrival + 0.5 {
            tokio::select! {
                Some(Ok((sp, _))) = px4_stream.next() => px4.push(sp),
                Some(Ok((m, _))) = mode_stream.next() => modes.push(m),
                Some(Ok((p, _))) = pose_stream.next() => poses.push(p),
                _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            }
        }
        (started, arrival, px4, modes, poses)
    });
    let _ = stop(&mut procs, node, STOP_GRACE);

    assert!(px4.len() > 50, "PX4 setpoints at 50 Hz: {}", px4.len());
    assert!(poses.len() > 50, "pose setpoints at 50 Hz: {}", poses.len());
    assert!(
        modes.len() >= 10,
        "heartbeat at 10 Hz for 2 s: {}",
        modes.len()
    );
    let us = |t: f64| (t * 1e6) as u64;
    for sp in &px4 {
        assert!(sp.yawspeed.is_nan(), "{sp:?}");
        assert!(sp.position.iter().all(|v| v.is_finite()), "{sp:?}");
        assert_eq!(sp.position[2], 0.0, "planar formation frame: z = 0");
        assert!(sp.timestamp >= us(started - 1.0) && sp.timestamp <= us(arrival + 2.0));
    }
    // Mid-flight: the straight line from (21, 22) to (24, 18) ENU, heading
    // atan2(-4, 3) from east, i.e. pi/2 - atan2(-4, 3) from north.
    let mid = px4
        .iter()
        .find(|sp| sp.velocity[0].hypot(sp.velocity[1]) > 1.0)
        .expect("a setpoint in motion");
    let yaw_ned = std::f64::consts::FRAC_PI_2 - (-4.0f64).atan2(3.0);
    assert!((f64::from(mid.yaw) - yaw_ned).abs() < 1e-5, "{mid:?}");
    // NED: north = ENU y, east = ENU x; the motion goes south-east.
    assert!(mid.velocity[0] < 0.0 && mid.velocity[1] > 0.0, "{mid:?}");
    let last = px4.last().unwrap();
    assert!(
        (f64::from(last.position[0]) - 18.0).abs() < 1e-5
            && (f64::from(last.position[1]) - 24.0).abs() < 1e-5,
        "{last:?}"
    );
    assert!(
        (f64::from(last.yaw) - yaw_ned).abs() < 1e-5,
        "heading held at rest"
    );
    for m in &modes {
        assert!(m.position && !m.velocity && !m.attitude && !m.direct_actuator);
        assert!(m.timestamp >= us(started - 1.0));
    }
    let p = poses.last().unwrap();
    assert_eq!(p.header.frame_id, "formation");
    assert!((p.pose.position.x - 24.0).abs() < 1e-9 && (p.pose.position.y - 18.0).abs() < 1e-9);
    let yaw_enu = (-4.0f64).atan2(3.0);
    assert!((p.pose.orientation.z - (0.5 * yaw_enu).sin()).abs() < 1e-9);
}
