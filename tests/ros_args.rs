//! Behaviour of ROS 2 command-line argument handling, checked against rcl's.

use formation_keeping::params::ParamValue;
use formation_keeping::ros_args::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

const NODE: &str = "follower_node";

fn argv(s: &[&str]) -> Vec<String> {
    s.iter().map(|a| (*a).to_owned()).collect()
}

fn parse(s: &[&str]) -> Result<NodeArgs, ArgsError> {
    parse_args(&argv(s), NODE)
}

fn ok(s: &[&str]) -> NodeArgs {
    match parse(s) {
        Ok(a) => a,
        Err(e) => panic!("{s:?} should parse: {e}"),
    }
}

fn err(s: &[&str]) -> ArgsError {
    match parse(s) {
        Ok(a) => panic!("{s:?} should fail, got {a:?}"),
        Err(e) => e,
    }
}

/// A params file under the temp dir with a name no other test (or run) uses.
struct TempFile(PathBuf);

impl TempFile {
    fn new(tag: &str, text: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::SeqCst);
        let path = std::env::temp_dir().join(format!(
            "formation_keeping_ros_args_{}_{n}_{tag}.yaml",
            std::process::id()
        ));
        std::fs::write(&path, text).expect("write temp params file");
        Self(path)
    }

    /// A named pipe (FIFO) in place of the file.
    fn fifo(tag: &str) -> Self {
        let f = Self::new(tag, "");
        std::fs::remove_file(&f.0).expect("remove the temp file");
        assert!(std::process::Command::new("mkfifo")
            .arg(&f.0)
            .status()
            .expect("mkfifo runs")
            .success());
        f
    }

    fn arg(&self) -> String {
        self.0.display().to_string()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn parse_owned(args: Vec<String>) -> NodeArgs {
    match parse_args(&args, NODE) {
        Ok(a) => a,
        Err(e) => panic!("{args:?} should parse: {e}"),
    }
}

// --- sections and application arguments ----------------------------------

#[test]
fn app_args_are_kept_in_order_around_ros_sections() {
    let a = ok(&[
        "--config",
        "x.toml",
        "--ros-args",
        "-p",
        "a:=1",
        "--",
        "--verbose",
        "--ros-args",
        "-r",
        "__ns:=/fy03",
        "--",
        "tail",
    ]);
    assert_eq!(
        a.app_args,
        argv(&["--config", "x.toml", "--verbose", "tail"])
    );
    assert_eq!(a.params["a"], ParamValue::Integer(1));
    assert_eq!(a.namespace, "/fy03");
}

#[test]
fn section_runs_to_the_end_without_double_dash() {
    let a = ok(&["app", "--ros-args", "-p", "a:=1", "-p", "b:=2"]);
    assert_eq!(a.app_args, argv(&["app"]));
    assert_eq!(a.params.len(), 2);
}

#[test]
fn lone_ros_args_flag_gives_defaults() {
    let a = ok(&["--ros-args"]);
    assert!(a.app_args.is_empty());
    assert_eq!(a.node_name, NODE);
    assert_eq!(a.namespace, "/");
    assert_eq!(a.fqn(), "/follower_node");
    assert!(a.params.is_empty() && a.remaps.is_empty() && a.param_files.is_empty());
    assert!(a.rosout_logs && a.stdout_logs && a.external_lib_logs);
    assert_eq!(a.log_level, None);
    assert_eq!(a.enclave, None);
}

#[test]
fn repeated_ros_args_flag_inside_a_section_is_ignored() {
    let a = ok(&["--ros-args", "--ros-args", "-p", "a:=1"]);
    assert!(a.app_args.is_empty());
    assert_eq!(a.params["a"], ParamValue::Integer(1));
}

#[test]
fn double_dash_outside_a_section_is_an_app_arg() {
    let a = ok(&["--", "x", "--ros-args", "--", "--"]);
    assert_eq!(a.app_args, argv(&["--", "x", "--"]));
}

#[test]
fn bare_remap_outside_a_section_is_an_app_arg() {
    let a = ok(&["__ns:=/fy03"]);
    assert_eq!(a.namespace, "/");
    assert_eq!(a.app_args, argv(&["__ns:=/fy03"]));
}

// --- -p -------------------------------------------------------------------

#[test]
fn param_overrides_are_typed_like_yaml() {
    let a = ok(&[
        "--ros-args",
        "-p",
        "i:=3",
        "-p",
        "d:=2.5",
        "--param",
        "b:=true",
        "-p",
        "s:=paper",
        "-p",
        "q:='42'",
        "-p",
        "ia:=[1, 2]",
        "-p",
        "da:=[1.5, 2]",
        "-p",
        "sa:=[a, b]",
        "-p",
        "ba:=[true, false]",
        "-p",
        "n:=-7",
    ]);
    assert_eq!(a.params["i"], ParamValue::Integer(3));
    assert_eq!(a.params["d"], ParamValue::Double(2.5));
    assert_eq!(a.params["b"], ParamValue::Bool(true));
    assert_eq!(a.params["s"], ParamValue::String("paper".into()));
    assert_eq!(a.params["q"], ParamValue::String("42".into()));
    assert_eq!(a.params["ia"], ParamValue::IntegerArray(vec![1, 2]));
    assert_eq!(a.params["da"], ParamValue::DoubleArray(vec![1.5, 2.0]));
    assert_eq!(
        a.params["sa"],
        ParamValue::StringArray(vec!["a".into(), "b".into()])
    );
    assert_eq!(a.params["ba"], ParamValue::BoolArray(vec![true, false]));
    assert_eq!(a.params["n"], ParamValue::Integer(-7));
}

#[test]
fn param_names_may_be_dotted_and_hold_slashes() {
    let a = ok(&[
        "--ros-args",
        "-p",
        "formation.radius_m:=100.0",
        "-p",
        "qos_overrides./parameter_events.publisher.depth:=1000",
    ]);
    assert_eq!(a.params["formation.radius_m"], ParamValue::Double(100.0));
    assert_eq!(
        a.params["qos_overrides./parameter_events.publisher.depth"],
        ParamValue::Integer(1000)
    );
}

#[test]
fn param_value_may_contain_separator_and_colons() {
    let a = ok(&["--ros-args", "-p", "url:=http://a:80", "-p", "s:=x:=y"]);
    assert_eq!(a.params["url"], ParamValue::String("http://a:80".into()));
    assert_eq!(a.params["s"], ParamValue::String("x:=y".into()));
}

#[test]
fn later_param_override_wins() {
    let a = ok(&["--ros-args", "-p", "a:=1", "-p", "a:=2"]);
    assert_eq!(a.params["a"], ParamValue::Integer(2));
}

#[test]
fn malformed_param_rule_is_refused_naming_it() {
    let e = err(&["--ros-args", "-p", "uav_id=3"]);
    assert!(matches!(e, ArgsError::BadParamRule { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("-p uav_id=3") && msg.contains("name:=value"),
        "{msg}"
    );

    for bad in [":=3", "a b:=3", "*:=3", "a..b:=3", "1a:=3", "node:x:y:=3"] {
        let e = err(&["--ros-args", "-p", bad]);
        assert!(matches!(e, ArgsError::BadParamRule { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{e}");
    }
}

#[test]
fn param_value_that_is_no_parameter_type_is_refused() {
    for bad in ["a:=", "a:=[1, x]", "a:={b: 1}"] {
        let e = err(&["--ros-args", "-p", bad]);
        assert!(matches!(e, ArgsError::BadParamValue { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{e}");
    }
}

// --- --params-file --------------------------------------------------------

#[test]
fn params_file_applies_wildcard_exact_and_star_sections() {
    let f = TempFile::new(
        "sections",
        "/**:\n  ros__parameters:\n    a: 1\n    b: 1\n    c: 1\n\
         /*/follower_node:\n  ros__parameters:\n    b: 2\n\
         /fy03/follower_node:\n  ros__parameters:\n    c: 3\n\
         /fy04/follower_node:\n  ros__parameters:\n    c: 4\n    d: 4\n\
         /fy03/other_node:\n  ros__parameters:\n    e: 5\n",
    );
    let a = parse_owned(argv(&[
        "--ros-args",
        "-r",
        "__ns:=/fy03",
        "--params-file",
        &f.arg(),
    ]));
    assert_eq!(a.params["a"], ParamValue::Integer(1));
    assert_eq!(a.params["b"], ParamValue::Integer(2));
    assert_eq!(a.params["c"], ParamValue::Integer(3));
    assert!(!a.params.contains_key("d"));
    assert!(!a.params.contains_key("e"));
    assert_eq!(a.param_files, vec![f.0.clone()]);
}

#[test]
fn later_params_file_overrides_earlier() {
    let f1 = TempFile::new("first", "/**:\n  ros__parameters:\n    a: 1\n    b: 1\n");
    let f2 = TempFile::new("second", "/**:\n  ros__parameters:\n    a: 2\n");
    let a = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f1.arg(),
        "--params-file",
        &f2.arg(),
    ]));
    assert_eq!(a.params["a"], ParamValue::Integer(2));
    assert_eq!(a.params["b"], ParamValue::Integer(1));
    assert_eq!(a.param_files, vec![f1.0.clone(), f2.0.clone()]);
}

/// Test idea: rcl merges every parameter file into one list of node
/// sections, each where its key first appeared, later values overwriting in
/// place; rclcpp applies the matching sections in that order. So a second
/// file's `/**` is applied where the first file's `/**` was, before the first
/// file's `/follower_node`, which still wins: Jazzy gives 2 here. Applying
/// the files one after the other gave 3, and a node here and its C++
/// counterpart started with different values from the same files.
#[test]
fn parameter_files_merge_by_node_section_as_rcl_merges_them() {
    let f1 = TempFile::new(
        "base",
        "/**:\n  ros__parameters:\n    a: 1\n    c: 1\n/follower_node:\n  ros__parameters:\n    a: 2\n",
    );
    let f2 = TempFile::new(
        "layer",
        "/**:\n  ros__parameters:\n    a: 3\n    c: 3\n/*:\n  ros__parameters:\n    d: 4\n",
    );
    let a = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f1.arg(),
        "--params-file",
        &f2.arg(),
    ]));
    assert_eq!(
        a.params["a"],
        ParamValue::Integer(2),
        "/follower_node is after /**"
    );
    assert_eq!(
        a.params["c"],
        ParamValue::Integer(3),
        "the later /** overwrote c"
    );
    assert_eq!(a.params["d"], ParamValue::Integer(4));
    // In the other order of files, /** comes first either way.
    let b = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f2.arg(),
        "--params-file",
        &f1.arg(),
    ]));
    assert_eq!(b.params["a"], ParamValue::Integer(2));
    assert_eq!(b.params["c"], ParamValue::Integer(1));
    // A section for another node is read, and its errors refused, as rcl
    // reads every section.
    let bad = TempFile::new("other", "/other_node:\n  ros__parameters:\n    \"\": 1\n");
    parse_args(&argv(&["--ros-args", "--params-file", &bad.arg()]), NODE).unwrap_err();
}

