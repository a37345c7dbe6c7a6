//! Test idea: our wire contract holds against an independent DDS implementation.
//! RustDDS matches topics by name only, so two of our own nodes would talk even
//! with a wrong DDS type name, topic name, QoS or field layout; Eclipse Cyclone
//! DDS (the default RMW of ROS 2), driven from Python by a peer written only from
//! `msg/*.msg` and the ROS 2 conventions (`tests/peer/cyclone_peer.py`), does not.
//!
//! 1. The peer alone drives a real `follower_node` through a round and decodes
//!    its fix and target.
//! 2. The peer decodes one sample of every message type we publish, and every
//!    field value round-trips.
//! 3. Setpoints that the patched RustDDS packs into one datagram (several
//!    writers' samples behind one RTPS header) reach the peer intact, each on
//!    its own topic.
//!
//! Both run in a private network namespace on loopback. The peer's venv comes
//! from `tests/peer/setup.sh` (run here, before entering the namespace, when
//! `.venv/bin/python` cannot import cyclonedds yet; CI runs it up front).

mod dds_peer;
mod netns;
mod procs;
mod venv;

use dds_peer::DdsPeer;
use formation_keeping::ros::qos;
use formation_keeping::wire::{
    Bearing, BearingMeasurement, EndpointTarget, FormationTruth, Header, LeaderAssignment,
    ListenPlan, Path, Point, Pose, PoseStamped, PositionFix, Quaternion, Time, TrajectorySetpoint,
    Vector3, WireType,
};
use futures::StreamExt;
use procs::{uav_args, Procs, STOP_GRACE};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use std::f64::consts::PI;
use std::path::{Path as FsPath, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Cyclone on the loopback interface only (the namespace has nothing else anyway).
const CYCLONE_LOOPBACK: &str = "<CycloneDDS><Domain><General><Interfaces>\
    <NetworkInterface name=\"lo\"/></Interfaces></General></Domain></CycloneDDS>";
/// How long the peer waits for everything it expects.
const PEER_TIMEOUT_S: &str = "15";

fn repo() -> &'static FsPath {
    FsPath::new(env!("CARGO_MANIFEST_DIR"))
}

/// The venv's python with cyclonedds, set up once per test process.
fn peer_python() -> &'static FsPath {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| venv::python("cyclonedds"))
}

/// The peer with `args`, on `domain`, stdout and stderr captured.
fn peer(domain: u16, args: &[&str]) -> Child {
    Command::new(peer_python())
        .arg(repo().join("tests/peer/cyclone_peer.py"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("CYCLONEDDS_URI", CYCLONE_LOOPBACK)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the peer's python starts")
}

/// The samples the peer printed, as (topic, type, sample), after checking it succeeded.
fn echoed(out: &Output) -> Vec<(String, String, Value)> {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("--- peer stderr\n{stderr}--- peer stdout\n{stdout}---");
    assert!(out.status.success(), "the Cyclone peer failed: {stderr}");
    stdout
        .lines()
        .map(|line| {
            let v: Value = serde_json::from_str(line).expect("the peer prints JSON lines");
            (
                v["topic"].as_str().unwrap().to_owned(),
                v["type"].as_str().unwrap().to_owned(),
                v["sample"].clone(),
            )
        })
        .collect()
}

/// The one sample the peer echoed from `topic`.
fn sample_on<'a>(samples: &'a [(String, String, Value)], topic: &str) -> &'a Value {
    let mut on = samples.iter().filter(|(t, _, _)| t == topic);
    let (_, _, sample) = on
        .next()
        .unwrap_or_else(|| panic!("the peer echoed nothing on {topic}"));
    assert!(on.next().is_none(), "one sample on {topic}");
    sample
}

/// `v` with every number replaced by null: the field names and nesting only.
fn shape(v: &Value) -> Value {
    match v {
        Value::Number(_) => Value::Null,
        Value::Array(a) => Value::Array(a.iter().map(shape).collect()),
        Value::Object(o) => Value::Object(o.iter().map(|(k, v)| (k.clone(), shape(v))).collect()),
        other => other.clone(),
    }
}

/// Decodes the peer's JSON of `topic` as a `T`, checking the field names match ours.
fn decoded<T: DeserializeOwned + Serialize + WireType>(
    samples: &[(String, String, Value)],
    topic: &str,
) -> T {
    let (_, type_name, sample) = samples
        .iter()
        .find(|(t, _, _)| t == topic)
        .unwrap_or_else(|| panic!("the peer echoed nothing on {topic}"));
    assert_eq!(type_name, &T::ros_type_name());
    let value: T =
        serde_json::from_value(sample.clone()).unwrap_or_else(|e| panic!("{topic}: {e}: {sample}"));
    assert_eq!(
        shape(sample),
        shape(&serde_json::to_value(&value).unwrap()),
        "{topic}: the peer's fields (from the .msg file) are ours"
    );
    value
}

fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

