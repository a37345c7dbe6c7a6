//! Wire types: serde mirrors of the ROS 2 `.msg` definitions we publish and
//! subscribe to, plus a `.msg` parser used to prove that the mirrors match.
//!
//! RustDDS (through `ros2-client`) matches topics by name only and serializes
//! with serde in field declaration order, so every struct here declares its
//! fields in exactly the order, and with exactly the CDR representation, of
//! the corresponding `.msg` file:
//!
//! | ROS type            | Rust type     | CDR                              |
//! |---------------------|---------------|----------------------------------|
//! | `uint8` / `int32`.. | `u8` / `i32`..| aligned to its size              |
//! | `float64`           | `f64`         | aligned to 8                     |
//! | `float32` / `bool`  | `f32` / `bool`| aligned to 4 / 1 byte            |
//! | `string`            | `String`      | `u32` length incl. NUL, bytes, NUL |
//! | `T[]`, `T[<=N]`     | `Vec<T>`      | `u32` element count, elements    |
//! | `T[N]`              | `[T; N]`      | elements only, no length prefix  |
//! | message type        | struct        | fields in order, no extra padding |
//!
//! Nothing else in the crate should touch these types' layout: nodes convert
//! to and from `nalgebra` at this boundary (see the `From`/`TryFrom` impls)
//! and check decoded messages with the `validate` methods.

use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt;
use std::str::FromStr;
use std::time::Duration;

use nalgebra as na;
use serde::{Deserialize, Serialize};

use crate::UavId;

/// ROS package of our own messages.
pub const PACKAGE: &str = "formation_keeping";

/// Default maximum number of entries in `BearingMeasurement.bearings`.
pub const MAX_BEARINGS: usize = 256;
/// Default maximum number of transmitters in a `LeaderAssignment` (and in a
/// `PositionFix`).
pub const MAX_TRANSMITTERS: usize = 256;
/// Default maximum number of plans in a `LeaderAssignment`.
pub const MAX_PLANS: usize = 256;
/// Most UAVs in one `FormationTruth`: every UAV number but `UNKNOWN_ID`
/// (the fake formation's truth names every UAV of the formation, which may be
/// thousands; the numbers must be distinct anyway).
pub const MAX_TRUTH_UAVS: usize = u16::MAX as usize;
/// Slack, rad, allowed beyond `[-pi, pi]` for a bearing.
pub const BEARING_SLACK: f64 = 1e-9;
/// Relative tolerance of the covariance symmetry / PSD checks.
pub const COVARIANCE_TOLERANCE: f64 = 1e-9;

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Everything that can go wrong in this module. Every variant names the
/// offending field (a path such as `bearings[3].bearing`) and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WireError {
    /// A `.msg` line could not be parsed (`line` is 1-based; 0 when a lone
    /// type or value string was parsed).
    #[error("msg line {line} `{text}`: {reason}")]
    Parse {
        line: usize,
        text: String,
        reason: String,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{field} = {value}: not a finite number")]
    NonFinite { field: String, value: f64 },
    /// A value outside its allowed range.
    #[error("{field} = {value}: out of range, expected {expected}")]
    OutOfRange {
        field: String,
        value: String,
        expected: String,
    },
    /// A sequence that must not be empty is empty.
    #[error("{field} = []: must not be empty")]
    Empty { field: String },
    /// A sequence longer than its limit.
    #[error("{field} has {len} entries, more than the maximum {max}")]
    TooLong {
        field: String,
        len: usize,
        max: usize,
    },
    /// Two sequences that must have the same length do not.
    #[error("{field} has {len} entries but {other} has {other_len}")]
    LengthMismatch {
        field: String,
        len: usize,
        other: String,
        other_len: usize,
    },
    /// An id that must be unique appears twice.
    #[error("{field} = {value}: duplicate of {first}")]
    Duplicate {
        field: String,
        value: String,
        first: String,
    },
    /// An entry names its own owner (a receiver listed as its own transmitter).
    #[error("{field} = {value}: refers to {owner} itself")]
    SelfReference {
        field: String,
        value: String,
        owner: String,
    },
    /// An entry names something that is not in the list it must come from.
    #[error("{field} = {value}: not listed in {reference}")]
    UnknownReference {
        field: String,
        value: String,
        reference: String,
    },
    /// Any other inconsistent value.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        field: String,
        value: String,
        reason: String,
    },
    /// A mirror does not match its `.msg` specification.
    #[error("{type_name} {item}: .msg has `{expected}`, mirror has `{found}`")]
    Mismatch {
        type_name: String,
        item: String,
        expected: String,
        found: String,
    },
}

// ---------------------------------------------------------------------------
// The WireType trait
// ---------------------------------------------------------------------------

/// One field of a message as written in its `.msg` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Field {
    /// Field name, e.g. `"transmitter_id"`.
    pub name: &'static str,
    /// Type exactly as written in the `.msg` file: `"uint16"`, `"float64[4]"`,
    /// `"Bearing[]"`, `"std_msgs/Header"`, `"geometry_msgs/Point[]"`, ...
    pub ros_type: &'static str,
}

/// One constant of a message. The value's variant fixes both the ROS type and
/// the Rust type of the associated const it is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    pub name: &'static str,
    pub value: ConstValue,
}

impl Constant {
    /// The constant's ROS type (`"uint8"`, `"uint16"`, ...).
    pub fn ros_type(&self) -> &'static str {
        self.value.ros_type()
    }
}

/// A message type mirrored from a `.msg` file.
pub trait WireType {
    /// ROS package, e.g. `"formation_keeping"` or `"std_msgs"`.
    const PACKAGE: &'static str;
    /// Message name, e.g. `"PositionFix"`.
    const NAME: &'static str;
    /// The fields, in `.msg` (and serde) order.
    fn fields() -> &'static [Field];
    /// The constants, in `.msg` order.
    fn constants() -> &'static [Constant] {
        &[]
    }
    /// The DDS type name ROS 2 uses on the wire, e.g.
    /// `formation_keeping::msg::dds_::PositionFix_`.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
    /// The ROS interface name, e.g. `formation_keeping/msg/PositionFix`.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

macro_rules! impl_wire_type {
    (
        $ty:ty, $pkg:expr, $name:literal,
        fields: [$($f:literal : $t:literal),* $(,)?]
        $(, constants: [$($c:literal = $v:expr),* $(,)?])?
    ) => {
        impl WireType for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            fn fields() -> &'static [Field] {
                const FIELDS: &[Field] = &[$(Field { name: $f, ros_type: $t }),*];
                FIELDS
            }
            $(
                fn constants() -> &'static [Constant] {
                    static CONSTANTS: &[Constant] = &[$(Constant { name: $c, value: $v }),*];
                    CONSTANTS
                }
            )?
        }
    };
}

// ---------------------------------------------------------------------------
// Standard interfaces (ROS 2 Jazzy)
// ---------------------------------------------------------------------------

