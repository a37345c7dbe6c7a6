//! Test idea: the real ROS 2 interface tools (Debian's rosidl, `rosidl translate
//! --to idl`) accept every `.msg` file, and the IDL they produce has exactly the
//! fields of our wire mirrors, in order, with the types a C++ ROS node would use.
//! `bash .ci/run` installs the tools; set FORMATION_KEEPING_SKIP_ROSIDL=1 to run
//! `cargo test` on a machine without them.

use formation_keeping::wire::{
    BearingMeasurement, EndpointTarget, Field, LeaderAssignment, ListenPlan, PositionFix,
    TrajectorySetpoint, WireType,
};
use std::path::PathBuf;
use std::process::Command;

/// The IDL spelling of a `.msg` field type, as rosidl writes it.
fn idl_type(ros_type: &str) -> String {
    fn base(t: &str) -> String {
        match t {
            "float64" => "double".into(),
            "float32" => "float".into(),
            "bool" => "boolean".into(),
            "byte" => "octet".into(),
            "string" => "string".into(),
            p if !p.contains('/') && p.chars().next().is_some_and(|c| c.is_ascii_lowercase()) => {
                p.into()
            }
            q if q.contains('/') => q.replace('/', "::msg::"),
            local => format!("formation_keeping::msg::{local}"),
        }
    }
    if let Some(inner) = ros_type.strip_suffix("[]") {
        format!("sequence<{}>", base(inner))
    } else if let Some((inner, n)) = ros_type.strip_suffix(']').and_then(|t| t.split_once('[')) {
        // Fixed arrays become a typedef named after the element type and size.
        format!("{}__{n}", base(inner))
    } else {
        base(ros_type)
    }
}

/// `(type, name)` of the members of `struct name` in an IDL text.
fn idl_members(idl: &str, name: &str) -> Vec<(String, String)> {
    let Some(start) = idl.find(&format!("struct {name} {{")) else {
        return Vec::new();
    };
    let body = &idl[start..];
    let end = body.find("\n    };").unwrap_or(body.len());
    body[..end]
        .lines()
        .skip(1)
        .map(str::trim)
        .filter(|l| l.ends_with(';') && !l.starts_with('@') && !l.starts_with('"'))
        .filter_map(|l| {
            let l = l.trim_end_matches(';');
            let (ty, field) = l.rsplit_once(' ')?;
            Some((ty.trim().to_owned(), field.trim().to_owned()))
        })
        .collect()
}

fn check<T: WireType>(out: &std::path::Path) {
    let idl = std::fs::read_to_string(out.join(format!("msg/{}.idl", T::NAME)))
        .unwrap_or_else(|e| panic!("rosidl wrote no IDL for {}: {e}", T::NAME));
    let members = idl_members(&idl, T::NAME);
    let expected: Vec<(String, String)> = T::fields()
        .iter()
        .map(|f: &Field| (idl_type(f.ros_type), f.name.to_owned()))
        .collect();
    assert_eq!(members, expected, "{} as rosidl reads it", T::NAME);
}

#[test]
fn rosidl_translates_every_msg_and_agrees_with_the_mirrors() {
    if std::env::var_os("FORMATION_KEEPING_SKIP_ROSIDL").is_some() {
        println!("skipped: FORMATION_KEEPING_SKIP_ROSIDL is set");
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("formation_keeping_rosidl_{}", std::process::id()));
    let mut files: Vec<String> = std::fs::read_dir(root.join("msg"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".msg"))
        .collect();
    files.sort();
    let mut cmd = Command::new("rosidl");
    cmd.args(["translate", "--to", "idl", "--output-path"])
        .arg(&out)
        .arg("formation_keeping");
    for f in &files {
        cmd.arg(format!("{}:msg/{f}", root.display()));
    }
    let result = cmd.output().unwrap_or_else(|e| {
        panic!("rosidl is not installed ({e}); bash .ci/run installs python3-rosidl, rosidl-tools, python3-catkin-pkg and python3-empy")
    });
    assert!(
        result.status.success(),
        "rosidl refused a .msg file:\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    check::<BearingMeasurement>(&out);
    check::<formation_keeping::wire::Bearing>(&out);
    check::<ListenPlan>(&out);
    check::<LeaderAssignment>(&out);
    check::<PositionFix>(&out);
    check::<EndpointTarget>(&out);
    check::<TrajectorySetpoint>(&out);
    check::<formation_keeping::wire::FormationTruth>(&out);
    assert_eq!(
        files.len(),
        8,
        "a new .msg file needs a check here: {files:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn idl_spellings_follow_rosidl() {
    assert_eq!(idl_type("float64"), "double");
    assert_eq!(idl_type("uint16[]"), "sequence<uint16>");
    assert_eq!(idl_type("float64[4]"), "double__4");
    assert_eq!(
        idl_type("Bearing[]"),
        "sequence<formation_keeping::msg::Bearing>"
    );
    assert_eq!(idl_type("std_msgs/Header"), "std_msgs::msg::Header");
    assert_eq!(
        idl_type("geometry_msgs/Point[]"),
        "sequence<geometry_msgs::msg::Point>"
    );
}