/// Slot of FYi in a 100 m circle of nine (FY00 at the centre, FY01 at 0°, 40° apart).
fn slot(i: u16) -> (f64, f64) {
    if i == 0 {
        return (0.0, 0.0);
    }
    let a = (40.0 * f64::from(i - 1)).to_radians();
    (100.0 * a.cos(), 100.0 * a.sin())
}

/// A `follower_node` for FY03 in `/fy03` that fixes itself from its own
/// bearings: the peer is its only receiver (pooling is tested with the whole
/// system).
fn fy03_follower(procs: &mut Procs, domain: u16) -> usize {
    procs.spawn(
        "follower_node",
        env!("CARGO_BIN_EXE_follower_node"),
        &uav_args(3, &["pooled:=false"]),
        &[("ROS_DOMAIN_ID", &domain.to_string())],
    )
}

/// SIGTERM to node `k`: whether it exited by itself with success, and its
/// stderr (shown).
fn stop(procs: &mut Procs, k: usize, name: &str) -> (bool, String) {
    let ended = procs.stop_one(k, STOP_GRACE);
    let err = procs.log(k);
    eprintln!("--- {name} stderr\n{err}---");
    (ended.success(), err)
}

/// Round 1 for FY03: its true position, heading, transmitters, the bearings it
/// measures and the assignment.
struct Fy03Round {
    me: (f64, f64),
    heading: f64,
    ids: [u16; 4],
    bearings: BearingMeasurement,
    assignment: LeaderAssignment,
}

fn fy03_round() -> Fy03Round {
    // FY03 truly at Table A1's (112 m, 80.21°), heading 0.3 rad.
    let (rho, theta) = (112.0_f64, 80.21_f64.to_radians());
    let me = (rho * theta.cos(), rho * theta.sin());
    let heading = 0.3;
    let ids = [0u16, 1, 2, 5];
    let bearings = BearingMeasurement {
        receiver_id: 3,
        round: 1,
        bearing_stddev: 0.0,
        bearings: ids
            .iter()
            .map(|&id| {
                let (x, y) = slot(id);
                Bearing {
                    transmitter_id: id,
                    bearing: wrap((y - me.1).atan2(x - me.0) - heading),
                }
            })
            .collect(),
        ..BearingMeasurement::default()
    };
    let assignment = LeaderAssignment {
        round: 1,
        transmitter_ids: ids.to_vec(),
        transmitter_positions: ids
            .iter()
            .map(|&i| Point::new(slot(i).0, slot(i).1, 0.0))
            .collect(),
        plans: vec![ListenPlan {
            receiver_id: 3,
            transmitter_ids: ids.to_vec(),
        }],
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        ..LeaderAssignment::default()
    };
    Fy03Round {
        me,
        heading,
        ids,
        bearings,
        assignment,
    }
}

#[test]
fn an_independent_dds_peer_drives_a_follower() {
    let _ = peer_python();
    if !netns::enter("an_independent_dds_peer_drives_a_follower") {
        return;
    }
    const DOMAIN: u16 = 31;
    let started = Instant::now();
    let mut procs = Procs::new("cyclone_peer-drives");
    let follower = fy03_follower(&mut procs, DOMAIN);
    let Fy03Round {
        me,
        heading,
        ids,
        bearings,
        assignment,
    } = fy03_round();
    let round = serde_json::json!({ "assignment": assignment, "bearings": bearings }).to_string();
    let out = peer(
        DOMAIN,
        &[
            "publish-round",
            &round,
            "rt/formation/fixes",
            "formation_keeping/msg/PositionFix",
            "1",
            "rt/fy03/target",
            "formation_keeping/msg/EndpointTarget",
            "1",
            PEER_TIMEOUT_S,
        ],
    )
    .wait_with_output()
    .unwrap();
    let (stopped, _) = stop(&mut procs, follower, "follower_node");
    let samples = echoed(&out);
    assert!(stopped, "follower_node exits cleanly on SIGTERM");

    let fix: PositionFix = decoded(&samples, "rt/formation/fixes");
    assert_eq!(
        (fix.status, fix.uav_id, fix.round),
        (PositionFix::STATUS_OK, 3, 1),
        "{}",
        fix.message
    );
    assert!(
        (fix.position.x - me.0).abs() < 1e-6 && (fix.position.y - me.1).abs() < 1e-6,
        "fix {:?}, truth {me:?}",
        fix.position
    );
    assert!(
        (fix.heading - heading).abs() < 1e-6,
        "heading {}",
        fix.heading
    );
    assert_eq!(fix.transmitter_ids, ids);
    let target: EndpointTarget = decoded(&samples, "rt/fy03/target");
    assert_eq!((target.uav_id, target.round), (3, 1));
    let goal = slot(3);
    assert!(
        (target.target.x - goal.0).abs() < 1e-6 && (target.target.y - goal.1).abs() < 1e-6,
        "target {:?}, slot {goal:?}",
        target.target
    );
    eprintln!("the peer drove a round in {:?}", started.elapsed());
}

fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame_id.to_owned(),
    }
}

#[test]
fn an_independent_dds_peer_reads_every_message_type_we_publish() {
    let _ = peer_python();
    if !netns::enter("an_independent_dds_peer_reads_every_message_type_we_publish") {
        return;
    }
    const DOMAIN: u16 = 32;
    let started = Instant::now();
    // Distinctive values: odd-length sequences and u8/u16 fields before doubles
    // (so alignment padding matters), negative time, non-ASCII and empty strings,
    // the unknown-id sentinel, values that are not round in binary.
    let assignment = LeaderAssignment {
        header: header(1_700_000_123, 456_789_012, "formation"),
        round: 4_000_000_001,
        cluster_id: 7,
        transmitter_ids: vec![0, 4, 6],
        transmitter_positions: vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(-12.5, 99.25, 0.125),
            Point::new(1000.0 / 3.0, -2.0 / 3.0, 0.0),
        ],
        plans: vec![
            ListenPlan {
                receiver_id: 4,
                transmitter_ids: vec![0, 6],
            },
            ListenPlan {
                receiver_id: 8,
                transmitter_ids: vec![0, 4, 6],
            },
        ],
        distance_weight: 0.9438,
        angle_weight: 0.0562,
        objective: 1.0 / 7.0,
        transmitter_covariances: vec![
            0.25,
            0.0625,
            0.0625,
            1.0 / 3.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1e-300,
            0.0,
            0.0,
            2.5,
        ],
        // Nested structs in a sequence: a string of odd length before the
        // u16, and a Time after the Points.
        member_targets: vec![
            EndpointTarget {
                header: header(1_700_000_100, 7, "fy05/é"),
                uav_id: 5,
                round: 4_000_000_000,
                start: Point::new(-1.5, 2.25, 0.0),
                target: Point::new(1.0 / 3.0, -2.0 / 3.0, 0.0),
                arrival_time: Time {
                    sec: 1_700_000_101,
                    nanosec: 5,
                },
                expected_cost: 0.125,
                constraint_probability: 0.5,
                samples: 1000,
            },
            EndpointTarget {
                uav_id: 8,
                round: 3_999_999_999,
                samples: 1,
                ..EndpointTarget::default()
            },
        ],
    };
    let bearings = BearingMeasurement {
        header: header(-2, 300_000_000, "fy03/α"),
        receiver_id: 3,
        round: 9,
        bearings: vec![
            Bearing {
                transmitter_id: 0,
                bearing: PI,
            },
            Bearing {
                transmitter_id: Bearing::UNKNOWN_ID,
                bearing: -1.25,
            },
            Bearing {
                transmitter_id: 5,
                bearing: 1e-300,
            },
        ],
        bearing_stddev: 0.0175,
    };
    let fix = PositionFix {
        header: header(12, 5, "formation"),
        uav_id: 3,
        round: 9,
        status: PositionFix::STATUS_AMBIGUOUS,
        position: Point::new(112.1, -3.5, 0.0),
        heading: -0.3,
        covariance: [4.0, -0.5, -0.25, 9.0],
        residual_rms: 1.5e-7,
        gdop: 12.75,
        transmitter_ids: vec![0, 1, 2, 5, 65534],
        message: "mirror image: ünïcode ✓".to_owned(),
    };
    let target = EndpointTarget {
        header: header(13, 6, "formation"),
        uav_id: 3,
        round: 77,
        start: Point::new(1.0, 2.0, -0.5),
        target: Point::new(17.364_817_766_693_033, 98.480_775_301_220_8, 0.0),
        arrival_time: Time {
            sec: 1_700_000_200,
            nanosec: 999_999_999,
        },
        expected_cost: 0.0625,
        constraint_probability: 0.953,
        samples: 4096,
    };
    let setpoint = TrajectorySetpoint {
        header: header(14, 7, "formation"),
        uav_id: 3,
        round: 77,
        position: Point::new(10.5, 20.25, 30.125),
        velocity: Vector3::new(-1.0, 2.0, -3.0),
        acceleration: Vector3::new(0.1, 0.2, 0.3),
        jerk: Vector3::new(-7.0e-3, 8.0e3, 9.0),
        status: TrajectorySetpoint::STATUS_STRETCHED,
    };
    let path = Path {
        header: header(15, 8, "formation"),
        poses: vec![
            PoseStamped {
                header: header(16, 9, "formation"),
                pose: Pose {
                    position: Point::new(1.0, 2.0, 3.0),
                    orientation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.15_f64.sin(),
                        w: 0.15_f64.cos(),
                    },
                },
            },
            PoseStamped {
                header: header(17, 10, ""),
                pose: Pose::default(),
            },
        ],
    };

    let truth = FormationTruth {
        header: header(18, 11, "formation"),
        round: 78,
        uav_ids: vec![0, 1, 3],
        true_positions: vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(100.0, 0.0, 0.0),
            Point::new(19.448_595_898_696_2, 110.298_468_339_672_7, -0.25),
        ],
        max_radial_error: 12.0,
        max_angular_error: 0.1_f64.to_radians(),
        rms_position_error: 4.003_348,
        max_position_error: 12.000_227_445,
    };
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let out = runtime.block_on(async {
        let mut ours = DdsPeer::new(DOMAIN, "cyclone_probe");
        let leader_pub = ours.publisher::<LeaderAssignment>("/formation", "leaders", &qos::LEADERS);
        let bearing_pub = ours.publisher::<BearingMeasurement>("/fy03", "bearings", &qos::BEARINGS);
        let fix_pub = ours.publisher::<PositionFix>("/formation", "fixes", &qos::FIXES);
        let target_pub = ours.publisher::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        let setpoint_pub =
            ours.publisher::<TrajectorySetpoint>("/fy03", "setpoint", &qos::SETPOINT);
        let path_pub = ours.publisher::<Path>("/fy03", "planned_path", &qos::PLANNED_PATH);
        let truth_pub = ours.publisher::<FormationTruth>("/formation", "truth", &qos::TRUTH);
        ours.spin();
        // Transient local: published before the peer exists, it joins late.
        leader_pub.publish(assignment.clone()).unwrap();
        target_pub.publish(target.clone()).unwrap();
        path_pub.publish(path.clone()).unwrap();
        truth_pub.publish(truth.clone()).unwrap();
        let echo = |topic: &'static str, ty: String| [topic.to_owned(), ty, "1".to_owned()];
        let mut args = vec!["echo".to_owned()];
        args.extend(echo(
            "rt/formation/leaders",
            LeaderAssignment::ros_type_name(),
        ));
        args.extend(echo(
            "rt/fy03/bearings",
            BearingMeasurement::ros_type_name(),
        ));
        args.extend(echo("rt/formation/fixes", PositionFix::ros_type_name()));
        args.extend(echo("rt/fy03/target", EndpointTarget::ros_type_name()));
        args.extend(echo(
            "rt/fy03/setpoint",
            TrajectorySetpoint::ros_type_name(),
        ));
        args.extend(echo("rt/fy03/planned_path", Path::ros_type_name()));
        args.extend(echo("rt/formation/truth", FormationTruth::ros_type_name()));
        args.push(PEER_TIMEOUT_S.to_owned());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut child = peer(DOMAIN, &args);
        // Volatile: only once the peer's readers are matched (and discovery settled).
        let matched = async {
            bearing_pub.wait_for_subscription(&ours.node).await;
            fix_pub.wait_for_subscription(&ours.node).await;
            setpoint_pub.wait_for_subscription(&ours.node).await;
        };
        tokio::time::timeout(Duration::from_secs(10), matched)
            .await
            .expect("the Cyclone peer's readers match our writers");
        tokio::time::sleep(Duration::from_millis(500)).await;
        bearing_pub.publish(bearings.clone()).unwrap();
        fix_pub.publish(fix.clone()).unwrap();
        // Best effort: a stream, as the trajectory node sends it, until the peer has one.
        let deadline = Instant::now() + Duration::from_secs(20);
        while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
            setpoint_pub.publish(setpoint.clone()).unwrap();
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        child.wait_with_output().unwrap()
    });
    let samples = echoed(&out);
    for topic in [
        "rt/formation/leaders",
        "rt/fy03/bearings",
        "rt/formation/fixes",
        "rt/fy03/target",
        "rt/fy03/setpoint",
        "rt/fy03/planned_path",
        "rt/formation/truth",
    ] {
        sample_on(&samples, topic);
    }
    assert_eq!(
        decoded::<LeaderAssignment>(&samples, "rt/formation/leaders"),
        assignment
    );
    assert_eq!(
        decoded::<BearingMeasurement>(&samples, "rt/fy03/bearings"),
        bearings
    );
    assert_eq!(decoded::<PositionFix>(&samples, "rt/formation/fixes"), fix);
    assert_eq!(
        decoded::<EndpointTarget>(&samples, "rt/fy03/target"),
        target
    );
    assert_eq!(
        decoded::<TrajectorySetpoint>(&samples, "rt/fy03/setpoint"),
        setpoint
    );
    assert_eq!(decoded::<Path>(&samples, "rt/fy03/planned_path"), path);
    assert_eq!(
        decoded::<FormationTruth>(&samples, "rt/formation/truth"),
        truth
    );
    eprintln!("the peer read every type in {:?}", started.elapsed());
}