/// Test idea: rcl reads every `--params-file` and `-p` into one set of node
/// sections in command-line order (a `-p` into `/**`), and rclcpp applies the
/// sections matching the node in the order they first appeared. Session 26
/// applied every `-p` after every file: a file after a `-p`, or a file's
/// section naming the node, lost to it where a Jazzy node takes it.
#[test]
fn param_overrides_and_files_merge_in_command_line_order_as_rcl() {
    let f = TempFile::new(
        "later",
        "/**:\n  ros__parameters:\n    a: 1\n/follower_node:\n  ros__parameters:\n    b: 1\n",
    );
    // The file after the `-p`s overwrites `a` in `/**`; its node section
    // comes after `/**` and wins for `b`.
    let a = parse_owned(argv(&[
        "--ros-args",
        "-p",
        "a:=5",
        "-p",
        "b:=6",
        "-p",
        "c:=7",
        "--params-file",
        &f.arg(),
    ]));
    assert_eq!(a.params["a"], ParamValue::Integer(1));
    assert_eq!(a.params["b"], ParamValue::Integer(1));
    assert_eq!(a.params["c"], ParamValue::Integer(7));
    // A `-p` after the file overwrites `/**`'s value where it stands: the
    // node's own section still comes after it.
    let g = TempFile::new(
        "earlier",
        "/**:\n  ros__parameters:\n    a: 1\n/follower_node:\n  ros__parameters:\n    a: 2\n    d: 3\n",
    );
    let b = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &g.arg(),
        "-p",
        "a:=9",
        "-p",
        "d:=9",
        "-p",
        "e:=9",
    ]));
    assert_eq!(b.params["a"], ParamValue::Integer(2));
    assert_eq!(b.params["d"], ParamValue::Integer(3));
    assert_eq!(b.params["e"], ParamValue::Integer(9));
    // With the node's section only, a later `-p` overwrites nothing of it.
    let c = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f.arg(),
        "-p",
        "a:=9",
    ]));
    assert_eq!(c.params["a"], ParamValue::Integer(9));
    // A `-p node:name:=v` is a section `/**/node` (the node in any
    // namespace), first seen after the file's sections: it applies last.
    let d = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f.arg(),
        "-p",
        "follower_node:b:=8",
    ]));
    assert_eq!(d.params["b"], ParamValue::Integer(8));
}