/// `builtin_interfaces/Time`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
pub struct Time {
    /// Seconds, valid over all `i32` values.
    pub sec: i32,
    /// Nanoseconds in `[0, 1e9)`, added to `sec` (-1.7 s is `{-2, 3e8}`).
    pub nanosec: u32,
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Quaternion`. Its default is the identity (`w = 1`), as in
/// the `.msg` file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Path {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

impl_wire_type!(Time, "builtin_interfaces", "Time",
    fields: ["sec": "int32", "nanosec": "uint32"]);
impl_wire_type!(Header, "std_msgs", "Header",
    fields: ["stamp": "builtin_interfaces/Time", "frame_id": "string"]);
impl_wire_type!(Point, "geometry_msgs", "Point",
    fields: ["x": "float64", "y": "float64", "z": "float64"]);
impl_wire_type!(Vector3, "geometry_msgs", "Vector3",
    fields: ["x": "float64", "y": "float64", "z": "float64"]);
impl_wire_type!(Quaternion, "geometry_msgs", "Quaternion",
    fields: ["x": "float64", "y": "float64", "z": "float64", "w": "float64"]);
impl_wire_type!(Pose, "geometry_msgs", "Pose",
    fields: ["position": "Point", "orientation": "Quaternion"]);
impl_wire_type!(PoseStamped, "geometry_msgs", "PoseStamped",
    fields: ["header": "std_msgs/Header", "pose": "Pose"]);
impl_wire_type!(Path, "nav_msgs", "Path",
    fields: ["header": "std_msgs/Header", "poses": "geometry_msgs/PoseStamped[]"]);

/// `builtin_interfaces/Duration` (named so as not to shadow `std::time::Duration`;
/// serde and DDS see `Duration`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
#[serde(rename = "Duration")]
pub struct RosDuration {
    /// Seconds, valid over all `i32` values.
    pub sec: i32,
    /// Nanoseconds in `[0, 1e9)`.
    pub nanosec: u32,
}

/// `std_msgs/ColorRGBA`: components in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `geometry_msgs/PoseArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

/// `sensor_msgs/CompressedImage` (a field of Jazzy's `Marker`; we send it empty).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker`, in the Jazzy layout (texture, UV coordinates
/// and an embedded mesh file among the older fields, exactly in `.msg` order).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    /// One of the shape constants (`Marker::SPHERE`, ...).
    pub r#type: i32,
    /// `Marker::ADD`, `DELETE` or `DELETEALL`.
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    /// Zero: forever.
    pub lifetime: RosDuration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const MESH_RESOURCE: i32 = 10;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ARROW_STRIP: i32 = 12;
    pub const ADD: i32 = 0;
    pub const MODIFY: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl_wire_type!(RosDuration, "builtin_interfaces", "Duration",
    fields: ["sec": "int32", "nanosec": "uint32"]);
impl_wire_type!(ColorRGBA, "std_msgs", "ColorRGBA",
    fields: ["r": "float32", "g": "float32", "b": "float32", "a": "float32"]);
impl_wire_type!(PoseArray, "geometry_msgs", "PoseArray",
    fields: ["header": "std_msgs/Header", "poses": "Pose[]"]);
impl_wire_type!(CompressedImage, "sensor_msgs", "CompressedImage",
    fields: ["header": "std_msgs/Header", "format": "string", "data": "uint8[]"]);
impl_wire_type!(UVCoordinate, "visualization_msgs", "UVCoordinate",
    fields: ["u": "float32", "v": "float32"]);
impl_wire_type!(MeshFile, "visualization_msgs", "MeshFile",
    fields: ["filename": "string", "data": "uint8[]"]);
impl_wire_type!(Marker, "visualization_msgs", "Marker",
fields: [
    "header": "std_msgs/Header",
    "ns": "string",
    "id": "int32",
    "type": "int32",
    "action": "int32",
    "pose": "geometry_msgs/Pose",
    "scale": "geometry_msgs/Vector3",
    "color": "std_msgs/ColorRGBA",
    "lifetime": "builtin_interfaces/Duration",
    "frame_locked": "bool",
    "points": "geometry_msgs/Point[]",
    "colors": "std_msgs/ColorRGBA[]",
    "texture_resource": "string",
    "texture": "sensor_msgs/CompressedImage",
    "uv_coordinates": "UVCoordinate[]",
    "text": "string",
    "mesh_resource": "string",
    "mesh_file": "MeshFile",
    "mesh_use_embedded_materials": "bool",
],
constants: [
    "ARROW" = ConstValue::Int32(Marker::ARROW),
    "CUBE" = ConstValue::Int32(Marker::CUBE),
    "SPHERE" = ConstValue::Int32(Marker::SPHERE),
    "CYLINDER" = ConstValue::Int32(Marker::CYLINDER),
    "LINE_STRIP" = ConstValue::Int32(Marker::LINE_STRIP),
    "LINE_LIST" = ConstValue::Int32(Marker::LINE_LIST),
    "CUBE_LIST" = ConstValue::Int32(Marker::CUBE_LIST),
    "SPHERE_LIST" = ConstValue::Int32(Marker::SPHERE_LIST),
    "POINTS" = ConstValue::Int32(Marker::POINTS),
    "TEXT_VIEW_FACING" = ConstValue::Int32(Marker::TEXT_VIEW_FACING),
    "MESH_RESOURCE" = ConstValue::Int32(Marker::MESH_RESOURCE),
    "TRIANGLE_LIST" = ConstValue::Int32(Marker::TRIANGLE_LIST),
    "ARROW_STRIP" = ConstValue::Int32(Marker::ARROW_STRIP),
    "ADD" = ConstValue::Int32(Marker::ADD),
    "MODIFY" = ConstValue::Int32(Marker::MODIFY),
    "DELETE" = ConstValue::Int32(Marker::DELETE),
    "DELETEALL" = ConstValue::Int32(Marker::DELETEALL),
]);
impl_wire_type!(MarkerArray, "visualization_msgs", "MarkerArray",
    fields: ["markers": "Marker[]"]);

// ---------------------------------------------------------------------------
// PX4 (px4_msgs, PX4 v1.15 / v1.16: the same fields)
// ---------------------------------------------------------------------------

/// Mirrors of the `px4_msgs` PX4's uXRCE-DDS bridge takes on `/fmu/in/...`
/// (v1.16's `.msg` files; v1.15's have the same fields, without the
/// `MESSAGE_VERSION` constant, which is not on the wire). Their own module:
/// `px4_msgs/TrajectorySetpoint` is not our `TrajectorySetpoint`.
pub mod px4 {
    use super::{ConstValue, Constant, Field, WireType};
    use serde::{Deserialize, Serialize};

    /// ROS package of the PX4 messages.
    pub const PACKAGE: &str = "px4_msgs";

    /// `px4_msgs/TrajectorySetpoint`: NED local frame; NaN means "not controlled".
    #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
    pub struct TrajectorySetpoint {
        /// Microseconds.
        pub timestamp: u64,
        /// m, NED.
        pub position: [f32; 3],
        /// m/s, NED.
        pub velocity: [f32; 3],
        /// m/s^2, NED.
        pub acceleration: [f32; 3],
        /// m/s^3, NED (PX4 logs it only).
        pub jerk: [f32; 3],
        /// rad, from north, clockwise (`-pi..pi`).
        pub yaw: f32,
        /// rad/s about NED z.
        pub yawspeed: f32,
    }

    impl TrajectorySetpoint {
        pub const MESSAGE_VERSION: u32 = 0;
    }

    /// `px4_msgs/OffboardControlMode`: the offboard heartbeat (PX4 wants > 2 Hz).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
    pub struct OffboardControlMode {
        /// Microseconds.
        pub timestamp: u64,
        pub position: bool,
        pub velocity: bool,
        pub acceleration: bool,
        pub attitude: bool,
        pub body_rate: bool,
        pub thrust_and_torque: bool,
        pub direct_actuator: bool,
    }

    impl_wire_type!(TrajectorySetpoint, PACKAGE, "TrajectorySetpoint",
    fields: [
        "timestamp": "uint64",
        "position": "float32[3]",
        "velocity": "float32[3]",
        "acceleration": "float32[3]",
        "jerk": "float32[3]",
        "yaw": "float32",
        "yawspeed": "float32",
    ],
    constants: ["MESSAGE_VERSION" = ConstValue::UInt32(TrajectorySetpoint::MESSAGE_VERSION)]);
    impl_wire_type!(OffboardControlMode, PACKAGE, "OffboardControlMode",
    fields: [
        "timestamp": "uint64",
        "position": "bool",
        "velocity": "bool",
        "acceleration": "bool",
        "attitude": "bool",
        "body_rate": "bool",
        "thrust_and_torque": "bool",
        "direct_actuator": "bool",
    ]);
}

// ---------------------------------------------------------------------------
// Our messages (msg/*.msg)
// ---------------------------------------------------------------------------

/// `formation_keeping/Bearing`: one direction of arrival.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Bearing {
    /// Transmitting UAV (FY00 is 0), or [`Bearing::UNKNOWN_ID`].
    pub transmitter_id: UavId,
    /// Direction of arrival, rad, receiver body frame, counter-clockwise.
    pub bearing: f64,
}

impl Bearing {
    /// `transmitter_id` when the receiver was not told who transmitted.
    pub const UNKNOWN_ID: UavId = 65535;
}

/// `formation_keeping/BearingMeasurement`: the bearings of one receiver in
/// one round.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BearingMeasurement {
    pub header: Header,
    pub receiver_id: UavId,
    pub round: u32,
    pub bearings: Vec<Bearing>,
    /// 1-sigma bearing noise, rad.
    pub bearing_stddev: f64,
}

/// `formation_keeping/ListenPlan`: whom one receiver listens to.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct ListenPlan {
    pub receiver_id: UavId,
    /// The centre UAV first.
    pub transmitter_ids: Vec<UavId>,
}

/// `formation_keeping/LeaderAssignment`: one round of the transformed
/// leader-follower program.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LeaderAssignment {
    pub header: Header,
    pub round: u32,
    pub cluster_id: u16,
    /// The centre UAV first, then ring UAVs.
    pub transmitter_ids: Vec<UavId>,
    /// Same order as `transmitter_ids`, formation frame, m.
    pub transmitter_positions: Vec<Point>,
    pub plans: Vec<ListenPlan>,
    pub distance_weight: f64,
    pub angle_weight: f64,
    pub objective: f64,
    /// Row-major 2x2 covariance of each transmitter's believed position, m^2, four
    /// values per transmitter (empty: not known).
    pub transmitter_covariances: Vec<f64>,
    /// The targets the leader heard from the cluster's members since its
    /// previous assignment, in arrival order: each a move flown after the
    /// bearings of its (earlier) round. Pooled followers learn the other
    /// members' moves from here.
    pub member_targets: Vec<EndpointTarget>,
}

/// `formation_keeping/PositionFix`: a bearing-only position fix.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PositionFix {
    pub header: Header,
    pub uav_id: UavId,
    pub round: u32,
    /// One of the `STATUS_*` constants.
    pub status: u8,
    /// Formation frame, m (z = 0).
    pub position: Point,
    /// Rad; NaN when only unsigned angles were used.
    pub heading: f64,
    /// Row-major 2x2 position covariance, m^2 (CDR: 4 doubles, no length).
    pub covariance: [f64; 4],
    pub residual_rms: f64,
    pub gdop: f64,
    pub transmitter_ids: Vec<UavId>,
    pub message: String,
}

impl PositionFix {
    pub const STATUS_OK: u8 = 0;
    pub const STATUS_INSUFFICIENT: u8 = 1;
    pub const STATUS_DEGENERATE: u8 = 2;
    pub const STATUS_NOT_CONVERGED: u8 = 3;
    pub const STATUS_INVALID_INPUT: u8 = 4;
    pub const STATUS_AMBIGUOUS: u8 = 5;
}