/// Test idea: an independent DDS peer (Cyclone, written from the .msg files)
/// sends a follower hostile input before a good round: assignments with a
/// plan naming its receiver as its own transmitter, mismatched lengths, a NaN
/// position and a million transmitter ids; bearings with NaN and infinity, a
/// duplicated and an unknown transmitter, another receiver's number, the
/// receiver as its own transmitter, a round from the past and one from the far
/// future; and bytes that are no BearingMeasurement at all. The follower logs a
/// specific reason for every one, keeps running, and answers the good round
/// with the exact fix.
#[test]
fn an_independent_dds_peer_cannot_knock_over_a_follower() {
    let _ = peer_python();
    if !netns::enter("an_independent_dds_peer_cannot_knock_over_a_follower") {
        return;
    }
    const DOMAIN: u16 = 33;
    let mut procs = Procs::new("cyclone_peer-hostile");
    let follower = fy03_follower(&mut procs, DOMAIN);
    let Fy03Round {
        me,
        bearings,
        assignment,
        ..
    } = fy03_round();
    let json = |v: &dyn erased::Json| v.to_json();
    let mut own_transmitter = assignment.clone();
    own_transmitter.plans[0].transmitter_ids.push(3);
    let mut short = assignment.clone();
    short.transmitter_positions.pop();
    let mut nan_position = json(&assignment);
    nan_position["transmitter_positions"][1]["x"] = serde_json::json!("nan");
    let bad_bearing = |f: &dyn Fn(&mut BearingMeasurement)| {
        let mut b = bearings.clone();
        f(&mut b);
        json(&b)
    };
    let mut nan = json(&bearings);
    nan["bearings"][1]["bearing"] = serde_json::json!("nan");
    let mut inf = json(&bearings);
    inf["bearings"][2]["bearing"] = serde_json::json!("inf");
    let bad_bearings = vec![
        nan,
        inf,
        bad_bearing(&|b| b.bearings[1].transmitter_id = 0),
        bad_bearing(&|b| b.bearings[3].transmitter_id = 77),
        bad_bearing(&|b| b.receiver_id = 4),
        bad_bearing(&|b| b.bearings[2].transmitter_id = 3),
        bad_bearing(&|b| b.round = 0),
        bad_bearing(&|b| b.round = 4_000_000_000),
    ];
    let round = serde_json::json!({
        "assignment": json(&assignment),
        "bearings": json(&bearings),
        "bad_assignments": [json(&own_transmitter), json(&short), nan_position],
        "oversized_assignment": 1_000_000,
        "bad_bearings": bad_bearings,
        "garbage_bearings": true,
    })
    .to_string();
    let out = peer(
        DOMAIN,
        &[
            "publish-round",
            &round,
            "rt/formation/fixes",
            "formation_keeping/msg/PositionFix",
            "1",
            PEER_TIMEOUT_S,
        ],
    )
    .wait_with_output()
    .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let (stopped, err) = stop(&mut procs, follower, "follower_node");
    eprintln!(
        "--- peer stderr\n{}---",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stopped, "follower_node kept running and stopped cleanly");
    let samples = echoed(&out);
    let fix: PositionFix = decoded(&samples, "rt/formation/fixes");
    assert_eq!(
        (fix.status, fix.round),
        (PositionFix::STATUS_OK, 1),
        "{}",
        fix.message
    );
    assert!((fix.position.x - me.0).abs() < 1e-6 && (fix.position.y - me.1).abs() < 1e-6);
    let refused: Vec<&str> = err.lines().filter(|l| l.contains("refused")).collect();
    for reason in [
        "refers to receiver_id itself",
        "transmitter_positions has 3 entries but transmitter_ids has 4",
        "transmitter_positions[1].x = NaN",
        "transmitter_ids has 1000000 entries",
        "bearings[1].bearing = NaN",
        "bearings[2].bearing = inf",
        "duplicate of",
        "FY77 is not in this UAV's cluster",
        "bearings for FY04 received by FY03",
        "is stale",
        "too far ahead",
        "undecodable",
    ] {
        assert!(
            refused.iter().any(|l| l.contains(reason)),
            "no refusal saying '{reason}' in:\n{}",
            refused.join("\n")
        );
    }
    assert!(
        refused.len() >= 13,
        "{} refusals:\n{}",
        refused.len(),
        refused.join("\n")
    );
}