#[test]
fn remaps_decide_which_params_file_section_applies() {
    let f = TempFile::new(
        "fqn",
        "/fy03/follower_node:\n  ros__parameters:\n    uav_id: 3\n\
         /fy04/leader:\n  ros__parameters:\n    uav_id: 4\n",
    );
    // The file comes first on the command line; the remaps after it still decide.
    let a = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f.arg(),
        "-r",
        "__ns:=/fy04",
        "-r",
        "__node:=leader",
    ]));
    assert_eq!(a.fqn(), "/fy04/leader");
    assert_eq!(a.params["uav_id"], ParamValue::Integer(4));

    let b = parse_owned(argv(&[
        "--ros-args",
        "--params-file",
        &f.arg(),
        "-r",
        "__ns:=/fy03",
    ]));
    assert_eq!(b.params["uav_id"], ParamValue::Integer(3));

    let c = parse_owned(argv(&["--ros-args", "--params-file", &f.arg()]));
    assert!(c.params.is_empty());
}

#[test]
fn unreadable_params_file_is_refused_naming_the_path() {
    let path = std::env::temp_dir().join("formation_keeping_ros_args_no_such_file.yaml");
    let e = parse_args(
        &argv(&["--ros-args", "--params-file", &path.display().to_string()]),
        NODE,
    )
    .expect_err("missing file");
    assert!(matches!(e, ArgsError::ParamsFileUnreadable { .. }), "{e:?}");
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
}

#[test]
fn malformed_params_file_is_refused_naming_the_path() {
    for (tag, text) in [
        ("yaml", "/**: [unclosed\n"),
        (
            "structure",
            "/**:\n  parameters:\n    a: 1\n  ros__parameters:\n    a: 1\n",
        ),
        ("value", "/**:\n  ros__parameters:\n    a: [1, x]\n"),
    ] {
        let f = TempFile::new(tag, text);
        let e = parse_args(&argv(&["--ros-args", "--params-file", &f.arg()]), NODE)
            .expect_err("bad file");
        assert!(matches!(e, ArgsError::ParamsFile { .. }), "{tag}: {e:?}");
        assert!(e.to_string().contains(&f.arg()), "{tag}: {e}");
    }
}

// --- __node and __ns ------------------------------------------------------

#[test]
fn ns_and_node_remaps_change_fqn() {
    let a = ok(&["--ros-args", "-r", "__ns:=/fy03", "--remap", "__node:=uav3"]);
    assert_eq!(a.node_name, "uav3");
    assert_eq!(a.namespace, "/fy03");
    assert_eq!(a.fqn(), "/fy03/uav3");

    let b = ok(&["--ros-args", "-r", "__name:=uav4", "-r", "__ns:=/a/b"]);
    assert_eq!(b.fqn(), "/a/b/uav4");

    let c = ok(&["--ros-args", "-r", "__ns:=/"]);
    assert_eq!(c.fqn(), "/follower_node");
}

#[test]
fn first_node_and_namespace_remap_wins() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/foo",
        "-r",
        "__ns:=/bar",
        "-r",
        "__node:=one",
        "-r",
        "__node:=two",
    ]);
    assert_eq!(a.fqn(), "/foo/one");
}

#[test]
fn node_prefixed_remaps_apply_only_to_the_matching_node() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "other_node:__ns:=/x",
        "-r",
        "other_node:__node:=y",
        "-r",
        "follower_node:__ns:=/fy03",
    ]);
    assert_eq!(a.fqn(), "/fy03/follower_node");
}

#[test]
fn node_prefix_of_node_rule_is_name_in_code_and_of_ns_rule_is_new_name() {
    // rcl node.c: __node rules match the name in code, __ns rules the remapped one.
    let a = ok(&[
        "--ros-args",
        "-r",
        "follower_node:__node:=uav3",
        "-r",
        "follower_node:__ns:=/old",
        "-r",
        "uav3:__ns:=/fy03",
    ]);
    assert_eq!(a.fqn(), "/fy03/uav3");
}