/// `formation_keeping/EndpointTarget`: the Monte Carlo endpoint target.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EndpointTarget {
    pub header: Header,
    pub uav_id: UavId,
    pub round: u32,
    pub start: Point,
    pub target: Point,
    pub arrival_time: Time,
    pub expected_cost: f64,
    pub constraint_probability: f64,
    pub samples: u32,
}

/// `formation_keeping/TrajectorySetpoint`: one minimum-jerk setpoint.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajectorySetpoint {
    pub header: Header,
    pub uav_id: UavId,
    pub round: u32,
    pub position: Point,
    pub velocity: Vector3,
    pub acceleration: Vector3,
    pub jerk: Vector3,
    pub status: u8,
}

impl TrajectorySetpoint {
    /// The plan arrives at the predefined time.
    pub const STATUS_ON_TIME: u8 = 0;
    /// The plan was stretched in time to stay within the limits.
    pub const STATUS_STRETCHED: u8 = 1;
    /// Stopping: another UAV's plan came within the minimum separation of the
    /// plan this UAV was flying, and this UAV gave way.
    pub const STATUS_SEPARATION_HOLD: u8 = 2;
    /// Flying a plan that comes within the minimum separation of another UAV's
    /// (`safety.policy: report`, or the other UAV gives way).
    pub const STATUS_SEPARATION_CONFLICT: u8 = 3;
}

/// `formation_keeping/FormationTruth`: the fake formation's ground truth.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FormationTruth {
    pub header: Header,
    pub round: u32,
    pub uav_ids: Vec<UavId>,
    pub true_positions: Vec<Point>,
    pub max_radial_error: f64,
    pub max_angular_error: f64,
    pub rms_position_error: f64,
    pub max_position_error: f64,
}

impl_wire_type!(Bearing, PACKAGE, "Bearing",
    fields: ["transmitter_id": "uint16", "bearing": "float64"],
    constants: ["UNKNOWN_ID" = ConstValue::UInt16(Bearing::UNKNOWN_ID)]);
impl_wire_type!(BearingMeasurement, PACKAGE, "BearingMeasurement",
fields: [
    "header": "std_msgs/Header",
    "receiver_id": "uint16",
    "round": "uint32",
    "bearings": "Bearing[]",
    "bearing_stddev": "float64",
]);
impl_wire_type!(ListenPlan, PACKAGE, "ListenPlan",
    fields: ["receiver_id": "uint16", "transmitter_ids": "uint16[]"]);
impl_wire_type!(LeaderAssignment, PACKAGE, "LeaderAssignment",
fields: [
    "header": "std_msgs/Header",
    "round": "uint32",
    "cluster_id": "uint16",
    "transmitter_ids": "uint16[]",
    "transmitter_positions": "geometry_msgs/Point[]",
    "plans": "ListenPlan[]",
    "distance_weight": "float64",
    "angle_weight": "float64",
    "objective": "float64",
    "transmitter_covariances": "float64[]",
    "member_targets": "EndpointTarget[]",
]);
impl_wire_type!(PositionFix, PACKAGE, "PositionFix",
fields: [
    "header": "std_msgs/Header",
    "uav_id": "uint16",
    "round": "uint32",
    "status": "uint8",
    "position": "geometry_msgs/Point",
    "heading": "float64",
    "covariance": "float64[4]",
    "residual_rms": "float64",
    "gdop": "float64",
    "transmitter_ids": "uint16[]",
    "message": "string",
],
constants: [
    "STATUS_OK" = ConstValue::UInt8(PositionFix::STATUS_OK),
    "STATUS_INSUFFICIENT" = ConstValue::UInt8(PositionFix::STATUS_INSUFFICIENT),
    "STATUS_DEGENERATE" = ConstValue::UInt8(PositionFix::STATUS_DEGENERATE),
    "STATUS_NOT_CONVERGED" = ConstValue::UInt8(PositionFix::STATUS_NOT_CONVERGED),
    "STATUS_INVALID_INPUT" = ConstValue::UInt8(PositionFix::STATUS_INVALID_INPUT),
    "STATUS_AMBIGUOUS" = ConstValue::UInt8(PositionFix::STATUS_AMBIGUOUS),
]);
impl_wire_type!(EndpointTarget, PACKAGE, "EndpointTarget",
fields: [
    "header": "std_msgs/Header",
    "uav_id": "uint16",
    "round": "uint32",
    "start": "geometry_msgs/Point",
    "target": "geometry_msgs/Point",
    "arrival_time": "builtin_interfaces/Time",
    "expected_cost": "float64",
    "constraint_probability": "float64",
    "samples": "uint32",
]);
impl_wire_type!(TrajectorySetpoint, PACKAGE, "TrajectorySetpoint",
fields: [
    "header": "std_msgs/Header",
    "uav_id": "uint16",
    "round": "uint32",
    "position": "geometry_msgs/Point",
    "velocity": "geometry_msgs/Vector3",
    "acceleration": "geometry_msgs/Vector3",
    "jerk": "geometry_msgs/Vector3",
    "status": "uint8",
],
constants: [
    "STATUS_ON_TIME" = ConstValue::UInt8(TrajectorySetpoint::STATUS_ON_TIME),
    "STATUS_STRETCHED" = ConstValue::UInt8(TrajectorySetpoint::STATUS_STRETCHED),
    "STATUS_SEPARATION_HOLD" = ConstValue::UInt8(TrajectorySetpoint::STATUS_SEPARATION_HOLD),
    "STATUS_SEPARATION_CONFLICT" = ConstValue::UInt8(TrajectorySetpoint::STATUS_SEPARATION_CONFLICT),
]);
impl_wire_type!(FormationTruth, PACKAGE, "FormationTruth",
fields: [
    "header": "std_msgs/Header",
    "round": "uint32",
    "uav_ids": "uint16[]",
    "true_positions": "geometry_msgs/Point[]",
    "max_radial_error": "float64",
    "max_angular_error": "float64",
    "rms_position_error": "float64",
    "max_position_error": "float64",
]);

/// The `PositionFix.status` values: the solver's own status type, whose
/// discriminants are the wire codes.
pub use crate::fix::FixStatus;

impl FixStatus {
    /// Every status, in code order.
    pub const ALL: [FixStatus; 6] = [
        FixStatus::Ok,
        FixStatus::Insufficient,
        FixStatus::Degenerate,
        FixStatus::NotConverged,
        FixStatus::InvalidInput,
        FixStatus::Ambiguous,
    ];

    /// The wire code (`PositionFix::STATUS_*`).
    pub const fn code(self) -> u8 {
        match self {
            FixStatus::Ok => PositionFix::STATUS_OK,
            FixStatus::Insufficient => PositionFix::STATUS_INSUFFICIENT,
            FixStatus::Degenerate => PositionFix::STATUS_DEGENERATE,
            FixStatus::NotConverged => PositionFix::STATUS_NOT_CONVERGED,
            FixStatus::InvalidInput => PositionFix::STATUS_INVALID_INPUT,
            FixStatus::Ambiguous => PositionFix::STATUS_AMBIGUOUS,
        }
    }

    /// The status with wire code `code`, if any.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.code() == code)
    }
}

impl From<FixStatus> for u8 {
    fn from(status: FixStatus) -> u8 {
        status.code()
    }
}

impl TryFrom<u8> for FixStatus {
    type Error = WireError;
    fn try_from(code: u8) -> Result<Self, WireError> {
        Self::from_code(code).ok_or_else(|| WireError::OutOfRange {
            field: "status".to_owned(),
            value: code.to_string(),
            expected: "one of the STATUS_* constants (0..=5)".to_owned(),
        })
    }
}

// ---------------------------------------------------------------------------
// Conversions (the only place nalgebra meets the wire)
// ---------------------------------------------------------------------------

impl Point {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
}

impl Vector3 {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
}

/// `z = 0`.
impl From<na::Vector2<f64>> for Point {
    fn from(v: na::Vector2<f64>) -> Self {
        Self::new(v.x, v.y, 0.0)
    }
}

/// Fails on non-finite `x` or `y`; `z` is ignored (the formation is planar).
impl TryFrom<Point> for na::Vector2<f64> {
    type Error = WireError;
    fn try_from(p: Point) -> Result<Self, WireError> {
        check_finite(p.x, || "x".to_owned())?;
        check_finite(p.y, || "y".to_owned())?;
        Ok(na::Vector2::new(p.x, p.y))
    }
}

/// `z = 0`.
impl From<na::Vector2<f64>> for Vector3 {
    fn from(v: na::Vector2<f64>) -> Self {
        Self::new(v.x, v.y, 0.0)
    }
}

/// Fails on non-finite `x` or `y`; `z` is ignored.
impl TryFrom<Vector3> for na::Vector2<f64> {
    type Error = WireError;
    fn try_from(v: Vector3) -> Result<Self, WireError> {
        check_finite(v.x, || "x".to_owned())?;
        check_finite(v.y, || "y".to_owned())?;
        Ok(na::Vector2::new(v.x, v.y))
    }
}

/// Row-major `[m00, m01, m10, m11]` of a 2x2 matrix (the `PositionFix.covariance` layout).
pub fn matrix2_to_row_major(m: &na::Matrix2<f64>) -> [f64; 4] {
    [m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]]
}

/// Inverse of [`matrix2_to_row_major`].
pub fn row_major_to_matrix2(c: &[f64; 4]) -> na::Matrix2<f64> {
    na::Matrix2::new(c[0], c[1], c[2], c[3])
}