/// JSON of the wire types, as the peer reads them.
mod erased {
    pub trait Json {
        fn to_json(&self) -> serde_json::Value;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> serde_json::Value {
            serde_json::to_value(self).unwrap()
        }
    }
}

/// Test idea: the RViz and PX4 outputs hold against an independent DDS peer.
/// A real `trajectory_node` with `px4.enabled` and `pose_setpoint.enabled`
/// flies a target; the leader's marker builder draws a Table A1 round (with a
/// fix and its ellipse). Cyclone, with types written from Jazzy's
/// `visualization_msgs/Marker` (texture, UV coordinates, mesh file) and from
/// px4_msgs, and reading PX4's topics best effort as PX4's bridge does, decodes
/// one `MarkerArray`, `PoseArray`, `PoseStamped`, `px4_msgs/TrajectorySetpoint`
/// (NaN `yawspeed`) and `px4_msgs/OffboardControlMode`.
#[test]
fn an_independent_dds_peer_reads_the_rviz_and_px4_outputs() {
    use formation_keeping::config::PlanConfig;
    use formation_keeping::nodes::leader::Leader;
    use formation_keeping::nodes::viz::{
        build_fix_poses, build_markers, ClusterView, FixView, VizConfig, VizSnapshot,
    };
    use formation_keeping::wire::px4;
    use formation_keeping::wire::{MarkerArray, PoseArray};

    let _ = peer_python();
    if !netns::enter("an_independent_dds_peer_reads_the_rviz_and_px4_outputs") {
        return;
    }
    const DOMAIN: u16 = 34;
    let mut procs = Procs::new("cyclone_peer-viz");
    let params = [
        "setpoint_rate_hz:=20.0",
        "px4.enabled:=true",
        "pose_setpoint.enabled:=true",
    ];
    let trajectory = procs.spawn(
        "trajectory_node",
        env!("CARGO_BIN_EXE_trajectory_node"),
        &uav_args(3, &params),
        &[("ROS_DOMAIN_ID", &DOMAIN.to_string())],
    );

    let config = PlanConfig::table_a1().unwrap();
    let cluster = config.formation.build().unwrap().clusters[0].clone();
    let mut leader = Leader::new(config, 0.0, "formation").unwrap();
    let assignment = leader.next_round(1_700_000_000.25).unwrap().remove(0);
    let receiver = assignment.plans[0].receiver_id;
    let mut snapshot = VizSnapshot {
        frame_id: "formation".into(),
        stamp: assignment.header.stamp,
        clusters: vec![ClusterView::new(&cluster, Some(&assignment))],
        fixes: Default::default(),
    };
    snapshot.fixes.insert(
        receiver,
        FixView {
            uav_id: receiver,
            position_m: [19.448_595_898_696_2, 110.298_468_339_672_7],
            covariance: [0.04, 0.01, 0.01, 0.09],
            heading_rad: -0.3,
        },
    );
    let markers = build_markers(&snapshot, &VizConfig::default()).markers;
    let poses = build_fix_poses(&snapshot);
    assert!(markers.markers.len() > 5);

    let runtime = tokio::runtime::Runtime::new().unwrap();
    let out = runtime.block_on(async {
        let mut ours = DdsPeer::new(DOMAIN, "viz_probe");
        let target_pub = ours.publisher::<EndpointTarget>("/fy03", "target", &qos::TARGET);
        let marker_pub = ours.publisher::<MarkerArray>("/formation", "markers", &qos::MARKERS);
        let pose_pub = ours.publisher::<PoseArray>("/formation", "fix_poses", &qos::MARKERS);
        ours.spin();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        target_pub
            .publish(EndpointTarget {
                uav_id: 3,
                round: 1,
                start: Point::new(1.0, 2.0, 0.0),
                target: Point::new(4.0, -2.0, 0.0),
                arrival_time: Time::from_secs_f64(now + 3.0).unwrap(),
                samples: 1,
                ..EndpointTarget::default()
            })
            .unwrap();
        let echo = |topic: &'static str, ty: String| [topic.to_owned(), ty, "1".to_owned()];
        let mut args = vec!["echo".to_owned()];
        args.extend(echo("rt/formation/markers", MarkerArray::ros_type_name()));
        args.extend(echo("rt/formation/fix_poses", PoseArray::ros_type_name()));
        args.extend(echo("rt/fy03/setpoint_pose", PoseStamped::ros_type_name()));
        args.extend(echo(
            "rt/fy03/fmu/in/trajectory_setpoint",
            px4::TrajectorySetpoint::ros_type_name(),
        ));
        args.extend(echo(
            "rt/fy03/fmu/in/offboard_control_mode",
            px4::OffboardControlMode::ros_type_name(),
        ));
        args.push(PEER_TIMEOUT_S.to_owned());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let child = peer(DOMAIN, &args);
        // Volatile, as RViz reads them: sent once the peer's readers are matched.
        let matched = async {
            marker_pub.wait_for_subscription(&ours.node).await;
            pose_pub.wait_for_subscription(&ours.node).await;
        };
        tokio::time::timeout(Duration::from_secs(10), matched)
            .await
            .expect("the Cyclone peer's marker readers match our writers");
        tokio::time::sleep(Duration::from_millis(500)).await;
        marker_pub.publish(markers.clone()).unwrap();
        pose_pub.publish(poses.clone()).unwrap();
        tokio::task::spawn_blocking(move || child.wait_with_output().unwrap())
            .await
            .unwrap()
    });
    let (stopped, _) = stop(&mut procs, trajectory, "trajectory_node");
    let samples = echoed(&out);
    assert!(stopped, "trajectory_node exits cleanly on SIGTERM");

    assert_eq!(
        decoded::<MarkerArray>(&samples, "rt/formation/markers"),
        markers
    );
    assert_eq!(
        decoded::<PoseArray>(&samples, "rt/formation/fix_poses"),
        poses
    );
    let pose: PoseStamped = decoded(&samples, "rt/fy03/setpoint_pose");
    assert_eq!(pose.header.frame_id, "formation");
    assert!(pose.pose.position.x.is_finite() && pose.pose.orientation.w.is_finite());

    // PX4's setpoint: NaN travels as the string "nan" in the peer's JSON.
    let sp = sample_on(&samples, "rt/fy03/fmu/in/trajectory_setpoint");
    assert_eq!(sp["yawspeed"], "nan", "{sp}");
    let mut keys: Vec<&str> = sp.as_object().unwrap().keys().map(String::as_str).collect();
    let mut ours: Vec<&str> = px4::TrajectorySetpoint::fields()
        .iter()
        .map(|f| f.name)
        .collect();
    keys.sort_unstable();
    ours.sort_unstable();
    assert_eq!(keys, ours);
    let timestamp_us = sp["timestamp"].as_u64().unwrap();
    assert!(timestamp_us > 1_700_000_000_000_000, "{sp}");
    let position: Vec<f64> = (0..3)
        .map(|i| sp["position"][i].as_f64().unwrap())
        .collect();
    // NED of a point on the line (1, 2) -> (4, -2) ENU: north = y in [-2, 2],
    // east = x in [1, 4], down = -z = 0.
    assert!(
        (-2.0..=2.0).contains(&position[0])
            && (1.0..=4.0).contains(&position[1])
            && position[2] == 0.0,
        "{sp}"
    );
    let mode: px4::OffboardControlMode = decoded(&samples, "rt/fy03/fmu/in/offboard_control_mode");
    assert!(
        mode.position && !mode.velocity && !mode.direct_actuator,
        "{mode:?}"
    );
    assert!(mode.timestamp > 1_700_000_000_000_000);
}

