//! Test idea: our REP-2011 (RIHS01) hashes are ROS 2 Jazzy's.
//!
//! 1. Known Jazzy hashes, pinned as literals (std_msgs/String, Header, Empty,
//!    nav_msgs/Path, rcl_interfaces/Log and ParameterEvent,
//!    rmw_dds_common/ParticipantEntitiesInfo): any change to the JSON form,
//!    the FieldType ids, the reference ordering or a standard field table
//!    changes at least one of them.
//! 2. The pieces one at a time: the exact JSON text, FieldType ids and
//!    capacities of every array and string kind, `char` as uint8, the empty
//!    message placeholder, transitive sorted references, errors.
//! 3. An independent implementation, PyPI's `rosbags` (tests/peer/rihs.py,
//!    venv from tests/peer/setup.sh), hashes every type we publish (ours from
//!    the `.msg` files, the standard ones from its own Jazzy store) and a
//!    synthetic type with every field kind; the hashes must be equal.

mod venv;

use formation_keeping::cli::run_types;
use formation_keeping::nodes::echo::KNOWN_TYPES;
use formation_keeping::type_hash::{
    field_type, published_hashes, split_type_name, type_hash, TypeHash, TypeHashError,
    TypeRegistry, OWN_MSGS, PUBLISHED,
};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

// ---------------------------------------------------------------------------
// Pinned Jazzy hashes
// ---------------------------------------------------------------------------