impl PositionFix {
    /// The covariance as a matrix.
    pub fn covariance_matrix(&self) -> na::Matrix2<f64> {
        row_major_to_matrix2(&self.covariance)
    }

    /// Store `m` row-major into `covariance`.
    pub fn set_covariance_matrix(&mut self, m: &na::Matrix2<f64>) {
        self.covariance = matrix2_to_row_major(m);
    }

    /// The status as an enum (fails on an unknown code).
    pub fn fix_status(&self) -> Result<FixStatus, WireError> {
        FixStatus::try_from(self.status)
    }

    /// `true` when `status == STATUS_OK`.
    pub fn is_ok(&self) -> bool {
        self.status == Self::STATUS_OK
    }
}

impl Time {
    /// Nanoseconds per second.
    pub const NANOS_PER_SEC: u32 = 1_000_000_000;

    /// A validated time (`nanosec < 1e9`).
    pub fn new(sec: i32, nanosec: u32) -> Result<Self, WireError> {
        let t = Self { sec, nanosec };
        t.validate()?;
        Ok(t)
    }

    /// From seconds: finite, `floor` within `i32`, nanoseconds rounded to
    /// the nearest (carrying into `sec` when they round to 1e9).
    pub fn from_secs_f64(secs: f64) -> Result<Self, WireError> {
        check_finite(secs, || "time".to_owned())?;
        let mut whole = secs.floor();
        let mut nanos = ((secs - whole) * 1e9).round();
        if nanos >= 1e9 {
            whole += 1.0;
            nanos = 0.0;
        }
        if whole < f64::from(i32::MIN) || whole > f64::from(i32::MAX) {
            return Err(WireError::OutOfRange {
                field: "time".to_owned(),
                value: secs.to_string(),
                expected: format!("seconds in [{}, {}]", i32::MIN, i32::MAX),
            });
        }
        // Both casts are exact: `whole` is an integer within i32 and
        // `nanos` an integer in [0, 1e9).
        Ok(Self {
            sec: whole as i32,
            nanosec: nanos as u32,
        })
    }

    /// Seconds as `f64` (`sec + nanosec * 1e-9`).
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Total nanoseconds (`sec * 1e9 + nanosec`).
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * i64::from(Self::NANOS_PER_SEC) + i64::from(self.nanosec)
    }

    /// Rejects `nanosec >= 1e9` (field `nanosec`).
    pub fn validate(&self) -> Result<(), WireError> {
        self.validate_at("")
    }

    fn validate_at(&self, prefix: &str) -> Result<(), WireError> {
        if self.nanosec >= Self::NANOS_PER_SEC {
            return Err(WireError::OutOfRange {
                field: join(prefix, "nanosec"),
                value: self.nanosec.to_string(),
                expected: "[0, 1000000000)".to_owned(),
            });
        }
        Ok(())
    }
}

/// A duration since the Unix epoch; fails beyond `i32::MAX` seconds (2038).
impl TryFrom<Duration> for Time {
    type Error = WireError;
    fn try_from(d: Duration) -> Result<Self, WireError> {
        let sec = i32::try_from(d.as_secs()).map_err(|_| WireError::OutOfRange {
            field: "sec".to_owned(),
            value: d.as_secs().to_string(),
            expected: format!("<= {}", i32::MAX),
        })?;
        Ok(Self {
            sec,
            nanosec: d.subsec_nanos(),
        })
    }
}

/// The duration since the Unix epoch; fails on negative or invalid times.
impl TryFrom<Time> for Duration {
    type Error = WireError;
    fn try_from(t: Time) -> Result<Self, WireError> {
        t.validate()?;
        let sec = u64::try_from(t.sec).map_err(|_| WireError::OutOfRange {
            field: "sec".to_owned(),
            value: t.sec.to_string(),
            expected: ">= 0".to_owned(),
        })?;
        Ok(Duration::new(sec, t.nanosec))
    }
}

/// See [`Time::from_secs_f64`].
impl TryFrom<f64> for Time {
    type Error = WireError;
    fn try_from(secs: f64) -> Result<Self, WireError> {
        Self::from_secs_f64(secs)
    }
}

impl Header {
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self {
            stamp,
            frame_id: frame_id.into(),
        }
    }

    /// Rejects an invalid stamp (field `stamp.nanosec`).
    pub fn validate(&self) -> Result<(), WireError> {
        self.validate_at("")
    }

    fn validate_at(&self, prefix: &str) -> Result<(), WireError> {
        self.stamp.validate_at(&join(prefix, "stamp"))
    }
}

// ---------------------------------------------------------------------------
// Decode validation
// ---------------------------------------------------------------------------

/// Size limits applied by the `validate_with` methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Limits {
    /// Maximum `BearingMeasurement.bearings` length.
    pub max_bearings: usize,
    /// Maximum transmitter list length (assignment, plans, fixes).
    pub max_transmitters: usize,
    /// Maximum `LeaderAssignment.plans` length.
    pub max_plans: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_bearings: MAX_BEARINGS,
            max_transmitters: MAX_TRANSMITTERS,
            max_plans: MAX_PLANS,
        }
    }
}

fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_owned()
    } else {
        format!("{prefix}.{name}")
    }
}

fn check_finite(value: f64, field: impl FnOnce() -> String) -> Result<(), WireError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(WireError::NonFinite {
            field: field(),
            value,
        })
    }
}

fn check_non_negative(value: f64, field: &str) -> Result<(), WireError> {
    check_finite(value, || field.to_owned())?;
    if value < 0.0 {
        return Err(WireError::OutOfRange {
            field: field.to_owned(),
            value: value.to_string(),
            expected: ">= 0".to_owned(),
        });
    }
    Ok(())
}

fn check_point(p: &Point, field: &str) -> Result<(), WireError> {
    check_finite(p.x, || format!("{field}.x"))?;
    check_finite(p.y, || format!("{field}.y"))?;
    check_finite(p.z, || format!("{field}.z"))
}

fn check_vector3(v: &Vector3, field: &str) -> Result<(), WireError> {
    check_finite(v.x, || format!("{field}.x"))?;
    check_finite(v.y, || format!("{field}.y"))?;
    check_finite(v.z, || format!("{field}.z"))
}

fn check_max_len(len: usize, max: usize, field: &str) -> Result<(), WireError> {
    if len > max {
        return Err(WireError::TooLong {
            field: field.to_owned(),
            len,
            max,
        });
    }
    Ok(())
}

fn check_uav_id(id: UavId, field: impl FnOnce() -> String) -> Result<(), WireError> {
    if id == Bearing::UNKNOWN_ID {
        return Err(WireError::Invalid {
            field: field(),
            value: id.to_string(),
            reason: "UNKNOWN_ID is not a UAV number".to_owned(),
        });
    }
    Ok(())
}

/// Rejects a repeated id in `ids`; `UNKNOWN_ID` may repeat when `allow_unknown`.
fn check_unique(
    ids: impl IntoIterator<Item = UavId>,
    allow_unknown: bool,
    field: impl Fn(usize) -> String,
) -> Result<(), WireError> {
    let mut seen: HashMap<UavId, usize> = HashMap::new();
    for (i, id) in ids.into_iter().enumerate() {
        if allow_unknown && id == Bearing::UNKNOWN_ID {
            continue;
        }
        if let Some(&first) = seen.get(&id) {
            return Err(WireError::Duplicate {
                field: field(i),
                value: id.to_string(),
                first: field(first),
            });
        }
        seen.insert(id, i);
    }
    Ok(())
}

fn check_covariance(c: &[f64; 4], field: &str) -> Result<(), WireError> {
    for (i, v) in c.iter().enumerate() {
        check_finite(*v, || format!("{field}[{i}]"))?;
    }
    let scale = c.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return Ok(());
    }
    let n = c.map(|v| v / scale);
    let invalid = |reason: &str| WireError::Invalid {
        field: field.to_owned(),
        value: format!("{c:?}"),
        reason: reason.to_owned(),
    };
    if (n[1] - n[2]).abs() > COVARIANCE_TOLERANCE {
        return Err(invalid("not symmetric"));
    }
    let off = 0.5 * (n[1] + n[2]);
    if n[0] < -COVARIANCE_TOLERANCE
        || n[3] < -COVARIANCE_TOLERANCE
        || n[0] * n[3] - off * off < -COVARIANCE_TOLERANCE
    {
        return Err(invalid("not positive semi-definite"));
    }
    Ok(())
}

impl BearingMeasurement {
    /// [`Self::validate_with`] the default [`Limits`].
    pub fn validate(&self) -> Result<(), WireError> {
        self.validate_with(&Limits::default())
    }

    /// Rejects: an invalid header stamp; `receiver_id == UNKNOWN_ID`;
    /// NaN/inf or negative `bearing_stddev`; an empty bearing list or one
    /// longer than `limits.max_bearings`; NaN/inf bearings or bearings
    /// outside `[-pi, pi]` (plus [`BEARING_SLACK`]); the receiver listed as
    /// a transmitter; a transmitter id listed twice (`UNKNOWN_ID` may repeat).
    pub fn validate_with(&self, limits: &Limits) -> Result<(), WireError> {
        self.header.validate_at("header")?;
        check_uav_id(self.receiver_id, || "receiver_id".to_owned())?;
        check_non_negative(self.bearing_stddev, "bearing_stddev")?;
        if self.bearings.is_empty() {
            return Err(WireError::Empty {
                field: "bearings".to_owned(),
            });
        }
        check_max_len(self.bearings.len(), limits.max_bearings, "bearings")?;
        let limit = std::f64::consts::PI + BEARING_SLACK;
        for (i, b) in self.bearings.iter().enumerate() {
            check_finite(b.bearing, || format!("bearings[{i}].bearing"))?;
            if b.bearing.abs() > limit {
                return Err(WireError::OutOfRange {
                    field: format!("bearings[{i}].bearing"),
                    value: b.bearing.to_string(),
                    expected: "[-pi, pi]".to_owned(),
                });
            }
            if b.transmitter_id == self.receiver_id {
                return Err(WireError::SelfReference {
                    field: format!("bearings[{i}].transmitter_id"),
                    value: b.transmitter_id.to_string(),
                    owner: "receiver_id".to_owned(),
                });
            }
        }
        check_unique(self.bearings.iter().map(|b| b.transmitter_id), true, |i| {
            format!("bearings[{i}].transmitter_id")
        })
    }
}