#[test]
fn bad_namespace_is_refused_naming_the_rule() {
    for bad in [
        "__ns:=ns",
        "__ns:=/fy03/",
        "__ns:=/a//b",
        "__ns:=/1abc",
        "__ns:=/a-b",
        "__ns:=",
    ] {
        let e = err(&["--ros-args", "-r", bad]);
        assert!(matches!(e, ArgsError::BadRemap { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{e}");
    }
    let e = err(&["--ros-args", "-r", "__ns:=fy03"]);
    assert!(e.to_string().contains("absolute"), "{e}");
    let e = err(&["--ros-args", "-r", "__ns:=/fy03/"]);
    assert!(e.to_string().contains("end with '/'"), "{e}");
}

#[test]
fn bad_node_name_is_refused() {
    for bad in [
        "__node:=1abc",
        "__node:=a-b",
        "__node:=a/b",
        "__node:=",
        "__node:=a__b",
    ] {
        let e = err(&["--ros-args", "-r", bad]);
        assert!(matches!(e, ArgsError::BadRemap { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{e}");
    }
    for bad in ["", "1node", "my-node", "ns/node"] {
        let e = parse_args(&argv(&["--ros-args"]), bad).expect_err("bad default name");
        assert!(
            matches!(e, ArgsError::InvalidNodeName { .. }),
            "{bad}: {e:?}"
        );
    }
}

// --- node-prefixed parameters ---------------------------------------------

#[test]
fn node_prefixed_params_apply_only_to_the_matching_node() {
    let a = ok(&[
        "--ros-args",
        "-p",
        "follower_node:a:=1",
        "-p",
        "leader:b:=2",
        "-p",
        "c:=3",
    ]);
    assert_eq!(a.params["a"], ParamValue::Integer(1));
    assert!(!a.params.contains_key("b"));
    assert_eq!(a.params["c"], ParamValue::Integer(3));
}

#[test]
fn node_prefixed_params_match_the_remapped_name() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "__node:=uav3",
        "-p",
        "uav3:a:=1",
        "-p",
        "follower_node:b:=2",
    ]);
    assert_eq!(a.params["a"], ParamValue::Integer(1));
    assert!(!a.params.contains_key("b"));
}

/// rclcpp applies the sections in the order they first appeared, so a
/// node-prefixed `-p` wins over an unprefixed one only when it comes after.
/// Its prefix names the node in any namespace here (rclcpp's `/prefix`
/// reaches only the root namespace's: a deliberate difference, so that the
/// nodes `uav_nodes` composes under `/fy03` can be told apart).
#[test]
fn node_prefixed_params_apply_in_the_order_their_sections_first_appear() {
    let a = ok(&["--ros-args", "-p", "follower_node:a:=1", "-p", "a:=2"]);
    assert_eq!(a.params["a"], ParamValue::Integer(2));
    let b = ok(&["--ros-args", "-p", "a:=2", "-p", "follower_node:a:=1"]);
    assert_eq!(b.params["a"], ParamValue::Integer(1));
    let c = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/fy03",
        "-p",
        "follower_node:a:=1",
        "-p",
        "leader:b:=1",
    ]);
    assert_eq!(c.params["a"], ParamValue::Integer(1));
    assert!(!c.params.contains_key("b"), "{:?}", c.params);
}

// --- topic remaps and resolution ------------------------------------------

fn in_fy03(extra: &[&str]) -> NodeArgs {
    let mut v = vec!["--ros-args", "-r", "__ns:=/fy03"];
    v.extend_from_slice(extra);
    ok(&v)
}

fn resolve(a: &NodeArgs, name: &str) -> String {
    match a.resolve_topic(name) {
        Ok(n) => n,
        Err(e) => panic!("{name} should resolve: {e}"),
    }
}

#[test]
fn resolve_topic_expands_relative_private_and_absolute_names() {
    let a = in_fy03(&[]);
    assert_eq!(resolve(&a, "bearings"), "/fy03/bearings");
    assert_eq!(resolve(&a, "a/b"), "/fy03/a/b");
    assert_eq!(resolve(&a, "~/x"), "/fy03/follower_node/x");
    assert_eq!(resolve(&a, "~"), "/fy03/follower_node");
    assert_eq!(resolve(&a, "/abs/t"), "/abs/t");
    assert_eq!(resolve(&a, "{node}/t"), "/fy03/follower_node/t");
    assert_eq!(resolve(&a, "{ns}/t"), "/fy03/t");
    assert_eq!(resolve(&a, "{namespace}/t"), "/fy03/t");

    let root = ok(&["--ros-args"]);
    assert_eq!(resolve(&root, "bearings"), "/bearings");
    assert_eq!(resolve(&root, "~/x"), "/follower_node/x");
    // As in rcl, `{ns}` in the root namespace leaves `//`, which is refused.
    assert!(root.resolve_topic("{ns}/t").is_err());
}

#[test]
fn resolve_topic_rejects_invalid_names() {
    let a = in_fy03(&[]);
    for bad in [
        "", "1a", "a/", "a//b", "~x", "a~", "a b", "{foo}/x", "{ns", "a/1b",
    ] {
        let e = a.resolve_topic(bad).expect_err(bad);
        assert!(matches!(e, ArgsError::InvalidName { .. }), "{bad}: {e:?}");
    }
    let e = a
        .resolve_topic("{foo}/x")
        .expect_err("unknown substitution");
    assert!(e.to_string().contains("{foo}"), "{e}");
}

#[test]
fn absolute_topic_remap_applies() {
    let a = in_fy03(&["-r", "/fy03/bearings:=/global/bearings"]);
    assert_eq!(resolve(&a, "bearings"), "/global/bearings");
    assert_eq!(resolve(&a, "/fy03/bearings"), "/global/bearings");
    assert_eq!(resolve(&a, "other"), "/fy03/other");
}

#[test]
fn relative_topic_remap_is_expanded_against_the_node() {
    let a = in_fy03(&["-r", "chatter:=talk"]);
    assert_eq!(resolve(&a, "chatter"), "/fy03/talk");
    assert_eq!(resolve(&a, "/fy03/chatter"), "/fy03/talk");
    assert_eq!(resolve(&a, "/chatter"), "/chatter");
}

#[test]
fn private_topic_remap_is_expanded_against_the_node() {
    let a = in_fy03(&["-r", "~/cmd:=~/command", "-r", "state:=~/state"]);
    assert_eq!(resolve(&a, "~/cmd"), "/fy03/follower_node/command");
    assert_eq!(resolve(&a, "state"), "/fy03/follower_node/state");
}

#[test]
fn node_prefixed_topic_remap_applies_only_to_the_matching_node() {
    let a = in_fy03(&[
        "-r",
        "leader:chatter:=nope",
        "-r",
        "follower_node:chatter:=yes",
    ]);
    assert_eq!(resolve(&a, "chatter"), "/fy03/yes");

    let b = in_fy03(&["-r", "__node:=uav3", "-r", "uav3:chatter:=renamed"]);
    assert_eq!(resolve(&b, "chatter"), "/fy03/renamed");
}

#[test]
fn first_matching_topic_remap_wins() {
    let a = in_fy03(&["-r", "chatter:=first", "-r", "chatter:=second"]);
    assert_eq!(resolve(&a, "chatter"), "/fy03/first");
}

#[test]
fn topic_and_service_scheme_remaps_apply_to_their_kind_only() {
    let a = in_fy03(&["-r", "rostopic://x:=t", "-r", "rosservice://x:=s"]);
    assert_eq!(resolve(&a, "x"), "/fy03/t");
    assert_eq!(a.resolve_service("x").expect("service"), "/fy03/s");
    let b = in_fy03(&["-r", "x:=both"]);
    assert_eq!(b.resolve_service("x").expect("service"), "/fy03/both");
}

#[test]
fn remaps_are_kept_in_order_as_given() {
    let a = in_fy03(&["-r", "n:rostopic://~/a:=/b"]);
    assert_eq!(
        a.remaps[1],
        Remap {
            node: Some("n".into()),
            kind: RemapKind::Topic,
            from: "~/a".into(),
            to: "/b".into(),
        }
    );
    assert_eq!(a.remaps[0].kind, RemapKind::Namespace);
    assert_eq!(a.remaps[0].to, "/fy03");
}

#[test]
fn malformed_remap_is_refused_naming_it() {
    for bad in [
        "chatter",
        "chatter=talk",
        ":=talk",
        "chatter:=",
        "a:=b:c",
        "*:=b",
        "a:=\\1",
        "a b:=c",
        "a:=b/",
        "/a//b:=c",
        "{node}/a:=b",
        "a:={ns}/b",
        "bad-node:a:=b",
        "~:=a",
        "a:=~",
        "a__b:=c",
    ] {
        let e = err(&["--ros-args", "-r", bad]);
        assert!(matches!(e, ArgsError::BadRemap { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{bad}: {e}");
    }
    let e = err(&["--ros-args", "-r", "*:=b"]);
    assert!(e.to_string().contains("wildcard"), "{e}");
    let e = err(&["--ros-args", "-r", "{node}/a:=b"]);
    assert!(e.to_string().contains("substitution"), "{e}");
}

// --- logging, enclave, flags ----------------------------------------------

#[test]
fn log_levels_are_read_case_insensitively() {
    let a = ok(&["--ros-args", "--log-level", "DeBuG"]);
    assert_eq!(a.log_level, Some(LogLevel::Debug));
    for (name, level) in [
        ("info", LogLevel::Info),
        ("WARN", LogLevel::Warn),
        ("error", LogLevel::Error),
        ("Fatal", LogLevel::Fatal),
    ] {
        assert_eq!(
            ok(&["--ros-args", "--log-level", name]).log_level,
            Some(level)
        );
    }
    let b = ok(&["--ros-args", "--log-level", "info", "--log-level", "error"]);
    assert_eq!(b.log_level, Some(LogLevel::Error));
}

#[test]
fn logger_levels_are_stored_per_logger() {
    let a = ok(&[
        "--ros-args",
        "--log-level",
        "rcl:=warn",
        "--log-level",
        "follower_node.ctl:=debug",
        "--log-level",
        "rcl:=error",
        "--log-level",
        "info",
    ]);
    assert_eq!(a.log_level, Some(LogLevel::Info));
    assert_eq!(a.logger_levels["rcl"], LogLevel::Error);
    assert_eq!(a.logger_levels["follower_node.ctl"], LogLevel::Debug);
    assert_eq!(a.logger_levels.len(), 2);
}

#[test]
fn bad_log_level_is_refused_naming_it() {
    for bad in ["loud", "verbose", "rcl:=loud", ":=info", "unset"] {
        let e = err(&["--ros-args", "--log-level", bad]);
        assert!(matches!(e, ArgsError::BadLogLevel { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{e}");
    }
}

#[test]
fn enclave_and_log_options_are_stored_and_flags_toggle() {
    let a = ok(&[
        "--ros-args",
        "--enclave",
        "/first",
        "-e",
        "/fleet/fy03",
        "--log-config-file",
        "/etc/log.conf",
        "--log-file-name",
        "fy03",
        "--disable-rosout-logs",
        "--disable-stdout-logs",
        "--disable-external-lib-logs",
    ]);
    assert_eq!(a.enclave.as_deref(), Some("/fleet/fy03"));
    assert_eq!(a.log_config_file, Some(PathBuf::from("/etc/log.conf")));
    assert_eq!(a.log_file_name.as_deref(), Some("fy03"));
    assert!(!a.rosout_logs && !a.stdout_logs && !a.external_lib_logs);

    let b = ok(&[
        "--ros-args",
        "--disable-rosout-logs",
        "--enable-rosout-logs",
        "--disable-stdout-logs",
        "--enable-stdout-logs",
        "--disable-external-lib-logs",
        "--enable-external-lib-logs",
    ]);
    assert!(b.rosout_logs && b.stdout_logs && b.external_lib_logs);
}

#[test]
fn bad_enclave_is_refused_naming_it() {
    for bad in ["fleet", "/fleet/", "/a//b"] {
        let e = err(&["--ros-args", "--enclave", bad]);
        assert!(matches!(e, ArgsError::BadEnclave { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(bad), "{e}");
    }
    // rcl allows an enclave 255 characters long, beyond a namespace's 245.
    let long = format!("/{}", "e".repeat(254));
    assert_eq!(
        ok(&["--ros-args", "--enclave", &long]).enclave,
        Some(long.clone())
    );
    let too_long = format!("{long}e");
    let e = err(&["--ros-args", "--enclave", &too_long]);
    assert!(matches!(e, ArgsError::BadEnclave { .. }), "{e:?}");
    assert!(e.to_string().contains("at most 255"), "{e}");
    let ns = format!("__ns:={long}");
    assert!(matches!(
        err(&["--ros-args", "-r", &ns]),
        ArgsError::BadRemap { .. }
    ));
}

// --- unknown and missing ---------------------------------------------------

#[test]
fn unknown_ros_arguments_are_refused_naming_each() {
    let e = err(&["--ros-args", "--frobnicate", "-p", "a:=1", "chatter:=talk"]);
    assert_eq!(
        e,
        ArgsError::UnknownRosArgs {
            arguments: argv(&["--frobnicate", "chatter:=talk"])
        }
    );
    let msg = e.to_string();
    assert!(
        msg.contains("'--frobnicate'") && msg.contains("'chatter:=talk'"),
        "{msg}"
    );
    // The same words outside a section are application arguments.
    assert_eq!(ok(&["--frobnicate"]).app_args, argv(&["--frobnicate"]));
}

#[test]
fn missing_value_after_a_flag_is_refused_naming_the_flag() {
    for flag in [
        "-p",
        "--param",
        "--params-file",
        "-r",
        "--remap",
        "--log-level",
        "--enclave",
        "-e",
        "--log-config-file",
        "--log-file-name",
    ] {
        for tail in [&[][..], &["--"][..]] {
            let mut v = vec!["--ros-args", flag];
            v.extend_from_slice(tail);
            let e = err(&v);
            assert!(
                matches!(&e, ArgsError::MissingValue { flag: f, .. } if f == flag),
                "{v:?}: {e:?}"
            );
            assert!(e.to_string().contains(flag), "{e}");
        }
    }
}

// --- environment ----------------------------------------------------------

#[test]
fn domain_id_edge_cases() {
    assert_eq!(domain_id_from_env(None), Ok(0));
    assert_eq!(domain_id_from_env(Some("")), Ok(0));
    assert_eq!(domain_id_from_env(Some("0")), Ok(0));
    assert_eq!(domain_id_from_env(Some("42")), Ok(42));
    assert_eq!(domain_id_from_env(Some(" 7 ")), Ok(7));
    assert_eq!(domain_id_from_env(Some("232")), Ok(232));
    // As rcl's strtoul(.., 0) reads them, so a C++ node given the same value
    // is on the same domain: octal after a 0, hexadecimal after 0x.
    assert_eq!(domain_id_from_env(Some("010")), Ok(8));
    assert_eq!(domain_id_from_env(Some("00")), Ok(0));
    assert_eq!(domain_id_from_env(Some("0350")), Ok(232));
    assert_eq!(domain_id_from_env(Some("0x10")), Ok(16));
    assert_eq!(domain_id_from_env(Some("0XE8")), Ok(232));
    for bad in [
        "233",
        "-1",
        "abc",
        "08",
        "0x",
        "0xE9",
        "0351",
        "5abc",
        "1.5",
        " ",
        "99999999999",
    ] {
        let e = domain_id_from_env(Some(bad)).expect_err(bad);
        assert!(matches!(e, ArgsError::DomainId { .. }), "{bad}: {e:?}");
        assert!(e.to_string().contains(&format!("'{bad}'")), "{e}");
    }
    let e = domain_id_from_env(Some("233")).expect_err("233");
    assert!(e.to_string().contains("232"), "{e}");
}

/// Test idea: the range was read case-insensitively, so `subnet` discovered
/// on every interface where a C++ node beside it (rcl: exact match, anything
/// else LOCALHOST with a warning) stays on the machine; and a typo stopped
/// the node where rcl goes on. It is read as rcl reads it now.
#[test]
fn discovery_range_is_read_as_rcl_reads_it() {
    let range = |v: Option<&str>| discovery_from_env(v, None).unwrap();
    for (value, want) in [
        (None, DiscoveryRange::SystemDefault),
        (Some(""), DiscoveryRange::SystemDefault),
        (Some("OFF"), DiscoveryRange::Off),
        (Some("LOCALHOST"), DiscoveryRange::Localhost),
        (Some("SUBNET"), DiscoveryRange::Subnet),
        (Some("SYSTEM_DEFAULT"), DiscoveryRange::SystemDefault),
    ] {
        let d = range(value);
        assert_eq!(d.range, want, "{value:?}");
        assert!(d.warnings.is_empty(), "{value:?}: {:?}", d.warnings);
    }
    for bad in [
        "subnet",
        "Subnet",
        " SUBNET",
        "SUBNET ",
        "LAN",
        "local host",
        "1",
    ] {
        let d = range(Some(bad));
        assert_eq!(d.range, DiscoveryRange::Localhost, "{bad:?}");
        assert_eq!(
            d.warnings,
            vec![format!(
                "Invalid value '{bad}' specified for 'ROS_AUTOMATIC_DISCOVERY_RANGE', \
                 assuming localhost only"
            )],
            "{bad:?}"
        );
    }
}

/// Test idea: Jazzy's rcl still honours the deprecated ROS_LOCALHOST_ONLY:
/// exactly 1 (rcl's strcmp) forces LOCALHOST and drops the static peers,
/// whatever ROS_AUTOMATIC_DISCOVERY_RANGE says. Ignored, it let a node the
/// user meant to keep on the machine discover over every interface.
#[test]
fn ros_localhost_only_is_honoured_as_jazzy_does() {
    use formation_keeping::ros_args::discovery_from_env_vars;
    let on = "1";
    let d = discovery_from_env_vars(Some("SUBNET"), Some("10.0.0.1"), Some(on)).unwrap();
    assert_eq!(d.range, DiscoveryRange::Localhost, "{on}");
    assert!(d.static_peers.is_empty(), "{on}");
    assert!(
        d.warnings.iter().any(|w| w.contains("deprecated"))
            && d.warnings.iter().any(|w| w.contains("will be ignored")),
        "{:?}",
        d.warnings
    );
    // Not read at all: a range rcl would not know is no error either.
    assert!(discovery_from_env_vars(Some("LAN"), None, Some(on)).is_ok());
    // rcl's strcmp: only exactly "1" enables it ("10", "1 " do not).
    for off in ["0", "10", "1 ", "1x", "true"] {
        let d = discovery_from_env_vars(Some("SUBNET"), Some("10.0.0.1"), Some(off)).unwrap();
        assert_eq!(
            (d.range, d.static_peers.clone()),
            (DiscoveryRange::Subnet, vec!["10.0.0.1".to_owned()]),
            "{off:?}"
        );
    }
    let d = discovery_from_env_vars(Some("SUBNET"), Some("10.0.0.1"), Some("0")).unwrap();
    assert!(
        d.warnings.iter().any(|w| w.contains("will be used")),
        "{:?}",
        d.warnings
    );
    for unset in [None, Some("")] {
        let d = discovery_from_env_vars(Some("SUBNET"), None, unset).unwrap();
        assert_eq!(d, discovery_from_env(Some("SUBNET"), None).unwrap());
        assert!(d.warnings.is_empty());
    }
    // Disabled: the range is read, its own warning kept with rcl's.
    let d = discovery_from_env_vars(Some("LAN"), None, Some("0")).unwrap();
    assert_eq!(d.range, DiscoveryRange::Localhost);
    assert!(
        d.warnings.iter().any(|w| w.contains("Invalid value 'LAN'")),
        "{:?}",
        d.warnings
    );
    // The warnings reach the node's log with the context's.
    let notes = formation_keeping::ros::dds::plan_networks(
        &discovery_from_env_vars(None, None, Some("1")).unwrap(),
    );
    assert!(notes
        .warnings
        .iter()
        .any(|w| w.contains("ROS_LOCALHOST_ONLY")));
    assert_eq!(
        notes.only_networks,
        Some(vec![std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)])
    );
}

#[test]
fn static_peers_are_split_trimmed_and_empties_dropped() {
    let d = discovery_from_env(
        Some("LOCALHOST"),
        Some(" 192.168.1.10 ;;uav4.local; ;10.0.0.1;"),
    )
    .expect("valid");
    assert_eq!(d.range, DiscoveryRange::Localhost);
    assert_eq!(
        d.static_peers,
        vec![
            "192.168.1.10".to_owned(),
            "uav4.local".into(),
            "10.0.0.1".into()
        ]
    );
    assert!(discovery_from_env(None, None)
        .expect("unset")
        .static_peers
        .is_empty());
    assert!(discovery_from_env(None, Some(""))
        .expect("empty")
        .static_peers
        .is_empty());

    let long = "h".repeat(MAX_STATIC_PEER_LEN + 1);
    let e = discovery_from_env(None, Some(&format!("a;{long}"))).expect_err("too long");
    assert!(matches!(e, ArgsError::StaticPeer { .. }), "{e:?}");
}

// --- what a shell can hand a node that is not a ROS argument at all --------

#[test]
fn an_argument_that_is_not_utf8_is_an_error_naming_it() {
    use std::os::unix::ffi::OsStringExt;
    let args = vec![
        std::ffi::OsString::from("--ros-args"),
        std::ffi::OsString::from("--params-file"),
        std::ffi::OsString::from_vec(b"p\xffq.yaml".to_vec()),
    ];
    let e = utf8_args(args).unwrap_err();
    assert!(
        matches!(&e, ArgsError::NotUtf8 { position: 3, lossy } if lossy == "p\u{fffd}q.yaml"),
        "{e:?}"
    );
    assert_eq!(
        utf8_args(["-p".into(), "a:=1".into()]).unwrap(),
        ["-p", "a:=1"]
    );
}

#[test]
fn a_params_file_is_a_regular_file_or_a_pipe_read_through_a_limit() {
    for (path, says) in [("/dev/zero", "not a regular file"), ("/tmp", "directory")] {
        let e = err(&["--ros-args", "--params-file", path]);
        assert!(
            matches!(&e, ArgsError::ParamsFileUnreadable { error, .. } if error.to_string().contains(says)),
            "{path}: {e}"
        );
    }
    // A pipe is read as rcl reads it (`--params-file <(envsubst < p.yaml)`),
    // through the limit.
    let fifo = TempFile::fifo("fifo");
    let writer = {
        let path = fifo.0.clone();
        std::thread::spawn(move || {
            std::fs::write(&path, "/**:\n  ros__parameters:\n    seed: 7\n").unwrap()
        })
    };
    let args = ["--ros-args", "--params-file", fifo.0.to_str().unwrap()];
    let a = ok(&args);
    writer.join().unwrap();
    assert_eq!(a.params["seed"], ParamValue::Integer(7));
    // Read once per process: the next node set up from the same command
    // line (uav_nodes sets up two or more) takes the same text, where a
    // second open would wait for a writer that is gone.
    let (tx, rx) = std::sync::mpsc::channel();
    let again: Vec<String> = args.iter().map(|a| (*a).to_owned()).collect();
    std::thread::spawn(move || drop(tx.send(parse_args(&again, "trajectory_node"))));
    let b = rx
        .recv_timeout(std::time::Duration::from_secs(10))
        .expect("the second node's set-up does not reopen the pipe")
        .unwrap();
    assert_eq!(b.params["seed"], ParamValue::Integer(7));
    // Through the limit: a writer that runs on is cut off after it, the
    // rest left unread (without the limit, all 1 MiB would be read).
    let pipe = TempFile::fifo("pipe");
    let writer = {
        let path = pipe.0.clone();
        std::thread::spawn(move || {
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
            let mut written = 0usize;
            // Until the reader closes its end (EPIPE: Rust ignores SIGPIPE).
            while written < 1 << 20 && f.write_all(&[b'#'; 4096]).is_ok() {
                written += 4096;
            }
            written
        })
    };
    assert_eq!(
        read_text_file(&pipe.0, 16),
        Err(TextFileError::GrewTooLarge { max: 16 })
    );
    let written = writer.join().unwrap();
    assert!(
        written < 1 << 20,
        "the reader stopped at the limit: {written} bytes written"
    );
    // A sparse file one byte past the limit: refused by its size, not read.
    let big = TempFile::new("big", "");
    std::fs::OpenOptions::new()
        .write(true)
        .open(&big.0)
        .unwrap()
        .set_len(PARAMS_FILE_MAX_BYTES + 1)
        .unwrap();
    let e = err(&["--ros-args", "--params-file", big.0.to_str().unwrap()]);
    assert!(
        matches!(
            &e,
            ArgsError::ParamsFileUnreadable {
                error: TextFileError::TooLarge { .. },
                ..
            }
        ),
        "{e}"
    );
    let text = TempFile::new("text", "/**:\n  ros__parameters:\n    a: 1\n");
    assert_eq!(
        read_text_file(&text.0, PARAMS_FILE_MAX_BYTES).unwrap(),
        "/**:\n  ros__parameters:\n    a: 1\n"
    );
    assert_eq!(
        read_text_file(&text.0, 4),
        Err(TextFileError::TooLarge { len: 33, max: 4 })
    );
}

#[test]
fn renamed_nodes_and_namespaces_keep_rmw_length_limits() {
    let long = "n".repeat(256);
    let e = err(&["--ros-args", "-r", &format!("__node:={long}")]);
    assert!(
        matches!(&e, ArgsError::BadRemap { reason, .. } if reason.contains("at most 255")),
        "{e}"
    );
    ok(&["--ros-args", "-r", &format!("__node:={}", "n".repeat(255))]);
    // RMW_NAMESPACE_MAX_LENGTH: 255 - 8 - 2 = 245.
    let ns = format!("/{}", "s".repeat(245));
    let e = err(&["--ros-args", "-r", &format!("__ns:={ns}")]);
    assert!(
        matches!(&e, ArgsError::BadRemap { reason, .. } if reason.contains("at most 245")),
        "{e}"
    );
    ok(&["--ros-args", "-r", &format!("__ns:=/{}", "s".repeat(244))]);
    // RMW_TOPIC_MAX_NAME_LENGTH: 255 - 8 = 247, for the name a topic ends
    // up with.
    let a = ok(&["--ros-args", "-r", &format!("__ns:=/{}", "s".repeat(200))]);
    let fits = "t".repeat(45);
    assert_eq!(a.resolve_topic(&fits).unwrap().len(), 247);
    let e = a.resolve_topic(&format!("{fits}t")).unwrap_err();
    assert!(e.to_string().contains("at most 247"), "{e}");
}

#[test]
fn a_level_for_the_nodes_own_logger_is_its_level() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/fy03",
        "--log-level",
        "warn",
        "--log-level",
        "fy03.follower_node:=debug",
        "--log-level",
        "rcl:=error",
    ]);
    assert_eq!(a.logger_name(), "fy03.follower_node");
    assert_eq!(a.effective_log_level(), LogLevel::Debug);
    // Another node's logger leaves this one at the default level.
    let b = ok(&[
        "--ros-args",
        "--log-level",
        "warn",
        "--log-level",
        "fy03.follower_node:=debug",
    ]);
    assert_eq!(b.logger_name(), "follower_node");
    assert_eq!(b.effective_log_level(), LogLevel::Warn);
    assert_eq!(ok(&["--ros-args"]).effective_log_level(), LogLevel::Info);
    // The nearest ancestor's level, as rcutils resolves it.
    let c = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/swarm/fy03",
        "--log-level",
        "swarm:=error",
        "--log-level",
        "swarm.fy03:=debug",
    ]);
    assert_eq!(c.logger_name(), "swarm.fy03.follower_node");
    assert_eq!(c.effective_log_level(), LogLevel::Debug);
    let d = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/swarm/fy03",
        "--log-level",
        "swarm:=error",
    ]);
    assert_eq!(d.effective_log_level(), LogLevel::Error);
    // A name that only begins like an ancestor is none.
    let e = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/swarm/fy03",
        "--log-level",
        "swa:=error",
    ]);
    assert_eq!(e.effective_log_level(), LogLevel::Info);
}