/// Test idea: samples of several of our writers that the patched RustDDS packs
/// into one datagram (a tick's setpoints of the UAVs composed in one
/// `uav_nodes`, vendor/rustdds/PATCHED.md) read, each on its own topic and
/// intact, by an independent DDS implementation.
#[test]
fn an_independent_dds_peer_reads_setpoints_packed_into_one_datagram() {
    let _ = peer_python();
    if !netns::enter("an_independent_dds_peer_reads_setpoints_packed_into_one_datagram") {
        return;
    }
    const DOMAIN: u16 = 33;
    const UAVS: [u16; 3] = [1, 2, 3];
    let setpoint = |uav: u16| TrajectorySetpoint {
        header: header(14, 7, "formation"),
        uav_id: uav,
        round: 77,
        position: Point::new(10.5 * f64::from(uav), -20.25, 30.125),
        velocity: Vector3::new(-1.0, 2.0 / f64::from(uav), -3.0),
        acceleration: Vector3::new(0.1, 0.2, 0.3),
        jerk: Vector3::new(-7.0e-3, 8.0e3, 9.0),
        status: TrajectorySetpoint::STATUS_ON_TIME,
    };
    let topic = |uav: u16| format!("rt/fy{uav:02}/setpoint");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let out = runtime.block_on(async {
        let mut ours = DdsPeer::new(DOMAIN, "cyclone_burst");
        let writers: Vec<_> = UAVS
            .iter()
            .map(|&uav| {
                ours.publisher::<TrajectorySetpoint>(
                    &format!("/fy{uav:02}"),
                    "setpoint",
                    &qos::SETPOINT,
                )
            })
            .collect();
        ours.spin();
        let mut args = vec!["echo".to_owned()];
        for &uav in &UAVS {
            args.extend([
                topic(uav),
                TrajectorySetpoint::ros_type_name(),
                // 30 bursts at least, for the datagram count below.
                "30".to_owned(),
            ]);
        }
        args.push(PEER_TIMEOUT_S.to_owned());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut child = peer(DOMAIN, &args);
        let matched = async {
            for w in &writers {
                w.wait_for_subscription(&ours.node).await;
            }
        };
        tokio::time::timeout(Duration::from_secs(10), matched)
            .await
            .expect("the Cyclone peer's readers match our writers");
        tokio::time::sleep(Duration::from_millis(500)).await;
        // Bursts, as the setpoints worker of uav_nodes writes them, until the
        // peer has 30 samples of each.
        let deadline = Instant::now() + Duration::from_secs(20);
        let sent_before = dds_peer::udp_datagrams_sent();
        let mut bursts = 0u64;
        std::thread::scope(|s| {
            s.spawn(|| {
                ros2_client::dds::rustdds::defer_writer_wakes_on_this_thread();
                while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
                    bursts += 1;
                    for (w, &uav) in writers.iter().zip(&UAVS) {
                        w.publish(setpoint(uav)).unwrap();
                    }
                    ros2_client::dds::rustdds::flush_deferred_writer_wakes();
                    std::thread::sleep(Duration::from_millis(50));
                }
            });
        });
        let sent = dds_peer::udp_datagrams_sent() - sent_before;
        (child.wait_with_output().unwrap(), bursts, sent)
    });
    let (out, bursts, sent) = out;
    let samples = echoed(&out);
    for &uav in &UAVS {
        assert_eq!(
            decoded::<TrajectorySetpoint>(&samples, &topic(uav)),
            setpoint(uav),
            "on {}",
            topic(uav)
        );
    }
    // Unpacked, each burst would be 3 datagrams (as many as the samples); a
    // few more are the participants' own discovery and liveliness.
    println!(
        "{bursts} bursts of {} setpoints: {sent} datagrams sent",
        UAVS.len()
    );
    assert!(
        sent < bursts * 2 + 10,
        "{sent} datagrams for {bursts} bursts: the setpoints were not packed"
    );
}

