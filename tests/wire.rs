//! The checker: proves that the serde mirrors in `formation_keeping::wire`
//! match the `.msg` files field by field (names, order, types, defaults,
//! constants), that they produce the CDR layout ROS 2 expects, and that the
//! decode validators reject what they must.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::fmt;
use std::fs;
use std::path::PathBuf;
use std::time::Duration;

use byteorder::LittleEndian;
use formation_keeping::wire::*;
use nalgebra::{Matrix2, Vector2};
use serde::de::{DeserializeOwned, IgnoredAny, MapAccess, Visitor};
use serde::ser::{self, Impossible, Serialize};
use serde::{Deserialize, Deserializer};

// ---------------------------------------------------------------------------
// Reference definitions
// ---------------------------------------------------------------------------

fn msg_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("msg")
}

/// The standard interfaces we mirror, verbatim from ROS 2 Jazzy
/// (ros2/rcl_interfaces and ros2/common_interfaces, branch `jazzy`), and the
/// two PX4 messages, verbatim from PX4/px4_msgs branch `release/1.16` (v1.15's
/// have the same fields, without the `MESSAGE_VERSION` constant).
const STD_MSGS: &[(&str, &str, &str)] = &[
    (
        "builtin_interfaces",
        "Time",
        "# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
",
    ),
    (
        "std_msgs",
        "Header",
        "# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
",
    ),
    (
        "geometry_msgs",
        "Point",
        "# This contains the position of a point in free space
float64 x
float64 y
float64 z
",
    ),
    (
        "geometry_msgs",
        "Vector3",
        "# This represents a vector in free space.

# This is semantically different than a point.
# A vector is always anchored at the origin.
# When a transform is applied to a vector, only the rotational component is applied.

float64 x
float64 y
float64 z
",
    ),
    (
        "geometry_msgs",
        "Quaternion",
        "# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
",
    ),
    (
        "geometry_msgs",
        "Pose",
        "# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
",
    ),
    (
        "geometry_msgs",
        "PoseStamped",
        "# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
",
    ),
    (
        "nav_msgs",
        "Path",
        "# An array of poses that represents a Path for a robot to follow.

# Indicates the frame_id of the path.
std_msgs/Header header

# Array of poses to follow.
geometry_msgs/PoseStamped[] poses
",
    ),
    (
        "builtin_interfaces",
        "Duration",
        "# Duration defines a period between two time points.
# Messages of this datatype are of ROS Time following this design:
# https://design.ros2.org/articles/clock_and_time.html

# Seconds component, range is valid over any possible int32 value.
int32 sec

# Nanoseconds component in the range of [0, 1e9).
uint32 nanosec
",
    ),
    (
        "std_msgs",
        "ColorRGBA",
        "float32 r
float32 g
float32 b
float32 a
",
    ),
    (
        "geometry_msgs",
        "PoseArray",
        "# An array of poses with a header for global reference.

std_msgs/Header header

Pose[] poses
",
    ),
    (
        "sensor_msgs",
        "CompressedImage",
        "# This message contains a compressed image.

std_msgs/Header header # Header timestamp should be acquisition time of image
                             # Header frame_id should be optical frame of camera
                             # origin of frame should be optical center of cameara
                             # +x should point to the right in the image
                             # +y should point down in the image
                             # +z should point into to plane of the image

string format                # Specifies the format of the data
                             # Acceptable values differ by the image transport used:
                             # - compressed_image_transport:
                             #     ORIG_PIXFMT; CODEC compressed [COMPRESSED_PIXFMT]
                             #   where:
                             #   - ORIG_PIXFMT is pixel format of the raw image, i.e.
                             #     the content of sensor_msgs/Image/encoding with
                             #     values from include/sensor_msgs/image_encodings.h
                             #   - CODEC is one of [jpeg, png, tiff]
                             #   - COMPRESSED_PIXFMT is only appended for color images
                             #     and is the pixel format used by the compression
                             #     algorithm. Valid values for jpeg encoding are:
                             #     [bgr8, rgb8]. Valid values for png encoding are:
                             #     [bgr8, rgb8, bgr16, rgb16].
                             #   If the field is empty or does not correspond to the
                             #   above pattern, the image is treated as bgr8 or mono8
                             #   jpeg image (depending on the number of channels).
                             # - compressed_depth_image_transport:
                             #     ORIG_PIXFMT; compressedDepth CODEC
                             #   where:
                             #   - ORIG_PIXFMT is pixel format of the raw image, i.e.
                             #     the content of sensor_msgs/Image/encoding with
                             #     values from include/sensor_msgs/image_encodings.h
                             #     It is usually one of [16UC1, 32FC1].
                             #   - CODEC is one of [png, rvl]
                             #   If the field is empty or does not correspond to the
                             #   above pattern, the image is treated as png image.
                             # - Other image transports can store whatever values they
                             #   need for successful decoding of the image. Refer to
                             #   documentation of the other transports for details.

uint8[] data                 # Compressed image buffer
",
    ),
    (
        "visualization_msgs",
        "UVCoordinate",
        "# Location of the pixel as a ratio of the width of a 2D texture.
# Values should be in range: [0.0-1.0].
float32 u
float32 v
",
    ),
    (
        "visualization_msgs",
        "MeshFile",
        "# Used to send raw mesh files.

# The filename is used for both debug purposes and to provide a file extension
# for whatever parser is used.
string filename

# This stores the raw text of the mesh file.
uint8[] data
",
    ),
    (
        "visualization_msgs",
        "Marker",
        "# See:
#  - http://www.ros.org/wiki/rviz/DisplayTypes/Marker
#  - http://www.ros.org/wiki/rviz/Tutorials/Markers%3A%20Basic%20Shapes
#
# for more information on using this message with rviz.

int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12

int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3

# Header for timestamp and frame id.
std_msgs/Header header
# Namespace in which to place the object.
# Used in conjunction with id to create a unique name for the object.
string ns
# Object ID used in conjunction with the namespace for manipulating and deleting the object later.
int32 id
# Type of object.
int32 type
# Action to take; one of:
#  - 0 add/modify an object
#  - 1 (deprecated)
#  - 2 deletes an object (with the given ns and id)
#  - 3 deletes all objects (or those with the given ns if any)
int32 action
# Pose of the object with respect the frame_id specified in the header.
geometry_msgs/Pose pose
# Scale of the object; 1,1,1 means default (usually 1 meter square).
geometry_msgs/Vector3 scale
# Color of the object; in the range: [0.0-1.0]
std_msgs/ColorRGBA color
# How long the object should last before being automatically deleted.
# 0 indicates forever.
builtin_interfaces/Duration lifetime
# If this marker should be frame-locked, i.e. retransformed into its frame every timestep.
bool frame_locked

# Only used if the type specified has some use for them (eg. POINTS, LINE_STRIP, ARROW_STRIP, etc.)
geometry_msgs/Point[] points
# Only used if the type specified has some use for them (eg. POINTS, LINE_STRIP, etc.)
# The number of colors provided must either be 0 or equal to the number of points provided.
# NOTE: alpha is not yet used
std_msgs/ColorRGBA[] colors

# Texture resource is a special URI that can either reference a texture file in
# a format acceptable to (resource retriever)[https://docs.ros.org/en/rolling/p/resource_retriever/]
# or an embedded texture via a string matching the format:
#   \"embedded://texture_name\"
string texture_resource
# An image to be loaded into the rendering engine as the texture for this marker.
# This will be used iff texture_resource is set to embedded.
sensor_msgs/CompressedImage texture
# Location of each vertex within the texture; in the range: [0.0-1.0]
UVCoordinate[] uv_coordinates

# Only used for text markers
string text

# Only used for MESH_RESOURCE markers.
# Similar to texture_resource, mesh_resource uses resource retriever to load a mesh.
# Optionally, a mesh file can be sent in-message via the mesh_file field. If doing so,
# use the following format for mesh_resource:
#   \"embedded://mesh_name\"
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
",
    ),
    (
        "visualization_msgs",
        "MarkerArray",
        "Marker[] markers
",
    ),
    (
        "px4_msgs",
        "TrajectorySetpoint",
        "# Trajectory setpoint in NED frame
# Input to PID position controller.
# Needs to be kinematically consistent and feasible for smooth flight.
# setting a value to NaN means the state should not be controlled

uint32 MESSAGE_VERSION = 0

uint64 timestamp # time since system start (microseconds)

# NED local world frame
float32[3] position # in meters
float32[3] velocity # in meters/second
float32[3] acceleration # in meters/second^2
float32[3] jerk # in meters/second^3 (for logging only)

float32 yaw # euler angle of desired attitude in radians -PI..+PI
float32 yawspeed # angular velocity around NED frame z-axis in radians/second
",
    ),
    (
        "px4_msgs",
        "OffboardControlMode",
        "# Off-board control mode

uint64 timestamp		# time since system start (microseconds)

bool position
bool velocity
bool acceleration
bool attitude
bool body_rate
bool thrust_and_torque
bool direct_actuator
",
    ),
];

/// Every known spec: ours from `msg/`, the standard ones from [`STD_MSGS`].
fn all_specs() -> HashMap<(String, String), MsgSpec> {
    let mut specs = HashMap::new();
    for entry in fs::read_dir(msg_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("msg") {
            continue;
        }
        let name = path.file_stem().unwrap().to_str().unwrap().to_owned();
        let text = fs::read_to_string(&path).unwrap();
        let spec = parse_msg(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        specs.insert((PACKAGE.to_owned(), name), spec);
    }
    for (package, name, text) in STD_MSGS {
        let spec = parse_msg(text).unwrap_or_else(|e| panic!("{package}/{name}: {e}"));
        specs.insert((package.to_string(), name.to_string()), spec);
    }
    specs
}

fn spec_of(specs: &HashMap<(String, String), MsgSpec>, package: &str, name: &str) -> MsgSpec {
    specs
        .get(&(package.to_owned(), name.to_owned()))
        .unwrap_or_else(|| panic!("no .msg for {package}/{name}"))
        .clone()
}

// ---------------------------------------------------------------------------
// Sample values (every sequence non-empty, so element types can be checked)
// ---------------------------------------------------------------------------

trait Sample {
    fn sample() -> Self;
}

impl Sample for Time {
    fn sample() -> Self {
        Time {
            sec: 1_700_000_000,
            nanosec: 250_000_000,
        }
    }
}
impl Sample for Header {
    fn sample() -> Self {
        Header::new(Time::sample(), "formation")
    }
}
impl Sample for Point {
    fn sample() -> Self {
        Point::new(100.0, -50.5, 0.0)
    }
}
impl Sample for Vector3 {
    fn sample() -> Self {
        Vector3::new(0.5, -0.25, 0.125)
    }
}
impl Sample for Quaternion {
    fn sample() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.382_683_432_365_089_8,
            w: 0.923_879_532_511_286_7,
        }
    }
}
impl Sample for Pose {
    fn sample() -> Self {
        Pose {
            position: Point::sample(),
            orientation: Quaternion::sample(),
        }
    }
}
impl Sample for PoseStamped {
    fn sample() -> Self {
        PoseStamped {
            header: Header::sample(),
            pose: Pose::sample(),
        }
    }
}
impl Sample for Path {
    fn sample() -> Self {
        Path {
            header: Header::sample(),
            poses: vec![PoseStamped::sample(), PoseStamped::default()],
        }
    }
}
impl Sample for Bearing {
    fn sample() -> Self {
        Bearing {
            transmitter_id: 1,
            bearing: 0.5,
        }
    }
}
impl Sample for BearingMeasurement {
    fn sample() -> Self {
        BearingMeasurement {
            header: Header::sample(),
            receiver_id: 4,
            round: 7,
            bearings: vec![
                Bearing {
                    transmitter_id: 0,
                    bearing: 0.1,
                },
                Bearing {
                    transmitter_id: 1,
                    bearing: -2.0,
                },
                Bearing {
                    transmitter_id: Bearing::UNKNOWN_ID,
                    bearing: 3.0,
                },
            ],
            bearing_stddev: 0.01,
        }
    }
}
impl Sample for ListenPlan {
    fn sample() -> Self {
        ListenPlan {
            receiver_id: 4,
            transmitter_ids: vec![0, 1],
        }
    }
}
impl Sample for LeaderAssignment {
    fn sample() -> Self {
        LeaderAssignment {
            header: Header::sample(),
            round: 7,
            cluster_id: 2,
            transmitter_ids: vec![0, 1, 2],
            transmitter_positions: vec![
                Point::new(0.0, 0.0, 0.0),
                Point::new(100.0, 0.0, 0.0),
                Point::new(-50.0, 86.6, 0.0),
            ],
            plans: vec![
                ListenPlan {
                    receiver_id: 4,
                    transmitter_ids: vec![0, 1],
                },
                ListenPlan {
                    receiver_id: 5,
                    transmitter_ids: vec![0, 2],
                },
                ListenPlan {
                    receiver_id: 6,
                    transmitter_ids: vec![0, 1, 2],
                },
            ],
            distance_weight: 1.0,
            angle_weight: 2.0,
            objective: 0.75,
            transmitter_covariances: vec![
                0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.25, 0.1, 0.1, 0.5,
            ],
            member_targets: vec![
                EndpointTarget {
                    round: 6,
                    ..EndpointTarget::sample()
                },
                EndpointTarget {
                    uav_id: 5,
                    round: 6,
                    ..EndpointTarget::sample()
                },
            ],
        }
    }
}
impl Sample for PositionFix {
    fn sample() -> Self {
        PositionFix {
            header: Header::sample(),
            uav_id: 4,
            round: 7,
            status: PositionFix::STATUS_OK,
            position: Point::new(99.5, 0.3, 0.0),
            heading: 0.01,
            covariance: [0.04, 0.01, 0.01, 0.09],
            residual_rms: 0.002,
            gdop: 1.5,
            transmitter_ids: vec![0, 1],
            message: "ok".to_owned(),
        }
    }
}
impl Sample for EndpointTarget {
    fn sample() -> Self {
        EndpointTarget {
            header: Header::sample(),
            uav_id: 4,
            round: 7,
            start: Point::new(99.5, 0.3, 0.0),
            target: Point::new(100.0, 0.0, 0.0),
            arrival_time: Time {
                sec: 1_700_000_060,
                nanosec: 0,
            },
            expected_cost: 0.3,
            constraint_probability: 0.95,
            samples: 1000,
        }
    }
}
impl Sample for FormationTruth {
    fn sample() -> Self {
        FormationTruth {
            header: Header::sample(),
            round: 7,
            uav_ids: vec![0, 1, 4],
            true_positions: vec![
                Point::new(0.0, 0.0, 0.0),
                Point::new(100.0, 0.0, 0.0),
                Point::new(-52.1, 91.2, 0.0),
            ],
            max_radial_error: 5.0,
            max_angular_error: 0.002,
            rms_position_error: 2.9,
            max_position_error: 5.0,
        }
    }
}
impl Sample for TrajectorySetpoint {
    fn sample() -> Self {
        TrajectorySetpoint {
            header: Header::sample(),
            uav_id: 4,
            round: 7,
            position: Point::new(99.6, 0.2, 0.0),
            velocity: Vector3::new(0.5, -0.1, 0.0),
            acceleration: Vector3::new(0.01, 0.0, 0.0),
            jerk: Vector3::new(-0.001, 0.0, 0.0),
            status: TrajectorySetpoint::STATUS_STRETCHED,
        }
    }
}