#[test]
fn a_child_logger_takes_its_own_level_else_the_nodes() {
    let args = |extra: &[&str]| {
        let mut v = vec!["--ros-args", "-r", "__ns:=/fy03"];
        v.extend_from_slice(extra);
        ok(&v)
    };
    let timing = "fy03.follower_node.timing";
    // Only the child at debug: the node stays at the default.
    let a = args(&["--log-level", "fy03.follower_node.timing:=debug"]);
    assert_eq!(a.logger_level(timing), LogLevel::Debug);
    assert_eq!(a.effective_log_level(), LogLevel::Info);
    // The default, or the node's own level, reaches the child.
    assert_eq!(
        args(&["--log-level", "debug"]).logger_level(timing),
        LogLevel::Debug
    );
    let b = args(&[
        "--log-level",
        "debug",
        "--log-level",
        "fy03.follower_node:=warn",
    ]);
    assert_eq!(b.logger_level(timing), LogLevel::Warn);
    // The child's own level wins over its node's, either way.
    let c = args(&[
        "--log-level",
        "fy03.follower_node:=debug",
        "--log-level",
        "fy03.follower_node.timing:=error",
    ]);
    assert_eq!(c.logger_level(timing), LogLevel::Error);
    assert_eq!(c.effective_log_level(), LogLevel::Debug);
    assert_eq!(args(&[]).logger_level(timing), LogLevel::Info);
}