impl LeaderAssignment {
    /// [`Self::validate_with`] the default [`Limits`].
    pub fn validate(&self) -> Result<(), WireError> {
        self.validate_with(&Limits::default())
    }

    /// Rejects: an invalid header stamp; an empty `transmitter_ids` or one
    /// longer than `limits.max_transmitters`; more plans than
    /// `limits.max_plans`; `transmitter_positions` not the same length as
    /// `transmitter_ids`; `UNKNOWN_ID` or duplicated transmitter ids;
    /// non-finite positions, weights or objective; negative weights; and
    /// for each plan: `UNKNOWN_ID` or duplicated receivers, a receiver that
    /// is a transmitter of the round, an empty or too long transmitter list,
    /// a plan listing its own receiver, a transmitter not in
    /// `transmitter_ids`, a transmitter listed twice, and a first
    /// transmitter other than the centre UAV `transmitter_ids[0]`; more
    /// member targets than `limits.max_plans`, an invalid one (as
    /// [`EndpointTarget::validate`]), one of this round or later, and two of
    /// one UAV and round.
    pub fn validate_with(&self, limits: &Limits) -> Result<(), WireError> {
        self.header.validate_at("header")?;
        let Some(&centre) = self.transmitter_ids.first() else {
            return Err(WireError::Empty {
                field: "transmitter_ids".to_owned(),
            });
        };
        check_max_len(
            self.transmitter_ids.len(),
            limits.max_transmitters,
            "transmitter_ids",
        )?;
        check_max_len(self.plans.len(), limits.max_plans, "plans")?;
        if self.transmitter_positions.len() != self.transmitter_ids.len() {
            return Err(WireError::LengthMismatch {
                field: "transmitter_positions".to_owned(),
                len: self.transmitter_positions.len(),
                other: "transmitter_ids".to_owned(),
                other_len: self.transmitter_ids.len(),
            });
        }
        for (i, id) in self.transmitter_ids.iter().enumerate() {
            check_uav_id(*id, || format!("transmitter_ids[{i}]"))?;
        }
        check_unique(self.transmitter_ids.iter().copied(), false, |i| {
            format!("transmitter_ids[{i}]")
        })?;
        for (i, p) in self.transmitter_positions.iter().enumerate() {
            check_point(p, &format!("transmitter_positions[{i}]"))?;
        }
        check_non_negative(self.distance_weight, "distance_weight")?;
        check_non_negative(self.angle_weight, "angle_weight")?;
        check_finite(self.objective, || "objective".to_owned())?;
        if !self.transmitter_covariances.is_empty() {
            if self.transmitter_covariances.len() != 4 * self.transmitter_ids.len() {
                return Err(WireError::LengthMismatch {
                    field: "transmitter_covariances".to_owned(),
                    len: self.transmitter_covariances.len(),
                    other: "4 x transmitter_ids".to_owned(),
                    other_len: 4 * self.transmitter_ids.len(),
                });
            }
            for (i, c) in self.transmitter_covariances.chunks(4).enumerate() {
                let field = format!("transmitter_covariances[{}..{}]", 4 * i, 4 * i + 4);
                for v in c {
                    check_finite(*v, || field.clone())?;
                }
                // Scaled first, as a fix's covariance is: the determinant of
                // large finite entries overflowed to inf - inf = NaN, which
                // no comparison refused.
                if let [c0, c1, c2, c3] = *c {
                    check_covariance(&[c0, c1, c2, c3], &field)?;
                }
            }
        }

        let transmitter_index: HashMap<UavId, usize> = self
            .transmitter_ids
            .iter()
            .enumerate()
            .map(|(i, id)| (*id, i))
            .collect();
        for (p, plan) in self.plans.iter().enumerate() {
            check_uav_id(plan.receiver_id, || format!("plans[{p}].receiver_id"))?;
            if let Some(&t) = transmitter_index.get(&plan.receiver_id) {
                return Err(WireError::Invalid {
                    field: format!("plans[{p}].receiver_id"),
                    value: plan.receiver_id.to_string(),
                    reason: format!("is a transmitter of this round (transmitter_ids[{t}])"),
                });
            }
            let Some(&first) = plan.transmitter_ids.first() else {
                return Err(WireError::Empty {
                    field: format!("plans[{p}].transmitter_ids"),
                });
            };
            check_max_len(
                plan.transmitter_ids.len(),
                limits.max_transmitters,
                &format!("plans[{p}].transmitter_ids"),
            )?;
            for (k, id) in plan.transmitter_ids.iter().enumerate() {
                if *id == plan.receiver_id {
                    return Err(WireError::SelfReference {
                        field: format!("plans[{p}].transmitter_ids[{k}]"),
                        value: id.to_string(),
                        owner: format!("plans[{p}].receiver_id"),
                    });
                }
                if !transmitter_index.contains_key(id) {
                    return Err(WireError::UnknownReference {
                        field: format!("plans[{p}].transmitter_ids[{k}]"),
                        value: id.to_string(),
                        reference: "transmitter_ids".to_owned(),
                    });
                }
            }
            check_unique(plan.transmitter_ids.iter().copied(), false, |k| {
                format!("plans[{p}].transmitter_ids[{k}]")
            })?;
            if first != centre {
                return Err(WireError::Invalid {
                    field: format!("plans[{p}].transmitter_ids[0]"),
                    value: first.to_string(),
                    reason: format!("must be the centre UAV transmitter_ids[0] = {centre}"),
                });
            }
        }
        check_unique(self.plans.iter().map(|p| p.receiver_id), false, |p| {
            format!("plans[{p}].receiver_id")
        })?;
        check_max_len(
            self.member_targets.len(),
            limits.max_plans,
            "member_targets",
        )?;
        for (i, t) in self.member_targets.iter().enumerate() {
            let field = format!("member_targets[{i}]");
            t.validate_at(&field)?;
            if t.round >= self.round {
                return Err(WireError::Invalid {
                    field: format!("{field}.round"),
                    value: t.round.to_string(),
                    reason: format!(
                        "a relayed target answers an earlier round than this one ({})",
                        self.round
                    ),
                });
            }
        }
        let mut seen: HashMap<(UavId, u32), usize> = HashMap::new();
        for (i, t) in self.member_targets.iter().enumerate() {
            if let Some(first) = seen.insert((t.uav_id, t.round), i) {
                return Err(WireError::Duplicate {
                    field: format!("member_targets[{i}]"),
                    value: format!("FY{:02} round {}", t.uav_id, t.round),
                    first: format!("member_targets[{first}]"),
                });
            }
        }
        Ok(())
    }
}

impl PositionFix {
    /// [`Self::validate_with`] the default [`Limits`].
    pub fn validate(&self) -> Result<(), WireError> {
        self.validate_with(&Limits::default())
    }

    /// Always rejects: an invalid header stamp; `uav_id == UNKNOWN_ID`; an
    /// unknown `status`; more than `limits.max_transmitters` transmitters, a
    /// transmitter listed twice (`UNKNOWN_ID` may repeat) or the UAV itself;
    /// an infinite heading. When `status == STATUS_OK` also rejects:
    /// non-finite position, residual or gdop; negative residual or gdop; a
    /// non-finite, asymmetric or not positive semi-definite covariance.
    /// `heading` may be NaN (only unsigned angles used).
    pub fn validate_with(&self, limits: &Limits) -> Result<(), WireError> {
        self.header.validate_at("header")?;
        check_uav_id(self.uav_id, || "uav_id".to_owned())?;
        let status = self.fix_status()?;
        check_max_len(
            self.transmitter_ids.len(),
            limits.max_transmitters,
            "transmitter_ids",
        )?;
        for (i, id) in self.transmitter_ids.iter().enumerate() {
            if *id == self.uav_id {
                return Err(WireError::SelfReference {
                    field: format!("transmitter_ids[{i}]"),
                    value: id.to_string(),
                    owner: "uav_id".to_owned(),
                });
            }
        }
        check_unique(self.transmitter_ids.iter().copied(), true, |i| {
            format!("transmitter_ids[{i}]")
        })?;
        if self.heading.is_infinite() {
            return Err(WireError::NonFinite {
                field: "heading".to_owned(),
                value: self.heading,
            });
        }
        if status == FixStatus::Ok {
            check_point(&self.position, "position")?;
            check_covariance(&self.covariance, "covariance")?;
            check_non_negative(self.residual_rms, "residual_rms")?;
            check_non_negative(self.gdop, "gdop")?;
        }
        Ok(())
    }
}