impl Sample for RosDuration {
    fn sample() -> Self {
        RosDuration {
            sec: -3,
            nanosec: 500_000_000,
        }
    }
}
impl Sample for ColorRGBA {
    fn sample() -> Self {
        ColorRGBA {
            r: 1.0,
            g: 0.5,
            b: 0.25,
            a: 0.75,
        }
    }
}
impl Sample for PoseArray {
    fn sample() -> Self {
        PoseArray {
            header: Header::sample(),
            poses: vec![Pose::sample(), Pose::default()],
        }
    }
}
impl Sample for CompressedImage {
    fn sample() -> Self {
        CompressedImage {
            header: Header::sample(),
            format: "png".to_owned(),
            data: vec![0x89, b'P', b'N', b'G'],
        }
    }
}
impl Sample for UVCoordinate {
    fn sample() -> Self {
        UVCoordinate { u: 0.25, v: 0.75 }
    }
}
impl Sample for MeshFile {
    fn sample() -> Self {
        MeshFile {
            filename: "uav.stl".to_owned(),
            data: vec![1, 2, 3],
        }
    }
}
impl Sample for Marker {
    fn sample() -> Self {
        Marker {
            header: Header::sample(),
            ns: "fixes".to_owned(),
            id: 7,
            r#type: Marker::LINE_STRIP,
            action: Marker::ADD,
            pose: Pose::sample(),
            scale: Vector3::new(0.5, 0.0, 0.0),
            color: ColorRGBA::sample(),
            lifetime: RosDuration::sample(),
            frame_locked: true,
            points: vec![Point::sample(), Point::default()],
            colors: vec![ColorRGBA::sample(), ColorRGBA::default()],
            texture_resource: "embedded://t".to_owned(),
            texture: CompressedImage::sample(),
            uv_coordinates: vec![UVCoordinate::sample(), UVCoordinate::default()],
            text: "FY03".to_owned(),
            mesh_resource: "embedded://m".to_owned(),
            mesh_file: MeshFile::sample(),
            mesh_use_embedded_materials: true,
        }
    }
}
impl Sample for MarkerArray {
    fn sample() -> Self {
        MarkerArray {
            markers: vec![
                Marker::sample(),
                Marker {
                    id: 8,
                    action: Marker::DELETE,
                    ..Marker::sample()
                },
            ],
        }
    }
}
impl Sample for px4::TrajectorySetpoint {
    fn sample() -> Self {
        px4::TrajectorySetpoint {
            timestamp: 1_700_000_000_123_456,
            position: [1.0, -2.0, -30.0],
            velocity: [0.5, 0.25, -0.125],
            acceleration: [0.0, 0.1, 0.2],
            jerk: [0.0, 0.0, 0.001],
            yaw: 1.5,
            yawspeed: 0.5,
        }
    }
}
impl Sample for px4::OffboardControlMode {
    fn sample() -> Self {
        px4::OffboardControlMode {
            timestamp: 1_700_000_000_123_456,
            position: true,
            velocity: false,
            acceleration: true,
            attitude: false,
            body_rate: false,
            thrust_and_torque: false,
            direct_actuator: true,
        }
    }
}

// ---------------------------------------------------------------------------
// A serializer recording what serde actually emits: field names in order and
// the primitive kind of every value.
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq)]
enum Shape {
    /// A primitive: the ROS spelling of the serde method used, and the value.
    Prim(&'static str, f64),
    Str(String),
    /// A sequence (CDR: u32 length + elements).
    Seq(Vec<Shape>),
    /// A tuple / fixed array (CDR: elements only).
    Tuple(Vec<Shape>),
    Struct(&'static str, Vec<(&'static str, Shape)>),
}

impl Shape {
    fn describe(&self) -> String {
        match self {
            Shape::Prim(kind, _) => kind.to_string(),
            Shape::Str(_) => "string".to_owned(),
            Shape::Seq(items) => format!("sequence of {}", items.len()),
            Shape::Tuple(items) => format!("fixed array of {}", items.len()),
            Shape::Struct(name, _) => format!("struct {name}"),
        }
    }
}

#[derive(Debug)]
struct ShapeError(String);

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for ShapeError {}
impl ser::Error for ShapeError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        ShapeError(msg.to_string())
    }
}

fn unsupported<T>(what: &str) -> Result<T, ShapeError> {
    Err(ShapeError(format!("{what} has no ROS 2 .msg equivalent")))
}

struct ShapeSer;

struct SeqRec {
    fixed: bool,
    items: Vec<Shape>,
}

struct StructRec {
    name: &'static str,
    fields: Vec<(&'static str, Shape)>,
}

impl ser::SerializeSeq for SeqRec {
    type Ok = Shape;
    type Error = ShapeError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), ShapeError> {
        self.items.push(value.serialize(ShapeSer)?);
        Ok(())
    }
    fn end(self) -> Result<Shape, ShapeError> {
        Ok(if self.fixed {
            Shape::Tuple(self.items)
        } else {
            Shape::Seq(self.items)
        })
    }
}

impl ser::SerializeTuple for SeqRec {
    type Ok = Shape;
    type Error = ShapeError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), ShapeError> {
        ser::SerializeSeq::serialize_element(self, value)
    }
    fn end(self) -> Result<Shape, ShapeError> {
        ser::SerializeSeq::end(self)
    }
}

impl ser::SerializeStruct for StructRec {
    type Ok = Shape;
    type Error = ShapeError;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), ShapeError> {
        self.fields.push((key, value.serialize(ShapeSer)?));
        Ok(())
    }
    fn end(self) -> Result<Shape, ShapeError> {
        Ok(Shape::Struct(self.name, self.fields))
    }
}

impl ser::Serializer for ShapeSer {
    type Ok = Shape;
    type Error = ShapeError;
    type SerializeSeq = SeqRec;
    type SerializeTuple = SeqRec;
    type SerializeTupleStruct = Impossible<Shape, ShapeError>;
    type SerializeTupleVariant = Impossible<Shape, ShapeError>;
    type SerializeMap = Impossible<Shape, ShapeError>;
    type SerializeStruct = StructRec;
    type SerializeStructVariant = Impossible<Shape, ShapeError>;

