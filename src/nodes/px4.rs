//! The trajectory node's optional outputs for flight stacks, without DDS: PX4
//! offboard setpoints (`px4_msgs/TrajectorySetpoint` and the
//! `OffboardControlMode` heartbeat) and `geometry_msgs/PoseStamped` setpoints.
//!
//! Frames. Our setpoints are ENU (x east, y north, z up, REP 103): the world
//! frame, or the formation frame read as one. PX4's local frame is NED:
//! `x_ned = y_enu`, `y_ned = x_enu`, `z_ned = -z_enu` (the same map takes NED
//! back to ENU), and a yaw measured from east counter-clockwise becomes one
//! from north clockwise: `yaw_ned = pi/2 - yaw_enu`, wrapped to `(-pi, pi]`.
//! The formation frame is planar (`z = 0`): to fly above PX4's origin, publish
//! in the world frame and put the altitude in `world.origin_m[2]`.
//!
//! Heading. Both outputs point the UAV along its horizontal velocity while it
//! moves faster than [`HOVER_SPEED_MPS`], and keep the last such heading while
//! it hovers (turning back to a fixed yaw at every stop would spin the UAV
//! twice per round). Before it has ever moved there is no heading: PX4 gets
//! `yaw = NaN` ("not controlled": PX4 keeps its yaw), the pose the identity.
//!
//! PX4 fields not computed here are NaN, PX4's "not controlled": `yawspeed`.
//! `jerk` is filled (the quintic has one; PX4 only logs it). Timestamps are
//! microseconds of the ROS clock, as px4_ros_com's offboard examples send them
//! (the uXRCE-DDS bridge's time sync maps them onto PX4's clock).

use crate::geometry::wrap_angle_rad;
use crate::nodes::viz::yaw_quaternion;
use crate::wire::px4::{OffboardControlMode, TrajectorySetpoint as Px4Setpoint};
use crate::wire::{Pose, PoseStamped, TrajectorySetpoint};
use std::f64::consts::FRAC_PI_2;

/// Below this horizontal speed, m/s, the UAV hovers and keeps its heading.
pub const HOVER_SPEED_MPS: f64 = 0.05;

/// Rate of the `OffboardControlMode` heartbeat, Hz (PX4 leaves offboard mode
/// below 2 Hz).
pub const HEARTBEAT_RATE_HZ: f64 = 10.0;

/// PX4's input topics, relative to the namespace PX4's bridge uses.
pub const TRAJECTORY_SETPOINT_TOPIC: &str = "fmu/in/trajectory_setpoint";
/// See [`TRAJECTORY_SETPOINT_TOPIC`].
pub const OFFBOARD_CONTROL_MODE_TOPIC: &str = "fmu/in/offboard_control_mode";

/// ENU to NED (and NED to ENU: the map is its own inverse).
pub fn enu_to_ned(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// NED to ENU.
pub fn ned_to_enu(v: [f64; 3]) -> [f64; 3] {
    enu_to_ned(v)
}

/// Yaw from east counter-clockwise to yaw from north clockwise, in `(-pi, pi]`.
pub fn yaw_enu_to_ned(yaw_enu_rad: f64) -> f64 {
    wrap_angle_rad(FRAC_PI_2 - yaw_enu_rad)
}

/// Inverse of [`yaw_enu_to_ned`] (the same formula).
pub fn yaw_ned_to_enu(yaw_ned_rad: f64) -> f64 {
    wrap_angle_rad(FRAC_PI_2 - yaw_ned_rad)
}

/// Microseconds of `t_s` seconds (0 before the epoch or when not finite).
pub fn timestamp_us(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        // Saturating: beyond u64 (year 586 000) is not a time we fly at.
        (t_s * 1e6).round() as u64
    } else {
        0
    }
}

/// The PX4 topic `name` (`fmu/in/...`) in `namespace`: relative (the node's
/// own namespace, e.g. `/fy03/fmu/in/...`) when `namespace` is empty.
pub fn px4_topic(namespace: &str, name: &str) -> String {
    if namespace.is_empty() {
        name.to_owned()
    } else {
        format!("{}/{name}", namespace.trim_end_matches('/'))
    }
}

/// Whether `ns` is an absolute ROS namespace (`/`, `/px4_1`, `/a/b`) or
/// empty. `/`, the root, is where a single PX4's bridge publishes by default
/// (`/fmu/in/...`), which a trajectory node in `/fy03` reaches no other way.
pub fn is_valid_namespace(ns: &str) -> bool {
    if ns.is_empty() || ns == "/" {
        return true;
    }
    let Some(rest) = ns.strip_prefix('/') else {
        return false;
    };
    !rest.is_empty()
        && rest.split('/').all(|token| {
            let mut chars = token.chars();
            matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
                && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

/// The heading of the motion, held while hovering.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadingHold {
    last_rad: Option<f64>,
}

impl HeadingHold {
    /// The ENU yaw for a setpoint moving at `velocity_enu_mps`: its direction
    /// when faster than [`HOVER_SPEED_MPS`], else the last one (none before
    /// the first motion, or with a non-finite velocity).
    pub fn update(&mut self, velocity_enu_mps: [f64; 3]) -> Option<f64> {
        let [vx, vy, _] = velocity_enu_mps;
        let speed = vx.hypot(vy);
        if speed.is_finite() && speed > HOVER_SPEED_MPS {
            self.last_rad = Some(vy.atan2(vx));
        }
        self.last_rad
    }
}

fn f32s(v: [f64; 3]) -> [f32; 3] {
    // f64 to f32: PX4's precision; rounding is intended.
    v.map(|x| x as f32)
}

/// Our setpoint (ENU) as PX4's (NED), with `yaw_enu_rad` (None: NaN, not
/// controlled) and the timestamp `timestamp_us`; `yawspeed` is NaN.
pub fn px4_setpoint(
    sp: &TrajectorySetpoint,
    yaw_enu_rad: Option<f64>,
    timestamp_us: u64,
) -> Px4Setpoint {
    let p = |v: (f64, f64, f64)| f32s(enu_to_ned([v.0, v.1, v.2]));
    Px4Setpoint {
        timestamp: timestamp_us,
        position: p((sp.position.x, sp.position.y, sp.position.z)),
        velocity: p((sp.velocity.x, sp.velocity.y, sp.velocity.z)),
        acceleration: p((sp.acceleration.x, sp.acceleration.y, sp.acceleration.z)),
        jerk: p((sp.jerk.x, sp.jerk.y, sp.jerk.z)),
        yaw: yaw_enu_rad.map_or(f32::NAN, |y| yaw_enu_to_ned(y) as f32),
        yawspeed: f32::NAN,
    }
}

/// The offboard heartbeat: position control. PX4 takes the first true flag as
/// the controller to run; with `position` it runs the position loop and uses
/// the setpoint's finite velocity and acceleration as feed-forward, which is
/// what a quintic's setpoints are. Setting `velocity` too would change nothing
/// but suggest a velocity-only mode.
pub fn offboard_heartbeat(timestamp_us: u64) -> OffboardControlMode {
    OffboardControlMode {
        timestamp: timestamp_us,
        position: true,
        ..OffboardControlMode::default()
    }
}

/// Our setpoint as a pose in its own frame: its position, and the yaw
/// `yaw_enu_rad` (None: identity).
pub fn pose_setpoint(sp: &TrajectorySetpoint, yaw_enu_rad: Option<f64>) -> PoseStamped {
    PoseStamped {
        header: sp.header.clone(),
        pose: Pose {
            position: sp.position,
            orientation: yaw_enu_rad.map_or_else(Default::default, yaw_quaternion),
        },
    }
}