impl EndpointTarget {
    /// Rejects: an invalid header stamp or `arrival_time` (`nanosec >= 1e9`);
    /// `uav_id == UNKNOWN_ID`; non-finite `start` / `target`; a non-finite
    /// or negative `expected_cost`; a `constraint_probability` that is
    /// non-finite or outside `[0, 1]`; `samples == 0`.
    pub fn validate(&self) -> Result<(), WireError> {
        self.validate_at("")
    }

    /// [`Self::validate`], naming fields under `prefix` (a relayed target).
    fn validate_at(&self, prefix: &str) -> Result<(), WireError> {
        self.header.validate_at(&join(prefix, "header"))?;
        check_uav_id(self.uav_id, || join(prefix, "uav_id"))?;
        check_point(&self.start, &join(prefix, "start"))?;
        check_point(&self.target, &join(prefix, "target"))?;
        self.arrival_time
            .validate_at(&join(prefix, "arrival_time"))?;
        check_non_negative(self.expected_cost, &join(prefix, "expected_cost"))?;
        check_finite(self.constraint_probability, || {
            join(prefix, "constraint_probability")
        })?;
        if !(0.0..=1.0).contains(&self.constraint_probability) {
            return Err(WireError::OutOfRange {
                field: join(prefix, "constraint_probability"),
                value: self.constraint_probability.to_string(),
                expected: "[0, 1]".to_owned(),
            });
        }
        if self.samples == 0 {
            return Err(WireError::OutOfRange {
                field: join(prefix, "samples"),
                value: "0".to_owned(),
                expected: ">= 1".to_owned(),
            });
        }
        Ok(())
    }
}

impl TrajectorySetpoint {
    /// Rejects an invalid header stamp, `uav_id == UNKNOWN_ID`, any
    /// non-finite component and a status none of the `STATUS_` constants.
    pub fn validate(&self) -> Result<(), WireError> {
        self.header.validate_at("header")?;
        check_uav_id(self.uav_id, || "uav_id".to_owned())?;
        check_point(&self.position, "position")?;
        check_vector3(&self.velocity, "velocity")?;
        check_vector3(&self.acceleration, "acceleration")?;
        check_vector3(&self.jerk, "jerk")?;
        if self.status > Self::STATUS_SEPARATION_CONFLICT {
            return Err(WireError::OutOfRange {
                field: "status".to_owned(),
                value: self.status.to_string(),
                expected: "STATUS_ON_TIME (0), STATUS_STRETCHED (1), STATUS_SEPARATION_HOLD (2) \
                           or STATUS_SEPARATION_CONFLICT (3)"
                    .to_owned(),
            });
        }
        Ok(())
    }
}

impl FormationTruth {
    /// Rejects an invalid stamp, more than [`MAX_TRUTH_UAVS`] UAVs, an unknown or
    /// repeated UAV number, `true_positions` not as long as `uav_ids`, and
    /// non-finite or negative errors.
    pub fn validate(&self) -> Result<(), WireError> {
        self.header.validate_at("header")?;
        check_max_len(self.uav_ids.len(), MAX_TRUTH_UAVS, "uav_ids")?;
        for (i, id) in self.uav_ids.iter().enumerate() {
            check_uav_id(*id, || format!("uav_ids[{i}]"))?;
        }
        check_unique(self.uav_ids.iter().copied(), false, |i| {
            format!("uav_ids[{i}]")
        })?;
        if self.true_positions.len() != self.uav_ids.len() {
            return Err(WireError::LengthMismatch {
                field: "true_positions".to_owned(),
                len: self.true_positions.len(),
                other: "uav_ids".to_owned(),
                other_len: self.uav_ids.len(),
            });
        }
        for (i, p) in self.true_positions.iter().enumerate() {
            check_point(p, &format!("true_positions[{i}]"))?;
        }
        check_non_negative(self.max_radial_error, "max_radial_error")?;
        check_non_negative(self.max_angular_error, "max_angular_error")?;
        check_non_negative(self.rms_position_error, "rms_position_error")?;
        check_non_negative(self.max_position_error, "max_position_error")
    }
}

// ---------------------------------------------------------------------------
// .msg parser
// ---------------------------------------------------------------------------

/// A ROS primitive type (strings are separate, see [`BaseType`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Primitive {
    Bool,
    Byte,
    Char,
    Float32,
    Float64,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
}

impl Primitive {
    /// Every primitive.
    pub const ALL: [Primitive; 13] = [
        Primitive::Bool,
        Primitive::Byte,
        Primitive::Char,
        Primitive::Float32,
        Primitive::Float64,
        Primitive::Int8,
        Primitive::UInt8,
        Primitive::Int16,
        Primitive::UInt16,
        Primitive::Int32,
        Primitive::UInt32,
        Primitive::Int64,
        Primitive::UInt64,
    ];

    /// The `.msg` spelling.
    pub const fn name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte => "byte",
            Primitive::Char => "char",
            Primitive::Float32 => "float32",
            Primitive::Float64 => "float64",
            Primitive::Int8 => "int8",
            Primitive::UInt8 => "uint8",
            Primitive::Int16 => "int16",
            Primitive::UInt16 => "uint16",
            Primitive::Int32 => "int32",
            Primitive::UInt32 => "uint32",
            Primitive::Int64 => "int64",
            Primitive::UInt64 => "uint64",
        }
    }

    /// The primitive spelled `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Inclusive integer range, `None` for bool and floats.
    fn int_range(self) -> Option<(i128, i128)> {
        Some(match self {
            Primitive::Byte | Primitive::Char | Primitive::UInt8 => (0, 255),
            Primitive::Int8 => (-128, 127),
            Primitive::Int16 => (i16::MIN.into(), i16::MAX.into()),
            Primitive::UInt16 => (0, u16::MAX.into()),
            Primitive::Int32 => (i32::MIN.into(), i32::MAX.into()),
            Primitive::UInt32 => (0, u32::MAX.into()),
            Primitive::Int64 => (i64::MIN.into(), i64::MAX.into()),
            Primitive::UInt64 => (0, u64::MAX.into()),
            Primitive::Bool | Primitive::Float32 | Primitive::Float64 => return None,
        })
    }
}

/// The element type of a field.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum BaseType {
    Primitive(Primitive),
    /// `string` or `string<=N`.
    String {
        bound: Option<usize>,
    },
    /// `wstring` or `wstring<=N`.
    WString {
        bound: Option<usize>,
    },
    /// `pkg/Name`, or `Name` (`package: None`) meaning the same package.
    Message {
        package: Option<String>,
        name: String,
    },
}

/// Whether and how a field is an array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ArrayKind {
    /// Not an array.
    Single,
    /// `T[N]`: fixed size, CDR without length prefix.
    Fixed(usize),
    /// `T[]`.
    Unbounded,
    /// `T[<=N]`.
    Bounded(usize),
}

/// A parsed `.msg` type such as `geometry_msgs/Point[]` or `string<=8[<=3]`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct MsgType {
    pub base: BaseType,
    pub array: ArrayKind,
}

impl MsgType {
    /// `true` for primitives and strings (ROS "primitive types").
    pub fn is_primitive(&self) -> bool {
        !matches!(self.base, BaseType::Message { .. })
    }

    /// For a message type, `(package, name)` with an unqualified type
    /// resolved to `context_package`; `None` for primitives and strings.
    pub fn resolve<'a>(&'a self, context_package: &'a str) -> Option<(&'a str, &'a str)> {
        match &self.base {
            BaseType::Message { package, name } => {
                Some((package.as_deref().unwrap_or(context_package), name))
            }
            _ => None,
        }
    }
}

impl fmt::Display for BaseType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BaseType::Primitive(p) => f.write_str(p.name()),
            BaseType::String { bound: None } => f.write_str("string"),
            BaseType::String { bound: Some(n) } => write!(f, "string<={n}"),
            BaseType::WString { bound: None } => f.write_str("wstring"),
            BaseType::WString { bound: Some(n) } => write!(f, "wstring<={n}"),
            BaseType::Message {
                package: Some(p),
                name,
            } => write!(f, "{p}/{name}"),
            BaseType::Message {
                package: None,
                name,
            } => f.write_str(name),
        }
    }
}

impl fmt::Display for MsgType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.base)?;
        match self.array {
            ArrayKind::Single => Ok(()),
            ArrayKind::Fixed(n) => write!(f, "[{n}]"),
            ArrayKind::Unbounded => f.write_str("[]"),
            ArrayKind::Bounded(n) => write!(f, "[<={n}]"),
        }
    }
}

impl FromStr for MsgType {
    type Err = WireError;
    fn from_str(text: &str) -> Result<Self, WireError> {
        parse_type(text).map_err(|reason| WireError::Parse {
            line: 0,
            text: text.to_owned(),
            reason,
        })
    }
}