#[test]
fn an_independent_dds_peer_takes_acknowledgements_packed_into_one_datagram() {
    // A cluster's followers composed in one process each read every member's
    // bearings, and each acknowledges every sample; the patched RustDDS packs
    // those acknowledgements (INFO_DST + ACKNACK, one pair a reader) into one
    // datagram to the writer (vendor/rustdds/PATCHED.md). A Cyclone writer
    // must take every one of them: `wait_for_acks` returns only once each
    // matched reader has acknowledged. The same run without packing costs a
    // datagram a reader.
    let _ = peer_python();
    if !netns::enter("an_independent_dds_peer_takes_acknowledgements_packed_into_one_datagram") {
        return;
    }
    const DOMAIN: u16 = 34;
    const READERS: usize = 16;
    const SAMPLES: usize = 60;
    let bearings = fy03_round().bearings;
    let sample = serde_json::to_string(&bearings).unwrap();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (plain_sent, packed_sent) = runtime.block_on(async {
        std::env::set_var("RUSTDDS_PACK_DATAGRAMS", "0");
        let mut plain = DdsPeer::new(DOMAIN, "cyclone_acks_plain");
        std::env::remove_var("RUSTDDS_PACK_DATAGRAMS");
        let mut packed = DdsPeer::new(DOMAIN, "cyclone_acks_packed");
        let readers_of = |peer: &mut DdsPeer, ns: &str| -> Vec<_> {
            (0..READERS)
                .map(|_| peer.subscription::<BearingMeasurement>(ns, "bearings", &qos::BEARINGS))
                .collect()
        };
        let plain_readers = readers_of(&mut plain, "/fy03");
        let packed_readers = readers_of(&mut packed, "/fy04");
        plain.spin();
        packed.spin();
        let mut sent = Vec::new();
        for (topic, readers) in [
            ("rt/fy03/bearings", plain_readers),
            ("rt/fy04/bearings", packed_readers),
        ] {
            // Each reader reads as the samples come.
            let collectors: Vec<_> = readers
                .into_iter()
                .map(|r| {
                    tokio::spawn(async move {
                        let mut stream = Box::pin(r.async_stream());
                        let mut read = Vec::new();
                        while let Ok(Some(sample)) =
                            tokio::time::timeout(Duration::from_secs(3), stream.next()).await
                        {
                            read.push(sample.expect("a sample decodes").0);
                        }
                        read
                    })
                })
                .collect();
            let before = dds_peer::udp_datagrams_sent();
            let child = peer(
                DOMAIN,
                &[
                    "publish-acked",
                    topic,
                    &BearingMeasurement::ros_type_name(),
                    &sample,
                    &READERS.to_string(),
                    &SAMPLES.to_string(),
                    PEER_TIMEOUT_S,
                ],
            );
            let out = tokio::task::spawn_blocking(move || child.wait_with_output().unwrap())
                .await
                .unwrap();
            let after = dds_peer::udp_datagrams_sent();
            let stdout = String::from_utf8_lossy(&out.stdout);
            let stderr = String::from_utf8_lossy(&out.stderr);
            eprintln!("--- peer stderr\n{stderr}--- peer stdout\n{stdout}---");
            assert!(
                out.status.success(),
                "the Cyclone writer on {topic} did not see every sample acknowledged by all {READERS} readers: {stdout}"
            );
            // Every reader has every sample, intact.
            for c in collectors {
                let read = c.await.unwrap();
                assert_eq!(read.len(), SAMPLES, "samples read on {topic}");
                assert!(read.iter().all(|m| *m == bearings), "on {topic}");
            }
            sent.push(after - before);
        }
        (sent[0], sent[1])
    });
    println!(
        "{SAMPLES} samples acknowledged by {READERS} readers: {plain_sent} datagrams sent in \
         the namespace with packing off, {packed_sent} with packing"
    );
    // Both runs carry the peer's own discovery and its samples (about 450
    // datagrams); an acknowledgement of a heartbeat is READERS datagrams
    // unpacked, one packed, and Cyclone asks for one every one or two samples
    // (measured: 1,292 against 561).
    let saved = u64::try_from(SAMPLES * (READERS - 1)).unwrap();
    assert!(
        packed_sent + saved / 3 <= plain_sent,
        "{packed_sent} datagrams packed against {plain_sent} unpacked: the acknowledgements were not packed"
    );
}
