//! REP-2011 type hashes (`RIHS01_<sha256 hex>`) of the types we publish.
//!
//! ROS 2 (Iron and later) hashes every interface from its *type description*:
//! the type's name and fields, each field's `type_description_interfaces/FieldType`
//! (type id, capacity, string capacity, nested type name), plus the descriptions
//! of every type it refers to, directly or not, sorted by name. The description
//! is written as JSON exactly as `rosidl_generator_type_description`'s
//! `calculate_type_hash` writes it (`json.dumps` with `", "` and `": "`
//! separators, keys in declaration order, no default values) and hashed with
//! SHA-256. Comments and constants are not part of the hash; field names, field
//! order, types, array kinds and bounds are.
//!
//! Jazzy's RMWs advertise the hash of each reader's and writer's type in its
//! USER_DATA QoS as `typehash=RIHS01_<hex>;` ([`TypeHash::user_data`]) and
//! warn when a discovered endpoint has none. RustDDS 0.15 sends no USER_DATA:
//! `docs/type_hashes.md` says what advertising them would take.
//!
//! The descriptions come from one source each: our own types from the `.msg`
//! files in `msg/` (compiled in, parsed by [`crate::wire::parse_msg`]), the
//! standard ones from the field tables of their mirrors in [`crate::wire`]
//! ([`WireType::fields`]) or, for types only ros2-client publishes, from the
//! tables here. A new published type is one more line in
//! [`TypeRegistry::package`] and one more row of [`PUBLISHED`].

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::io;
use std::str::FromStr;

use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::wire::{
    self, ArrayKind, BaseType, Field, MsgSpec, MsgType, Primitive, WireError, WireType,
};

/// The prefix of a version-1 hash string.
pub const RIHS01_PREFIX: &str = "RIHS01_";
/// The USER_DATA key under which ROS 2 RMWs advertise a type hash.
pub const USER_DATA_KEY: &str = "typehash";
/// The field rosidl adds to a message without fields (IDL structs cannot be empty).
pub const EMPTY_STRUCT_FIELD: &str = "structure_needs_at_least_one_member";

/// Everything that can go wrong while describing or hashing a type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TypeHashError {
    /// A type name is not of the form `pkg/msg/Name`.
    #[error("type name `{0}`: expected `package/msg/Name`")]
    BadTypeName(String),
    /// A type refers to a type the registry does not know.
    #[error("{type_name} is not known (referred to by {referred_by})")]
    UnknownType {
        type_name: String,
        referred_by: String,
    },
    /// A type is registered twice with different fields.
    #[error("{type_name} is registered twice with different fields")]
    Conflict { type_name: String },
    /// A field's name or type cannot be described.
    #[error("{type_name}.{field}: `{ros_type}`: {reason}")]
    BadField {
        type_name: String,
        field: String,
        ros_type: String,
        reason: String,
    },
    /// A `.msg` text did not parse.
    #[error("{type_name}: {source}")]
    Msg {
        type_name: String,
        source: WireError,
    },
    /// A hash string is not `RIHS01_` and 64 lower-case hex digits.
    #[error("type hash `{value}`: {reason}")]
    BadHash { value: String, reason: String },
    /// USER_DATA that has a `typehash` key whose value is not a hash.
    #[error("USER_DATA `{value}`: {reason}")]
    BadUserData { value: String, reason: String },
}

// ---------------------------------------------------------------------------
// type_description_interfaces/msg/FieldType
// ---------------------------------------------------------------------------

/// `type_description_interfaces/msg/FieldType` ids (the ones a `.msg` can produce).
pub mod field_type {
    pub const NESTED_TYPE: u8 = 1;
    pub const INT8: u8 = 2;
    pub const UINT8: u8 = 3;
    pub const INT16: u8 = 4;
    pub const UINT16: u8 = 5;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const INT64: u8 = 8;
    pub const UINT64: u8 = 9;
    pub const FLOAT: u8 = 10;
    pub const DOUBLE: u8 = 11;
    pub const BOOLEAN: u8 = 15;
    pub const BYTE: u8 = 16;
    pub const STRING: u8 = 17;
    pub const WSTRING: u8 = 18;
    pub const BOUNDED_STRING: u8 = 21;
    pub const BOUNDED_WSTRING: u8 = 22;
    /// Added to the element's id for a fixed-size array `T[N]`.
    pub const ARRAY_OFFSET: u8 = 48;
    /// Added for a bounded sequence `T[<=N]`.
    pub const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
    /// Added for an unbounded sequence `T[]`.
    pub const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;
}

