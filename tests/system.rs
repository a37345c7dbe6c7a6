//! Test idea: the whole system as separate processes, as a user would launch it
//! (one leader, one fake formation, a follower and a trajectory node per ring UAV
//! in its /fyNN namespace, all from the same parameter file), converges on Table
//! A1 over DDS, as `formation plan` does for the same data. Runs in a private
//! network namespace; the fake formation's log gives the error per round.

mod netns;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn spawn(exe: &str, args: &[String]) -> Child {
    Command::new(exe)
        .args(args)
        .env("ROS_DOMAIN_ID", "27")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn separate_node_processes_converge_like_formation_plan() {
    if !netns::enter("separate_node_processes_converge_like_formation_plan") {
        return;
    }
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml").to_string();
    let ros = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec!["--ros-args".into(), "--params-file".into(), params.clone()];
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let mut children = Vec::new();
    let mut fake = spawn(env!("CARGO_BIN_EXE_fake_formation_node"), &ros(&[]));
    for id in 1..=9u16 {
        let ns = format!("__ns:=/fy{id:02}");
        let uav = format!("uav_id:={id}");
        // Each UAV arrives well within the 1.5 s round.
        children.push(spawn(
            env!("CARGO_BIN_EXE_follower_node"),
            &ros(&["-r", &ns, "-p", &uav, "-p", "trajectory_duration_s:=0.8"]),
        ));
        children.push(spawn(
            env!("CARGO_BIN_EXE_trajectory_node"),
            &ros(&[
                "-r",
                &ns,
                "-p",
                &uav,
                "-p",
                "setpoint_rate_hz:=50.0",
                "--log-level",
                "warn",
            ]),
        ));
    }
    let mut leader = spawn(
        env!("CARGO_BIN_EXE_leader_assignment_node"),
        &ros(&["-p", "round_period_s:=1.5"]),
    );
    let lines = BufReader::new(fake.stderr.take().unwrap()).lines();
    let start = Instant::now();
    let mut errors = Vec::new();
    for line in lines {
        let line = line.unwrap();
        if let Some(rest) = line.split("max position error ").nth(1) {
            let value: f64 = rest.split(' ').next().unwrap().parse().unwrap();
            errors.push(value);
            if value <= 1e-6 || errors.len() >= 16 {
                break;
            }
        }
        if start.elapsed() > Duration::from_secs(60) {
            break;
        }
    }
    for c in children.iter_mut().chain([&mut leader, &mut fake]) {
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
    }
    for c in children.iter_mut().chain([&mut leader, &mut fake]) {
        let _ = c.wait();
    }
    println!("max position error at the start of each round: {errors:?}");
    assert!(
        errors.len() >= 2,
        "the fake formation reported rounds: {errors:?}"
    );
    assert!(errors[0] > 10.0, "Table A1 starts 12 m off: {errors:?}");
    assert!(
        *errors.last().unwrap() <= 1e-6,
        "converged like formation plan (<= 1e-6 m): {errors:?}"
    );
}