/// A constant's value, typed by its ROS type.
#[derive(Debug, Clone, PartialEq)]
pub enum ConstValue {
    Bool(bool),
    Byte(u8),
    Char(u8),
    Float32(f32),
    Float64(f64),
    Int8(i8),
    UInt8(u8),
    Int16(i16),
    UInt16(u16),
    Int32(i32),
    UInt32(u32),
    Int64(i64),
    UInt64(u64),
    String(Cow<'static, str>),
    WString(Cow<'static, str>),
}

impl ConstValue {
    /// The ROS type of the value.
    pub fn ros_type(&self) -> &'static str {
        match self {
            ConstValue::Bool(_) => "bool",
            ConstValue::Byte(_) => "byte",
            ConstValue::Char(_) => "char",
            ConstValue::Float32(_) => "float32",
            ConstValue::Float64(_) => "float64",
            ConstValue::Int8(_) => "int8",
            ConstValue::UInt8(_) => "uint8",
            ConstValue::Int16(_) => "int16",
            ConstValue::UInt16(_) => "uint16",
            ConstValue::Int32(_) => "int32",
            ConstValue::UInt32(_) => "uint32",
            ConstValue::Int64(_) => "int64",
            ConstValue::UInt64(_) => "uint64",
            ConstValue::String(_) => "string",
            ConstValue::WString(_) => "wstring",
        }
    }

    /// Parse `text` as a value of the non-array primitive or string type
    /// `ros_type`, with the rules of ROS 2's `rosidl_adapter`.
    pub fn parse(ros_type: &str, text: &str) -> Result<Self, WireError> {
        let err = |reason: String| WireError::Parse {
            line: 0,
            text: format!("{ros_type} {text}"),
            reason,
        };
        let ty = parse_type(ros_type).map_err(err)?;
        if ty.array != ArrayKind::Single {
            return Err(err("an array is not a scalar type".to_owned()));
        }
        parse_scalar(&ty.base, text).map_err(err)
    }
}

/// A default value of a field.
#[derive(Debug, Clone, PartialEq)]
pub enum DefaultValue {
    Scalar(ConstValue),
    Array(Vec<ConstValue>),
}

/// A field of a parsed `.msg` file.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct MsgField {
    pub name: String,
    /// The type exactly as written.
    pub ros_type: String,
    /// The parsed type.
    pub ty: MsgType,
    /// The default value text, if any.
    pub default: Option<String>,
}

impl MsgField {
    /// The parsed default value, if any.
    pub fn default_value(&self) -> Result<Option<DefaultValue>, WireError> {
        match &self.default {
            None => Ok(None),
            Some(text) => {
                parse_default(&self.ty, text)
                    .map(Some)
                    .map_err(|reason| WireError::Parse {
                        line: 0,
                        text: format!("{} {} {}", self.ros_type, self.name, text),
                        reason,
                    })
            }
        }
    }
}

/// A constant of a parsed `.msg` file.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct MsgConstant {
    pub name: String,
    /// The type as written (a primitive or `string` / `wstring`).
    pub ros_type: String,
    /// The value text as written (trimmed).
    pub value: String,
}

impl MsgConstant {
    /// The value parsed according to `ros_type`.
    pub fn typed_value(&self) -> Result<ConstValue, WireError> {
        ConstValue::parse(&self.ros_type, &self.value)
    }
}

/// A parsed `.msg` file: fields and constants, each in file order.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct MsgSpec {
    pub fields: Vec<MsgField>,
    pub constants: Vec<MsgConstant>,
}

fn is_valid_field_name(name: &str) -> bool {
    // ^(?!.*__)(?!.*_$)[a-z][a-z0-9_]*$ (also the package name pattern)
    let mut chars = name.chars();
    matches!(chars.next(), Some('a'..='z'))
        && chars.all(|c| matches!(c, 'a'..='z' | '0'..='9' | '_'))
        && !name.contains("__")
        && !name.ends_with('_')
}

fn is_valid_message_name(name: &str) -> bool {
    // ^[A-Z][A-Za-z0-9]*$
    let mut chars = name.chars();
    matches!(chars.next(), Some('A'..='Z')) && chars.all(|c| c.is_ascii_alphanumeric())
}

fn is_valid_constant_name(name: &str) -> bool {
    // ^[A-Z]([A-Z0-9_]?[A-Z0-9]+)*$
    let mut chars = name.chars();
    matches!(chars.next(), Some('A'..='Z'))
        && chars.all(|c| matches!(c, 'A'..='Z' | '0'..='9' | '_'))
        && !name.contains("__")
        && !name.ends_with('_')
}

fn parse_positive(text: &str, what: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n > 0 && text.bytes().all(|b| b.is_ascii_digit()) => Ok(n),
        _ => Err(format!("{what} `{text}` must be an integer > 0")),
    }
}

fn parse_base_type(text: &str) -> Result<BaseType, String> {
    if let Some(p) = Primitive::from_name(text) {
        return Ok(BaseType::Primitive(p));
    }
    match text {
        "string" => return Ok(BaseType::String { bound: None }),
        "wstring" => return Ok(BaseType::WString { bound: None }),
        "time" | "duration" => {
            return Err(format!(
                "ROS 1 type `{text}` is not supported, use builtin_interfaces/{}",
                if text == "time" { "Time" } else { "Duration" }
            ))
        }
        _ => {}
    }
    if let Some(bound) = text.strip_prefix("string<=") {
        let bound = Some(parse_positive(bound, "string bound")?);
        return Ok(BaseType::String { bound });
    }
    if let Some(bound) = text.strip_prefix("wstring<=") {
        let bound = Some(parse_positive(bound, "wstring bound")?);
        return Ok(BaseType::WString { bound });
    }
    let parts: Vec<&str> = text.split('/').collect();
    let (package, name) = match parts.as_slice() {
        [name] => (None, *name),
        [package, name] => (Some(*package), *name),
        _ => {
            return Err(format!(
                "invalid type `{text}`: expected `pkg/Type` or `Type`"
            ))
        }
    };
    if let Some(package) = package {
        if !is_valid_package_name(package) {
            return Err(format!("invalid package name `{package}`"));
        }
    }
    if !is_valid_message_name(name) {
        return Err(format!("invalid type `{text}`"));
    }
    Ok(BaseType::Message {
        package: package.map(str::to_owned),
        name: name.to_owned(),
    })
}

fn is_valid_package_name(name: &str) -> bool {
    is_valid_field_name(name)
}

fn parse_type(text: &str) -> Result<MsgType, String> {
    if text.is_empty() {
        return Err("empty type".to_owned());
    }
    let (base_text, array) = match text.strip_suffix(']') {
        None => (text, ArrayKind::Single),
        Some(inner) => {
            let open = inner
                .rfind('[')
                .ok_or_else(|| format!("type `{text}` ends with `]` but has no `[`"))?;
            let size = &inner[open + 1..];
            let array = if size.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(bound) = size.strip_prefix("<=") {
                ArrayKind::Bounded(parse_positive(bound, "array bound")?)
            } else {
                ArrayKind::Fixed(parse_positive(size, "array size")?)
            };
            (&inner[..open], array)
        }
    };
    Ok(MsgType {
        base: parse_base_type(base_text)?,
        array,
    })
}

fn parse_int(text: &str) -> Option<i128> {
    let t = text.trim();
    let (negative, digits) = match t.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, t.strip_prefix('+').unwrap_or(t)),
    };
    let lower = digits.to_ascii_lowercase();
    let (radix, body) = if let Some(b) = lower.strip_prefix("0x") {
        (16, b)
    } else if let Some(b) = lower.strip_prefix("0o") {
        (8, b)
    } else if let Some(b) = lower.strip_prefix("0b") {
        (2, b)
    } else {
        (10, lower.as_str())
    };
    if body.is_empty() || !body.chars().all(|c| c.is_digit(radix)) {
        return None;
    }
    let value = i128::from_str_radix(body, radix).ok()?;
    Some(if negative { -value } else { value })
}

fn parse_string_value(text: &str, bound: Option<usize>) -> Result<String, String> {
    let mut value = text.to_owned();
    for quote in ['"', '\''] {
        if text.starts_with(quote) && text.ends_with(quote) {
            let inner = if text.len() >= 2 {
                &text[1..text.len() - 1]
            } else {
                ""
            };
            let mut prev = None;
            for c in inner.chars() {
                if c == quote && prev != Some('\\') {
                    return Err(format!("string `{text}`: inner quotes not escaped"));
                }
                prev = Some(c);
            }
            value = inner.replace(&format!("\\{quote}"), &quote.to_string());
            break;
        }
    }
    if let Some(bound) = bound {
        let len = value.chars().count();
        if len > bound {
            return Err(format!(
                "string `{value}` has {len} characters, more than the bound {bound}"
            ));
        }
    }
    Ok(value)
}

fn parse_scalar(base: &BaseType, text: &str) -> Result<ConstValue, String> {
    let p = match base {
        BaseType::Primitive(p) => *p,
        BaseType::String { bound } => {
            return parse_string_value(text, *bound).map(|s| ConstValue::String(Cow::Owned(s)))
        }
        BaseType::WString { bound } => {
            return parse_string_value(text, *bound).map(|s| ConstValue::WString(Cow::Owned(s)))
        }
        BaseType::Message { .. } => {
            return Err(format!("`{base}` is not a primitive type"));
        }
    };
    let bad = |expected: String| format!("value `{text}` is not {expected}");
    match p {
        Primitive::Bool => match text.to_ascii_lowercase().as_str() {
            "true" | "1" => Ok(ConstValue::Bool(true)),
            "false" | "0" => Ok(ConstValue::Bool(false)),
            _ => Err(bad("true / 1 / false / 0".to_owned())),
        },
        Primitive::Float32 => text
            .trim()
            .parse::<f32>()
            .map(ConstValue::Float32)
            .map_err(|_| bad("a float32".to_owned())),
        Primitive::Float64 => text
            .trim()
            .parse::<f64>()
            .map(ConstValue::Float64)
            .map_err(|_| bad("a float64".to_owned())),
        _ => {
            let (lo, hi) = p.int_range().ok_or_else(|| bad(p.name().to_owned()))?;
            let expected = || bad(format!("an integer in [{lo}, {hi}]"));
            let v = parse_int(text)
                .filter(|v| (lo..=hi).contains(v))
                .ok_or_else(expected)?;
            let conv = |_| expected();
            Ok(match p {
                Primitive::Byte => ConstValue::Byte(u8::try_from(v).map_err(conv)?),
                Primitive::Char => ConstValue::Char(u8::try_from(v).map_err(conv)?),
                Primitive::UInt8 => ConstValue::UInt8(u8::try_from(v).map_err(conv)?),
                Primitive::Int8 => ConstValue::Int8(i8::try_from(v).map_err(conv)?),
                Primitive::Int16 => ConstValue::Int16(i16::try_from(v).map_err(conv)?),
                Primitive::UInt16 => ConstValue::UInt16(u16::try_from(v).map_err(conv)?),
                Primitive::Int32 => ConstValue::Int32(i32::try_from(v).map_err(conv)?),
                Primitive::UInt32 => ConstValue::UInt32(u32::try_from(v).map_err(conv)?),
                Primitive::Int64 => ConstValue::Int64(i64::try_from(v).map_err(conv)?),
                _ => ConstValue::UInt64(u64::try_from(v).map_err(conv)?),
            })
        }
    }
}