/// The FieldType id of a `.msg` primitive. `.msg`'s `char` is IDL `uint8`
/// and `byte` is IDL `octet` (rosidl_adapter's `MSG_TYPE_TO_IDL`).
fn primitive_id(p: Primitive) -> u8 {
    use field_type as t;
    match p {
        Primitive::Bool => t::BOOLEAN,
        Primitive::Byte => t::BYTE,
        Primitive::Char | Primitive::UInt8 => t::UINT8,
        Primitive::Float32 => t::FLOAT,
        Primitive::Float64 => t::DOUBLE,
        Primitive::Int8 => t::INT8,
        Primitive::Int16 => t::INT16,
        Primitive::UInt16 => t::UINT16,
        Primitive::Int32 => t::INT32,
        Primitive::UInt32 => t::UINT32,
        Primitive::Int64 => t::INT64,
        Primitive::UInt64 => t::UINT64,
    }
}

// ---------------------------------------------------------------------------
// Type descriptions (type_description_interfaces, default values left out)
// ---------------------------------------------------------------------------

/// `type_description_interfaces/FieldType`. Serialized in this field order.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct FieldTypeDescription {
    pub type_id: u8,
    /// Array size or sequence bound; 0 otherwise.
    pub capacity: u64,
    /// String bound; 0 otherwise.
    pub string_capacity: u64,
    /// `pkg/msg/Name` of a nested type; empty otherwise.
    pub nested_type_name: String,
}

/// `type_description_interfaces/Field` without `default_value` (which the
/// hash leaves out).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct FieldDescription {
    pub name: String,
    #[serde(rename = "type")]
    pub field_type: FieldTypeDescription,
}

/// `type_description_interfaces/IndividualTypeDescription`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct IndividualTypeDescription {
    /// `pkg/msg/Name`.
    pub type_name: String,
    pub fields: Vec<FieldDescription>,
}

/// `type_description_interfaces/TypeDescription`: a type and every type it
/// refers to, directly or not, sorted by name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct TypeDescription {
    pub type_description: IndividualTypeDescription,
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

impl TypeDescription {
    /// The JSON that is hashed: Python's `json.dumps(..., separators=(", ", ": "))`
    /// of the description (names are ASCII, so `ensure_ascii` changes nothing).
    pub fn hashable_json(&self) -> String {
        let mut out = Vec::new();
        let mut ser = serde_json::Serializer::with_formatter(&mut out, PythonJson);
        // Serializing plain structs of strings and integers into a Vec cannot fail.
        if self.serialize(&mut ser).is_err() {
            return String::new();
        }
        String::from_utf8(out).unwrap_or_default()
    }

    /// The RIHS01 hash of this description.
    pub fn hash(&self) -> TypeHash {
        TypeHash(Sha256::digest(self.hashable_json().as_bytes()).into())
    }
}

/// serde_json formatting as Python's `json.dumps(separators=(", ", ": "))`.
struct PythonJson;

impl serde_json::ser::Formatter for PythonJson {
    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        writer: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            writer.write_all(b", ")
        }
    }

    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        writer: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            writer.write_all(b", ")
        }
    }

    fn begin_object_value<W: ?Sized + io::Write>(&mut self, writer: &mut W) -> io::Result<()> {
        writer.write_all(b": ")
    }
}

// ---------------------------------------------------------------------------
// The hash
// ---------------------------------------------------------------------------

/// A REP-2011 version-1 type hash; shown as `RIHS01_<64 hex digits>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TypeHash(pub [u8; 32]);