#[test]
fn console_lines_follow_rcutils_format() {
    use formation_keeping::ros::node::{console_line, ConsoleRecord, DEFAULT_CONSOLE_FORMAT};
    let r = ConsoleRecord {
        severity: LogLevel::Warn.as_str(),
        name: "fy03.follower_node",
        message: "round 4: no fix",
        time_ns: 1_766_620_800_000_000_042,
        file: "src/nodes/follower_node.rs",
        line: 321,
    };
    assert_eq!(
        console_line(DEFAULT_CONSOLE_FORMAT, &r),
        "[WARN] [1766620800.000000042] [fy03.follower_node]: round 4: no fix"
    );
    assert_eq!(
        console_line(
            "{time_as_nanoseconds} {file_name}:{line_number} {function_name} {severity}: {message}",
            &r
        ),
        "1766620800000000042 src/nodes/follower_node.rs:321 formation_keeping WARN: round 4: no fix"
    );
    // Unknown tokens, lone braces and an unterminated token are kept as written.
    assert_eq!(
        console_line("{nope} {{name}} {name", &r),
        "{nope} {fy03.follower_node} {name"
    );
    // As rcutils prints them: the sign, then the magnitude, padded.
    let early = ConsoleRecord { time_ns: -1, ..r };
    assert_eq!(console_line("{time}", &early), "-0000000000.000000001");
    assert_eq!(
        console_line("{time_as_nanoseconds}", &early),
        "-0000000000000000001"
    );
    let soon = ConsoleRecord {
        time_ns: 1_500_000_000,
        ..r
    };
    assert_eq!(console_line("{time}", &soon), "0000000001.500000000");
    // Local time to the millisecond, as `date` (same TZ) prints the second.
    let at = ConsoleRecord {
        time_ns: 1_766_620_800_123_456_789,
        ..r
    };
    let date = std::process::Command::new("date")
        .args(["-d", "@1766620800", "+%Y-%m-%d %H:%M:%S"])
        .output()
        .unwrap();
    assert!(date.status.success());
    assert_eq!(
        console_line("{date_time_with_ms} {message}", &at),
        format!(
            "{}.123 round 4: no fix",
            String::from_utf8_lossy(&date.stdout).trim()
        )
    );
    // In a node, under a TZ of its own (a POSIX rule, no tzdata needed):
    // the local time that `date` gives for the line's own {time}.
    let tz = "XYZ-5:45";
    let logs = std::env::temp_dir().join(format!("date_time_with_ms-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trajectory_node"))
        .args(["--ros-args", "-p", "uav_id:=4"])
        .env(
            "RCUTILS_CONSOLE_OUTPUT_FORMAT",
            "{date_time_with_ms}|{time}|{severity}",
        )
        .env("TZ", tz)
        .env("ROS_LOG_DIR", &logs)
        .env("FORMATION_KEEPING_START_TIMEOUT_S", "1")
        .env("FORMATION_KEEPING_TEST_STALL_START_S", "60")
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&logs);
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .find(|l| l.ends_with("|FATAL"))
        .unwrap_or_else(|| panic!("a FATAL line: {err}"));
    let mut parts = line.split('|');
    let (local, time) = (parts.next().unwrap(), parts.next().unwrap());
    let (seconds, fraction) = time.split_once('.').unwrap();
    let date = |zone: &str| {
        let o = std::process::Command::new("date")
            .args([
                format!("-d@{}", seconds.trim_start_matches('0')),
                "+%Y-%m-%d %H:%M:%S".into(),
            ])
            .env("TZ", zone)
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).trim().to_owned()
    };
    assert_eq!(local, format!("{}.{}", date(tz), &fraction[..3]), "{line}");
    assert_ne!(date(tz), date("UTC"), "the zone applies");
    // The escapes of RCUTILS_CONSOLE_OUTPUT_FORMAT.
    use formation_keeping::ros::node::expand_escapes;
    assert_eq!(
        expand_escapes(r"\x1b[31m{severity}\x1b[0m\t{message}\n\q\"),
        "\u{1b}[31m{severity}\u{1b}[0m\t{message}\n\\q\\"
    );
}

