//! The PX4 and pose outputs' conversions: ENU to NED on known vectors and
//! round trips, yaw from east counter-clockwise to north clockwise, the
//! heading held while hovering, microsecond timestamps, NaN in the fields not
//! controlled, and the topic names PX4's bridge listens on.

use formation_keeping::nodes::px4::{
    enu_to_ned, is_valid_namespace, ned_to_enu, offboard_heartbeat, pose_setpoint, px4_setpoint,
    px4_topic, timestamp_us, yaw_enu_to_ned, yaw_ned_to_enu, HeadingHold,
    TRAJECTORY_SETPOINT_TOPIC,
};
use formation_keeping::wire::{Header, Point, Time, TrajectorySetpoint, Vector3};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

#[test]
fn enu_to_ned_on_known_vectors() {
    // East is NED y, north is NED x, up is NED -z.
    assert_eq!(enu_to_ned([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]);
    assert_eq!(enu_to_ned([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0]);
    assert_eq!(enu_to_ned([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0]);
    assert_eq!(enu_to_ned([3.0, -4.0, 25.0]), [-4.0, 3.0, -25.0]);
    for v in [[1.5, -2.25, 7.0], [0.0, 0.0, 0.0], [-1e6, 3e-9, -40.0]] {
        assert_eq!(ned_to_enu(enu_to_ned(v)), v);
        assert_eq!(enu_to_ned(ned_to_enu(v)), v);
    }
}

#[test]
fn yaw_from_east_ccw_to_north_cw() {
    for (enu, ned) in [
        (0.0, FRAC_PI_2),              // facing east
        (FRAC_PI_2, 0.0),              // north
        (PI, -FRAC_PI_2),              // west
        (-FRAC_PI_2, PI),              // south: +pi, not -pi
        (FRAC_PI_4, FRAC_PI_4),        // north-east
        (-FRAC_PI_4, 3.0 * FRAC_PI_4), // south-east
    ] {
        let got = yaw_enu_to_ned(enu);
        assert!((got - ned).abs() < 1e-12, "{enu}: {got} != {ned}");
        assert!((yaw_ned_to_enu(ned) - enu).abs() < 1e-12, "{ned} back");
    }
    for yaw in [-3.0, -1.0, 0.1, 2.5, 3.1] {
        let back = yaw_ned_to_enu(yaw_enu_to_ned(yaw));
        assert!((back - yaw).abs() < 1e-12, "{yaw} -> {back}");
        let ned = yaw_enu_to_ned(yaw);
        assert!(ned > -PI && ned <= PI);
    }
    // A velocity's direction survives the frame change: the NED heading of the
    // NED vector is the converted ENU heading.
    let v_enu = [2.0, 1.0, 0.0];
    let v_ned = enu_to_ned(v_enu);
    let heading_ned = v_ned[1].atan2(v_ned[0]);
    assert!((heading_ned - yaw_enu_to_ned(v_enu[1].atan2(v_enu[0]))).abs() < 1e-12);
}

#[test]
fn timestamps_are_microseconds() {
    assert_eq!(timestamp_us(1.5), 1_500_000);
    assert_eq!(timestamp_us(1_700_000_000.123_456), 1_700_000_000_123_456);
    assert_eq!(timestamp_us(-1.0), 0);
    assert_eq!(timestamp_us(f64::NAN), 0);
}

fn setpoint(v: (f64, f64)) -> TrajectorySetpoint {
    TrajectorySetpoint {
        header: Header::new(Time { sec: 3, nanosec: 4 }, "world"),
        uav_id: 3,
        round: 2,
        position: Point::new(10.0, 20.0, 30.0),
        velocity: Vector3::new(v.0, v.1, 0.5),
        acceleration: Vector3::new(0.1, -0.2, 0.0),
        jerk: Vector3::new(0.01, 0.0, -0.02),
        status: 0,
    }
}

#[test]
fn a_px4_setpoint_is_ned_with_nan_where_not_controlled() {
    let sp = setpoint((1.0, 1.0));
    let p = px4_setpoint(&sp, Some(FRAC_PI_4), 42);
    assert_eq!(p.timestamp, 42);
    assert_eq!(p.position, [20.0, 10.0, -30.0]);
    assert_eq!(p.velocity, [1.0, 1.0, -0.5]);
    assert_eq!(p.acceleration, [-0.2, 0.1, -0.0]);
    assert_eq!(p.jerk, [0.0, 0.01, 0.02]);
    assert!((f64::from(p.yaw) - FRAC_PI_4).abs() < 1e-6);
    assert!(p.yawspeed.is_nan(), "yawspeed is not computed");
    let p = px4_setpoint(&sp, None, 42);
    assert!(p.yaw.is_nan(), "no heading yet: yaw not controlled");
    let hb = offboard_heartbeat(7);
    assert_eq!(hb.timestamp, 7);
    assert!(hb.position);
    assert!(
        !(hb.velocity
            || hb.acceleration
            || hb.attitude
            || hb.body_rate
            || hb.thrust_and_torque
            || hb.direct_actuator)
    );
}

#[test]
fn the_heading_follows_the_motion_and_holds_while_hovering() {
    let mut h = HeadingHold::default();
    assert_eq!(h.update([0.0, 0.0, 0.0]), None, "never moved");
    assert_eq!(h.update([0.01, 0.01, 3.0]), None, "climbing is no heading");
    let north = h.update([0.0, 2.0, 0.0]).unwrap();
    assert!((north - FRAC_PI_2).abs() < 1e-12);
    assert_eq!(h.update([0.0, 0.0, 0.0]), Some(north), "held");
    assert_eq!(h.update([f64::NAN, 1.0, 0.0]), Some(north), "held on NaN");
    let west = h.update([-1.0, 0.0, 0.0]).unwrap();
    assert!((west - PI).abs() < 1e-12);

    let sp = setpoint((0.0, 0.0));
    let pose = pose_setpoint(&sp, None);
    assert_eq!(pose.header, sp.header);
    assert_eq!(pose.pose.position, sp.position);
    assert_eq!(pose.pose.orientation.w, 1.0, "identity before any motion");
    let pose = pose_setpoint(&sp, Some(FRAC_PI_2));
    let q = pose.pose.orientation;
    assert!((q.z - FRAC_PI_4.sin()).abs() < 1e-12 && (q.w - FRAC_PI_4.cos()).abs() < 1e-12);
}

#[test]
fn px4_topics_are_relative_unless_a_namespace_is_given() {
    assert_eq!(
        px4_topic("", TRAJECTORY_SETPOINT_TOPIC),
        "fmu/in/trajectory_setpoint"
    );
    assert_eq!(
        px4_topic("/px4_1", TRAJECTORY_SETPOINT_TOPIC),
        "/px4_1/fmu/in/trajectory_setpoint"
    );
    assert_eq!(
        px4_topic("/px4_1/", TRAJECTORY_SETPOINT_TOPIC),
        "/px4_1/fmu/in/trajectory_setpoint"
    );
    // The root: a single PX4's default topics, from a node in `/fy03`.
    assert_eq!(
        px4_topic("/", TRAJECTORY_SETPOINT_TOPIC),
        "/fmu/in/trajectory_setpoint"
    );
    for ok in ["", "/", "/px4_1", "/a/b_2"] {
        assert!(is_valid_namespace(ok), "{ok}");
    }
    for bad in ["px4_1", "//", "/1abc", "/a//b", "/a-b", "/a b"] {
        assert!(!is_valid_namespace(bad), "{bad}");
    }
}

/// Test idea: with PX4 output and a world origin at a UTM northing
/// (1e7 m), the setpoints went to PX4 as float32, whose step there is 1 m:
/// the 50 Hz stream moved in metre jumps, without a word. Such an origin is
/// refused at start; a local one, or the formation frame, is taken.
#[test]
fn px4_output_refuses_a_world_origin_where_float32_loses_centimetres() {
    use formation_keeping::nodes::trajectory_node::{TrajectoryParams, PX4_MAX_ORIGIN_M};
    use formation_keeping::params::{ParamMap, ParamValue};
    let params = |origin_m: [f64; 3], frame: &str, px4: bool| {
        let mut m = ParamMap::new();
        m.insert("uav_id".into(), ParamValue::Integer(3));
        m.insert("frame_id".into(), ParamValue::String(frame.into()));
        m.insert("px4.enabled".into(), ParamValue::Bool(px4));
        m.insert(
            "world.origin_m".into(),
            ParamValue::DoubleArray(origin_m.to_vec()),
        );
        TrajectoryParams::from_params(&m).unwrap()
    };
    let far = [0.0, 1e7, 0.0];
    let e = params(far, "world", true)
        .check_px4_frame(1.7e9)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("world.origin_m") && e.contains("px4.enabled"),
        "{e}"
    );
    assert!(e.contains("step by 1.000 m"), "{e}");
    // Why: setpoints 0.2 m apart there read the same to PX4.
    assert_eq!((1e7f64 + 0.2) as f32, (1e7f64 + 0.4) as f32);
    for ok in [
        params([0.0, PX4_MAX_ORIGIN_M, 30.0], "world", true),
        params(far, "world", false),
        params(far, "formation", true),
    ] {
        assert_eq!(ok.check_px4_frame(1.7e9), Ok(()));
    }
}