impl fmt::Display for TypeHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(RIHS01_PREFIX)?;
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl FromStr for TypeHash {
    type Err = TypeHashError;
    fn from_str(text: &str) -> Result<Self, TypeHashError> {
        let bad = |reason: &str| TypeHashError::BadHash {
            value: text.to_owned(),
            reason: reason.to_owned(),
        };
        let hex = text
            .strip_prefix(RIHS01_PREFIX)
            .ok_or_else(|| bad("does not start with RIHS01_"))?;
        if hex.len() != 64 || !hex.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')) {
            return Err(bad("expected 64 lower-case hex digits after RIHS01_"));
        }
        let mut bytes = [0u8; 32];
        for (i, byte) in bytes.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
                .map_err(|_| bad("expected 64 lower-case hex digits after RIHS01_"))?;
        }
        Ok(Self(bytes))
    }
}

impl TypeHash {
    /// The USER_DATA value ROS 2 RMWs advertise for an endpoint of this type
    /// (`rmw_dds_common::encode_type_hash_for_user_data_qos`):
    /// `typehash=RIHS01_<hex>;`.
    pub fn user_data(&self) -> String {
        format!("{USER_DATA_KEY}={self};")
    }

    /// The hash in an endpoint's USER_DATA, as
    /// `rmw_dds_common::parse_type_hash_from_user_data` reads it: `key=value;`
    /// pairs, `None` when there is no `typehash` key (a non-ROS or pre-Iron
    /// endpoint), an error when its value is not a RIHS01 hash.
    pub fn from_user_data(user_data: &[u8]) -> Result<Option<Self>, TypeHashError> {
        let text = String::from_utf8_lossy(user_data);
        for pair in text.split(';') {
            if let Some((key, value)) = pair.split_once('=') {
                if key == USER_DATA_KEY {
                    return value.parse::<TypeHash>().map(Some).map_err(|e| {
                        TypeHashError::BadUserData {
                            value: text.clone().into_owned(),
                            reason: e.to_string(),
                        }
                    });
                }
            }
        }
        Ok(None)
    }
}

// ---------------------------------------------------------------------------
// The registry
// ---------------------------------------------------------------------------

/// Individual type descriptions by `pkg/msg/Name`; hashes a type by
/// collecting everything it refers to.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TypeRegistry {
    types: BTreeMap<String, IndividualTypeDescription>,
    /// Each type's definition as `.msg` text (the file, or lines rendered
    /// from a field table).
    sources: BTreeMap<String, String>,
}

/// Our own `.msg` files, compiled in: `(name, text)`.
pub const OWN_MSGS: &[(&str, &str)] = &[
    ("Bearing", include_str!("../msg/Bearing.msg")),
    (
        "BearingMeasurement",
        include_str!("../msg/BearingMeasurement.msg"),
    ),
    ("EndpointTarget", include_str!("../msg/EndpointTarget.msg")),
    ("FormationTruth", include_str!("../msg/FormationTruth.msg")),
    (
        "LeaderAssignment",
        include_str!("../msg/LeaderAssignment.msg"),
    ),
    ("ListenPlan", include_str!("../msg/ListenPlan.msg")),
    ("PositionFix", include_str!("../msg/PositionFix.msg")),
    (
        "TrajectorySetpoint",
        include_str!("../msg/TrajectorySetpoint.msg"),
    ),
];

/// `(package, name, fields)` of Jazzy types that have no mirror in
/// [`crate::wire`] because ros2-client publishes them, not our code.
pub const ROS2_CLIENT_TYPES: &[(&str, &str, &[Field])] = &[
    (
        "rcl_interfaces",
        "Log",
        &[
            f("stamp", "builtin_interfaces/Time"),
            f("level", "uint8"),
            f("name", "string"),
            f("msg", "string"),
            f("file", "string"),
            f("function", "string"),
            f("line", "uint32"),
        ],
    ),
    (
        "rcl_interfaces",
        "ParameterEvent",
        &[
            f("stamp", "builtin_interfaces/Time"),
            f("node", "string"),
            f("new_parameters", "Parameter[]"),
            f("changed_parameters", "Parameter[]"),
            f("deleted_parameters", "Parameter[]"),
        ],
    ),
    (
        "rcl_interfaces",
        "Parameter",
        &[f("name", "string"), f("value", "ParameterValue")],
    ),
    (
        "rcl_interfaces",
        "ParameterValue",
        &[
            f("type", "uint8"),
            f("bool_value", "bool"),
            f("integer_value", "int64"),
            f("double_value", "float64"),
            f("string_value", "string"),
            f("byte_array_value", "byte[]"),
            f("bool_array_value", "bool[]"),
            f("integer_array_value", "int64[]"),
            f("double_array_value", "float64[]"),
            f("string_array_value", "string[]"),
        ],
    ),
    (
        "rmw_dds_common",
        "ParticipantEntitiesInfo",
        &[
            f("gid", "Gid"),
            f("node_entities_info_seq", "NodeEntitiesInfo[]"),
        ],
    ),
    ("rmw_dds_common", "Gid", &[f("data", "char[16]")]),
    (
        "rmw_dds_common",
        "NodeEntitiesInfo",
        &[
            f("node_namespace", "string<=256"),
            f("node_name", "string<=256"),
            f("reader_gid_seq", "Gid[]"),
            f("writer_gid_seq", "Gid[]"),
        ],
    ),
];

