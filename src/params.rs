//! ROS 2 parameters: values, parameter YAML files and `name:=value` overrides.
//!
//! A ROS 2 parameter file maps node-name patterns to `ros__parameters`:
//!
//! ```yaml
//! /**:                       # every node
//!   ros__parameters:
//!     formation:
//!       radius_m: 100.0      # nested keys flatten to `formation.radius_m`
//! /fy03/follower_node:       # one node, by fully qualified name
//!   ros__parameters:
//!     uav_id: 3
//! ```
//!
//! Patterns follow rcl: `*` matches one name segment, `**` any number, a key
//! without a leading `/` is taken from the root namespace, and namespace levels
//! may nest (`fy03: {follower_node: {ros__parameters: ...}}`). Sections apply in
//! file order, so a later match overrides an earlier one; several files merge
//! as rcl merges them ([`ParamSections`]).
//!
//! Values are typed as rcl types them, not as YAML 1.2 would (`yes` is a bool,
//! `010` is eight, `null` a string: [`crate::rcl_yaml`]), with two leniencies,
//! both documented where values are read: an integer is accepted where a double
//! is wanted, and an empty array reads as an empty `double[]` (rcl cannot type
//! it at all). An array of integers and doubles reads as a `double[]`, where
//! rcl refuses the mix. This module only reads and
//! types values; what a parameter means, and its allowed range, is the job of
//! the typed configuration that consumes it.

use crate::rcl_yaml::{self, Node, Scalar, Typed};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use thiserror::Error;

/// A parameter value of one of the ROS 2 parameter types.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ParamValue {
    /// `bool`.
    Bool(bool),
    /// `integer` (int64).
    Integer(i64),
    /// `double`.
    Double(f64),
    /// `string`.
    String(String),
    /// `bool[]`.
    BoolArray(Vec<bool>),
    /// `integer[]`.
    IntegerArray(Vec<i64>),
    /// `double[]`.
    DoubleArray(Vec<f64>),
    /// `string[]`.
    StringArray(Vec<String>),
}

impl ParamValue {
    /// The ROS 2 type name, for messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Bool(_) => "bool",
            Self::Integer(_) => "integer",
            Self::Double(_) => "double",
            Self::String(_) => "string",
            Self::BoolArray(_) => "bool[]",
            Self::IntegerArray(_) => "integer[]",
            Self::DoubleArray(_) => "double[]",
            Self::StringArray(_) => "string[]",
        }
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bool(v) => write!(f, "{v}"),
            Self::Integer(v) => write!(f, "{v}"),
            Self::Double(v) => write!(f, "{v:?}"),
            Self::String(v) => write!(f, "'{v}'"),
            Self::BoolArray(v) => write!(f, "{v:?}"),
            Self::IntegerArray(v) => write!(f, "{v:?}"),
            Self::DoubleArray(v) => write!(f, "{v:?}"),
            Self::StringArray(v) => write!(f, "{v:?}"),
        }
    }
}