/// Split the inside of a string array default, honouring quotes.
fn split_string_elements(inner: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut rest = inner.trim_start();
    while !rest.is_empty() {
        if rest.starts_with(',') {
            return Err(format!("unexpected `,` in `[{inner}]`"));
        }
        let quote = rest.chars().next().filter(|c| *c == '"' || *c == '\'');
        let element;
        if let Some(q) = quote {
            let mut end = None;
            let mut prev = None;
            for (i, c) in rest.char_indices().skip(1) {
                if c == q && prev != Some('\\') {
                    end = Some(i);
                    break;
                }
                prev = Some(c);
            }
            let end = end.ok_or_else(|| format!("unterminated quote in `[{inner}]`"))?;
            element = rest[..=end].to_owned();
            rest = rest[end + 1..].trim_start();
            if !rest.is_empty() {
                rest = rest
                    .strip_prefix(',')
                    .ok_or_else(|| format!("expected `,` after {element} in `[{inner}]`"))?
                    .trim_start();
            }
        } else {
            match rest.split_once(',') {
                Some((e, r)) => {
                    element = e.trim_end().to_owned();
                    rest = r.trim_start();
                }
                None => {
                    element = rest.trim_end().to_owned();
                    rest = "";
                }
            }
        }
        out.push(element);
    }
    Ok(out)
}

fn parse_default(ty: &MsgType, text: &str) -> Result<DefaultValue, String> {
    if !ty.is_primitive() {
        return Err(format!(
            "default values are only allowed for primitive types, not `{ty}`"
        ));
    }
    if ty.array == ArrayKind::Single {
        return parse_scalar(&ty.base, text).map(DefaultValue::Scalar);
    }
    let inner = text
        .strip_prefix('[')
        .and_then(|t| t.strip_suffix(']'))
        .ok_or_else(|| format!("array default `{text}` must start with `[` and end with `]`"))?;
    let elements: Vec<String> = match ty.base {
        BaseType::String { .. } | BaseType::WString { .. } => split_string_elements(inner)?,
        _ if inner.trim().is_empty() => Vec::new(),
        _ => inner.split(',').map(|e| e.trim().to_owned()).collect(),
    };
    match ty.array {
        ArrayKind::Fixed(n) if elements.len() != n => {
            return Err(format!(
                "array default has {} elements, `{ty}` needs exactly {n}",
                elements.len()
            ))
        }
        ArrayKind::Bounded(n) if elements.len() > n => {
            return Err(format!(
                "array default has {} elements, `{ty}` allows at most {n}",
                elements.len()
            ))
        }
        _ => {}
    }
    elements
        .iter()
        .map(|e| parse_scalar(&ty.base, e))
        .collect::<Result<Vec<_>, _>>()
        .map(DefaultValue::Array)
}

/// Parse a ROS 2 `.msg` file with the rules of `rosidl_adapter`:
///
/// * tabs count as spaces; a `#` starts a comment (everywhere, also inside
///   quotes, as in ROS); blank and comment-only lines are skipped; a
///   definition must not be indented;
/// * `TYPE NAME=VALUE` is a constant (TYPE a primitive or `string` /
///   `wstring`, NAME upper case, VALUE validated against TYPE and kept as
///   text);
/// * `TYPE NAME [DEFAULT]` is a field (NAME lower snake case, DEFAULT only
///   for primitive types, validated);
/// * TYPE is a primitive, `string`, `string<=N`, `wstring`, `wstring<=N`,
///   `pkg/Type` or `Type` (same package), optionally followed by `[]`,
///   `[N]` or `[<=N]` (`N > 0`);
/// * field names and constant names must each be unique.
pub fn parse_msg(text: &str) -> Result<MsgSpec, WireError> {
    let mut spec = MsgSpec::default();
    for (index, raw) in text.lines().enumerate() {
        let err = |reason: String| WireError::Parse {
            line: index + 1,
            text: raw.to_owned(),
            reason,
        };
        let replaced = raw.replace('\t', " ");
        let mut line = replaced.trim_end();
        if let Some(hash) = line.find('#') {
            line = line[..hash].trim_end();
        }
        if line.trim_start().is_empty() {
            continue;
        }
        if line.starts_with(' ') {
            return Err(err("a definition must not be indented".to_owned()));
        }
        let (type_text, rest) = match line.split_once(' ') {
            Some((t, r)) => (t, r.trim_start()),
            None => (line, ""),
        };
        if rest.is_empty() {
            return Err(err(format!("type `{type_text}` is not followed by a name")));
        }
        if let Some((name, value)) = rest.split_once('=') {
            let name = name.trim_end();
            let value = value.trim_start();
            let ty = parse_type(type_text).map_err(err)?;
            if !ty.is_primitive() || ty.array != ArrayKind::Single {
                return Err(err(format!(
                    "constant type `{type_text}` must be a primitive type or string"
                )));
            }
            if matches!(
                ty.base,
                BaseType::String { bound: Some(_) } | BaseType::WString { bound: Some(_) }
            ) {
                return Err(err(format!(
                    "constant type `{type_text}` must not be bounded"
                )));
            }
            if !is_valid_constant_name(name) {
                return Err(err(format!("invalid constant name `{name}`")));
            }
            if spec.constants.iter().any(|c| c.name == name) {
                return Err(err(format!("duplicate constant `{name}`")));
            }
            parse_scalar(&ty.base, value).map_err(err)?;
            spec.constants.push(MsgConstant {
                name: name.to_owned(),
                ros_type: type_text.to_owned(),
                value: value.to_owned(),
            });
        } else {
            let (name, default) = match rest.split_once(' ') {
                Some((n, d)) => (n, Some(d.trim_start()).filter(|d| !d.is_empty())),
                None => (rest, None),
            };
            let ty = parse_type(type_text).map_err(err)?;
            if !is_valid_field_name(name) {
                return Err(err(format!("invalid field name `{name}`")));
            }
            if spec.fields.iter().any(|f| f.name == name) {
                return Err(err(format!("duplicate field `{name}`")));
            }
            if let Some(default) = default {
                parse_default(&ty, default).map_err(err)?;
            }
            spec.fields.push(MsgField {
                name: name.to_owned(),
                ros_type: type_text.to_owned(),
                ty,
                default: default.map(str::to_owned),
            });
        }
    }
    Ok(spec)
}

/// Check that `T`'s [`WireType::fields`] and [`WireType::constants`] match
/// `spec` exactly: same names and type texts in the same order, same
/// constant names, types and values. Returns the first difference.
pub fn check_mirror<T: WireType>(spec: &MsgSpec) -> Result<(), WireError> {
    let type_name = format!("{}/{}", T::PACKAGE, T::NAME);
    let mismatch = |item: String, expected: String, found: String| WireError::Mismatch {
        type_name: type_name.clone(),
        item,
        expected,
        found,
    };
    let none = || "<none>".to_owned();
    let fields = T::fields();
    for i in 0..spec.fields.len().max(fields.len()) {
        let expected = spec
            .fields
            .get(i)
            .map(|f| (f.name.as_str(), f.ros_type.as_str()));
        let found = fields.get(i).map(|f| (f.name, f.ros_type));
        if expected != found {
            let show = |f: Option<(&str, &str)>| f.map_or_else(none, |(n, t)| format!("{t} {n}"));
            return Err(mismatch(format!("field {i}"), show(expected), show(found)));
        }
    }
    let constants = T::constants();
    for i in 0..spec.constants.len().max(constants.len()) {
        let item = format!("constant {i}");
        let show_c = |c: &Constant| format!("{} {}={:?}", c.ros_type(), c.name, c.value);
        match (spec.constants.get(i), constants.get(i)) {
            (None, None) => {}
            (Some(e), None) => {
                return Err(mismatch(
                    item,
                    format!("{} {}={}", e.ros_type, e.name, e.value),
                    none(),
                ))
            }
            (None, Some(c)) => return Err(mismatch(item, none(), show_c(c))),
            (Some(e), Some(c)) => {
                let value = e.typed_value()?;
                if e.name != c.name || e.ros_type != c.ros_type() || value != c.value {
                    return Err(mismatch(
                        item,
                        format!("{} {}={}", e.ros_type, e.name, e.value),
                        show_c(c),
                    ));
                }
            }
        }
    }
    Ok(())
}