const fn f(name: &'static str, ros_type: &'static str) -> Field {
    Field { name, ros_type }
}

/// A topic our processes publish and its ROS type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Published {
    /// Topic name; `/fyNN/...` stands for every UAV's namespace, `cluster_NN`
    /// for every cluster.
    pub topic: &'static str,
    /// `pkg/msg/Name`.
    pub type_name: &'static str,
    /// Who creates the writer: `"formation_keeping"` or `"ros2-client"`.
    pub by: &'static str,
}

const fn published(topic: &'static str, type_name: &'static str, by: &'static str) -> Published {
    Published {
        topic,
        type_name,
        by,
    }
}

/// Every topic a node of this package publishes on, with its type.
pub const PUBLISHED: &[Published] = &[
    published(
        "/formation/leaders",
        "formation_keeping/msg/LeaderAssignment",
        wire::PACKAGE,
    ),
    published(
        "/formation/cluster_NN/leaders",
        "formation_keeping/msg/LeaderAssignment",
        wire::PACKAGE,
    ),
    published(
        "/fyNN/bearings",
        "formation_keeping/msg/BearingMeasurement",
        wire::PACKAGE,
    ),
    published(
        "/formation/fixes",
        "formation_keeping/msg/PositionFix",
        wire::PACKAGE,
    ),
    published(
        "/fyNN/target",
        "formation_keeping/msg/EndpointTarget",
        wire::PACKAGE,
    ),
    published(
        "/fyNN/setpoint",
        "formation_keeping/msg/TrajectorySetpoint",
        wire::PACKAGE,
    ),
    published("/fyNN/planned_path", "nav_msgs/msg/Path", wire::PACKAGE),
    published(
        "/formation/truth",
        "formation_keeping/msg/FormationTruth",
        wire::PACKAGE,
    ),
    published("/rosout", "rcl_interfaces/msg/Log", "ros2-client"),
    published(
        "/parameter_events",
        "rcl_interfaces/msg/ParameterEvent",
        "ros2-client",
    ),
    published(
        "ros_discovery_info",
        "rmw_dds_common/msg/ParticipantEntitiesInfo",
        "ros2-client",
    ),
];

/// `pkg/msg/Name`.
pub fn type_name(package: &str, name: &str) -> String {
    format!("{package}/msg/{name}")
}

fn is_ascii_name(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
}

/// Describe one field of `owner` (a type of `package`).
fn describe_field(
    owner: &str,
    package: &str,
    name: &str,
    ros_type: &str,
    ty: &MsgType,
) -> Result<FieldDescription, TypeHashError> {
    let bad = |reason: String| TypeHashError::BadField {
        type_name: owner.to_owned(),
        field: name.to_owned(),
        ros_type: ros_type.to_owned(),
        reason,
    };
    if !is_ascii_name(name) {
        return Err(bad("field names must be ASCII letters, digits and _".into()));
    }
    let to_u64 = |n: usize| u64::try_from(n).map_err(|_| bad(format!("bound {n} too large")));
    let (mut type_id, string_capacity, nested_type_name) = match &ty.base {
        BaseType::Primitive(p) => (primitive_id(*p), 0, String::new()),
        BaseType::String { bound: None } => (field_type::STRING, 0, String::new()),
        BaseType::String { bound: Some(n) } => {
            (field_type::BOUNDED_STRING, to_u64(*n)?, String::new())
        }
        BaseType::WString { bound: None } => (field_type::WSTRING, 0, String::new()),
        BaseType::WString { bound: Some(n) } => {
            (field_type::BOUNDED_WSTRING, to_u64(*n)?, String::new())
        }
        BaseType::Message {
            package: p,
            name: n,
        } => (
            field_type::NESTED_TYPE,
            0,
            type_name(p.as_deref().unwrap_or(package), n),
        ),
    };
    let capacity = match ty.array {
        ArrayKind::Single => 0,
        ArrayKind::Fixed(n) => {
            type_id += field_type::ARRAY_OFFSET;
            to_u64(n)?
        }
        ArrayKind::Bounded(n) => {
            type_id += field_type::BOUNDED_SEQUENCE_OFFSET;
            to_u64(n)?
        }
        ArrayKind::Unbounded => {
            type_id += field_type::UNBOUNDED_SEQUENCE_OFFSET;
            0
        }
    };
    Ok(FieldDescription {
        name: name.to_owned(),
        field_type: FieldTypeDescription {
            type_id,
            capacity,
            string_capacity,
            nested_type_name,
        },
    })
}