#[test]
fn a_ros_variable_that_is_not_utf8_stops_the_node_naming_it() {
    use std::os::unix::ffi::OsStrExt;
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trajectory_node"))
        .args(["--ros-args", "-p", "uav_id:=5"])
        .env("ROS_DOMAIN_ID", std::ffi::OsStr::from_bytes(b"\xff"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("environment variable ROS_DOMAIN_ID is not valid UTF-8"),
        "{err}"
    );
}

#[test]
fn log_files_go_where_rcl_puts_them() {
    use formation_keeping::ros::log_file::{log_directory, log_file_name, LogFileError};
    use std::ffi::OsString;
    fn dir(pairs: &[(&str, &str)]) -> Result<PathBuf, LogFileError> {
        log_directory(&|name: &str| {
            pairs
                .iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| OsString::from(v))
        })
    }
    let all = [
        ("ROS_LOG_DIR", "/var/log/swarm"),
        ("ROS_HOME", "/opt/ros_home"),
        ("HOME", "/home/pilot"),
    ];
    assert_eq!(dir(&all).unwrap(), PathBuf::from("/var/log/swarm"));
    assert_eq!(
        dir(&[("ROS_HOME", "/opt/ros_home"), ("HOME", "/home/pilot")]).unwrap(),
        PathBuf::from("/opt/ros_home/log")
    );
    assert_eq!(
        dir(&[("HOME", "/home/pilot")]).unwrap(),
        PathBuf::from("/home/pilot/.ros/log")
    );
    // Empty is unset; a leading ~ is HOME.
    assert_eq!(
        dir(&[
            ("ROS_LOG_DIR", ""),
            ("ROS_HOME", "~/rh"),
            ("HOME", "/home/pilot")
        ])
        .unwrap(),
        PathBuf::from("/home/pilot/rh/log")
    );
    assert_eq!(
        dir(&[("ROS_LOG_DIR", "~/logs"), ("HOME", "/home/pilot")]).unwrap(),
        PathBuf::from("/home/pilot/logs")
    );
    // A relative directory stays relative (to the node's working directory).
    assert_eq!(
        dir(&[("ROS_LOG_DIR", "logs")]).unwrap(),
        PathBuf::from("logs")
    );
    assert!(matches!(dir(&[]), Err(LogFileError::NoDirectory)));
    assert!(matches!(
        dir(&[("ROS_LOG_DIR", "~/logs")]),
        Err(LogFileError::NoDirectory)
    ));
    assert_eq!(
        log_file_name("uav_nodes", 4242, 1_766_620_800_123).unwrap(),
        "uav_nodes_4242_1766620800123.log"
    );
    use formation_keeping::ros::log_file::file_name_for;
    assert_eq!(file_name_for(Some("fy04_flight"), "node"), "fy04_flight");
    // Empty is not given, as in rcl: the executable's name.
    let exe = file_name_for(None, "node");
    assert!(!exe.is_empty() && !exe.contains('/'), "{exe}");
    assert_eq!(file_name_for(Some(""), "node"), exe);
    assert!(matches!(
        log_file_name("", 1, 2),
        Err(LogFileError::BadName(_))
    ));
    // A subdirectory of the log directory, as rcl_logging_spdlog takes it.
    assert_eq!(
        log_file_name("flights/fy04", 1, 2).unwrap(),
        "flights/fy04_1_2.log"
    );
}