    fn serialize_bool(self, v: bool) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("bool", if v { 1.0 } else { 0.0 }))
    }
    fn serialize_i8(self, v: i8) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("int8", v.into()))
    }
    fn serialize_i16(self, v: i16) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("int16", v.into()))
    }
    fn serialize_i32(self, v: i32) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("int32", v.into()))
    }
    fn serialize_i64(self, v: i64) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("int64", v as f64))
    }
    fn serialize_u8(self, v: u8) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("uint8", v.into()))
    }
    fn serialize_u16(self, v: u16) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("uint16", v.into()))
    }
    fn serialize_u32(self, v: u32) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("uint32", v.into()))
    }
    fn serialize_u64(self, v: u64) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("uint64", v as f64))
    }
    fn serialize_f32(self, v: f32) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("float32", v.into()))
    }
    fn serialize_f64(self, v: f64) -> Result<Shape, ShapeError> {
        Ok(Shape::Prim("float64", v))
    }
    fn serialize_char(self, _v: char) -> Result<Shape, ShapeError> {
        unsupported("Rust char (4 bytes in CDR; ROS char is u8)")
    }
    fn serialize_str(self, v: &str) -> Result<Shape, ShapeError> {
        Ok(Shape::Str(v.to_owned()))
    }
    fn serialize_bytes(self, _v: &[u8]) -> Result<Shape, ShapeError> {
        unsupported("serde bytes")
    }
    fn serialize_none(self) -> Result<Shape, ShapeError> {
        unsupported("Option")
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _v: &T) -> Result<Shape, ShapeError> {
        unsupported("Option")
    }
    fn serialize_unit(self) -> Result<Shape, ShapeError> {
        unsupported("()")
    }
    fn serialize_unit_struct(self, name: &'static str) -> Result<Shape, ShapeError> {
        unsupported(name)
    }
    fn serialize_unit_variant(
        self,
        name: &'static str,
        _i: u32,
        _v: &'static str,
    ) -> Result<Shape, ShapeError> {
        unsupported(name)
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        name: &'static str,
        _v: &T,
    ) -> Result<Shape, ShapeError> {
        unsupported(name)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        name: &'static str,
        _i: u32,
        _variant: &'static str,
        _v: &T,
    ) -> Result<Shape, ShapeError> {
        unsupported(name)
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<SeqRec, ShapeError> {
        Ok(SeqRec {
            fixed: false,
            items: Vec::with_capacity(len.unwrap_or(0)),
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqRec, ShapeError> {
        Ok(SeqRec {
            fixed: true,
            items: Vec::with_capacity(len),
        })
    }
    fn serialize_tuple_struct(
        self,
        name: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleStruct, ShapeError> {
        unsupported(name)
    }
    fn serialize_tuple_variant(
        self,
        name: &'static str,
        _i: u32,
        _v: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleVariant, ShapeError> {
        unsupported(name)
    }
    fn serialize_map(self, _len: Option<usize>) -> Result<Self::SerializeMap, ShapeError> {
        unsupported("map")
    }
    fn serialize_struct(self, name: &'static str, len: usize) -> Result<StructRec, ShapeError> {
        Ok(StructRec {
            name,
            fields: Vec::with_capacity(len),
        })
    }
    fn serialize_struct_variant(
        self,
        name: &'static str,
        _i: u32,
        _v: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeStructVariant, ShapeError> {
        unsupported(name)
    }
}

/// The serde method a ROS primitive must be serialized with.
fn serde_kind(p: Primitive) -> &'static str {
    match p {
        Primitive::Bool => "bool",
        Primitive::Byte | Primitive::Char | Primitive::UInt8 => "uint8",
        Primitive::Int8 => "int8",
        Primitive::Int16 => "int16",
        Primitive::UInt16 => "uint16",
        Primitive::Int32 => "int32",
        Primitive::UInt32 => "uint32",
        Primitive::Int64 => "int64",
        Primitive::UInt64 => "uint64",
        Primitive::Float32 => "float32",
        Primitive::Float64 => "float64",
    }
}

fn field_path(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_owned()
    } else {
        format!("{path}.{name}")
    }
}

type Specs = HashMap<(String, String), MsgSpec>;

/// Check that the Rust value's serde shape has the CDR representation of `ty`.
fn check_shape(
    shape: &Shape,
    ty: &MsgType,
    context: &str,
    specs: &Specs,
    path: &str,
) -> Result<(), String> {
    match ty.array {
        ArrayKind::Single => check_base(shape, ty, context, specs, path),
        ArrayKind::Fixed(n) => match shape {
            Shape::Tuple(items) if items.len() == n => {
                for (i, item) in items.iter().enumerate() {
                    check_base(item, ty, context, specs, &format!("{path}[{i}]"))?;
                }
                Ok(())
            }
            other => Err(format!(
                "{path}: .msg `{ty}` needs [T; {n}] (no CDR length prefix), Rust emits {}",
                other.describe()
            )),
        },
        ArrayKind::Unbounded | ArrayKind::Bounded(_) => match shape {
            Shape::Seq(items) => {
                if items.is_empty() {
                    return Err(format!(
                        "{path}: the sample's sequence is empty, element type unchecked"
                    ));
                }
                if let ArrayKind::Bounded(n) = ty.array {
                    if items.len() > n {
                        return Err(format!("{path}: sample exceeds the bound {n}"));
                    }
                }
                for (i, item) in items.iter().enumerate() {
                    check_base(item, ty, context, specs, &format!("{path}[{i}]"))?;
                }
                Ok(())
            }
            other => Err(format!(
                "{path}: .msg `{ty}` needs a Vec (CDR sequence), Rust emits {}",
                other.describe()
            )),
        },
    }
}

fn check_base(
    shape: &Shape,
    ty: &MsgType,
    context: &str,
    specs: &Specs,
    path: &str,
) -> Result<(), String> {
    match &ty.base {
        BaseType::Primitive(p) => match shape {
            Shape::Prim(kind, _) if *kind == serde_kind(*p) => Ok(()),
            other => Err(format!(
                "{path}: .msg `{}` needs {}, Rust emits {}",
                p.name(),
                serde_kind(*p),
                other.describe()
            )),
        },
        BaseType::String { bound } => match shape {
            Shape::Str(s) => match bound {
                Some(n) if s.chars().count() > *n => {
                    Err(format!("{path}: sample string exceeds the bound {n}"))
                }
                _ => Ok(()),
            },
            other => Err(format!(
                "{path}: .msg string, Rust emits {}",
                other.describe()
            )),
        },
        BaseType::WString { .. } => Err(format!("{path}: wstring has no mirror support")),
        BaseType::Message { .. } => {
            let (package, name) = ty.resolve(context).unwrap();
            let spec = specs
                .get(&(package.to_owned(), name.to_owned()))
                .ok_or_else(|| format!("{path}: no .msg for {package}/{name}"))?;
            match shape {
                Shape::Struct(rust_name, fields) if *rust_name == name => {
                    check_struct(fields, spec, package, specs, path)
                }
                other => Err(format!(
                    "{path}: .msg `{package}/{name}`, Rust emits {}",
                    other.describe()
                )),
            }
        }
    }
}

fn check_struct(
    fields: &[(&'static str, Shape)],
    spec: &MsgSpec,
    package: &str,
    specs: &Specs,
    path: &str,
) -> Result<(), String> {
    let rust: Vec<&str> = fields.iter().map(|(n, _)| *n).collect();
    let msg: Vec<&str> = spec.fields.iter().map(|f| f.name.as_str()).collect();
    if rust != msg {
        return Err(format!(
            "{path}: serde field order {rust:?} != .msg order {msg:?}"
        ));
    }
    for (f, (name, shape)) in spec.fields.iter().zip(fields) {
        check_shape(shape, &f.ty, package, specs, &field_path(path, name))?;
    }
    Ok(())
}

fn const_as_f64(v: &ConstValue) -> Option<f64> {
    Some(match v {
        ConstValue::Bool(b) => f64::from(u8::from(*b)),
        ConstValue::Byte(x) | ConstValue::Char(x) | ConstValue::UInt8(x) => (*x).into(),
        ConstValue::Float32(x) => (*x).into(),
        ConstValue::Float64(x) => *x,
        ConstValue::Int8(x) => (*x).into(),
        ConstValue::Int16(x) => (*x).into(),
        ConstValue::UInt16(x) => (*x).into(),
        ConstValue::Int32(x) => (*x).into(),
        ConstValue::UInt32(x) => (*x).into(),
        ConstValue::Int64(x) => *x as f64,
        ConstValue::UInt64(x) => *x as f64,
        ConstValue::String(_) | ConstValue::WString(_) => return None,
    })
}

fn check_scalar_default(shape: &Shape, value: &ConstValue, path: &str) -> Result<(), String> {
    let ok = match (shape, value) {
        (Shape::Str(s), ConstValue::String(v) | ConstValue::WString(v)) => s == v.as_ref(),
        (Shape::Prim(_, x), v) => const_as_f64(v) == Some(*x),
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{path}: Default gives {shape:?}, .msg default is {value:?}"
        ))
    }
}

/// The ROS default of a value without an explicit default: zero, empty,
/// or the nested message's own defaults.
fn check_implicit_default(
    shape: &Shape,
    ty: &MsgType,
    context: &str,
    specs: &Specs,
    path: &str,
) -> Result<(), String> {
    match (ty.array, shape) {
        (ArrayKind::Unbounded | ArrayKind::Bounded(_), Shape::Seq(items)) if items.is_empty() => {
            Ok(())
        }
        (ArrayKind::Fixed(n), Shape::Tuple(items)) if items.len() == n => {
            let single = MsgType {
                base: ty.base.clone(),
                array: ArrayKind::Single,
            };
            for (i, item) in items.iter().enumerate() {
                check_implicit_default(item, &single, context, specs, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        (ArrayKind::Single, Shape::Prim(_, x)) if *x == 0.0 => Ok(()),
        (ArrayKind::Single, Shape::Str(s)) if s.is_empty() => Ok(()),
        (ArrayKind::Single, Shape::Struct(_, fields)) => {
            let (package, name) = ty
                .resolve(context)
                .ok_or_else(|| format!("{path}: struct for a primitive"))?;
            let spec = spec_of(specs, package, name);
            check_defaults(fields, &spec, package, specs, path)
        }
        _ => Err(format!(
            "{path}: Default gives {shape:?}, ROS default of `{ty}` is zero / empty"
        )),
    }
}

fn check_defaults(
    fields: &[(&'static str, Shape)],
    spec: &MsgSpec,
    package: &str,
    specs: &Specs,
    path: &str,
) -> Result<(), String> {
    for (f, (name, shape)) in spec.fields.iter().zip(fields) {
        let path = field_path(path, name);
        match f.default_value().map_err(|e| e.to_string())? {
            Some(DefaultValue::Scalar(v)) => check_scalar_default(shape, &v, &path)?,
            Some(DefaultValue::Array(values)) => match shape {
                Shape::Seq(items) | Shape::Tuple(items) if items.len() == values.len() => {
                    for (i, (item, v)) in items.iter().zip(&values).enumerate() {
                        check_scalar_default(item, v, &format!("{path}[{i}]"))?;
                    }
                }
                other => return Err(format!("{path}: Default gives {other:?}")),
            },
            None => check_implicit_default(shape, &f.ty, package, specs, &path)?,
        }
    }
    Ok(())
}

/// Field names in the order serde_json writes them.
struct KeyOrder(Vec<String>);

impl<'de> Deserialize<'de> for KeyOrder {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = KeyOrder;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<KeyOrder, A::Error> {
                let mut keys = Vec::new();
                while let Some(key) = map.next_key::<String>()? {
                    map.next_value::<IgnoredAny>()?;
                    keys.push(key);
                }
                Ok(KeyOrder(keys))
            }
        }
        d.deserialize_map(V)
    }
}

// ---------------------------------------------------------------------------
// Registry of mirrors
// ---------------------------------------------------------------------------

struct Mirror {
    package: &'static str,
    name: &'static str,
    fields: &'static [Field],
    constants: &'static [Constant],
    check_mirror: fn(&MsgSpec) -> Result<(), WireError>,
    sample_shape: fn() -> Result<Shape, ShapeError>,
    default_shape: fn() -> Result<Shape, ShapeError>,
    json_keys: fn() -> Vec<String>,
    cdr_round_trip: fn() -> Result<(), String>,
}

fn sample_shape<T: Sample + Serialize>() -> Result<Shape, ShapeError> {
    T::sample().serialize(ShapeSer)
}

fn default_shape<T: Default + Serialize>() -> Result<Shape, ShapeError> {
    T::default().serialize(ShapeSer)
}

fn json_keys<T: Sample + Serialize>() -> Vec<String> {
    let json = serde_json::to_string(&T::sample()).unwrap();
    serde_json::from_str::<KeyOrder>(&json).unwrap().0
}

fn cdr_round_trip<T: Sample + Default + Serialize + DeserializeOwned + PartialEq + fmt::Debug>(
) -> Result<(), String> {
    for value in [T::sample(), T::default()] {
        let bytes = cdr_encoding::to_vec::<T, LittleEndian>(&value).map_err(|e| e.to_string())?;
        let (back, consumed) =
            cdr_encoding::from_bytes::<T, LittleEndian>(&bytes).map_err(|e| e.to_string())?;
        if back != value {
            return Err(format!("{back:?} != {value:?}"));
        }
        if consumed != bytes.len() {
            return Err(format!("consumed {consumed} of {} bytes", bytes.len()));
        }
    }
    Ok(())
}

fn mirror<T>() -> Mirror
where
    T: WireType + Sample + Default + Serialize + DeserializeOwned + PartialEq + fmt::Debug,
{
    Mirror {
        package: T::PACKAGE,
        name: T::NAME,
        fields: T::fields(),
        constants: T::constants(),
        check_mirror: check_mirror::<T>,
        sample_shape: sample_shape::<T>,
        default_shape: default_shape::<T>,
        json_keys: json_keys::<T>,
        cdr_round_trip: cdr_round_trip::<T>,
    }
}

fn mirrors() -> Vec<Mirror> {
    vec![
        mirror::<Time>(),
        mirror::<Header>(),
        mirror::<Point>(),
        mirror::<Vector3>(),
        mirror::<Quaternion>(),
        mirror::<Pose>(),
        mirror::<PoseStamped>(),
        mirror::<Path>(),
        mirror::<Bearing>(),
        mirror::<BearingMeasurement>(),
        mirror::<ListenPlan>(),
        mirror::<LeaderAssignment>(),
        mirror::<PositionFix>(),
        mirror::<EndpointTarget>(),
        mirror::<TrajectorySetpoint>(),
        mirror::<FormationTruth>(),
        mirror::<RosDuration>(),
        mirror::<ColorRGBA>(),
        mirror::<PoseArray>(),
        mirror::<CompressedImage>(),
        mirror::<UVCoordinate>(),
        mirror::<MeshFile>(),
        mirror::<Marker>(),
        mirror::<MarkerArray>(),
        mirror::<px4::TrajectorySetpoint>(),
        mirror::<px4::OffboardControlMode>(),
    ]
}

fn field_pairs(spec: &MsgSpec) -> Vec<(String, String)> {
    spec.fields
        .iter()
        .map(|f| (f.name.clone(), f.ros_type.clone()))
        .collect()
}

fn mirror_pairs(fields: &[Field]) -> Vec<(String, String)> {
    fields
        .iter()
        .map(|f| (f.name.to_owned(), f.ros_type.to_owned()))
        .collect()
}

// ---------------------------------------------------------------------------
// Mirror vs .msg
// ---------------------------------------------------------------------------

#[test]
fn every_msg_file_has_a_mirror() {
    let ours: Vec<&str> = mirrors()
        .iter()
        .filter(|m| m.package == PACKAGE)
        .map(|m| m.name)
        .collect();
    let mut files = Vec::new();
    for entry in fs::read_dir(msg_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) == Some("msg") {
            let stem = path.file_stem().unwrap().to_str().unwrap().to_owned();
            assert!(
                ours.contains(&stem.as_str()),
                "{} has no mirror in formation_keeping::wire (or is not registered in tests/wire.rs)",
                path.display()
            );
            files.push(stem);
        }
    }
    assert!(
        !files.is_empty(),
        "no .msg files in {}",
        msg_dir().display()
    );
    for name in &ours {
        assert!(
            files.iter().any(|f| f == name),
            "mirror {name} has no msg/{name}.msg"
        );
    }
}

#[test]
fn msg_fields_match_mirrors() {
    let specs = all_specs();
    for m in mirrors().iter().filter(|m| m.package == PACKAGE) {
        let spec = spec_of(&specs, m.package, m.name);
        assert_eq!(
            mirror_pairs(m.fields),
            field_pairs(&spec),
            "{}::fields() vs msg/{}.msg",
            m.name,
            m.name
        );
        (m.check_mirror)(&spec).unwrap();
        for f in m.fields {
            let parsed: MsgType = f.ros_type.parse().unwrap();
            assert_eq!(parsed.to_string(), f.ros_type, "{}.{}", m.name, f.name);
        }
    }
}

#[test]
fn standard_mirrors_match_jazzy_definitions() {
    let specs = all_specs();
    let mut checked = 0;
    for m in mirrors().iter().filter(|m| m.package != PACKAGE) {
        let spec = spec_of(&specs, m.package, m.name);
        assert_eq!(
            mirror_pairs(m.fields),
            field_pairs(&spec),
            "{}/{}",
            m.package,
            m.name
        );
        (m.check_mirror)(&spec).unwrap();
        checked += 1;
    }
    assert_eq!(checked, STD_MSGS.len());
}

#[test]
fn msg_constants_match_associated_consts() {
    let specs = all_specs();
    // The constants tables (built from the associated consts) equal the .msg
    // constants: names, types and parsed values, in order.
    for m in mirrors() {
        let spec = spec_of(&specs, m.package, m.name);
        let from_msg: Vec<(String, String, ConstValue)> = spec
            .constants
            .iter()
            .map(|c| (c.name.clone(), c.ros_type.clone(), c.typed_value().unwrap()))
            .collect();
        let from_rust: Vec<(String, String, ConstValue)> = m
            .constants
            .iter()
            .map(|c| (c.name.to_owned(), c.ros_type().to_owned(), c.value.clone()))
            .collect();
        assert_eq!(from_rust, from_msg, "{}/{} constants", m.package, m.name);
    }
    // And explicitly, each associated const.
    let value = |name: &str, constant: &str| -> ConstValue {
        spec_of(&specs, PACKAGE, name)
            .constants
            .iter()
            .find(|c| c.name == constant)
            .unwrap_or_else(|| panic!("{name}.msg has no {constant}"))
            .typed_value()
            .unwrap()
    };
    assert_eq!(
        value("Bearing", "UNKNOWN_ID"),
        ConstValue::UInt16(Bearing::UNKNOWN_ID)
    );
    for (name, code) in [
        ("STATUS_OK", PositionFix::STATUS_OK),
        ("STATUS_INSUFFICIENT", PositionFix::STATUS_INSUFFICIENT),
        ("STATUS_DEGENERATE", PositionFix::STATUS_DEGENERATE),
        ("STATUS_NOT_CONVERGED", PositionFix::STATUS_NOT_CONVERGED),
        ("STATUS_INVALID_INPUT", PositionFix::STATUS_INVALID_INPUT),
        ("STATUS_AMBIGUOUS", PositionFix::STATUS_AMBIGUOUS),
    ] {
        assert_eq!(
            value("PositionFix", name),
            ConstValue::UInt8(code),
            "{name}"
        );
    }
}

#[test]
fn fix_status_covers_status_constants() {
    let spec = spec_of(&all_specs(), PACKAGE, "PositionFix");
    let codes: Vec<ConstValue> = spec
        .constants
        .iter()
        .filter(|c| c.name.starts_with("STATUS_"))
        .map(|c| c.typed_value().unwrap())
        .collect();
    let ours: Vec<ConstValue> = FixStatus::ALL
        .iter()
        .map(|s| ConstValue::UInt8(s.code()))
        .collect();
    assert_eq!(ours, codes);
    for s in FixStatus::ALL {
        assert_eq!(FixStatus::try_from(s.code()), Ok(s));
        assert_eq!(u8::from(s), s.code());
    }
    let err = FixStatus::try_from(6).unwrap_err();
    assert!(err.to_string().contains("status = 6"), "{err}");
}

#[test]
fn serde_field_order_matches_fields() {
    for m in mirrors() {
        let names: Vec<&str> = m.fields.iter().map(|f| f.name).collect();
        match (m.sample_shape)().unwrap() {
            Shape::Struct(rust_name, fields) => {
                assert_eq!(rust_name, m.name, "serde struct name");
                let serde_names: Vec<&str> = fields.iter().map(|(n, _)| *n).collect();
                assert_eq!(serde_names, names, "{} serde order", m.name);
            }
            other => panic!("{} serializes as {other:?}", m.name),
        }
        assert_eq!((m.json_keys)(), names, "{} serde_json key order", m.name);
    }
}

#[test]
fn rust_field_types_match_msg_types() {
    let specs = all_specs();
    for m in mirrors() {
        let spec = spec_of(&specs, m.package, m.name);
        match (m.sample_shape)().unwrap() {
            Shape::Struct(name, fields) => {
                assert_eq!(name, m.name);
                if let Err(e) = check_struct(&fields, &spec, m.package, &specs, m.name) {
                    panic!("{}/{}: {e}", m.package, m.name);
                }
            }
            other => panic!("{} serializes as {other:?}", m.name),
        }
    }
}

#[test]
fn rust_defaults_match_msg_defaults() {
    let specs = all_specs();
    for m in mirrors() {
        let spec = spec_of(&specs, m.package, m.name);
        match (m.default_shape)().unwrap() {
            Shape::Struct(_, fields) => {
                if let Err(e) = check_defaults(&fields, &spec, m.package, &specs, m.name) {
                    panic!("{}/{}: {e}", m.package, m.name);
                }
            }
            other => panic!("{} serializes as {other:?}", m.name),
        }
    }
    // The one explicit default we mirror.
    let q = spec_of(&specs, "geometry_msgs", "Quaternion");
    assert_eq!(q.fields[3].name, "w");
    assert_eq!(q.fields[3].default.as_deref(), Some("1"));
    assert_eq!(Quaternion::default().w, 1.0);
    assert_eq!(Pose::default().orientation.w, 1.0);
}

#[test]
fn nested_types_resolve_to_mirrors() {
    let specs = all_specs();
    let known: Vec<(&str, &str)> = mirrors().iter().map(|m| (m.package, m.name)).collect();
    for ((package, name), spec) in &specs {
        for f in &spec.fields {
            if let Some(target) = f.ty.resolve(package) {
                assert!(
                    known.contains(&target),
                    "{package}/{name}.{}: {}/{} has no mirror",
                    f.name,
                    target.0,
                    target.1
                );
            }
        }
    }
    let bm = spec_of(&specs, PACKAGE, "BearingMeasurement");
    assert_eq!(bm.fields[3].ty.resolve(PACKAGE), Some((PACKAGE, "Bearing")));
    assert_eq!(
        bm.fields[0].ty.resolve(PACKAGE),
        Some(("std_msgs", "Header"))
    );
}

#[test]
fn dds_type_names() {
    let expected = [
        (
            Time::dds_type_name(),
            "builtin_interfaces::msg::dds_::Time_",
        ),
        (Header::dds_type_name(), "std_msgs::msg::dds_::Header_"),
        (Point::dds_type_name(), "geometry_msgs::msg::dds_::Point_"),
        (
            Vector3::dds_type_name(),
            "geometry_msgs::msg::dds_::Vector3_",
        ),
        (
            Quaternion::dds_type_name(),
            "geometry_msgs::msg::dds_::Quaternion_",
        ),
        (Pose::dds_type_name(), "geometry_msgs::msg::dds_::Pose_"),
        (
            PoseStamped::dds_type_name(),
            "geometry_msgs::msg::dds_::PoseStamped_",
        ),
        (Path::dds_type_name(), "nav_msgs::msg::dds_::Path_"),
        (
            Bearing::dds_type_name(),
            "formation_keeping::msg::dds_::Bearing_",
        ),
        (
            BearingMeasurement::dds_type_name(),
            "formation_keeping::msg::dds_::BearingMeasurement_",
        ),
        (
            ListenPlan::dds_type_name(),
            "formation_keeping::msg::dds_::ListenPlan_",
        ),
        (
            LeaderAssignment::dds_type_name(),
            "formation_keeping::msg::dds_::LeaderAssignment_",
        ),
        (
            PositionFix::dds_type_name(),
            "formation_keeping::msg::dds_::PositionFix_",
        ),
        (
            EndpointTarget::dds_type_name(),
            "formation_keeping::msg::dds_::EndpointTarget_",
        ),
        (
            TrajectorySetpoint::dds_type_name(),
            "formation_keeping::msg::dds_::TrajectorySetpoint_",
        ),
        (
            FormationTruth::dds_type_name(),
            "formation_keeping::msg::dds_::FormationTruth_",
        ),
        (
            RosDuration::dds_type_name(),
            "builtin_interfaces::msg::dds_::Duration_",
        ),
        (
            ColorRGBA::dds_type_name(),
            "std_msgs::msg::dds_::ColorRGBA_",
        ),
        (
            PoseArray::dds_type_name(),
            "geometry_msgs::msg::dds_::PoseArray_",
        ),
        (
            CompressedImage::dds_type_name(),
            "sensor_msgs::msg::dds_::CompressedImage_",
        ),
        (
            UVCoordinate::dds_type_name(),
            "visualization_msgs::msg::dds_::UVCoordinate_",
        ),
        (
            MeshFile::dds_type_name(),
            "visualization_msgs::msg::dds_::MeshFile_",
        ),
        (
            Marker::dds_type_name(),
            "visualization_msgs::msg::dds_::Marker_",
        ),
        (
            MarkerArray::dds_type_name(),
            "visualization_msgs::msg::dds_::MarkerArray_",
        ),
        (
            px4::TrajectorySetpoint::dds_type_name(),
            "px4_msgs::msg::dds_::TrajectorySetpoint_",
        ),
        (
            px4::OffboardControlMode::dds_type_name(),
            "px4_msgs::msg::dds_::OffboardControlMode_",
        ),
    ];
    assert_eq!(expected.len(), mirrors().len());
    for (got, want) in expected {
        assert_eq!(got, want);
    }
    assert_eq!(
        PositionFix::ros_type_name(),
        "formation_keeping/msg/PositionFix"
    );
}

// ---------------------------------------------------------------------------
// CDR byte layout (hand-computed)
// ---------------------------------------------------------------------------

fn cdr<T: Serialize>(value: &T) -> Vec<u8> {
    cdr_encoding::to_vec::<T, LittleEndian>(value).unwrap()
}

fn decode<T: DeserializeOwned>(bytes: &[u8]) -> T {
    let (value, consumed) = cdr_encoding::from_bytes::<T, LittleEndian>(bytes).unwrap();
    assert_eq!(consumed, bytes.len(), "bytes consumed");
    value
}

/// Little-endian byte builder for expected layouts; padding is explicit.
#[derive(Default)]
struct Le(Vec<u8>);

impl Le {
    fn at(&mut self, offset: usize) -> &mut Self {
        assert_eq!(self.0.len(), offset, "hand-computed offset");
        self
    }
    fn pad(&mut self, n: usize) -> &mut Self {
        self.0.extend(std::iter::repeat_n(0u8, n));
        self
    }
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
}

#[test]
fn cdr_bearing_layout() {
    let b = Bearing {
        transmitter_id: 0x0102,
        bearing: 1.5,
    };
    // u16 id, 6 bytes padding to the 8-aligned double, 1.5 = 0x3FF8_0000_0000_0000.
    let expected = [0x02, 0x01, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xF8, 0x3F];
    assert_eq!(cdr(&b), expected);
    assert_eq!(decode::<Bearing>(&expected), b);
}

#[test]
fn cdr_string_layout() {
    // u32 length including the NUL, the bytes, the NUL.
    assert_eq!(cdr(&"map".to_owned()), [4, 0, 0, 0, b'm', b'a', b'p', 0]);
    assert_eq!(cdr(&String::new()), [1, 0, 0, 0, 0]);
    let h = Header::new(Time { sec: 1, nanosec: 2 }, "map");
    let expected = [
        1, 0, 0, 0, // stamp.sec
        2, 0, 0, 0, // stamp.nanosec
        4, 0, 0, 0, // frame_id length 3 + NUL
        b'm', b'a', b'p', 0,
    ];
    assert_eq!(cdr(&h), expected);
    assert_eq!(decode::<Header>(&expected), h);
}

#[test]
fn cdr_fixed_array_has_no_length_prefix() {
    assert_eq!(cdr(&[1.0f64; 4]).len(), 32);
    // A sequence of the same values: u32 count, 4 bytes padding, 32 bytes.
    assert_eq!(cdr(&vec![1.0f64; 4]).len(), 40);
}

#[test]
fn cdr_position_fix_layout() {
    let fix = PositionFix {
        header: Header::new(
            Time {
                sec: 10,
                nanosec: 20,
            },
            "",
        ),
        uav_id: 4,
        round: 7,
        status: PositionFix::STATUS_DEGENERATE,
        position: Point::new(1.0, 2.0, 0.0),
        heading: 0.5,
        covariance: [0.25, 0.125, 0.125, 4.0],
        residual_rms: 0.001,
        gdop: 3.0,
        transmitter_ids: vec![3, 5],
        message: "no".to_owned(),
    };
    let mut e = Le::default();
    e.at(0)
        .i32(10) // header.stamp.sec
        .at(4)
        .u32(20) // header.stamp.nanosec
        .at(8)
        .u32(1)
        .u8(0) // header.frame_id "": length 1, NUL
        .at(13)
        .pad(1)
        .at(14)
        .u16(4) // uav_id
        .at(16)
        .u32(7) // round
        .at(20)
        .u8(2) // status
        .pad(3)
        .at(24)
        .f64(1.0)
        .f64(2.0)
        .f64(0.0) // position
        .at(48)
        .f64(0.5) // heading
        .at(56)
        .f64(0.25)
        .f64(0.125)
        .f64(0.125)
        .f64(4.0) // covariance: no length prefix
        .at(88)
        .f64(0.001) // residual_rms
        .at(96)
        .f64(3.0) // gdop
        .at(104)
        .u32(2)
        .u16(3)
        .u16(5) // transmitter_ids: u32 count, elements
        .at(112)
        .u32(3)
        .raw(b"no")
        .u8(0) // message
        .at(119);
    let bytes = cdr(&fix);
    assert_eq!(bytes, e.0);
    assert_eq!(bytes.len(), 119);
    assert_eq!(decode::<PositionFix>(&e.0), fix);
}

#[test]
fn cdr_bearing_measurement_layout() {
    let m = BearingMeasurement {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "ab"),
        receiver_id: 4,
        round: 9,
        bearings: vec![
            Bearing {
                transmitter_id: 0,
                bearing: -1.0,
            },
            Bearing {
                transmitter_id: Bearing::UNKNOWN_ID,
                bearing: 2.0,
            },
        ],
        bearing_stddev: 0.5,
    };
    let mut e = Le::default();
    e.at(0)
        .i32(1)
        .u32(2) // stamp
        .at(8)
        .u32(3)
        .raw(b"ab")
        .u8(0) // frame_id
        .at(15)
        .pad(1)
        .at(16)
        .u16(4) // receiver_id
        .at(18)
        .pad(2)
        .at(20)
        .u32(9) // round
        .at(24)
        .u32(2) // bearings: count
        .at(28)
        .u16(0)
        .pad(2)
        .at(32)
        .f64(-1.0) // bearings[0]
        .at(40)
        .u16(0xFFFF)
        .pad(6)
        .at(48)
        .f64(2.0) // bearings[1]
        .at(56)
        .f64(0.5) // bearing_stddev
        .at(64);
    assert_eq!(cdr(&m), e.0);
    assert_eq!(decode::<BearingMeasurement>(&e.0), m);
}

#[test]
fn cdr_color_and_duration_layout() {
    let c = ColorRGBA {
        r: 1.0,
        g: 0.5,
        b: 0.25,
        a: -2.0,
    };
    let mut e = Le::default();
    e.at(0).f32(1.0).f32(0.5).f32(0.25).f32(-2.0).at(16);
    assert_eq!(cdr(&c), e.0);
    assert_eq!(decode::<ColorRGBA>(&e.0), c);
    let d = RosDuration {
        sec: -2,
        nanosec: 300_000_000,
    };
    let mut e = Le::default();
    e.at(0).i32(-2).u32(300_000_000).at(8);
    assert_eq!(cdr(&d), e.0);
    assert_eq!(decode::<RosDuration>(&e.0), d);
}

#[test]
fn cdr_pose_array_layout() {
    let a = PoseArray {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "a"),
        poses: vec![Pose {
            position: Point::new(1.0, 2.0, 3.0),
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.5,
                w: 0.75,
            },
        }],
    };
    let mut e = Le::default();
    e.at(0)
        .i32(1)
        .u32(2)
        .u32(2)
        .raw(b"a")
        .u8(0) // header, frame_id "a"
        .at(14)
        .pad(2)
        .at(16)
        .u32(1) // poses: count
        .pad(4)
        .at(24)
        .f64(1.0)
        .f64(2.0)
        .f64(3.0)
        .f64(0.0)
        .f64(0.0)
        .f64(0.5)
        .f64(0.75)
        .at(80);
    assert_eq!(cdr(&a), e.0);
    assert_eq!(decode::<PoseArray>(&e.0), a);
}

/// Jazzy's Marker, every field set, against offsets worked out by hand from
/// the `.msg` order and the CDR alignment rules.
#[test]
fn cdr_marker_layout() {
    let m = Marker {
        header: Header::new(Time { sec: 5, nanosec: 6 }, "map"),
        ns: "ab".to_owned(),
        id: -7,
        r#type: Marker::SPHERE_LIST,
        action: Marker::DELETEALL,
        pose: Pose {
            position: Point::new(1.0, 2.0, 3.0),
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
        scale: Vector3::new(0.5, 0.25, 0.125),
        color: ColorRGBA {
            r: 1.0,
            g: 0.0,
            b: 0.5,
            a: 1.0,
        },
        lifetime: RosDuration { sec: 2, nanosec: 9 },
        frame_locked: true,
        points: vec![Point::new(-1.0, -2.0, -3.0)],
        colors: vec![ColorRGBA {
            r: 0.25,
            g: 0.5,
            b: 0.75,
            a: 1.0,
        }],
        texture_resource: "t".to_owned(),
        texture: CompressedImage {
            header: Header::new(Time { sec: 3, nanosec: 4 }, ""),
            format: "png".to_owned(),
            data: vec![0xAB, 0xCD],
        },
        uv_coordinates: vec![UVCoordinate { u: 0.5, v: 0.25 }],
        text: "x".to_owned(),
        mesh_resource: String::new(),
        mesh_file: MeshFile {
            filename: "m".to_owned(),
            data: vec![0xEF],
        },
        mesh_use_embedded_materials: true,
    };
    let mut e = Le::default();
    e.at(0)
        .i32(5)
        .u32(6)
        .u32(4)
        .raw(b"map")
        .u8(0) // header
        .at(16)
        .u32(3)
        .raw(b"ab")
        .u8(0) // ns
        .at(23)
        .pad(1)
        .at(24)
        .i32(-7) // id
        .i32(7) // type SPHERE_LIST
        .i32(3) // action DELETEALL
        .at(36)
        .pad(4)
        .at(40)
        .f64(1.0)
        .f64(2.0)
        .f64(3.0) // pose.position
        .f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(1.0) // pose.orientation
        .at(96)
        .f64(0.5)
        .f64(0.25)
        .f64(0.125) // scale
        .at(120)
        .f32(1.0)
        .f32(0.0)
        .f32(0.5)
        .f32(1.0) // color
        .at(136)
        .i32(2)
        .u32(9) // lifetime
        .at(144)
        .u8(1) // frame_locked
        .pad(3)
        .at(148)
        .u32(1) // points: count, then 8-aligned already
        .at(152)
        .f64(-1.0)
        .f64(-2.0)
        .f64(-3.0)
        .at(176)
        .u32(1) // colors
        .f32(0.25)
        .f32(0.5)
        .f32(0.75)
        .f32(1.0)
        .at(196)
        .u32(2)
        .raw(b"t")
        .u8(0) // texture_resource
        .at(202)
        .pad(2)
        .at(204)
        .i32(3)
        .u32(4)
        .u32(1)
        .u8(0) // texture.header
        .at(217)
        .pad(3)
        .at(220)
        .u32(4)
        .raw(b"png")
        .u8(0) // texture.format
        .at(228)
        .u32(2)
        .u8(0xAB)
        .u8(0xCD) // texture.data
        .at(234)
        .pad(2)
        .at(236)
        .u32(1)
        .f32(0.5)
        .f32(0.25) // uv_coordinates
        .at(248)
        .u32(2)
        .raw(b"x")
        .u8(0) // text
        .at(254)
        .pad(2)
        .at(256)
        .u32(1)
        .u8(0) // mesh_resource ""
        .at(261)
        .pad(3)
        .at(264)
        .u32(2)
        .raw(b"m")
        .u8(0) // mesh_file.filename
        .at(270)
        .pad(2)
        .at(272)
        .u32(1)
        .u8(0xEF) // mesh_file.data
        .at(277)
        .u8(1) // mesh_use_embedded_materials
        .at(278);
    let bytes = cdr(&m);
    assert_eq!(bytes, e.0);
    assert_eq!(decode::<Marker>(&e.0), m);
    // In an array the marker starts after the u32 count: its doubles realign.
    let array = MarkerArray {
        markers: vec![Marker::default()],
    };
    let bytes = cdr(&array);
    assert_eq!(&bytes[0..4], &[1, 0, 0, 0]);
    assert_eq!(decode::<MarkerArray>(&bytes), array);
}

#[test]
fn cdr_px4_trajectory_setpoint_layout() {
    let sp = px4::TrajectorySetpoint {
        timestamp: 0x0102_0304_0506_0708,
        position: [1.0, 2.0, -3.0],
        velocity: [0.5, -0.5, 0.25],
        acceleration: [0.0, 0.125, -0.125],
        jerk: [f32::NAN; 3],
        yaw: 1.5,
        yawspeed: f32::NAN,
    };
    let mut e = Le::default();
    e.at(0).u64(0x0102_0304_0506_0708).at(8);
    for v in [1.0, 2.0, -3.0, 0.5, -0.5, 0.25, 0.0, 0.125, -0.125] {
        e.f32(v);
    }
    e.at(44)
        .f32(f32::NAN)
        .f32(f32::NAN)
        .f32(f32::NAN) // float32[3]: no length prefix
        .at(56)
        .f32(1.5)
        .f32(f32::NAN)
        .at(64);
    assert_eq!(cdr(&sp), e.0);
    let back: px4::TrajectorySetpoint = decode(&e.0);
    assert_eq!(back.position, sp.position);
    assert!(back.jerk.iter().all(|v| v.is_nan()) && back.yawspeed.is_nan());
}

#[test]
fn cdr_px4_offboard_control_mode_layout() {
    let m = px4::OffboardControlMode {
        timestamp: 42,
        position: true,
        velocity: false,
        acceleration: true,
        attitude: false,
        body_rate: false,
        thrust_and_torque: true,
        direct_actuator: false,
    };
    let mut e = Le::default();
    e.at(0).u64(42).at(8);
    for b in [1, 0, 1, 0, 0, 1, 0] {
        e.u8(b);
    }
    e.at(15);
    assert_eq!(cdr(&m), e.0);
    assert_eq!(decode::<px4::OffboardControlMode>(&e.0), m);
}

#[test]
fn cdr_round_trip_every_type() {
    for m in mirrors() {
        if let Err(e) = (m.cdr_round_trip)() {
            panic!("{}/{}: {e}", m.package, m.name);
        }
    }
}

// ---------------------------------------------------------------------------
// Parser
// ---------------------------------------------------------------------------

fn field(name: &str, ros_type: &str, default: Option<&str>) -> MsgField {
    MsgField {
        name: name.to_owned(),
        ros_type: ros_type.to_owned(),
        ty: ros_type.parse().unwrap(),
        default: default.map(str::to_owned),
    }
}

fn constant(name: &str, ros_type: &str, value: &str) -> MsgConstant {
    MsgConstant {
        name: name.to_owned(),
        ros_type: ros_type.to_owned(),
        value: value.to_owned(),
    }
}

#[test]
fn parse_msg_grammar() {
    let text = "# file comment\n\
        \n\
        uint8 MODE_A=1   # trailing comment\n\
        int32 NEG = -5\n\
        string GREETING='hello world'\n\
        bool FLAG=True\n\
        float64 RATIO=2.5e-1\n\
        uint16 HEX=0x1F\n\
        \n\
        std_msgs/Header header\n\
        uint16\t id\n\
        float64[4] covariance\n\
        uint16[] ids\n\
        int32[<=3] bounded [1, 2]\n\
        string<=8 name \"fk\"\n\
        string<=4[<=2] tags ['a', \"b,c\"]\n\
        Bearing[] bearings\n\
        geometry_msgs/Point[2] corners\n\
        float64 w 1\n\
        \x20 # indented comment\n\
        \t# tab-indented comment\n";
    let spec = parse_msg(text).unwrap();
    assert_eq!(
        spec.constants,
        vec![
            constant("MODE_A", "uint8", "1"),
            constant("NEG", "int32", "-5"),
            constant("GREETING", "string", "'hello world'"),
            constant("FLAG", "bool", "True"),
            constant("RATIO", "float64", "2.5e-1"),
            constant("HEX", "uint16", "0x1F"),
        ]
    );
    let values: Vec<ConstValue> = spec
        .constants
        .iter()
        .map(|c| c.typed_value().unwrap())
        .collect();
    assert_eq!(
        values,
        vec![
            ConstValue::UInt8(1),
            ConstValue::Int32(-5),
            ConstValue::String("hello world".into()),
            ConstValue::Bool(true),
            ConstValue::Float64(0.25),
            ConstValue::UInt16(31),
        ]
    );
    assert_eq!(
        spec.fields,
        vec![
            field("header", "std_msgs/Header", None),
            field("id", "uint16", None),
            field("covariance", "float64[4]", None),
            field("ids", "uint16[]", None),
            field("bounded", "int32[<=3]", Some("[1, 2]")),
            field("name", "string<=8", Some("\"fk\"")),
            field("tags", "string<=4[<=2]", Some("['a', \"b,c\"]")),
            field("bearings", "Bearing[]", None),
            field("corners", "geometry_msgs/Point[2]", None),
            field("w", "float64", Some("1")),
        ]
    );
    let ty = |i: usize| spec.fields[i].ty.clone();
    assert_eq!(
        ty(0).base,
        BaseType::Message {
            package: Some("std_msgs".into()),
            name: "Header".into()
        }
    );
    assert_eq!(ty(2).array, ArrayKind::Fixed(4));
    assert_eq!(ty(3).array, ArrayKind::Unbounded);
    assert_eq!(ty(4).array, ArrayKind::Bounded(3));
    assert_eq!(ty(5).base, BaseType::String { bound: Some(8) });
    assert_eq!(
        ty(6),
        MsgType {
            base: BaseType::String { bound: Some(4) },
            array: ArrayKind::Bounded(2)
        }
    );
    assert_eq!(
        ty(7).base,
        BaseType::Message {
            package: None,
            name: "Bearing".into()
        }
    );
    assert_eq!(
        ty(7).resolve("formation_keeping"),
        Some(("formation_keeping", "Bearing"))
    );
    assert_eq!(
        ty(8).resolve("formation_keeping"),
        Some(("geometry_msgs", "Point"))
    );
    assert_eq!(ty(1).resolve("formation_keeping"), None);
    assert_eq!(
        spec.fields[4].default_value().unwrap(),
        Some(DefaultValue::Array(vec![
            ConstValue::Int32(1),
            ConstValue::Int32(2)
        ]))
    );
    assert_eq!(
        spec.fields[6].default_value().unwrap(),
        Some(DefaultValue::Array(vec![
            ConstValue::String("a".into()),
            ConstValue::String("b,c".into())
        ]))
    );
    assert_eq!(
        spec.fields[9].default_value().unwrap(),
        Some(DefaultValue::Scalar(ConstValue::Float64(1.0)))
    );
}

#[test]
fn parse_msg_hash_always_starts_a_comment() {
    // As in rosidl_adapter, `#` starts a comment even inside quotes.
    let spec = parse_msg("string S=\"a#b\"\n").unwrap();
    assert_eq!(spec.constants, vec![constant("S", "string", "\"a")]);
}

#[test]
fn parse_msg_rejects_invalid_lines() {
    let cases = [
        ("int32\n", 1, "not followed by a name"),
        ("int32 a\n  int32 x\n", 2, "indented"),
        ("int32 X\n", 1, "invalid field name"),
        ("int32 x_\n", 1, "invalid field name"),
        ("int32 a__b\n", 1, "invalid field name"),
        ("int32 a\nint32 a\n", 2, "duplicate field"),
        ("int32 A=1\nint32 A=2\n", 2, "duplicate constant"),
        ("int32 a_b=1\n", 1, "invalid constant name"),
        ("int32[0] x\n", 1, "must be an integer > 0"),
        ("int32[<=0] x\n", 1, "must be an integer > 0"),
        ("int32[-1] x\n", 1, "must be an integer > 0"),
        ("string<=0 s\n", 1, "must be an integer > 0"),
        ("int32[ x\n", 1, "invalid type"),
        ("int32] x\n", 1, "no `[`"),
        ("a/b/Type x\n", 1, "expected `pkg/Type`"),
        ("Bad-Pkg/Type x\n", 1, "invalid package name"),
        ("pkg/lower x\n", 1, "invalid type"),
        ("Foo_Bar x\n", 1, "invalid type"),
        ("time t\n", 1, "builtin_interfaces/Time"),
        ("int32[] A=1\n", 1, "must be a primitive type"),
        ("geometry_msgs/Point A=1\n", 1, "must be a primitive type"),
        ("string<=3 A=ab\n", 1, "must not be bounded"),
        ("uint8 A=256\n", 1, "integer in [0, 255]"),
        ("int8 A=-129\n", 1, "integer in [-128, 127]"),
        ("uint16 A=1.5\n", 1, "integer in"),
        ("bool B=2\n", 1, "true / 1 / false / 0"),
        ("float64 F=abc\n", 1, "not a float64"),
        ("string S='a'b'\n", 1, "inner quotes"),
        (
            "geometry_msgs/Point p 0\n",
            1,
            "only allowed for primitive types",
        ),
        ("int32[2] a [1]\n", 1, "needs exactly 2"),
        ("int32[<=1] a [1, 2]\n", 1, "at most 1"),
        ("int32[] a 1\n", 1, "must start with `[`"),
        ("string<=3 s 'abcd'\n", 1, "more than the bound 3"),
        ("uint8 a 300\n", 1, "integer in [0, 255]"),
    ];
    for (text, line, reason) in cases {
        match parse_msg(text) {
            Ok(spec) => panic!("accepted {text:?}: {spec:?}"),
            Err(WireError::Parse {
                line: got_line,
                reason: got,
                ..
            }) => {
                assert_eq!(got_line, line, "{text:?}: {got}");
                assert!(got.contains(reason), "{text:?}: `{got}` lacks `{reason}`");
            }
            Err(other) => panic!("{text:?}: unexpected {other:?}"),
        }
    }
}

#[test]
fn parse_msg_accepts_ros_value_forms() {
    let spec = parse_msg(
        "int8 A=-0x10\nuint8 B=0b101\nuint32 C=0o17\nint64 D=+42\nbool E=FALSE\n\
         float32 F=1\nfloat64 G=-inf\nchar H=65\nbyte I=255\nstring J=\nstring K=\"\"\n",
    )
    .unwrap();
    let values: Vec<ConstValue> = spec
        .constants
        .iter()
        .map(|c| c.typed_value().unwrap())
        .collect();
    assert_eq!(
        values,
        vec![
            ConstValue::Int8(-16),
            ConstValue::UInt8(5),
            ConstValue::UInt32(15),
            ConstValue::Int64(42),
            ConstValue::Bool(false),
            ConstValue::Float32(1.0),
            ConstValue::Float64(f64::NEG_INFINITY),
            ConstValue::Char(65),
            ConstValue::Byte(255),
            ConstValue::String("".into()),
            ConstValue::String("".into()),
        ]
    );
    assert_eq!(parse_msg("").unwrap(), MsgSpec::default());
    assert_eq!(parse_msg("# only\n\n   \n").unwrap(), MsgSpec::default());
    // CRLF line endings.
    assert_eq!(
        parse_msg("uint16 a\r\nfloat64 b\r\n").unwrap().fields,
        vec![field("a", "uint16", None), field("b", "float64", None)]
    );
}

#[test]
fn msg_type_display_round_trips() {
    for text in [
        "bool",
        "uint8[4]",
        "float64[]",
        "int32[<=5]",
        "string",
        "string<=10",
        "string<=10[<=3]",
        "wstring<=2[2]",
        "Bearing[]",
        "geometry_msgs/Point",
        "nav_msgs/Path[<=1]",
    ] {
        let ty: MsgType = text.parse().unwrap();
        assert_eq!(ty.to_string(), text);
    }
    assert!("".parse::<MsgType>().is_err());
    assert!("uint8[x]".parse::<MsgType>().is_err());
}

#[test]
fn check_mirror_reports_differences() {
    let swapped =
        parse_msg("uint16 UNKNOWN_ID=65535\nfloat64 bearing\nuint16 transmitter_id\n").unwrap();
    let err = check_mirror::<Bearing>(&swapped).unwrap_err();
    assert!(matches!(err, WireError::Mismatch { .. }), "{err:?}");
    assert!(err.to_string().contains("field 0"), "{err}");
    let retyped =
        parse_msg("uint16 UNKNOWN_ID=65535\nuint32 transmitter_id\nfloat64 bearing\n").unwrap();
    assert!(check_mirror::<Bearing>(&retyped).is_err());
    let extra = parse_msg(
        "uint16 UNKNOWN_ID=65535\nuint16 transmitter_id\nfloat64 bearing\nfloat64 stddev\n",
    )
    .unwrap();
    assert!(check_mirror::<Bearing>(&extra).is_err());
    let value =
        parse_msg("uint16 UNKNOWN_ID=65534\nuint16 transmitter_id\nfloat64 bearing\n").unwrap();
    let err = check_mirror::<Bearing>(&value).unwrap_err();
    assert!(err.to_string().contains("constant 0"), "{err}");
    let missing = parse_msg("uint16 transmitter_id\nfloat64 bearing\n").unwrap();
    assert!(check_mirror::<Bearing>(&missing).is_err());
    let good =
        parse_msg("uint16 UNKNOWN_ID=0xFFFF\nuint16 transmitter_id\nfloat64 bearing\n").unwrap();
    assert_eq!(check_mirror::<Bearing>(&good), Ok(()));
}

// ---------------------------------------------------------------------------
// Conversions
// ---------------------------------------------------------------------------

#[test]
fn point_vector2_conversions() {
    assert_eq!(
        Point::from(Vector2::new(1.5, -2.0)),
        Point::new(1.5, -2.0, 0.0)
    );
    assert_eq!(
        Vector2::try_from(Point::new(1.5, -2.0, 7.0)),
        Ok(Vector2::new(1.5, -2.0))
    );
    let err = Vector2::try_from(Point::new(f64::NAN, 0.0, 0.0)).unwrap_err();
    assert!(matches!(err, WireError::NonFinite { ref field, .. } if field == "x"));
    let err = Vector2::try_from(Point::new(0.0, f64::INFINITY, 0.0)).unwrap_err();
    assert!(err.to_string().contains("y = inf"), "{err}");
    assert_eq!(
        Vector3::from(Vector2::new(0.5, 0.25)),
        Vector3::new(0.5, 0.25, 0.0)
    );
    assert_eq!(
        Vector2::try_from(Vector3::new(0.5, 0.25, 1.0)),
        Ok(Vector2::new(0.5, 0.25))
    );
    assert!(Vector2::try_from(Vector3::new(0.0, f64::NAN, 0.0)).is_err());
}

#[test]
fn time_from_secs_f64() {
    let t = |s: f64| Time::from_secs_f64(s).map(|t| (t.sec, t.nanosec));
    assert_eq!(t(1.7), Ok((1, 700_000_000)));
    assert_eq!(t(-1.7), Ok((-2, 300_000_000)));
    assert_eq!(t(0.0), Ok((0, 0)));
    assert_eq!(t(0.999_999_999_9), Ok((1, 0)));
    assert_eq!(t(-0.000_000_000_1), Ok((0, 0)));
    assert_eq!(t(f64::from(i32::MIN)), Ok((i32::MIN, 0)));
    assert_eq!(t(f64::from(i32::MAX) + 0.5), Ok((i32::MAX, 500_000_000)));
    assert_eq!(
        Time::try_from(2.25),
        Ok(Time {
            sec: 2,
            nanosec: 250_000_000
        })
    );
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(
            matches!(Time::from_secs_f64(bad), Err(WireError::NonFinite { .. })),
            "{bad}"
        );
    }
    for bad in [
        2_147_483_648.0,
        f64::from(i32::MAX) + 0.999_999_999_9,
        -2_147_483_649.0,
    ] {
        assert!(
            matches!(Time::from_secs_f64(bad), Err(WireError::OutOfRange { .. })),
            "{bad}"
        );
    }
    let t = Time {
        sec: -2,
        nanosec: 300_000_000,
    };
    assert!((t.as_secs_f64() + 1.7).abs() < 1e-12);
    assert_eq!(t.as_nanos(), -1_700_000_000);
}

#[test]
fn time_duration_conversions() {
    let d = Duration::new(1_700_000_000, 123_456_789);
    let t = Time::try_from(d).unwrap();
    assert_eq!(
        t,
        Time {
            sec: 1_700_000_000,
            nanosec: 123_456_789
        }
    );
    assert_eq!(Duration::try_from(t), Ok(d));
    let err = Time::try_from(Duration::from_secs(1 << 31)).unwrap_err();
    assert!(err.to_string().contains("sec = 2147483648"), "{err}");
    let err = Duration::try_from(Time {
        sec: -1,
        nanosec: 0,
    })
    .unwrap_err();
    assert!(err.to_string().contains("sec = -1"), "{err}");
    let err = Duration::try_from(Time {
        sec: 0,
        nanosec: 1_000_000_000,
    })
    .unwrap_err();
    assert!(err.to_string().contains("nanosec = 1000000000"), "{err}");
    assert!(Time::new(0, 999_999_999).is_ok());
    assert!(Time::new(0, 1_000_000_000).is_err());
}

#[test]
fn covariance_matrix_round_trip() {
    let m = Matrix2::new(1.0, 2.0, 3.0, 4.0); // rows (1, 2), (3, 4)
    assert_eq!(matrix2_to_row_major(&m), [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(row_major_to_matrix2(&[1.0, 2.0, 3.0, 4.0]), m);
    let mut fix = PositionFix::sample();
    fix.set_covariance_matrix(&m);
    assert_eq!(fix.covariance, [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(fix.covariance_matrix(), m);
    assert_eq!(fix.covariance_matrix()[(0, 1)], 2.0);
}

// ---------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------

/// Asserts a rejection whose message names `field` and `value`.
fn rejected(result: Result<(), WireError>, field: &str, value: &str) -> WireError {
    let err = match result {
        Ok(()) => panic!("expected a rejection of {field} = {value}"),
        Err(e) => e,
    };
    let text = err.to_string();
    assert!(
        text.contains(field) && text.contains(value),
        "`{text}` should name `{field}` and `{value}`"
    );
    err
}

#[test]
fn samples_pass_validation() {
    assert_eq!(BearingMeasurement::sample().validate(), Ok(()));
    assert_eq!(LeaderAssignment::sample().validate(), Ok(()));
    assert_eq!(PositionFix::sample().validate(), Ok(()));
    assert_eq!(EndpointTarget::sample().validate(), Ok(()));
    assert_eq!(TrajectorySetpoint::sample().validate(), Ok(()));
    assert_eq!(Header::sample().validate(), Ok(()));
    assert_eq!(Time::sample().validate(), Ok(()));
}

#[test]
fn bearing_measurement_rejects_non_finite_bearing() {
    let mut m = BearingMeasurement::sample();
    m.bearings[1].bearing = f64::NAN;
    let e = rejected(m.validate(), "bearings[1].bearing", "NaN");
    assert!(matches!(e, WireError::NonFinite { .. }));
    m.bearings[1].bearing = f64::NEG_INFINITY;
    rejected(m.validate(), "bearings[1].bearing", "-inf");
}

#[test]
fn bearing_measurement_rejects_bad_stddev() {
    let mut m = BearingMeasurement::sample();
    m.bearing_stddev = f64::NAN;
    rejected(m.validate(), "bearing_stddev", "NaN");
    m.bearing_stddev = f64::INFINITY;
    rejected(m.validate(), "bearing_stddev", "inf");
    m.bearing_stddev = -0.1;
    let e = rejected(m.validate(), "bearing_stddev", "-0.1");
    assert!(matches!(e, WireError::OutOfRange { .. }));
    m.bearing_stddev = 0.0;
    assert_eq!(m.validate(), Ok(()));
}

#[test]
fn bearing_measurement_rejects_bearing_outside_pi() {
    let mut m = BearingMeasurement::sample();
    m.bearings[0].bearing = 3.2;
    let e = rejected(m.validate(), "bearings[0].bearing", "3.2");
    assert!(matches!(e, WireError::OutOfRange { .. }));
    m.bearings[0].bearing = -3.2;
    rejected(m.validate(), "bearings[0].bearing", "-3.2");
    m.bearings[0].bearing = PI + 2e-9;
    rejected(m.validate(), "bearings[0].bearing", "3.14159");
    for ok in [PI, -PI, PI + 5e-10, -PI - 5e-10] {
        m.bearings[0].bearing = ok;
        assert_eq!(m.validate(), Ok(()), "{ok}");
    }
}

#[test]
fn bearing_measurement_rejects_empty_bearings() {
    let mut m = BearingMeasurement::sample();
    m.bearings.clear();
    let e = rejected(m.validate(), "bearings", "[]");
    assert!(matches!(e, WireError::Empty { .. }));
}

#[test]
fn bearing_measurement_rejects_duplicate_transmitter() {
    let mut m = BearingMeasurement::sample();
    m.bearings[2].transmitter_id = 0;
    let e = rejected(m.validate(), "bearings[2].transmitter_id", "0");
    assert!(e.to_string().contains("bearings[0].transmitter_id"), "{e}");
    assert!(matches!(e, WireError::Duplicate { .. }));
}

#[test]
fn bearing_measurement_allows_repeated_unknown_transmitters() {
    let mut m = BearingMeasurement::sample();
    for b in &mut m.bearings {
        b.transmitter_id = Bearing::UNKNOWN_ID;
    }
    assert_eq!(m.validate(), Ok(()));
}

#[test]
fn bearing_measurement_rejects_receiver_as_own_transmitter() {
    let mut m = BearingMeasurement::sample();
    m.bearings[1].transmitter_id = m.receiver_id;
    let e = rejected(m.validate(), "bearings[1].transmitter_id", "4");
    assert!(e.to_string().contains("receiver_id"), "{e}");
    assert!(matches!(e, WireError::SelfReference { .. }));
}

#[test]
fn bearing_measurement_rejects_too_many_bearings() {
    let mut m = BearingMeasurement::sample();
    m.bearings = vec![
        Bearing {
            transmitter_id: Bearing::UNKNOWN_ID,
            bearing: 0.0,
        };
        MAX_BEARINGS
    ];
    assert_eq!(m.validate(), Ok(()));
    m.bearings.push(m.bearings[0]);
    let e = rejected(m.validate(), "bearings", "257");
    assert!(matches!(e, WireError::TooLong { max: 256, .. }));
    let small = Limits {
        max_bearings: 2,
        ..Limits::default()
    };
    rejected(
        BearingMeasurement::sample().validate_with(&small),
        "bearings",
        "3",
    );
}

#[test]
fn bearing_measurement_rejects_bad_header_and_receiver() {
    let mut m = BearingMeasurement::sample();
    m.header.stamp.nanosec = 1_000_000_000;
    rejected(m.validate(), "header.stamp.nanosec", "1000000000");
    let mut m = BearingMeasurement::sample();
    m.receiver_id = Bearing::UNKNOWN_ID;
    rejected(m.validate(), "receiver_id", "65535");
}

#[test]
fn leader_assignment_rejects_length_mismatch() {
    let mut a = LeaderAssignment::sample();
    a.transmitter_positions.pop();
    let e = rejected(a.validate(), "transmitter_positions", "2");
    assert!(e.to_string().contains("transmitter_ids has 3"), "{e}");
    assert!(matches!(e, WireError::LengthMismatch { .. }));
}

#[test]
fn leader_assignment_rejects_non_finite_position() {
    let mut a = LeaderAssignment::sample();
    a.transmitter_positions[1].y = f64::NAN;
    rejected(a.validate(), "transmitter_positions[1].y", "NaN");
    let mut a = LeaderAssignment::sample();
    a.transmitter_positions[2].z = f64::INFINITY;
    rejected(a.validate(), "transmitter_positions[2].z", "inf");
}

#[test]
fn leader_assignment_rejects_duplicate_transmitters() {
    let mut a = LeaderAssignment::sample();
    a.transmitter_ids[2] = 1;
    let e = rejected(a.validate(), "transmitter_ids[2]", "1");
    assert!(matches!(e, WireError::Duplicate { .. }));
    let mut a = LeaderAssignment::sample();
    a.transmitter_ids[1] = Bearing::UNKNOWN_ID;
    rejected(a.validate(), "transmitter_ids[1]", "65535");
}

#[test]
fn leader_assignment_rejects_receiver_that_transmits() {
    let mut a = LeaderAssignment::sample();
    a.plans[0].receiver_id = 2;
    let e = rejected(a.validate(), "plans[0].receiver_id", "2");
    assert!(e.to_string().contains("transmitter_ids[2]"), "{e}");
}

#[test]
fn leader_assignment_rejects_plan_listing_itself() {
    let mut a = LeaderAssignment::sample();
    a.plans[1].transmitter_ids.push(5);
    let e = rejected(a.validate(), "plans[1].transmitter_ids[2]", "5");
    assert!(matches!(e, WireError::SelfReference { .. }));
}

#[test]
fn leader_assignment_rejects_plan_with_unknown_transmitter() {
    let mut a = LeaderAssignment::sample();
    a.plans[2].transmitter_ids.push(9);
    let e = rejected(a.validate(), "plans[2].transmitter_ids[3]", "9");
    assert!(
        e.to_string().contains("not listed in transmitter_ids"),
        "{e}"
    );
    assert!(matches!(e, WireError::UnknownReference { .. }));
}

#[test]
fn leader_assignment_rejects_bad_plans() {
    let mut a = LeaderAssignment::sample();
    a.plans[2].transmitter_ids = vec![0, 1, 1];
    rejected(a.validate(), "plans[2].transmitter_ids[2]", "1");
    let mut a = LeaderAssignment::sample();
    a.plans[0].transmitter_ids = vec![1, 0];
    let e = rejected(a.validate(), "plans[0].transmitter_ids[0]", "1");
    assert!(e.to_string().contains("centre"), "{e}");
    let mut a = LeaderAssignment::sample();
    a.plans[1].receiver_id = 4;
    let e = rejected(a.validate(), "plans[1].receiver_id", "4");
    assert!(matches!(e, WireError::Duplicate { .. }));
    let mut a = LeaderAssignment::sample();
    a.plans[0].transmitter_ids.clear();
    rejected(a.validate(), "plans[0].transmitter_ids", "[]");
    let mut a = LeaderAssignment::sample();
    a.plans[0].receiver_id = Bearing::UNKNOWN_ID;
    rejected(a.validate(), "plans[0].receiver_id", "65535");
    let mut a = LeaderAssignment::sample();
    a.plans.clear();
    assert_eq!(a.validate(), Ok(()));
}

#[test]
fn leader_assignment_rejects_sizes_above_max() {
    let mut a = LeaderAssignment::sample();
    a.transmitter_ids = (100..100 + 257).collect();
    a.transmitter_positions = vec![Point::default(); 257];
    let e = rejected(a.validate(), "transmitter_ids", "257");
    assert!(matches!(e, WireError::TooLong { max: 256, .. }));
    let mut a = LeaderAssignment::sample();
    a.plans = (0..257)
        .map(|i| ListenPlan {
            receiver_id: 10 + i,
            transmitter_ids: vec![0],
        })
        .collect();
    rejected(a.validate(), "plans", "257");
    a.plans.truncate(MAX_PLANS);
    assert_eq!(a.validate(), Ok(()));
    let small = Limits {
        max_plans: 2,
        max_transmitters: 2,
        ..Limits::default()
    };
    rejected(
        LeaderAssignment::sample().validate_with(&small),
        "transmitter_ids",
        "3",
    );
}

#[test]
fn leader_assignment_rejects_bad_scalars() {
    let mut a = LeaderAssignment::sample();
    a.transmitter_ids.clear();
    a.transmitter_positions.clear();
    rejected(a.validate(), "transmitter_ids", "[]");
    let mut a = LeaderAssignment::sample();
    a.distance_weight = -1.0;
    rejected(a.validate(), "distance_weight", "-1");
    let mut a = LeaderAssignment::sample();
    a.angle_weight = f64::NAN;
    rejected(a.validate(), "angle_weight", "NaN");
    let mut a = LeaderAssignment::sample();
    a.objective = f64::INFINITY;
    rejected(a.validate(), "objective", "inf");
}

#[test]
fn position_fix_rejects_non_finite_when_ok() {
    let mut f = PositionFix::sample();
    f.position.x = f64::NAN;
    let e = rejected(f.validate(), "position.x", "NaN");
    assert!(matches!(e, WireError::NonFinite { .. }));
    let mut f = PositionFix::sample();
    f.covariance[2] = f64::INFINITY;
    rejected(f.validate(), "covariance[2]", "inf");
    let mut f = PositionFix::sample();
    f.residual_rms = f64::NAN;
    rejected(f.validate(), "residual_rms", "NaN");
    let mut f = PositionFix::sample();
    f.gdop = -1.0;
    rejected(f.validate(), "gdop", "-1");
}

#[test]
fn position_fix_allows_nan_when_not_ok() {
    let mut f = PositionFix::sample();
    f.status = PositionFix::STATUS_DEGENERATE;
    f.position = Point::new(f64::NAN, f64::NAN, f64::NAN);
    f.heading = f64::NAN;
    f.covariance = [f64::NAN; 4];
    f.residual_rms = f64::NAN;
    f.gdop = f64::INFINITY;
    f.message = "geometry degenerate".to_owned();
    assert_eq!(f.validate(), Ok(()));
}

#[test]
fn position_fix_rejects_bad_covariance_when_ok() {
    let mut f = PositionFix::sample();
    f.covariance = [1.0, 0.5, 0.4, 1.0];
    let e = rejected(f.validate(), "covariance", "0.4");
    assert!(e.to_string().contains("not symmetric"), "{e}");
    f.covariance = [1.0, 2.0, 2.0, 1.0];
    let e = rejected(f.validate(), "covariance", "2.0");
    assert!(e.to_string().contains("positive semi-definite"), "{e}");
    f.covariance = [-1.0, 0.0, 0.0, 1.0];
    rejected(f.validate(), "covariance", "-1.0");
    for ok in [
        [0.0; 4],
        [1e-12, 0.0, 0.0, 1e-12],
        [1.0, 0.5, 0.5 + 1e-12, 1.0],
        [1.0, 1.0, 1.0, 1.0],
    ] {
        f.covariance = ok;
        assert_eq!(f.validate(), Ok(()), "{ok:?}");
    }
    f.covariance = [1.0, 2.0, 2.0, 1.0];
    f.status = PositionFix::STATUS_AMBIGUOUS;
    assert_eq!(f.validate(), Ok(()));
}

#[test]
fn position_fix_rejects_unknown_status_and_bad_ids() {
    let mut f = PositionFix::sample();
    f.status = 6;
    let e = rejected(f.validate(), "status", "6");
    assert!(matches!(e, WireError::OutOfRange { .. }));
    let mut f = PositionFix::sample();
    f.transmitter_ids = vec![0, 4];
    rejected(f.validate(), "transmitter_ids[1]", "4");
    let mut f = PositionFix::sample();
    f.transmitter_ids = vec![1, 1];
    rejected(f.validate(), "transmitter_ids[1]", "1");
    f.transmitter_ids = vec![Bearing::UNKNOWN_ID, Bearing::UNKNOWN_ID];
    assert_eq!(f.validate(), Ok(()));
}

#[test]
fn position_fix_heading_may_be_nan_but_not_infinite() {
    let mut f = PositionFix::sample();
    f.heading = f64::NAN;
    assert_eq!(f.validate(), Ok(()));
    f.heading = f64::INFINITY;
    rejected(f.validate(), "heading", "inf");
}

#[test]
fn endpoint_target_rejects_non_finite_points() {
    let mut t = EndpointTarget::sample();
    t.start.x = f64::NAN;
    rejected(t.validate(), "start.x", "NaN");
    let mut t = EndpointTarget::sample();
    t.target.y = f64::NEG_INFINITY;
    rejected(t.validate(), "target.y", "-inf");
}

#[test]
fn endpoint_target_rejects_bad_probability() {
    let mut t = EndpointTarget::sample();
    t.constraint_probability = 1.5;
    let e = rejected(t.validate(), "constraint_probability", "1.5");
    assert!(matches!(e, WireError::OutOfRange { .. }));
    t.constraint_probability = -0.1;
    rejected(t.validate(), "constraint_probability", "-0.1");
    t.constraint_probability = f64::NAN;
    rejected(t.validate(), "constraint_probability", "NaN");
    for ok in [0.0, 1.0] {
        t.constraint_probability = ok;
        assert_eq!(t.validate(), Ok(()));
    }
}

#[test]
fn endpoint_target_rejects_invalid_time() {
    let mut t = EndpointTarget::sample();
    t.arrival_time.nanosec = 1_000_000_000;
    rejected(t.validate(), "arrival_time.nanosec", "1000000000");
    let mut t = EndpointTarget::sample();
    t.header.stamp.nanosec = u32::MAX;
    rejected(t.validate(), "header.stamp.nanosec", "4294967295");
}

#[test]
fn endpoint_target_rejects_bad_cost_and_samples() {
    let mut t = EndpointTarget::sample();
    t.expected_cost = -0.5;
    rejected(t.validate(), "expected_cost", "-0.5");
    let mut t = EndpointTarget::sample();
    t.samples = 0;
    rejected(t.validate(), "samples", "0");
}

#[test]
fn trajectory_setpoint_rejects_non_finite() {
    let mut s = TrajectorySetpoint::sample();
    s.jerk.z = f64::INFINITY;
    rejected(s.validate(), "jerk.z", "inf");
    let mut s = TrajectorySetpoint::sample();
    s.velocity.x = f64::NAN;
    rejected(s.validate(), "velocity.x", "NaN");
}

#[test]
fn leader_assignment_covariances_must_be_four_per_transmitter_and_psd() {
    let mut a = LeaderAssignment::sample();
    a.transmitter_covariances.pop();
    let e = a.validate().unwrap_err().to_string();
    assert!(e.contains("transmitter_covariances"), "{e}");
    let mut a = LeaderAssignment::sample();
    a.transmitter_covariances[4] = -1.0;
    let e = a.validate().unwrap_err().to_string();
    assert!(e.contains("transmitter_covariances[4..8]"), "{e}");
    let mut a = LeaderAssignment::sample();
    a.transmitter_covariances[9] = 0.3;
    assert!(a.validate().is_err(), "asymmetric");
    let mut a = LeaderAssignment::sample();
    a.transmitter_covariances.clear();
    assert!(a.validate().is_ok(), "empty means not known");
    // Large finite entries: the determinant, -3e400, overflowed to NaN and
    // the assignment passed.
    let mut a = LeaderAssignment::sample();
    a.transmitter_covariances[4..8].copy_from_slice(&[1e200, 2e200, 2e200, 1e200]);
    let e = a.validate().unwrap_err().to_string();
    assert!(
        e.contains("transmitter_covariances[4..8]") && e.contains("positive semi-definite"),
        "{e}"
    );
    a.transmitter_covariances[4..8].copy_from_slice(&[2e200, 1e200, 1e200, 2e200]);
    assert_eq!(a.validate(), Ok(()), "a valid large one passes");
}

#[test]
fn leader_assignment_member_targets_must_be_valid_earlier_and_once_each() {
    assert_eq!(LeaderAssignment::sample().validate(), Ok(()));
    // A relayed target is checked as a target, named by its place.
    let mut a = LeaderAssignment::sample();
    a.member_targets[1].target.y = f64::NAN;
    rejected(a.validate(), "member_targets[1].target.y", "NaN");
    let mut a = LeaderAssignment::sample();
    a.member_targets[0].arrival_time.nanosec = 1_000_000_000;
    rejected(
        a.validate(),
        "member_targets[0].arrival_time.nanosec",
        "1000000000",
    );
    let mut a = LeaderAssignment::sample();
    a.member_targets[1].samples = 0;
    rejected(a.validate(), "member_targets[1].samples", "0");
    // It answers an earlier round: one of this round (or later) is no move yet.
    let mut a = LeaderAssignment::sample();
    a.member_targets[1].round = a.round;
    rejected(a.validate(), "member_targets[1].round", "7");
    // One UAV's move of one round once.
    let mut a = LeaderAssignment::sample();
    a.member_targets[1].uav_id = a.member_targets[0].uav_id;
    let e = a.validate().unwrap_err();
    assert!(
        matches!(&e, WireError::Duplicate { field, first, .. }
            if field == "member_targets[1]" && first == "member_targets[0]"),
        "{e}"
    );
    // The same UAV's moves of two rounds are two moves.
    a.member_targets[1].round = 5;
    assert_eq!(a.validate(), Ok(()));
    // At most as many as plans.
    let mut a = LeaderAssignment::sample();
    a.member_targets = (0..=formation_keeping::wire::MAX_PLANS as u32)
        .map(|r| EndpointTarget {
            round: r % 7,
            uav_id: 1 + (r / 7) as u16,
            ..EndpointTarget::sample()
        })
        .collect();
    assert!(
        matches!(a.validate(), Err(WireError::TooLong { ref field, .. }) if field == "member_targets"),
        "{:?}",
        a.validate()
    );
    a.member_targets.pop();
    assert_eq!(a.validate(), Ok(()));
}

#[test]
fn formation_truth_refuses_what_a_truth_cannot_be() {
    assert_eq!(FormationTruth::sample().validate(), Ok(()));
    let mut t = FormationTruth::sample();
    t.true_positions.pop();
    assert!(matches!(
        t.validate(),
        Err(WireError::LengthMismatch { .. })
    ));
    let mut t = FormationTruth::sample();
    t.uav_ids[2] = 1;
    assert!(t.validate().is_err(), "a UAV listed twice");
    let mut t = FormationTruth::sample();
    t.true_positions[1].y = f64::INFINITY;
    assert!(
        matches!(t.validate(), Err(WireError::NonFinite { field, .. }) if field == "true_positions[1].y")
    );
    let mut t = FormationTruth::sample();
    t.rms_position_error = -1.0;
    assert!(t.validate().is_err());
    let mut t = FormationTruth::sample();
    t.uav_ids = vec![0; 1_000_000];
    t.true_positions = vec![Point::default(); 1_000_000];
    assert!(matches!(t.validate(), Err(WireError::TooLong { .. })));
}

/// Test idea: the trajectory node sends setpoints with the separation
/// statuses (2 and 3) that TrajectorySetpoint.msg defines, and `validate`
/// refused them, so a consumer validating as the nodes do dropped the very
/// setpoints that hold or report a conflict. Every constant passes; the
/// next value is refused, naming the field.
#[test]
fn every_setpoint_status_the_msg_defines_is_valid() {
    let mut s = TrajectorySetpoint::sample();
    for status in [
        TrajectorySetpoint::STATUS_ON_TIME,
        TrajectorySetpoint::STATUS_STRETCHED,
        TrajectorySetpoint::STATUS_SEPARATION_HOLD,
        TrajectorySetpoint::STATUS_SEPARATION_CONFLICT,
    ] {
        s.status = status;
        assert_eq!(s.validate(), Ok(()), "status {status}");
    }
    s.status = TrajectorySetpoint::STATUS_SEPARATION_CONFLICT + 1;
    let e = rejected(s.validate(), "status", "4");
    assert!(
        e.to_string().contains("STATUS_SEPARATION_CONFLICT (3)"),
        "{e}"
    );
}