impl TypeRegistry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Every type this package publishes and everything they refer to: our
    /// `.msg` files, the standard mirrors of [`crate::wire`] and
    /// [`ROS2_CLIENT_TYPES`].
    pub fn package() -> Result<Self, TypeHashError> {
        let mut reg = Self::new();
        for (name, text) in OWN_MSGS {
            reg.insert_msg_text(wire::PACKAGE, name, text)?;
        }
        reg.insert_wire::<wire::Time>()?;
        reg.insert_wire::<wire::Header>()?;
        reg.insert_wire::<wire::Point>()?;
        reg.insert_wire::<wire::Vector3>()?;
        reg.insert_wire::<wire::Quaternion>()?;
        reg.insert_wire::<wire::Pose>()?;
        reg.insert_wire::<wire::PoseStamped>()?;
        reg.insert_wire::<wire::Path>()?;
        for (package, name, fields) in ROS2_CLIENT_TYPES {
            reg.insert_fields(package, name, fields)?;
        }
        Ok(reg)
    }

    /// Adds `package/msg/name` from the text of its `.msg` file.
    pub fn insert_msg_text(
        &mut self,
        package: &str,
        name: &str,
        text: &str,
    ) -> Result<(), TypeHashError> {
        let spec = wire::parse_msg(text).map_err(|source| TypeHashError::Msg {
            type_name: type_name(package, name),
            source,
        })?;
        self.insert_msg(package, name, &spec)?;
        self.sources
            .insert(type_name(package, name), text.to_owned());
        Ok(())
    }

    /// Adds `package/msg/name` from a parsed `.msg` file.
    pub fn insert_msg(
        &mut self,
        package: &str,
        name: &str,
        spec: &MsgSpec,
    ) -> Result<(), TypeHashError> {
        let owner = type_name(package, name);
        let fields = spec
            .fields
            .iter()
            .map(|fd| describe_field(&owner, package, &fd.name, &fd.ros_type, &fd.ty))
            .collect::<Result<Vec<_>, _>>()?;
        let source = spec
            .fields
            .iter()
            .map(|fd| format!("{} {}\n", fd.ros_type, fd.name))
            .collect();
        self.insert(owner, fields, source)
    }

    /// Adds a type from its field table (type texts as in a `.msg` file).
    pub fn insert_fields(
        &mut self,
        package: &str,
        name: &str,
        fields: &[Field],
    ) -> Result<(), TypeHashError> {
        let owner = type_name(package, name);
        let source = fields
            .iter()
            .map(|fd| format!("{} {}\n", fd.ros_type, fd.name))
            .collect();
        let fields = fields
            .iter()
            .map(|fd| {
                let ty: MsgType =
                    fd.ros_type
                        .parse()
                        .map_err(|e: WireError| TypeHashError::BadField {
                            type_name: owner.clone(),
                            field: fd.name.to_owned(),
                            ros_type: fd.ros_type.to_owned(),
                            reason: e.to_string(),
                        })?;
                describe_field(&owner, package, fd.name, fd.ros_type, &ty)
            })
            .collect::<Result<Vec<_>, _>>()?;
        self.insert(owner, fields, source)
    }

    /// Adds the type of a wire mirror.
    pub fn insert_wire<T: WireType>(&mut self) -> Result<(), TypeHashError> {
        self.insert_fields(T::PACKAGE, T::NAME, T::fields())
    }

    fn insert(
        &mut self,
        owner: String,
        mut fields: Vec<FieldDescription>,
        source: String,
    ) -> Result<(), TypeHashError> {
        split_type_name(&owner)?;
        if fields.is_empty() {
            fields.push(FieldDescription {
                name: EMPTY_STRUCT_FIELD.to_owned(),
                field_type: FieldTypeDescription {
                    type_id: field_type::UINT8,
                    capacity: 0,
                    string_capacity: 0,
                    nested_type_name: String::new(),
                },
            });
        }
        let description = IndividualTypeDescription {
            type_name: owner.clone(),
            fields,
        };
        match self.types.get(&owner) {
            Some(existing) if *existing != description => {
                Err(TypeHashError::Conflict { type_name: owner })
            }
            _ => {
                self.sources.insert(owner.clone(), source);
                self.types.insert(owner, description);
                Ok(())
            }
        }
    }

    /// The registered type names, sorted.
    pub fn type_names(&self) -> impl Iterator<Item = &str> {
        self.types.keys().map(String::as_str)
    }

    /// The definition of one type as `.msg` text: the file it was read
    /// from, or `TYPE NAME` lines rendered from its field table.
    pub fn source(&self, type_name: &str) -> Option<&str> {
        self.sources.get(type_name).map(String::as_str)
    }

    /// The individual description of one type.
    pub fn individual(&self, type_name: &str) -> Option<&IndividualTypeDescription> {
        self.types.get(type_name)
    }

    /// The full description of `type_name`: the type and every type it
    /// refers to, sorted by name (`extract_full_type_description`).
    pub fn description(&self, type_name: &str) -> Result<TypeDescription, TypeHashError> {
        split_type_name(type_name)?;
        let top = self
            .types
            .get(type_name)
            .ok_or_else(|| TypeHashError::UnknownType {
                type_name: type_name.to_owned(),
                referred_by: "the caller".to_owned(),
            })?;
        let mut referenced = BTreeSet::new();
        let mut queue: Vec<(&str, &str)> = nested(top).map(|n| (n, type_name)).collect();
        while let Some((name, referred_by)) = queue.pop() {
            if name == type_name || !referenced.insert(name) {
                continue;
            }
            let individual = self
                .types
                .get(name)
                .ok_or_else(|| TypeHashError::UnknownType {
                    type_name: name.to_owned(),
                    referred_by: referred_by.to_owned(),
                })?;
            queue.extend(nested(individual).map(|n| (n, name)));
        }
        Ok(TypeDescription {
            type_description: top.clone(),
            referenced_type_descriptions: referenced
                .into_iter()
                .filter_map(|n| self.types.get(n).cloned())
                .collect(),
        })
    }

    /// The RIHS01 hash of `type_name`.
    pub fn hash(&self, type_name: &str) -> Result<TypeHash, TypeHashError> {
        Ok(self.description(type_name)?.hash())
    }
}

fn nested(t: &IndividualTypeDescription) -> impl Iterator<Item = &str> {
    t.fields
        .iter()
        .map(|f| f.field_type.nested_type_name.as_str())
        .filter(|n| !n.is_empty())
}

/// `(package, name)` of `pkg/msg/Name`.
pub fn split_type_name(full: &str) -> Result<(&str, &str), TypeHashError> {
    match full.split('/').collect::<Vec<_>>().as_slice() {
        [package, "msg", name] if is_ascii_name(package) && is_ascii_name(name) => {
            Ok((package, name))
        }
        _ => Err(TypeHashError::BadTypeName(full.to_owned())),
    }
}

/// The RIHS01 hash of one of the types this package publishes or refers to.
pub fn type_hash(type_name: &str) -> Result<TypeHash, TypeHashError> {
    TypeRegistry::package()?.hash(type_name)
}

/// Every [`PUBLISHED`] topic with its type's hash.
pub fn published_hashes() -> Result<Vec<(Published, TypeHash)>, TypeHashError> {
    let reg = TypeRegistry::package()?;
    PUBLISHED
        .iter()
        .map(|p| Ok((*p, reg.hash(p.type_name)?)))
        .collect()
}
