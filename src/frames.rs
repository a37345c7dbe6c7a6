//! Frames of the published points.
//!
//! - `formation`: the frame of the slots (FY00 at the origin, FY01 on the +x
//!   axis), as the UAVs' navigation believes it (see `launch_notes.md`). Every
//!   topic uses it by default.
//! - `world`: the formation frame carried by the formation's travel. The
//!   formation frame's origin is at `world.origin_m` at `world.epoch_s` (seconds
//!   on the ROS clock) and moves at the constant `world.velocity_mps`; its x axis
//!   is turned `world.yaw_deg` counter-clockwise from the world's x axis (ENU,
//!   z up, as REP 103). A world setpoint's velocity includes the travel.
//!
//! `trajectory_node` publishes setpoints and paths in the frame its `frame_id`
//! names; the fake formation reads the same `world.*` parameters to take world
//! setpoints back into the formation frame.

use crate::config::{ConfigError, ParamReader};
use nalgebra::{Rotation3, Vector3};

/// Frame names a node can publish in.
pub const FRAMES: &[&str] = &["formation", "world"];

/// The `world.*` parameter names.
pub const WORLD_PARAMETERS: &[&str] = &[
    "world.origin_m",
    "world.yaw_deg",
    "world.velocity_mps",
    "world.epoch_s",
];

/// Where the formation frame is in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldFrame {
    /// Formation origin in the world at `epoch_s`, metres.
    pub origin_m: [f64; 3],
    /// Formation x axis from the world x axis, counter-clockwise, radians.
    pub yaw_rad: f64,
    /// Travel of the formation, metres per second.
    pub velocity_mps: [f64; 3],
    /// When the origin is at `origin_m`, seconds.
    pub epoch_s: f64,
}

impl Default for WorldFrame {
    fn default() -> Self {
        Self {
            origin_m: [0.0; 3],
            yaw_rad: 0.0,
            velocity_mps: [0.0; 3],
            epoch_s: 0.0,
        }
    }
}

/// The farthest `world.origin_m` may be from the world frame's origin on an
/// axis, m: Earth-centred coordinates (6.4e6 m) and UTM northings (1e7 m)
/// fit, and a position there keeps 1.5e-8 m of f64's precision.
pub const MAX_ORIGIN_M: f64 = 1e8;

fn triple(r: &mut ParamReader<'_>, name: &str) -> Result<[f64; 3], ConfigError> {
    let v = r.double_array(name)?;
    match v.as_slice() {
        [] => Ok([0.0; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(ConfigError::OutOfRange {
            name: name.to_owned(),
            value: format!("{v:?}"),
            allowed: "three numbers [x, y, z]".into(),
        }),
    }
}

impl WorldFrame {
    /// Reads the `world.*` parameters (all optional; the identity by default).
    pub fn from_params(r: &mut ParamReader<'_>) -> Result<Self, ConfigError> {
        let origin_m = triple(r, "world.origin_m")?;
        // Past this, a formation-frame position added to it and taken off
        // again loses metres (1e300 + x - 1e300 = 0): every setpoint would
        // collapse onto the origin.
        if let Some(v) = origin_m.iter().find(|v| v.abs() > MAX_ORIGIN_M) {
            return Err(ConfigError::OutOfRange {
                name: "world.origin_m".into(),
                value: format!("{v:?}"),
                allowed: format!("[-{MAX_ORIGIN_M:e}, {MAX_ORIGIN_M:e}] m per axis"),
            });
        }
        let yaw_rad = r.double("world.yaw_deg", 0.0, -360.0, 360.0)?.to_radians();
        let velocity_mps = triple(r, "world.velocity_mps")?;
        if let Some(v) = velocity_mps.iter().find(|v| v.abs() > 1000.0) {
            return Err(ConfigError::OutOfRange {
                name: "world.velocity_mps".into(),
                value: v.to_string(),
                allowed: "[-1000, 1000] per axis".into(),
            });
        }
        let epoch_s = r.double("world.epoch_s", 0.0, 0.0, 1.0e11)?;
        if velocity_mps.iter().any(|&v| v != 0.0) && epoch_s == 0.0 {
            return Err(ConfigError::OutOfRange {
                name: "world.epoch_s".into(),
                value: "0".into(),
                allowed: "a time on the ROS clock (s): a travelling formation needs \
                          the time its origin is at world.origin_m"
                    .into(),
            });
        }
        Ok(Self {
            origin_m,
            yaw_rad,
            velocity_mps,
            epoch_s,
        })
    }

    fn rotation(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_rad)
    }

    /// Refuses a travelling frame whose origin is, at `now_s`, farther than
    /// [`MAX_ORIGIN_M`] on an axis (an epoch long ago: 1000 m/s since 1970
    /// is 1.7e12 m), where positions added to it and taken off lose metres.
    pub fn check_at(&self, now_s: f64) -> Result<(), ConfigError> {
        let o = self.origin_at(now_s);
        match o.iter().find(|v| v.is_nan() || v.abs() > MAX_ORIGIN_M) {
            None => Ok(()),
            Some(v) => Err(ConfigError::OutOfRange {
                name: "world.epoch_s".into(),
                value: self.epoch_s.to_string(),
                allowed: format!(
                    "a time at which world.origin_m held: with world.velocity_mps the \
                     origin is now {v:e} m on an axis, beyond {MAX_ORIGIN_M:e} m"
                ),
            }),
        }
    }

    fn origin_at(&self, t_s: f64) -> Vector3<f64> {
        Vector3::from(self.origin_m) + Vector3::from(self.velocity_mps) * (t_s - self.epoch_s)
    }

    /// A formation-frame position at time `t_s` in the world.
    pub fn position_to_world(&self, t_s: f64, p: [f64; 3]) -> [f64; 3] {
        (self.origin_at(t_s) + self.rotation() * Vector3::from(p)).into()
    }

    /// A world position at time `t_s` in the formation frame.
    pub fn position_to_formation(&self, t_s: f64, p: [f64; 3]) -> [f64; 3] {
        (self.rotation().inverse() * (Vector3::from(p) - self.origin_at(t_s))).into()
    }

    /// A formation-frame velocity in the world (the travel added).
    pub fn velocity_to_world(&self, v: [f64; 3]) -> [f64; 3] {
        (Vector3::from(self.velocity_mps) + self.rotation() * Vector3::from(v)).into()
    }

    /// A formation-frame acceleration or jerk in the world (the travel is
    /// constant, so only the rotation applies).
    pub fn derivative_to_world(&self, a: [f64; 3]) -> [f64; 3] {
        (self.rotation() * Vector3::from(a)).into()
    }
}