/// Hashes that Jazzy's rosidl generates (the same values are hard-coded by
/// other ROS 2 implementations; ParticipantEntitiesInfo's, for one, by
/// eclipse-zenoh/zenoh-plugin-ros2dds for `ros_discovery_info`).
const JAZZY: &[(&str, &str)] = &[
    (
        "nav_msgs/msg/Path",
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    ),
    (
        "std_msgs/msg/Header",
        "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    ),
    (
        "builtin_interfaces/msg/Time",
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    ),
    (
        "rcl_interfaces/msg/Log",
        "RIHS01_e28ce254ca8abc06abf92773b74602cdbf116ed34fbaf294fb9f81da9f318eac",
    ),
    (
        "rcl_interfaces/msg/ParameterEvent",
        "RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204",
    ),
    (
        "rmw_dds_common/msg/ParticipantEntitiesInfo",
        "RIHS01_91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e",
    ),
];

#[test]
fn std_msgs_string_has_jazzys_hash() {
    let mut reg = TypeRegistry::new();
    reg.insert_msg_text("std_msgs", "String", "# a comment\nstring data\n")
        .unwrap();
    assert_eq!(
        reg.hash("std_msgs/msg/String").unwrap().to_string(),
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    );
}

#[test]
fn standard_types_have_jazzys_hashes() {
    let reg = TypeRegistry::package().unwrap();
    for (name, expected) in JAZZY {
        assert_eq!(reg.hash(name).unwrap().to_string(), *expected, "{name}");
    }
}

#[test]
fn empty_message_hashes_as_rosidls_placeholder_struct() {
    let mut reg = TypeRegistry::new();
    reg.insert_msg_text("std_msgs", "Empty", "# nothing\n")
        .unwrap();
    let description = reg.description("std_msgs/msg/Empty").unwrap();
    let fields = &description.type_description.fields;
    assert_eq!(fields.len(), 1);
    assert_eq!(fields[0].name, "structure_needs_at_least_one_member");
    assert_eq!(fields[0].field_type.type_id, field_type::UINT8);
    assert_eq!(
        description.hash().to_string(),
        "RIHS01_20b625256f32d5dbc0d04fee44f43c41e51c70d3502f84b4a08e7a9c26a96312"
    );
}

// ---------------------------------------------------------------------------
// The pieces
// ---------------------------------------------------------------------------

#[test]
fn hashed_json_is_rosidls_form() {
    let mut reg = TypeRegistry::new();
    reg.insert_msg_text("fk_test", "Inner", "uint8 a\n")
        .unwrap();
    reg.insert_msg_text("fk_test", "Outer", "Inner[<=3] inner\nstring<=5 s\n")
        .unwrap();
    let json = reg
        .description("fk_test/msg/Outer")
        .unwrap()
        .hashable_json();
    // What Python's json.dumps(..., separators=(", ", ": ")) writes.
    let expected = concat!(
        r#"{"type_description": {"type_name": "fk_test/msg/Outer", "fields": ["#,
        r#"{"name": "inner", "type": {"type_id": 97, "capacity": 3, "string_capacity": 0, "nested_type_name": "fk_test/msg/Inner"}}, "#,
        r#"{"name": "s", "type": {"type_id": 21, "capacity": 0, "string_capacity": 5, "nested_type_name": ""}}]}, "#,
        r#""referenced_type_descriptions": [{"type_name": "fk_test/msg/Inner", "fields": ["#,
        r#"{"name": "a", "type": {"type_id": 3, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}]}"#,
    );
    assert_eq!(json, expected);
}

/// Every field kind a `.msg` can have, for the id table and for rosbags.
const ALL_KINDS: &str = "\
uint8 CONSTANT=7
bool b
byte y
char c
float32 f
float64 d
int8 i8
uint8 u8
int16 i16
uint16 u16
int32 i32
uint32 u32
int64 i64
uint64 u64
string s
string<=5 bs
float64[4] fixed
uint16[] seq
int32[<=3] bounded
string[2] strings
string<=5[<=2] bounded_strings
Inner inner
Inner[3] inner_fixed
Inner[] inner_seq
Inner[<=2] inner_bounded
builtin_interfaces/Time stamp
";

fn all_kinds_registry() -> TypeRegistry {
    let mut reg = TypeRegistry::new();
    reg.insert_msg_text("fk_test", "Inner", "int8 a 3\nstring b \"x\"\n")
        .unwrap();
    reg.insert_msg_text("fk_test", "AllKinds", ALL_KINDS)
        .unwrap();
    reg.insert_msg_text("builtin_interfaces", "Time", "int32 sec\nuint32 nanosec\n")
        .unwrap();
    reg
}

#[test]
fn field_type_ids_follow_type_description_interfaces() {
    let reg = all_kinds_registry();
    let d = reg.description("fk_test/msg/AllKinds").unwrap();
    let got: Vec<(String, u8, u64, u64, String)> = d
        .type_description
        .fields
        .iter()
        .map(|f| {
            let t = &f.field_type;
            (
                f.name.clone(),
                t.type_id,
                t.capacity,
                t.string_capacity,
                t.nested_type_name.clone(),
            )
        })
        .collect();
    let inner = "fk_test/msg/Inner";
    let row = |n: &str, id: u8, cap: u64, scap: u64, nested: &str| {
        (n.to_owned(), id, cap, scap, nested.to_owned())
    };
    let expected = vec![
        row("b", 15, 0, 0, ""),
        row("y", 16, 0, 0, ""),
        row("c", 3, 0, 0, ""), // .msg char is IDL uint8
        row("f", 10, 0, 0, ""),
        row("d", 11, 0, 0, ""),
        row("i8", 2, 0, 0, ""),
        row("u8", 3, 0, 0, ""),
        row("i16", 4, 0, 0, ""),
        row("u16", 5, 0, 0, ""),
        row("i32", 6, 0, 0, ""),
        row("u32", 7, 0, 0, ""),
        row("i64", 8, 0, 0, ""),
        row("u64", 9, 0, 0, ""),
        row("s", 17, 0, 0, ""),
        row("bs", 21, 0, 5, ""),
        row("fixed", 59, 4, 0, ""),
        row("seq", 149, 0, 0, ""),
        row("bounded", 102, 3, 0, ""),
        row("strings", 65, 2, 0, ""),
        row("bounded_strings", 117, 2, 5, ""),
        row("inner", 1, 0, 0, inner),
        row("inner_fixed", 49, 3, 0, inner),
        row("inner_seq", 145, 0, 0, inner),
        row("inner_bounded", 97, 2, 0, inner),
        row("stamp", 1, 0, 0, "builtin_interfaces/msg/Time"),
    ];
    assert_eq!(got, expected);
    // Constants are no fields; the referenced types are sorted by name.
    let refs: Vec<&str> = d
        .referenced_type_descriptions
        .iter()
        .map(|t| t.type_name.as_str())
        .collect();
    assert_eq!(refs, ["builtin_interfaces/msg/Time", inner]);
}

fn hash_of(text: &str) -> TypeHash {
    let mut reg = TypeRegistry::new();
    reg.insert_msg_text("fk_test", "T", text).unwrap();
    reg.hash("fk_test/msg/T").unwrap()
}

#[test]
fn hash_covers_names_order_types_and_bounds_but_not_comments_constants_or_defaults() {
    let base = hash_of("uint8 a\nfloat64[] b\n");
    assert_eq!(
        hash_of("# doc\nuint8 K=1\nuint8 a 5 # default\nfloat64[] b\n"),
        base
    );
    assert_eq!(hash_of("char a\nfloat64[] b\n"), base, "char is uint8");
    for changed in [
        "uint8 x\nfloat64[] b\n",
        "float64[] b\nuint8 a\n",
        "int8 a\nfloat64[] b\n",
        "byte a\nfloat64[] b\n",
        "uint8 a\nfloat64[<=9] b\n",
        "uint8 a\nfloat64[9] b\n",
        "uint8 a\nfloat64[] b\nbool c\n",
    ] {
        assert_ne!(hash_of(changed), base, "{changed:?}");
    }
}

#[test]
fn path_refers_to_every_nested_type_transitively_and_sorted() {
    let reg = TypeRegistry::package().unwrap();
    let d = reg.description("nav_msgs/msg/Path").unwrap();
    let refs: Vec<&str> = d
        .referenced_type_descriptions
        .iter()
        .map(|t| t.type_name.as_str())
        .collect();
    assert_eq!(
        refs,
        [
            "builtin_interfaces/msg/Time",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Pose",
            "geometry_msgs/msg/PoseStamped",
            "geometry_msgs/msg/Quaternion",
            "std_msgs/msg/Header",
        ]
    );
}

#[test]
fn unknown_and_bad_types_are_errors_naming_them() {
    let mut reg = TypeRegistry::new();
    reg.insert_msg_text("fk_test", "A", "Missing m\n").unwrap();
    assert_eq!(
        reg.hash("fk_test/msg/A"),
        Err(TypeHashError::UnknownType {
            type_name: "fk_test/msg/Missing".into(),
            referred_by: "fk_test/msg/A".into(),
        })
    );
    assert!(matches!(
        reg.hash("fk_test/msg/Nope"),
        Err(TypeHashError::UnknownType { type_name, .. }) if type_name == "fk_test/msg/Nope"
    ));
    assert_eq!(
        reg.hash("fk_test/A"),
        Err(TypeHashError::BadTypeName("fk_test/A".into()))
    );
    assert!(matches!(
        reg.insert_msg_text("fk_test", "B", "uint8 Bad_Name\n"),
        Err(TypeHashError::Msg { type_name, .. }) if type_name == "fk_test/msg/B"
    ));
    // The same name again with other fields is refused, the same fields are not.
    reg.insert_msg_text("fk_test", "A", "Missing m\n").unwrap();
    assert_eq!(
        reg.insert_msg_text("fk_test", "A", "uint8 m\n"),
        Err(TypeHashError::Conflict {
            type_name: "fk_test/msg/A".into()
        })
    );
    assert_eq!(
        split_type_name("rcl_interfaces/msg/Log"),
        Ok(("rcl_interfaces", "Log"))
    );
    assert!(split_type_name("rcl_interfaces/srv/Log").is_err());
}

// ---------------------------------------------------------------------------
// USER_DATA
// ---------------------------------------------------------------------------

#[test]
fn user_data_is_rmw_dds_commons_form() {
    let hash = type_hash("nav_msgs/msg/Path").unwrap();
    let user_data = hash.user_data();
    assert_eq!(
        user_data,
        "typehash=RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b;"
    );
    assert_eq!(
        TypeHash::from_user_data(user_data.as_bytes()),
        Ok(Some(hash))
    );
    let among_others = format!("a=1;{user_data}b=2;");
    assert_eq!(
        TypeHash::from_user_data(among_others.as_bytes()),
        Ok(Some(hash))
    );
    // A non-ROS endpoint (or RustDDS 0.15's, which sends none): no hash, no error.
    assert_eq!(TypeHash::from_user_data(b""), Ok(None));
    assert_eq!(TypeHash::from_user_data(b"key1=value1;"), Ok(None));
    assert!(matches!(
        TypeHash::from_user_data(b"typehash=RIHS01_abc;"),
        Err(TypeHashError::BadUserData { .. })
    ));
}

#[test]
fn hash_strings_parse_strictly() {
    let text = "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b";
    let hash: TypeHash = text.parse().unwrap();
    assert_eq!(hash.to_string(), text);
    for bad in [
        "RIHS02_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
        "RIHS01_1957A5BB3CEE5DA65C4E52E52B65A93DF227EFCE4C20F8458B36E73066CA334B",
        "RIHS01_1957a5bb",
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334bff",
        "RIHS01_g957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    ] {
        assert!(
            matches!(bad.parse::<TypeHash>(), Err(TypeHashError::BadHash { value, .. }) if value == bad),
            "{bad}"
        );
    }
}

// ---------------------------------------------------------------------------
// What is published
// ---------------------------------------------------------------------------

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn every_msg_file_is_compiled_in() {
    let mut files: Vec<String> = std::fs::read_dir(repo().join("msg"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "msg"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let own: Vec<String> = OWN_MSGS.iter().map(|(n, _)| (*n).to_owned()).collect();
    assert_eq!(own, files, "OWN_MSGS must list msg/*.msg, sorted");
}

#[test]
fn every_published_and_echoed_type_has_a_hash() {
    let rows = published_hashes().unwrap();
    assert_eq!(rows.len(), PUBLISHED.len());
    for known in KNOWN_TYPES {
        assert!(
            PUBLISHED.iter().any(|p| p.type_name == *known),
            "{known} is echoed but not in PUBLISHED"
        );
    }
    // Distinct types have distinct hashes.
    let mut by_hash = BTreeMap::new();
    for (p, h) in &rows {
        if let Some(other) = by_hash.insert(*h, p.type_name) {
            assert_eq!(other, p.type_name, "two types share {h}");
        }
    }
}

#[test]
fn formation_types_prints_every_topic_with_its_hash() {
    let mut text = Vec::new();
    run_types(&mut text, false).unwrap();
    let text = String::from_utf8(text).unwrap();
    let mut json = Vec::new();
    run_types(&mut json, true).unwrap();
    let json = String::from_utf8(json).unwrap();
    assert_eq!(text.lines().count(), PUBLISHED.len());
    for ((p, hash), (line, object)) in published_hashes()
        .unwrap()
        .iter()
        .zip(text.lines().zip(json.lines()))
    {
        let words: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(
            words,
            [p.topic, p.type_name, hash.to_string().as_str()],
            "{line}"
        );
        let v: Value = serde_json::from_str(object).unwrap();
        assert_eq!(v["topic"], p.topic);
        assert_eq!(v["type"], p.type_name);
        assert_eq!(v["hash"], hash.to_string());
        assert_eq!(v["user_data"], hash.user_data());
    }
    // And the binary says the same.
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .arg("types")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8(out.stdout).unwrap(), text);
}

// ---------------------------------------------------------------------------
// rosbags, an independent implementation
// ---------------------------------------------------------------------------

fn rosbags(request: &Value) -> BTreeMap<String, Value> {
    // The venv's python with rosbags (tests/peer/setup.sh installs it).
    let mut child = Command::new(venv::python("rosbags.typesys, cyclonedds"))
        .arg(repo().join("tests/peer/rihs.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "rihs.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Packages that are not part of ROS 2 Jazzy (rosbags' store cannot have them).
const NOT_IN_JAZZY: &[&str] = &["formation_keeping", "px4_msgs", "fk_test"];

#[test]
fn rosbags_computes_the_same_hash_of_every_type() {
    let reg = TypeRegistry::package().unwrap();
    let all_kinds = all_kinds_registry();
    let mut types = serde_json::Map::new();
    let mut ours = BTreeMap::new();
    for (r, names) in [
        (&reg, reg.type_names().collect::<Vec<_>>()),
        (
            &all_kinds,
            vec!["fk_test/msg/AllKinds", "fk_test/msg/Inner"],
        ),
    ] {
        for name in names {
            let (package, _) = split_type_name(name).unwrap();
            types.insert(
                name.to_owned(),
                json!({
                    "msg": r.source(name).unwrap(),
                    "register": NOT_IN_JAZZY.contains(&package),
                }),
            );
            ours.insert(name.to_owned(), r.hash(name).unwrap().to_string());
        }
    }
    let theirs = rosbags(&json!({ "types": types }));
    assert_eq!(
        theirs.keys().collect::<Vec<_>>(),
        ours.keys().collect::<Vec<_>>()
    );
    for (name, hash) in &ours {
        let t = &theirs[name];
        let (package, _) = split_type_name(name).unwrap();
        // Ours from our .msg files; every Jazzy type from rosbags' own store.
        let expected_source = if NOT_IN_JAZZY.contains(&package) {
            "msg"
        } else {
            "store"
        };
        assert_eq!(t["source"], expected_source, "{name}");
        assert_eq!(t["hash"], hash.as_str(), "{name}");
        // rosbags as shipped differs exactly where `char` is involved.
        let description = reg
            .description(name)
            .or_else(|_| all_kinds.description(name))
            .unwrap();
        let source_of = |n: &str| reg.source(n).or_else(|| all_kinds.source(n)).unwrap();
        let uses_char = std::iter::once(&description.type_description)
            .chain(&description.referenced_type_descriptions)
            .any(|t| {
                source_of(&t.type_name)
                    .lines()
                    .any(|l| l.starts_with("char"))
            });
        assert_eq!(t["raw_hash"] != hash.as_str(), uses_char, "{name}");
    }
    assert!(ours.len() >= 20, "only {} types compared", ours.len());
}

/// Test idea: docs/type_hashes.md gives the table of `formation types` for a
/// reader to compare with a Jazzy peer's; it had kept LeaderAssignment's hash
/// from before `member_targets`, a false mismatch for whoever compared. Every
/// published topic's row must hold today's type and hash, and every full hash
/// in the table must be one of them.
#[test]
fn the_documented_hash_table_is_todays() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/type_hashes.md"))
        .unwrap();
    let rows: Vec<&str> = doc.lines().filter(|l| l.starts_with("| `")).collect();
    let published = published_hashes().unwrap();
    for (p, hash) in &published {
        let topic = format!("| `{}`", p.topic);
        let row = rows
            .iter()
            .find(|r| r.starts_with(&topic))
            .unwrap_or_else(|| panic!("no row for {}", p.topic));
        assert!(
            row.contains(&format!("`{}`", p.type_name)) && row.contains(&format!("`{hash}`")),
            "{} should read {} {hash}: {row}",
            p.topic,
            p.type_name
        );
    }
    for row in rows {
        for word in row
            .split('`')
            .filter(|w| w.starts_with("RIHS01_") && w.len() == 71)
        {
            assert!(
                published.iter().any(|(_, h)| h.to_string() == word),
                "{word} is no published type's hash: {row}"
            );
        }
    }
}