/// Errors reading parameters; each says where and what.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// The file is not YAML.
    #[error("{source_name}: not valid YAML: {message}")]
    Yaml {
        /// File name or other origin.
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// The file's structure is not that of a ROS 2 parameter file.
    #[error("{source_name}: {message}")]
    Structure {
        /// File name or other origin.
        source_name: String,
        /// What is wrong.
        message: String,
    },
    /// A value that is not one of the ROS 2 parameter types.
    #[error("parameter '{name}': {message}")]
    BadValue {
        /// Parameter name.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A `-p` argument without `:=`.
    #[error("parameter override '{argument}' is not of the form name:=value")]
    BadOverride {
        /// The argument as given.
        argument: String,
    },
}

/// The longest parameter name read from a file, in bytes.
pub const MAX_NAME_BYTES: usize = 4096;

/// Parameters by fully flattened name (`formation.radius_m`), sorted.
pub type ParamMap = BTreeMap<String, ParamValue>;

/// Reads the parameters a ROS 2 parameter YAML text gives the node with fully
/// qualified name `node_fqn` (e.g. `/fy03/follower_node`), merged into `into`.
pub fn read_params_yaml(
    text: &str,
    source_name: &str,
    node_fqn: &str,
    into: &mut ParamMap,
) -> Result<(), ParamError> {
    let mut sections = ParamSections::default();
    sections.read_yaml(text, source_name)?;
    sections.apply(node_fqn, into);
    Ok(())
}

/// Parameter files merged as rcl merges every `--params-file` of a command
/// line into one `rcl_params_t`: one list of node sections, keyed by the
/// node name as written (`/**`, `fy03/follower_node`), each where its key
/// first appeared, a later file's values overwriting an earlier one's in
/// place. rclcpp then applies the sections matching the node in that order.
///
/// So a later file does not always win: with `/**` then `/follower_node` in
/// a first file, a second file's `/**` is applied first, where `/**` first
/// appeared, and the first file's `/follower_node` still overrides it.
#[derive(Debug, Clone, Default)]
pub struct ParamSections {
    sections: Vec<(String, ParamMap)>,
}

impl ParamSections {
    /// Adds the sections of one parameter file (every node's: rcl reads, and
    /// refuses errors in, all of them).
    pub fn read_yaml(&mut self, text: &str, source_name: &str) -> Result<(), ParamError> {
        let mut read = Vec::new();
        read_params_sections(text, source_name, &mut read)?;
        for (key, params) in read {
            self.section(&key).extend(params);
        }
        Ok(())
    }

    /// The section `key`, made last (empty) if there is none: rcl's
    /// `find_node`, a key set again overwritten where it was first set.
    fn section(&mut self, key: &str) -> &mut ParamMap {
        let at = match self.sections.iter().position(|(k, _)| k == key) {
            Some(at) => at,
            None => {
                self.sections.push((key.to_owned(), ParamMap::new()));
                self.sections.len() - 1
            }
        };
        &mut self.sections[at].1
    }

    /// Sets `name` in the section `key` (a `-p` rule: `/**`, or the node
    /// name it is prefixed with), where it is if set before, as rcl's
    /// `rcl_parse_yaml_value` does.
    pub fn set(&mut self, key: &str, name: String, value: ParamValue) {
        self.section(key).insert(name, value);
    }

    /// Merges into `into` the sections that apply to `node_fqn`, in order.
    pub fn apply(&self, node_fqn: &str, into: &mut ParamMap) {
        for (key, params) in &self.sections {
            if node_pattern_matches(key, node_fqn) {
                into.extend(params.iter().map(|(k, v)| (k.clone(), v.clone())));
            }
        }
    }
}

/// Every node section of a parameter file, flattened, in file order.
fn read_params_sections(
    text: &str,
    source_name: &str,
    into: &mut Vec<(String, ParamMap)>,
) -> Result<(), ParamError> {
    let doc = rcl_yaml::parse(text).map_err(|message| ParamError::Yaml {
        source_name: source_name.to_owned(),
        message,
    })?;
    let structure = |message: String| ParamError::Structure {
        source_name: source_name.to_owned(),
        message,
    };
    let top = match doc {
        Some(Node::Map(m)) => m,
        None => return Ok(()),
        Some(_) => {
            return Err(structure(
                "the top level must map node names to sections".into(),
            ))
        }
    };
    for (key, section) in &top {
        read_section(&key.text, section, into, &structure)?;
    }
    Ok(())
}

/// One level of a parameter file below the top: either a node section holding
/// `ros__parameters`, or a namespace level (`fy03: {follower_node: {...}}`) whose
/// keys extend the node name, as rcl allows.
fn read_section(
    pattern: &str,
    section: &Node,
    into: &mut Vec<(String, ParamMap)>,
    structure: &dyn Fn(String) -> ParamError,
) -> Result<(), ParamError> {
    let Node::Map(m) = section else {
        return Err(structure(format!("section '{pattern}' is not a mapping")));
    };
    let is_parameters = |k: &Scalar| k.text == "ros__parameters";
    if m.iter().any(|(k, _)| is_parameters(k)) {
        if let Some((other, _)) = m.iter().find(|(k, _)| !is_parameters(k)) {
            return Err(structure(format!(
                "section '{pattern}' has a key besides 'ros__parameters': '{}' (line {})",
                other.text, other.line
            )));
        }
        let mut params = ParamMap::new();
        for (_, v) in m {
            flatten("", v, &mut params)?;
        }
        into.push((pattern.to_owned(), params));
        return Ok(());
    }
    for (k, v) in m {
        read_section(
            &format!("{}/{}", pattern.trim_end_matches('/'), k.text),
            v,
            into,
            structure,
        )?;
    }
    Ok(())
}

/// Parses a `-p name:=value` override (the value is read as YAML and typed as
/// rcl types it).
pub fn parse_override(argument: &str) -> Result<(String, ParamValue), ParamError> {
    let (name, value) = argument
        .split_once(":=")
        .ok_or_else(|| ParamError::BadOverride {
            argument: argument.to_owned(),
        })?;
    if name.is_empty() {
        return Err(ParamError::BadOverride {
            argument: argument.to_owned(),
        });
    }
    // rcl reads the value as YAML and refuses the rule when it is not
    // (`-p x:=[1,2`, `-p x:='a`): taking it for a string instead would hand
    // the node a value the user did not write.
    let bad = |message: String| ParamError::BadValue {
        name: name.to_owned(),
        message,
    };
    match rcl_yaml::parse(value) {
        Err(e) => Err(bad(format!("'{value}' is not a YAML value: {e}"))),
        Ok(None) => Err(bad("has no value".into())),
        Ok(Some(v)) => Ok((name.to_owned(), to_param(name, &v)?)),
    }
}

/// True when a node-name key of a parameter file applies to `node_fqn`.
pub fn node_pattern_matches(pattern: &str, node_fqn: &str) -> bool {
    let pattern = pattern.strip_prefix('/').unwrap_or(pattern);
    let pat: Vec<&str> = pattern.split('/').filter(|s| !s.is_empty()).collect();
    let name: Vec<&str> = node_fqn.split('/').filter(|s| !s.is_empty()).collect();
    segments_match(&pat, &name)
}

/// Whether the pattern's segments (`*` one segment, `**` any number) match
/// the name's, by dynamic programming over prefixes: time pattern × name
/// segments, where trying each split of every `**` in turn grows with the
/// binomial of their counts (a key of 20 `**` against a 20-deep name was
/// 1e11 steps).
fn segments_match(pat: &[&str], name: &[&str]) -> bool {
    // reach[j]: the pattern so far matches the name's first j segments.
    let mut reach = vec![false; name.len() + 1];
    if let Some(r) = reach.first_mut() {
        *r = true;
    }
    let mut next = vec![false; name.len() + 1];
    for &p in pat {
        if p == "**" {
            let mut any = false;
            for (n, &r) in next.iter_mut().zip(&reach) {
                any |= r;
                *n = any;
            }
        } else {
            if let Some(n) = next.first_mut() {
                *n = false;
            }
            for ((n, &r), &segment) in next.iter_mut().skip(1).zip(&reach).zip(name) {
                *n = r && (p == "*" || p == segment);
            }
        }
        std::mem::swap(&mut reach, &mut next);
    }
    reach.last().copied().unwrap_or(false)
}

fn flatten(prefix: &str, v: &Node, into: &mut ParamMap) -> Result<(), ParamError> {
    match v {
        Node::Map(m) => {
            for (k, child) in m {
                if k.text.is_empty() {
                    return Err(ParamError::BadValue {
                        name: prefix.to_owned(),
                        message: format!("an empty key (line {}) is not a name", k.line),
                    });
                }
                let name = if prefix.is_empty() {
                    k.text.clone()
                } else {
                    format!("{prefix}.{}", k.text)
                };
                // Every leaf holds its whole name: a long key above many
                // leaves would multiply the text's size.
                if name.len() > MAX_NAME_BYTES {
                    return Err(ParamError::BadValue {
                        name: format!("{}...", name.chars().take(64).collect::<String>()),
                        message: format!(
                            "a name longer than {MAX_NAME_BYTES} bytes (line {})",
                            k.line
                        ),
                    });
                }
                flatten(&name, child, into)?;
            }
            Ok(())
        }
        _ => {
            into.insert(prefix.to_owned(), to_param(prefix, v)?);
            Ok(())
        }
    }
}

fn to_param(name: &str, v: &Node) -> Result<ParamValue, ParamError> {
    let bad = |message: String| ParamError::BadValue {
        name: name.to_owned(),
        message,
    };
    Ok(match v {
        Node::Scalar(s) => match rcl_yaml::type_scalar(s) {
            Typed::Bool(b) => ParamValue::Bool(b),
            Typed::Integer(i) => ParamValue::Integer(i),
            Typed::Double(d) => ParamValue::Double(d),
            Typed::String(t) => ParamValue::String(t),
            Typed::Empty => return Err(bad(format!("has no value (line {})", s.line))),
        },
        Node::Seq(items) => sequence(items).map_err(bad)?,
        Node::Map(_) => return Err(bad("is a mapping, not a value".into())),
    })
}

fn sequence(items: &[Node]) -> Result<ParamValue, String> {
    if items.is_empty() {
        // ROS 2 cannot type an empty array either; an empty double array is the
        // useful reading for every array parameter this package has.
        return Ok(ParamValue::DoubleArray(Vec::new()));
    }
    let mut typed = Vec::with_capacity(items.len());
    for item in items {
        let Node::Scalar(s) = item else {
            return Err("an array must hold values, not arrays or mappings".into());
        };
        match rcl_yaml::type_scalar(s) {
            Typed::Empty => return Err(format!("an array item has no value (line {})", s.line)),
            t => typed.push(t),
        }
    }
    if let Some(v) = all_of(&typed, |t| match t {
        Typed::Bool(b) => Some(*b),
        _ => None,
    }) {
        return Ok(ParamValue::BoolArray(v));
    }
    if let Some(v) = all_of(&typed, |t| match t {
        Typed::Integer(i) => Some(*i),
        _ => None,
    }) {
        return Ok(ParamValue::IntegerArray(v));
    }
    if let Some(v) = all_of(&typed, |t| match t {
        // An integer among doubles reads as a double (a leniency: rcl
        // refuses the mix).
        Typed::Integer(i) => Some(*i as f64),
        Typed::Double(d) => Some(*d),
        _ => None,
    }) {
        return Ok(ParamValue::DoubleArray(v));
    }
    if let Some(v) = all_of(&typed, |t| match t {
        Typed::String(s) => Some(s.clone()),
        _ => None,
    }) {
        return Ok(ParamValue::StringArray(v));
    }
    Err("an array must hold values of one type (bool, integer, double or string)".into())
}

/// Every item read by `one`, or None when one of them is not of its type.
fn all_of<T>(typed: &[Typed], one: impl Fn(&Typed) -> Option<T>) -> Option<Vec<T>> {
    typed.iter().map(one).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards_match_like_rcl() {
        assert!(node_pattern_matches("/**", "/fy03/follower_node"));
        assert!(node_pattern_matches(
            "/**/follower_node",
            "/fy03/follower_node"
        ));
        assert!(node_pattern_matches(
            "/*/follower_node",
            "/fy03/follower_node"
        ));
        assert!(!node_pattern_matches(
            "/*/follower_node",
            "/a/b/follower_node"
        ));
        assert!(node_pattern_matches("follower_node", "/follower_node"));
        assert!(!node_pattern_matches(
            "follower_node",
            "/fy03/follower_node"
        ));
        assert!(node_pattern_matches(
            "/fy03/follower_node",
            "/fy03/follower_node"
        ));
    }

    /// The matcher before the dynamic programme: each split of every `**`
    /// in turn (exponential in their count, exact on small cases).
    fn by_backtracking(pat: &[&str], name: &[&str]) -> bool {
        match pat.split_first() {
            None => name.is_empty(),
            Some((&"**", rest)) => (0..=name.len()).any(|k| by_backtracking(rest, &name[k..])),
            Some((&p, rest)) => match name.split_first() {
                Some((&n, name_rest)) => (p == "*" || p == n) && by_backtracking(rest, name_rest),
                None => false,
            },
        }
    }

    proptest::proptest! {
        #[test]
        fn the_dynamic_programme_matches_as_backtracking_does(
            pat in proptest::collection::vec(proptest::sample::select(vec!["**", "*", "a", "b"]), 0..7),
            name in proptest::collection::vec(proptest::sample::select(vec!["a", "b"]), 0..7),
        ) {
            proptest::prop_assert_eq!(segments_match(&pat, &name), by_backtracking(&pat, &name));
        }
    }

    #[test]
    fn many_double_wildcards_are_matched_in_polynomial_time() {
        // Backtracking tried about 1e11 splits here (hours); the programme
        // takes 21 x 21 steps.
        let name = format!("{}/x_node", "/a".repeat(20));
        let key = format!("{}/y_node", "/**".repeat(20));
        assert!(!node_pattern_matches(&key, &name));
        assert!(node_pattern_matches(
            &key.replace("y_node", "x_node"),
            &name
        ));
    }

    #[test]
    fn later_sections_override_earlier_and_nesting_flattens() {
        let text = "/**:\n  ros__parameters:\n    a:\n      b: 1\n    c: [1.0, 2]\n/n:\n  ros__parameters:\n    a.b: 2.5\n";
        let mut map = ParamMap::new();
        read_params_yaml(text, "t", "/n", &mut map).unwrap();
        assert_eq!(map["a.b"], ParamValue::Double(2.5));
        assert_eq!(map["c"], ParamValue::DoubleArray(vec![1.0, 2.0]));
    }

    #[test]
    fn rejects_keys_beside_ros_parameters() {
        let text = "/**:\n  ros__parameters:\n    a: 1\n  parameters:\n    a: 1\n";
        let err = read_params_yaml(text, "f.yaml", "/n", &mut ParamMap::new()).unwrap_err();
        assert!(err.to_string().contains("ros__parameters"), "{err}");
    }

    #[test]
    fn namespace_levels_nest_like_rcl() {
        let text = "fy03:\n  follower_node:\n    ros__parameters:\n      uav_id: 3\n";
        let mut map = ParamMap::new();
        read_params_yaml(text, "t", "/fy03/follower_node", &mut map).unwrap();
        assert_eq!(map["uav_id"], ParamValue::Integer(3));
        let mut other = ParamMap::new();
        read_params_yaml(text, "t", "/fy04/follower_node", &mut other).unwrap();
        assert!(other.is_empty());
    }

    #[test]
    fn overrides_are_typed_like_yaml() {
        assert_eq!(parse_override("k:=3").unwrap().1, ParamValue::Integer(3));
        assert_eq!(parse_override("k:=3.5").unwrap().1, ParamValue::Double(3.5));
        assert_eq!(parse_override("k:=true").unwrap().1, ParamValue::Bool(true));
        assert_eq!(
            parse_override("k:=paper").unwrap().1,
            ParamValue::String("paper".into())
        );
        assert!(parse_override("k=3").is_err());
        for bad in ["k:=[1,2", "k:='a", "k:=@x"] {
            assert!(
                matches!(parse_override(bad), Err(ParamError::BadValue { ref message, .. }) if message.contains("not a YAML value")),
                "{bad}: {:?}",
                parse_override(bad)
            );
        }
    }

    #[test]
    fn overrides_and_files_are_typed_as_rcl_types_them() {
        use ParamValue::*;
        let o = |a: &str| parse_override(a).map(|(_, v)| v);
        assert_eq!(o("k:=yes"), Ok(Bool(true)));
        assert_eq!(o("k:=Off"), Ok(Bool(false)));
        assert_eq!(o("k:=\"yes\""), Ok(String("yes".into())));
        assert_eq!(o("k:='on'"), Ok(String("on".into())));
        assert_eq!(o("k:=010"), Ok(Integer(8)));
        assert_eq!(o("k:=0x10"), Ok(Integer(16)));
        assert_eq!(o("k:=null"), Ok(String("null".into())));
        assert_eq!(o("k:=[y, n, on]"), Ok(BoolArray(vec![true, false, true])));
        assert_eq!(o("k:=[1, 2.5]"), Ok(DoubleArray(vec![1.0, 2.5])));
        assert_eq!(
            o("k:=['1', '2']"),
            Ok(StringArray(vec!["1".into(), "2".into()]))
        );
        assert!(
            matches!(o("k:="), Err(ParamError::BadValue { ref message, .. }) if message == "has no value")
        );
        assert!(
            matches!(o("k:=[1, yes]"), Err(ParamError::BadValue { ref message, .. }) if message.contains("one type"))
        );
        assert!(
            matches!(o("k:=[[1]]"), Err(ParamError::BadValue { ref message, .. }) if message.contains("not arrays"))
        );
        assert!(
            matches!(o("k:=!!str 5"), Err(ParamError::BadValue { ref message, .. }) if message.contains("tag !!str"))
        );

        let text = "/**:\n  ros__parameters:\n    a: yes\n    b: \"yes\"\n    c: 010\n    d: ~\n    1.50: x\n    e:\n/*:\n  ros__parameters:\n    f: on\n/n:\n  ros__parameters:\n    f: off\n";
        let mut map = ParamMap::new();
        let err = read_params_yaml(text, "p.yaml", "/n", &mut map).unwrap_err();
        assert_eq!(err.to_string(), "parameter 'e': has no value (line 8)");
        let mut map = ParamMap::new();
        read_params_yaml(&text.replace("    e:\n", ""), "p.yaml", "/n", &mut map).unwrap();
        assert_eq!(map["a"], Bool(true));
        assert_eq!(map["b"], String("yes".into()));
        assert_eq!(map["c"], Integer(8));
        assert_eq!(map["d"], String("~".into()));
        // A key is its text as written.
        assert_eq!(map["1.50"], String("x".into()));
        // Sections apply in order.
        assert_eq!(map["f"], Bool(false));
        // A repeated key is refused with both lines, two `ros__parameters`
        // under one node included.
        let twice = read_params_yaml(
            "n:\n  ros__parameters:\n    a: 1\n    a: 2\n",
            "p.yaml",
            "/n",
            &mut map,
        )
        .unwrap_err();
        assert!(
            twice
                .to_string()
                .ends_with("line 4: key 'a' repeated (first at line 3)"),
            "{twice}"
        );
        let twice = read_params_yaml(
            "n:\n  ros__parameters:\n    a: 1\n  ros__parameters:\n    b: 2\n",
            "p.yaml",
            "/n",
            &mut map,
        )
        .unwrap_err();
        assert!(
            twice.to_string().contains("key 'ros__parameters' repeated"),
            "{twice}"
        );
        // A document of only `---` is empty.
        let mut none = ParamMap::new();
        read_params_yaml("---\n", "p.yaml", "/n", &mut none).unwrap();
        assert!(none.is_empty());
        // A name past the limit, however it is built (a key's own text is
        // at most 1024 characters in YAML).
        let mut long = "n:\n  ros__parameters:\n".to_string();
        for level in 0..5 {
            long.push_str(&format!(
                "{}{}:\n",
                "  ".repeat(level + 2),
                "k".repeat(1000)
            ));
        }
        long.push_str(&format!("{}x: 1\n", "  ".repeat(7)));
        let e = read_params_yaml(&long, "p.yaml", "/n", &mut none).unwrap_err();
        assert!(
            e.to_string().contains("longer than 4096 bytes (line 7)"),
            "{e}"
        );
        let alias = read_params_yaml(
            "/**:\n  ros__parameters:\n    a: &x 1\n    b: *x\n",
            "p.yaml",
            "/n",
            &mut map,
        )
        .unwrap_err();
        assert!(
            alias
                .to_string()
                .starts_with("p.yaml: not valid YAML: line 4: an alias"),
            "{alias}"
        );
    }
}
