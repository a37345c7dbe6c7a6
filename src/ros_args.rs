//! ROS 2 command-line arguments (`ros2 run pkg node --ros-args ...`), parsed
//! the way rcl parses them, because `ros2-client` does no argument handling and
//! our executables must accept exactly what every other ROS 2 node accepts.
//!
//! The reference is rcl (Jazzy, rcl 9.2): `rcl/src/rcl/arguments.c`
//! (`rcl_parse_arguments` and its `_rcl_parse_*` helpers, driven by the lexer in
//! `rcl/src/rcl/lexer.c`), `remap.c` (`rcl_remap_first_match`), `node.c` (how
//! `__node` and `__ns` are applied), `expand_topic_name.c`,
//! `validate_topic_name.c`, `domain_id.c` and `discovery_options.c`.
//!
//! # What is parsed
//!
//! * Arguments outside `--ros-args ... [--]` sections are application arguments,
//!   kept in order. Several sections may appear; a section ends at `--` or at the
//!   end of argv; a `--ros-args` inside a section is ignored, as rcl does.
//! * Inside a section: `-p/--param`, `--params-file`, `-r/--remap`,
//!   `--log-level`, `--log-file-name`, `--log-config-file`, `-e/--enclave` and
//!   the `--enable-`/`--disable-` `rosout-logs`, `stdout-logs` and
//!   `external-lib-logs` flags. Anything else is an error naming every unknown
//!   argument (rcl collects them, and rclcpp then refuses to start with
//!   `UnknownROSArgsError`).
//!
//! # Where this differs from rcl, on purpose
//!
//! * A bare `from:=to` outside a ROS section is an application argument here;
//!   rcl still reads it as a remap rule in its deprecated form (with a warning).
//! * `-e` is the short form of `--enclave`, as in rcl (it is not a logging flag).
//! * A node-prefixed `-p node:name:=v` applies to a node of that (remapped)
//!   name in any namespace. rclcpp matches `/node` against the fully
//!   qualified name, so there it reaches only a node in the root namespace,
//!   and the nodes `uav_nodes` composes under `/fy03` could not be told apart
//!   on the command line. Otherwise `-p` and `--params-file` merge as rcl
//!   merges them, in command-line order.

use crate::params::{self, ParamError, ParamMap, ParamValue};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Starts a section of ROS arguments (`RCL_ROS_ARGS_FLAG`).
pub const ROS_ARGS_FLAG: &str = "--ros-args";
/// Ends a section of ROS arguments (`RCL_ROS_ARGS_EXPLICIT_END_TOKEN`).
pub const ROS_ARGS_END: &str = "--";

/// Highest usable `ROS_DOMAIN_ID`. DDS derives UDP ports as
/// `7400 + 250 * domain_id + offset`; from 233 on the ports pass 65535.
pub const MAX_DOMAIN_ID: u16 = 232;

/// Longest static peer rmw accepts (`RMW_DISCOVERY_OPTIONS_STATIC_PEERS_MAX_LENGTH`
/// is 256 including the terminating NUL).
pub const MAX_STATIC_PEER_LEN: usize = 255;

/// Errors in ROS arguments or ROS environment variables; each names the
/// offending argument or value and says why it was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ArgsError {
    /// A flag that takes a value came last in its section.
    #[error("ROS argument '{flag}' needs a value ({what}) but none follows it")]
    MissingValue {
        /// The flag, e.g. `-p`.
        flag: String,
        /// What value the flag takes.
        what: &'static str,
    },
    /// A `-p` argument that is not a parameter rule `[node:]name:=value`.
    #[error("bad parameter rule '{flag} {argument}': {reason}")]
    BadParamRule {
        /// `-p` or `--param`.
        flag: String,
        /// The rule as given.
        argument: String,
        /// What is wrong.
        reason: String,
    },
    /// A `-p` rule whose value is not one of the ROS 2 parameter types.
    #[error("bad parameter value in '{flag} {argument}': {error}")]
    BadParamValue {
        /// `-p` or `--param`.
        flag: String,
        /// The rule as given.
        argument: String,
        /// Why the value was refused.
        error: ParamError,
    },
    /// A `-r` argument that is not a valid remap rule.
    #[error("bad remap rule '{flag} {argument}': {reason}")]
    BadRemap {
        /// `-r` or `--remap`.
        flag: String,
        /// The rule as given.
        argument: String,
        /// What is wrong.
        reason: String,
    },
    /// A `--log-level` value that is not a level or `logger:=level`.
    #[error("bad log level '{flag} {argument}': {reason}")]
    BadLogLevel {
        /// `--log-level`.
        flag: String,
        /// The value as given.
        argument: String,
        /// What is wrong.
        reason: String,
    },
    /// A `--enclave` value that is not an absolute enclave name.
    #[error("bad enclave '{flag} {argument}': {reason}")]
    BadEnclave {
        /// `-e` or `--enclave`.
        flag: String,
        /// The value as given.
        argument: String,
        /// What is wrong.
        reason: String,
    },
    /// Arguments in a ROS section that are no ROS argument at all.
    #[error("unknown ROS argument(s) {}", quote_list(.arguments))]
    UnknownRosArgs {
        /// Every unknown argument, in order.
        arguments: Vec<String>,
    },
    /// The node name the executable was built with is not a valid node name.
    #[error("invalid node name '{name}': {reason}")]
    InvalidNodeName {
        /// The name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// A command-line argument that is not valid UTF-8.
    #[error("argument {position} is not valid UTF-8: '{lossy}'")]
    NotUtf8 {
        /// Its position after the executable's name, from 1.
        position: usize,
        /// The argument with each invalid sequence shown as U+FFFD.
        lossy: String,
    },
    /// An environment variable whose value is not valid UTF-8.
    #[error("environment variable {name} is not valid UTF-8: '{lossy}'")]
    EnvNotUtf8 {
        /// The variable.
        name: String,
        /// Its value with each invalid sequence shown as U+FFFD.
        lossy: String,
    },
    /// A params file that cannot be read.
    #[error("cannot read --params-file '{}': {error}", .path.display())]
    ParamsFileUnreadable {
        /// The path as given.
        path: PathBuf,
        /// Why not.
        error: TextFileError,
    },
    /// A params file that is not a valid ROS 2 parameter file.
    #[error("{}", params_file_message(.path, .error))]
    ParamsFile {
        /// The path as given.
        path: PathBuf,
        /// What is wrong in it.
        error: ParamError,
    },
    /// A topic or service name that cannot be resolved.
    #[error("invalid topic or service name '{name}': {reason}")]
    InvalidName {
        /// The name as given, or as remapped when the remap produced it.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// A bad `ROS_DOMAIN_ID`.
    #[error("ROS_DOMAIN_ID '{value}': {reason}")]
    DomainId {
        /// The variable's value.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// A bad entry of `ROS_STATIC_PEERS`.
    #[error("ROS_STATIC_PEERS entry '{peer}': {reason}")]
    StaticPeer {
        /// The entry (trimmed).
        peer: String,
        /// What is wrong.
        reason: String,
    },
}

fn quote_list(items: &[String]) -> String {
    items
        .iter()
        .map(|a| format!("'{a}'"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// YAML and structure errors already start with the file name (it is passed as
/// their source name); value errors do not, so add it.
fn params_file_message(path: &Path, error: &ParamError) -> String {
    match error {
        ParamError::Yaml { .. } | ParamError::Structure { .. } => {
            format!("bad --params-file: {error}")
        }
        _ => format!("bad --params-file '{}': {error}", path.display()),
    }
}

/// A log severity (`RCUTILS_LOG_SEVERITY`), read case-insensitively as rcutils
/// does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LogLevel {
    /// `DEBUG`.
    Debug,
    /// `INFO`.
    Info,
    /// `WARN`.
    Warn,
    /// `ERROR`.
    Error,
    /// `FATAL`.
    Fatal,
}

impl LogLevel {
    /// Reads a level name, case-insensitively (`rcutils_logging_severity_level_from_string`
    /// upper-cases before comparing). `UNSET` is refused: it only means "inherit",
    /// which not giving `--log-level` already says.
    pub fn from_name(name: &str) -> Option<Self> {
        match name.to_ascii_uppercase().as_str() {
            "DEBUG" => Some(Self::Debug),
            "INFO" => Some(Self::Info),
            "WARN" => Some(Self::Warn),
            "ERROR" => Some(Self::Error),
            "FATAL" => Some(Self::Fatal),
            _ => None,
        }
    }

    /// The rcutils name, upper case.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Debug => "DEBUG",
            Self::Info => "INFO",
            Self::Warn => "WARN",
            Self::Error => "ERROR",
            Self::Fatal => "FATAL",
        }
    }
}

impl fmt::Display for LogLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a remap rule renames (`rcl_remap_type_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RemapKind {
    /// `__node:=name` (or `__name:=name`): the node's name.
    NodeName,
    /// `__ns:=/ns`: the node's namespace.
    Namespace,
    /// `from:=to`: topic and service names alike.
    TopicAndService,
    /// `rostopic://from:=to`: topic names only.
    Topic,
    /// `rosservice://from:=to`: service names only.
    Service,
}

/// One `-r` rule, as given (names are expanded only when matched, as rcl does).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// The `node:` prefix, if any: the rule applies only to that node.
    pub node: Option<String>,
    /// What the rule renames.
    pub kind: RemapKind,
    /// The match side: `__node`/`__name`/`__ns`, or the name to match without
    /// any `rostopic://`/`rosservice://` scheme (may be relative or `~/...`).
    pub from: String,
    /// The replacement.
    pub to: String,
}

/// Everything the ROS arguments say about one node.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeArgs {
    /// The node's name, after `__node` remapping.
    pub node_name: String,
    /// The node's namespace, after `__ns` remapping; `/` by default.
    pub namespace: String,
    /// Parameters for this node, as rcl and rclcpp merge them: every
    /// `--params-file` and `-p` goes, in command-line order, into one set of
    /// node sections (a `-p` into `/**`, or into the section its prefix
    /// names, `/prefix`), a key set again overwriting it where it was first
    /// set; then the sections matching the node's name apply in the order they
    /// first appeared. So a file after a `-p` can win, and so can a section
    /// naming the node over a later `/**` value. (A prefixed `-p` names the
    /// node in any namespace, where rclcpp reaches only the root's.)
    pub params: ParamMap,
    /// Every `--params-file`, in order.
    pub param_files: Vec<PathBuf>,
    /// Every `-r` rule, in order (including rules for other nodes).
    pub remaps: Vec<Remap>,
    /// The default log level (`--log-level LEVEL`); the last one given wins.
    pub log_level: Option<LogLevel>,
    /// Per-logger levels (`--log-level name:=LEVEL`); the last one per logger wins.
    pub logger_levels: BTreeMap<String, LogLevel>,
    /// `--enclave`; the last one given wins.
    pub enclave: Option<String>,
    /// `--log-config-file`; the last one given wins.
    pub log_config_file: Option<PathBuf>,
    /// `--log-file-name` (prefix of the external log file); the last one wins.
    pub log_file_name: Option<String>,
    /// Publish logs on `/rosout`; on unless `--disable-rosout-logs`.
    pub rosout_logs: bool,
    /// Log to the console; on unless `--disable-stdout-logs`.
    pub stdout_logs: bool,
    /// Let the external logging library log; on unless `--disable-external-lib-logs`.
    pub external_lib_logs: bool,
    /// Arguments outside ROS sections, in order.
    pub app_args: Vec<String>,
}

impl NodeArgs {
    /// The fully qualified node name, e.g. `/fy03/follower_node`.
    pub fn fqn(&self) -> String {
        fqn(&self.namespace, &self.node_name)
    }

    /// The node's logger name as rcl makes it (`rcl_node_get_logger_name`):
    /// the namespace's segments and the name joined by dots,
    /// `fy03.follower_node` for `/fy03/follower_node`.
    pub fn logger_name(&self) -> String {
        self.namespace
            .split('/')
            .filter(|s| !s.is_empty())
            .chain(std::iter::once(self.node_name.as_str()))
            .collect::<Vec<_>>()
            .join(".")
    }

    /// The level the node logs at, as rcutils finds a logger's effective
    /// level: `--log-level <its logger name>:=LEVEL`, else the level of the
    /// nearest ancestor given (`fy03:=debug` for `fy03.follower_node`), else
    /// `--log-level LEVEL`, else info.
    pub fn effective_log_level(&self) -> LogLevel {
        self.logger_level(&self.logger_name())
    }

    /// The effective level of any logger, as [`NodeArgs::effective_log_level`]
    /// finds the node's: a child logger (`fy03.follower_node.timing`, as
    /// rclcpp's `get_child`) takes its own level, else its nearest ancestor's
    /// (the node's own, `fy03`), else the default.
    pub fn logger_level(&self, name: &str) -> LogLevel {
        let mut logger = name;
        loop {
            if let Some(&level) = self.logger_levels.get(logger) {
                return level;
            }
            match logger.rsplit_once('.') {
                Some((parent, _)) => logger = parent,
                None => return self.log_level.unwrap_or(LogLevel::Info),
            }
        }
    }

    /// The name a topic of this node really has: `name` expanded against the
    /// node (`bearings` -> `/fy03/bearings`, `~/x` -> `/fy03/follower_node/x`,
    /// `{node}`, `{ns}`, `{namespace}` substituted) and then remapped by the
    /// first topic rule whose expanded match side equals it (rcl
    /// `rcl_node_resolve_name`: expand, remap, validate).
    pub fn resolve_topic(&self, name: &str) -> Result<String, ArgsError> {
        self.resolve(name, false)
    }

    /// As [`NodeArgs::resolve_topic`], for service names (service rules apply).
    pub fn resolve_service(&self, name: &str) -> Result<String, ArgsError> {
        self.resolve(name, true)
    }

    fn resolve(&self, name: &str, service: bool) -> Result<String, ArgsError> {
        let invalid = |name: &str, reason: String| ArgsError::InvalidName {
            name: name.to_owned(),
            reason,
        };
        let expanded = expand_topic_name(name, &self.node_name, &self.namespace)
            .map_err(|r| invalid(name, r))?;
        let mut resolved = None;
        for rule in &self.remaps {
            let wanted = match rule.kind {
                RemapKind::TopicAndService => true,
                RemapKind::Topic => !service,
                RemapKind::Service => service,
                RemapKind::NodeName | RemapKind::Namespace => false,
            };
            if !wanted || rule.node.as_ref().is_some_and(|n| *n != self.node_name) {
                continue;
            }
            // rcl skips a rule whose match side cannot be expanded.
            let Ok(matched) = expand_topic_name(&rule.from, &self.node_name, &self.namespace)
            else {
                continue;
            };
            if matched == expanded {
                let to = expand_topic_name(&rule.to, &self.node_name, &self.namespace)
                    .map_err(|r| invalid(&rule.to, r))?;
                resolved = Some(to);
                break;
            }
        }
        let resolved = resolved.unwrap_or(expanded);
        validate_full_topic_name(&resolved).map_err(|r| invalid(&resolved, r))?;
        Ok(resolved)
    }
}

fn fqn(namespace: &str, node_name: &str) -> String {
    if namespace == "/" {
        format!("/{node_name}")
    } else {
        format!("{namespace}/{node_name}")
    }
}

/// A `-p` rule.
struct ParamOverride {
    node: Option<String>,
    name: String,
    value: ParamValue,
}

/// Where a node's parameters come from, in command-line order.
enum ParamSource {
    File(PathBuf),
    Override(ParamOverride),
}

/// Parses a node's arguments (`argv` without the program name) for a node whose
/// name in code is `default_node_name`, in its default namespace `/`.
///
/// Order of work, as in rcl's node initialisation: remap the node name (first
/// `__node` rule whose prefix, if any, is the name in code), then the namespace
/// (first `__ns` rule whose prefix, if any, is the remapped name), then read the
/// params files for the resulting fully qualified name, then apply `-p`.
pub fn parse_args(argv: &[String], default_node_name: &str) -> Result<NodeArgs, ArgsError> {
    validate_node_name(default_node_name).map_err(|reason| ArgsError::InvalidNodeName {
        name: default_node_name.to_owned(),
        reason,
    })?;
    let mut out = NodeArgs {
        node_name: default_node_name.to_owned(),
        namespace: "/".to_owned(),
        params: ParamMap::new(),
        param_files: Vec::new(),
        remaps: Vec::new(),
        log_level: None,
        logger_levels: BTreeMap::new(),
        enclave: None,
        log_config_file: None,
        log_file_name: None,
        rosout_logs: true,
        stdout_logs: true,
        external_lib_logs: true,
        app_args: Vec::new(),
    };
    let mut sources: Vec<ParamSource> = Vec::new();
    let mut unknown: Vec<String> = Vec::new();
    let mut in_ros = false;
    let mut i = 0;
    while i < argv.len() {
        let arg = argv[i].as_str();
        i += 1;
        if !in_ros {
            if arg == ROS_ARGS_FLAG {
                in_ros = true;
            } else {
                out.app_args.push(arg.to_owned());
            }
            continue;
        }
        match arg {
            ROS_ARGS_FLAG => {}
            ROS_ARGS_END => in_ros = false,
            "-p" | "--param" => {
                let value = take_value(argv, &mut i, arg, "a parameter rule name:=value")?;
                sources.push(ParamSource::Override(parse_param_rule(arg, value)?));
            }
            "-r" | "--remap" => {
                let value = take_value(argv, &mut i, arg, "a remap rule from:=to")?;
                out.remaps.push(parse_remap_rule(arg, value)?);
            }
            "--params-file" => {
                let value = take_value(argv, &mut i, arg, "a parameter file path")?;
                out.param_files.push(PathBuf::from(value));
                sources.push(ParamSource::File(PathBuf::from(value)));
            }
            "--log-level" => {
                let value = take_value(argv, &mut i, arg, "a log level or logger:=level")?;
                parse_log_level(arg, value, &mut out)?;
            }
            "--log-file-name" => {
                let value = take_value(argv, &mut i, arg, "a log file name prefix")?;
                out.log_file_name = Some(value.to_owned());
            }
            "--log-config-file" => {
                let value = take_value(argv, &mut i, arg, "a log configuration file path")?;
                out.log_config_file = Some(PathBuf::from(value));
            }
            "-e" | "--enclave" => {
                let value = take_value(argv, &mut i, arg, "an enclave name")?;
                validate_enclave(value).map_err(|reason| ArgsError::BadEnclave {
                    flag: arg.to_owned(),
                    argument: value.to_owned(),
                    reason,
                })?;
                out.enclave = Some(value.to_owned());
            }
            "--enable-rosout-logs" => out.rosout_logs = true,
            "--disable-rosout-logs" => out.rosout_logs = false,
            "--enable-stdout-logs" => out.stdout_logs = true,
            "--disable-stdout-logs" => out.stdout_logs = false,
            "--enable-external-lib-logs" => out.external_lib_logs = true,
            "--disable-external-lib-logs" => out.external_lib_logs = false,
            other => unknown.push(other.to_owned()),
        }
    }
    if !unknown.is_empty() {
        return Err(ArgsError::UnknownRosArgs { arguments: unknown });
    }

    // Node name: the prefix of a `__node` rule names the node as written in code.
    if let Some(rule) = out.remaps.iter().find(|r| {
        r.kind == RemapKind::NodeName && r.node.as_deref().is_none_or(|n| n == default_node_name)
    }) {
        out.node_name = rule.to.clone();
    }
    // Namespace: the prefix of a `__ns` rule names the node after renaming.
    if let Some(rule) = out.remaps.iter().find(|r| {
        r.kind == RemapKind::Namespace && r.node.as_deref().is_none_or(|n| n == out.node_name)
    }) {
        out.namespace = rule.to.clone();
    }

    let node_fqn = out.fqn();
    // One `rcl_params_t`, in argv order (rcl's `arguments.c`), then
    // rclcpp's `parameter_map_from` for this node's name.
    let mut sections = params::ParamSections::default();
    for source in sources {
        match source {
            ParamSource::File(path) => read_params_file(&path, &mut sections)?,
            ParamSource::Override(o) => {
                // `node:` names the node in any namespace (see the notes
                // at the top); a section of its own, as rcl makes one.
                let key = o
                    .node
                    .map_or_else(|| "/**".to_owned(), |n| format!("/**/{n}"));
                sections.set(&key, o.name, o.value);
            }
        }
    }
    sections.apply(&node_fqn, &mut out.params);
    Ok(out)
}

/// The argument after a flag. rcl takes whatever follows; a `--` there would
/// be read as the value, which is never what was meant, so it counts as missing.
fn take_value<'a>(
    argv: &'a [String],
    i: &mut usize,
    flag: &str,
    what: &'static str,
) -> Result<&'a str, ArgsError> {
    match argv.get(*i) {
        Some(v) if v != ROS_ARGS_END => {
            *i += 1;
            Ok(v.as_str())
        }
        _ => Err(ArgsError::MissingValue {
            flag: flag.to_owned(),
            what,
        }),
    }
}

/// The `--params-file` texts this process has read, by path as given.
static PARAMS_FILE_TEXTS: std::sync::Mutex<BTreeMap<PathBuf, Result<String, TextFileError>>> =
    std::sync::Mutex::new(BTreeMap::new());

/// A params file's text, read once per process and path: `uav_nodes` sets
/// up two nodes, or two per UAV, from one command line, as rclcpp parses
/// the global arguments once per context, and a pipe
/// (`<(envsubst < p.yaml)`) can be read only once (a named FIFO's second
/// open would wait for a writer that is gone).
pub fn params_file_text(path: &Path) -> Result<String, TextFileError> {
    // A poisoned lock only means a panic elsewhere mid-insert: the map is
    // still a map.
    let mut texts = PARAMS_FILE_TEXTS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    texts
        .entry(path.to_owned())
        .or_insert_with(|| read_text_file(path, PARAMS_FILE_MAX_BYTES))
        .clone()
}

fn read_params_file(path: &Path, into: &mut params::ParamSections) -> Result<(), ArgsError> {
    let text = params_file_text(path).map_err(|error| ArgsError::ParamsFileUnreadable {
        path: path.to_owned(),
        error,
    })?;
    into.read_yaml(&text, &path.display().to_string())
        .map_err(|error| ArgsError::ParamsFile {
            path: path.to_owned(),
            error,
        })
}

/// The largest `--params-file` read: a formation's parameters are
/// kilobytes; this leaves room for any real file and stops `/dev/zero`.
pub const PARAMS_FILE_MAX_BYTES: u64 = 16 * 1024 * 1024;

/// Why [`read_text_file`] read no text.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum TextFileError {
    /// The operating system's error (no such file, no permission, ...).
    #[error("{0}")]
    Io(String),
    /// A directory.
    #[error("it is a directory")]
    Directory,
    /// A device, socket or terminal: `/dev/zero` never ends.
    #[error("not a regular file or a pipe (a device or socket)")]
    NotRegular,
    /// A regular file larger than the limit.
    #[error("{len} bytes, more than the {max} a file may have")]
    TooLarge {
        /// Its size, bytes.
        len: u64,
        /// The limit, bytes.
        max: u64,
    },
    /// A pipe, or a file that grew while read, past the limit.
    #[error("more than the {max} bytes a file may have")]
    GrewTooLarge {
        /// The limit, bytes.
        max: u64,
    },
    /// Bytes that are not UTF-8.
    #[error("not UTF-8 text ({0})")]
    NotUtf8(String),
}

/// The text of a file of at most `max_bytes`: a regular file, or a pipe
/// (`--params-file <(envsubst < p.yaml)`, `/dev/stdin` piped), as rcl's
/// `fopen` takes them. A device, socket or terminal is refused before it is
/// opened (`/dev/zero` would never end), and everything is read through
/// the limit, should a file grow or a pipe run on. Opening a pipe waits
/// for its writer, as with rcl; a path swapped for a device between the
/// look and the open is refused once opened.
pub fn read_text_file(path: &Path, max_bytes: u64) -> Result<String, TextFileError> {
    use std::io::Read;
    use std::os::unix::fs::FileTypeExt;
    let io = |e: std::io::Error| TextFileError::Io(e.to_string());
    let kind = |meta: &std::fs::Metadata| -> Result<(), TextFileError> {
        let t = meta.file_type();
        if t.is_file() || t.is_fifo() {
            Ok(())
        } else if t.is_dir() {
            Err(TextFileError::Directory)
        } else {
            Err(TextFileError::NotRegular)
        }
    };
    // Looked at before it is opened (a device may do anything on open),
    // then again on the file opened, should the path have changed.
    kind(&std::fs::metadata(path).map_err(io)?)?;
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    kind(&meta)?;
    if meta.is_file() && meta.len() > max_bytes {
        return Err(TextFileError::TooLarge {
            len: meta.len(),
            max: max_bytes,
        });
    }
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(TextFileError::GrewTooLarge { max: max_bytes });
    }
    String::from_utf8(bytes).map_err(|e| TextFileError::NotUtf8(e.to_string()))
}

/// An environment variable's value: `None` when unset, an error naming it
/// when it is not valid UTF-8 (where `std::env::var(..).ok()` would take
/// it for unset, and a node would quietly join domain 0).
pub fn env_text(name: &str) -> Result<Option<String>, ArgsError> {
    match std::env::var(name) {
        Ok(v) => Ok(Some(v)),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(v)) => Err(ArgsError::EnvNotUtf8 {
            name: name.to_owned(),
            lossy: v.to_string_lossy().into_owned(),
        }),
    }
}

/// The process's arguments after the executable's name, as text: an
/// argument that is not valid UTF-8 is an error naming it (rcl takes bytes,
/// but every ROS name and parameter is text), where `std::env::args` would
/// panic.
pub fn utf8_args(
    args: impl IntoIterator<Item = std::ffi::OsString>,
) -> Result<Vec<String>, ArgsError> {
    args.into_iter()
        .enumerate()
        .map(|(i, a)| {
            a.into_string().map_err(|a| ArgsError::NotUtf8 {
                position: i + 1,
                lossy: a.to_string_lossy().into_owned(),
            })
        })
        .collect()
}

fn parse_log_level(flag: &str, value: &str, out: &mut NodeArgs) -> Result<(), ArgsError> {
    let bad = |reason: String| ArgsError::BadLogLevel {
        flag: flag.to_owned(),
        argument: value.to_owned(),
        reason,
    };
    let level_of = |name: &str| {
        LogLevel::from_name(name).ok_or_else(|| {
            bad(format!(
                "'{name}' is not one of debug, info, warn, error, fatal (any case)"
            ))
        })
    };
    match value.split_once(":=") {
        Some((logger, level)) => {
            if logger.is_empty() {
                return Err(bad("the logger name before ':=' is empty".into()));
            }
            out.logger_levels
                .insert(logger.to_owned(), level_of(level)?);
        }
        None => out.log_level = Some(level_of(value)?),
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// The rcl lexer (rcl/src/rcl/lexer.c), for remap and parameter rules.
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lx {
    Eof,
    TildeSlash,
    UrlService,
    UrlTopic,
    Colon,
    Node,
    Ns,
    Separator,
    Backref,
    /// A name token: `(([a-zA-Z](_)?)|_)([0-9a-zA-Z](_)?)*`.
    Token,
    Slash,
    WildOne,
    WildMulti,
    Dot,
    /// Not a lexeme (the lexer stops here).
    None,
}

#[derive(Debug, Clone, Copy)]
struct Lexeme {
    kind: Lx,
    start: usize,
    len: usize,
}

/// The first lexeme of `b` and its length, following rcl's state machine.
fn lex_one(b: &[u8]) -> (Lx, usize) {
    let at = |i: usize| b.get(i).copied();
    let Some(c) = at(0) else {
        return (Lx::Eof, 0);
    };
    if b.starts_with(b"rostopic://") {
        return (Lx::UrlTopic, 11);
    }
    if b.starts_with(b"rosservice://") {
        return (Lx::UrlService, 13);
    }
    match c {
        b'/' => (Lx::Slash, 1),
        b'.' => (Lx::Dot, 1),
        b'\\' if matches!(at(1), Some(b'1'..=b'9')) => (Lx::Backref, 2),
        b'~' if at(1) == Some(b'/') => (Lx::TildeSlash, 2),
        b'*' if at(1) == Some(b'*') => (Lx::WildMulti, 2),
        b'*' => (Lx::WildOne, 1),
        b':' if at(1) == Some(b'=') => (Lx::Separator, 2),
        b':' => (Lx::Colon, 1),
        b'_' if at(1) == Some(b'_') => {
            if b.starts_with(b"__ns") {
                (Lx::Ns, 4)
            } else if b.starts_with(b"__node") || b.starts_with(b"__name") {
                (Lx::Node, 6)
            } else {
                (Lx::None, 1)
            }
        }
        b'_' | b'a'..=b'z' | b'A'..=b'Z' => {
            let mut i = 1;
            if c != b'_' && at(1) == Some(b'_') {
                i = 2;
            }
            while at(i).is_some_and(|c| c.is_ascii_alphanumeric()) {
                i += 1;
                if at(i) == Some(b'_') {
                    i += 1;
                }
            }
            (Lx::Token, i)
        }
        _ => (Lx::None, 1),
    }
}

/// Lexes `s` up to its end (then `Eof`) or up to the first non-lexeme (`None`).
fn lex_all(s: &str) -> Vec<Lexeme> {
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut start = 0;
    loop {
        let (kind, len) = lex_one(&b[start..]);
        out.push(Lexeme { kind, start, len });
        if matches!(kind, Lx::Eof | Lx::None) {
            return out;
        }
        start += len;
    }
}

/// A recursive-descent reader over lexemes, like rcl's `lexer_lookahead2`.
struct Reader<'a> {
    text: &'a str,
    lexemes: Vec<Lexeme>,
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            text,
            lexemes: lex_all(text),
            pos: 0,
        }
    }

    fn peek_at(&self, k: usize) -> Lexeme {
        let last = self.lexemes.len().saturating_sub(1);
        self.lexemes
            .get(self.pos + k)
            .or_else(|| self.lexemes.get(last))
            .copied()
            .unwrap_or(Lexeme {
                kind: Lx::Eof,
                start: self.text.len(),
                len: 0,
            })
    }

    fn peek(&self) -> Lx {
        self.peek_at(0).kind
    }

    fn offset(&self) -> usize {
        self.peek_at(0).start
    }

    fn advance(&mut self) -> &'a str {
        let l = self.peek_at(0);
        if !matches!(l.kind, Lx::Eof | Lx::None) {
            self.pos += 1;
        }
        self.text.get(l.start..l.start + l.len).unwrap_or("")
    }

    fn accept(&mut self, kind: Lx) -> bool {
        if self.peek() == kind {
            self.advance();
            true
        } else {
            false
        }
    }

    /// Why the lexeme under the cursor is not `wanted`.
    fn unexpected(&self, wanted: &str) -> String {
        let l = self.peek_at(0);
        let rest = self.text.get(l.start..).unwrap_or("");
        let what = match l.kind {
            Lx::Eof => "the end of the rule".to_owned(),
            Lx::None => match rest.chars().next() {
                Some('{') => {
                    "'{' (substitutions are not allowed in remap or parameter rules)".to_owned()
                }
                Some('~') => "'~' not followed by '/'".to_owned(),
                Some('_') => {
                    "'__' (a name may not start with two underscores, nor have three in a row)"
                        .to_owned()
                }
                Some(c) if c.is_ascii_digit() => {
                    format!("'{c}' (a name token may not start with a digit)")
                }
                Some(c) => format!("'{c}' (not allowed in a ROS name)"),
                None => "the end of the rule".to_owned(),
            },
            Lx::WildOne | Lx::WildMulti => {
                "a wildcard ('*' and '**' are not implemented by rcl)".to_owned()
            }
            Lx::Backref => "a backreference (not implemented by rcl)".to_owned(),
            Lx::Token => {
                let prev_is_token = self.pos > 0 && self.lexemes[self.pos - 1].kind == Lx::Token;
                if prev_is_token {
                    "'__' inside a name (repeated underscores are not allowed)".to_owned()
                } else {
                    format!(
                        "'{}'",
                        self.text.get(l.start..l.start + l.len).unwrap_or("")
                    )
                }
            }
            _ => format!(
                "'{}'",
                self.text.get(l.start..l.start + l.len).unwrap_or("")
            ),
        };
        format!("expected {wanted} at byte {}, found {what}", l.start)
    }
}

/// Parses a remap rule like rcl's `_rcl_parse_remap_begin_remap_rule`:
/// `[node:](__node:=token | __ns:=/fq/ns | [rostopic://|rosservice://]name:=name)`
/// where a name is `[/|~/]token(/token)*`.
fn parse_remap_rule(flag: &str, arg: &str) -> Result<Remap, ArgsError> {
    let bad = |reason: String| ArgsError::BadRemap {
        flag: flag.to_owned(),
        argument: arg.to_owned(),
        reason,
    };
    if !arg.contains(":=") {
        return Err(bad("a remap rule has the form from:=to".into()));
    }
    let mut r = Reader::new(arg);
    let mut node = None;
    if r.peek() == Lx::Token && r.peek_at(1).kind == Lx::Colon {
        node = Some(r.advance().to_owned());
        r.advance();
    }
    let rule = match r.peek() {
        Lx::Node => {
            let from = r.advance().to_owned();
            if !r.accept(Lx::Separator) {
                return Err(bad(r.unexpected("':='")));
            }
            if r.peek() != Lx::Token {
                return Err(bad(format!(
                    "the new node name must be one token [A-Za-z_][A-Za-z0-9_]* without repeated underscores; {}",
                    r.unexpected("a node name")
                )));
            }
            let to = r.advance().to_owned();
            // rmw_validate_node_name then refuses a name past 255 bytes.
            validate_node_name(&to).map_err(bad)?;
            Remap {
                node,
                kind: RemapKind::NodeName,
                from,
                to,
            }
        }
        Lx::Ns => {
            let from = r.advance().to_owned();
            if !r.accept(Lx::Separator) {
                return Err(bad(r.unexpected("':='")));
            }
            let start = r.offset();
            if !r.accept(Lx::Slash) {
                return Err(bad(
                    "the namespace must be absolute (start with '/'), e.g. __ns:=/fy03".into(),
                ));
            }
            while r.accept(Lx::Token) && r.accept(Lx::Slash) {}
            if r.peek() != Lx::Eof {
                return Err(bad(format!(
                    "not a fully qualified namespace: {}",
                    r.unexpected("'/' or a name token")
                )));
            }
            let to = arg.get(start..).unwrap_or("").to_owned();
            // rcl's parser lets a trailing '/' through; rmw_validate_namespace
            // then refuses the node. Say so here, naming the argument.
            validate_namespace(&to).map_err(bad)?;
            Remap {
                node,
                kind: RemapKind::Namespace,
                from,
                to,
            }
        }
        _ => {
            let kind = if r.accept(Lx::UrlTopic) {
                RemapKind::Topic
            } else if r.accept(Lx::UrlService) {
                RemapKind::Service
            } else {
                RemapKind::TopicAndService
            };
            let from_start = r.offset();
            read_name(&mut r, Lx::Separator).map_err(|e| bad(format!("match side: {e}")))?;
            let from = arg.get(from_start..r.offset()).unwrap_or("").to_owned();
            if !r.accept(Lx::Separator) {
                return Err(bad(r.unexpected("':='")));
            }
            let to_start = r.offset();
            read_name(&mut r, Lx::Eof).map_err(|e| bad(format!("replacement side: {e}")))?;
            let to = arg.get(to_start..).unwrap_or("").to_owned();
            Remap {
                node,
                kind,
                from,
                to,
            }
        }
    };
    if r.peek() != Lx::Eof {
        return Err(bad(r.unexpected("the end of the rule")));
    }
    Ok(rule)
}

/// `[/|~/]token(/token)*` up to (not including) `until`.
fn read_name(r: &mut Reader<'_>, until: Lx) -> Result<(), String> {
    if !r.accept(Lx::TildeSlash) {
        r.accept(Lx::Slash);
    }
    loop {
        if !r.accept(Lx::Token) {
            return Err(r.unexpected("a name token"));
        }
        if r.peek() == until {
            return Ok(());
        }
        if !r.accept(Lx::Slash) {
            return Err(r.unexpected("'/' or ':='"));
        }
    }
}

/// Parses a parameter rule like rcl's `_rcl_parse_param_rule`:
/// `[node:]name:=yaml` where a name is dot-separated parts made of tokens and
/// slashes (`qos_overrides./parameter_events.publisher.depth`).
fn parse_param_rule(flag: &str, arg: &str) -> Result<ParamOverride, ArgsError> {
    let bad = |reason: String| ArgsError::BadParamRule {
        flag: flag.to_owned(),
        argument: arg.to_owned(),
        reason,
    };
    if !arg.contains(":=") {
        return Err(bad("a parameter rule has the form name:=value".into()));
    }
    let mut r = Reader::new(arg);
    let mut node = None;
    if r.peek() == Lx::Token && r.peek_at(1).kind == Lx::Colon {
        node = Some(r.advance().to_owned());
        r.advance();
    }
    let name_start = r.offset();
    loop {
        if !matches!(r.peek(), Lx::Token | Lx::Slash) {
            return Err(bad(r.unexpected("a parameter name")));
        }
        while matches!(r.peek(), Lx::Token | Lx::Slash) {
            r.advance();
        }
        if r.peek() == Lx::Separator {
            break;
        }
        if !r.accept(Lx::Dot) {
            return Err(bad(r.unexpected("'.' or ':='")));
        }
    }
    let rest = arg.get(name_start..).unwrap_or("");
    let (name, value) = params::parse_override(rest).map_err(|error| match error {
        ParamError::BadOverride { .. } => bad("a parameter rule has the form name:=value".into()),
        error => ArgsError::BadParamValue {
            flag: flag.to_owned(),
            argument: arg.to_owned(),
            error,
        },
    })?;
    Ok(ParamOverride { node, name, value })
}

// ---------------------------------------------------------------------------
// Name validation and expansion (rmw validate_*, rcl expand_topic_name.c).
// ---------------------------------------------------------------------------

/// `rmw_validate_node_name`: `[A-Za-z_][A-Za-z0-9_]*`, at most 255 bytes.
fn validate_node_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("a node name may not be empty".into());
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        return Err(format!(
            "'{c}' is not allowed; a node name is [A-Za-z_][A-Za-z0-9_]*"
        ));
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        return Err("a node name may not start with a digit".into());
    }
    if name.len() > 255 {
        return Err(format!(
            "a node name is at most 255 characters (it has {})",
            name.len()
        ));
    }
    Ok(())
}

/// `rmw_validate_namespace`: `/` or `/seg(/seg)*`, segments `[A-Za-z_][A-Za-z0-9_]*`.
fn validate_namespace(ns: &str) -> Result<(), String> {
    validate_namespace_within(ns, NAMESPACE_MAX_BYTES)
}

/// `rcl_validate_enclave_name`: a namespace's rules, but rcl ignores rmw's
/// verdict on its length and allows `RCL_ENCLAVE_NAME_MAX_LENGTH` (255).
fn validate_enclave(name: &str) -> Result<(), String> {
    validate_namespace_within(name, ENCLAVE_MAX_BYTES)
}

/// `RCL_ENCLAVE_NAME_MAX_LENGTH`.
const ENCLAVE_MAX_BYTES: usize = 255;

/// A namespace of at most `max_bytes`.
fn validate_namespace_within(ns: &str, max_bytes: usize) -> Result<(), String> {
    if !ns.starts_with('/') {
        return Err("a namespace must be absolute (start with '/')".into());
    }
    if ns == "/" {
        return Ok(());
    }
    if ns.ends_with('/') {
        return Err("a namespace may not end with '/'".into());
    }
    if ns.len() > max_bytes {
        return Err(format!(
            "a namespace is at most {max_bytes} characters (it has {})",
            ns.len()
        ));
    }
    validate_segments(ns)
}

/// `RMW_NAMESPACE_MAX_LENGTH`: [`TOPIC_MAX_BYTES`] less room for `/` and one
/// character of a name (rmw writes `255U - 8U - 2U`).
const NAMESPACE_MAX_BYTES: usize = TOPIC_MAX_BYTES - 2;

/// `RMW_TOPIC_MAX_NAME_LENGTH`: 255 less 8 kept for the middleware's prefixes
/// (`rt/`, `rq/`, `Request`...).
const TOPIC_MAX_BYTES: usize = 255 - 8;

/// The segment rules shared by namespaces and fully qualified topic names.
fn validate_segments(name: &str) -> Result<(), String> {
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '/'))
    {
        return Err(format!("'{c}' is not allowed in a ROS name"));
    }
    if name.contains("//") {
        return Err("'//' (an empty segment) is not allowed".into());
    }
    if name
        .split('/')
        .any(|s| s.starts_with(|c: char| c.is_ascii_digit()))
    {
        return Err("a name segment may not start with a digit".into());
    }
    Ok(())
}

/// `rmw_validate_full_topic_name`, for the name a topic ends up with.
fn validate_full_topic_name(name: &str) -> Result<(), String> {
    if !name.starts_with('/') {
        return Err("a fully qualified name must start with '/'".into());
    }
    if name.ends_with('/') {
        return Err("a topic name may not end with '/'".into());
    }
    if name.len() > TOPIC_MAX_BYTES {
        return Err(format!(
            "a topic name is at most {TOPIC_MAX_BYTES} characters (it has {})",
            name.len()
        ));
    }
    validate_segments(name)
}

/// `rcl_validate_topic_name`: a name as written in code or in a rule, which may
/// be relative, private (`~`, `~/x`) and hold `{substitutions}`.
fn validate_topic_name(name: &str) -> Result<(), String> {
    let b = name.as_bytes();
    let Some(&first) = b.first() else {
        return Err("a topic name may not be empty".into());
    };
    if first.is_ascii_digit() {
        return Err("a topic name may not start with a digit".into());
    }
    if name.ends_with('/') {
        return Err("a topic name may not end with '/'".into());
    }
    let mut open: Option<usize> = None;
    for (i, &c) in b.iter().enumerate() {
        match c {
            b'0'..=b'9' if open.is_some_and(|o| o + 1 == i) => {
                return Err("a substitution may not start with a digit".into());
            }
            b'a'..=b'z' | b'A'..=b'Z' | b'0'..=b'9' | b'_' => {}
            b'/' if open.is_some() => {
                return Err("'/' is not allowed inside a substitution".into());
            }
            b'/' => {}
            b'~' if i != 0 => return Err("'~' is only allowed as the first character".into()),
            b'~' => {}
            b'{' if open.is_some() => return Err("substitutions may not nest".into()),
            b'{' => open = Some(i),
            b'}' if open.is_none() => return Err("unmatched '}'".into()),
            b'}' => open = None,
            _ => {
                let c = name.get(i..).and_then(|s| s.chars().next()).unwrap_or('?');
                return Err(format!("'{c}' is not allowed in a topic name"));
            }
        }
    }
    if open.is_some() {
        return Err("unmatched '{'".into());
    }
    if b.windows(2).any(|w| w[0] == b'/' && w[1].is_ascii_digit()) {
        return Err("a name segment may not start with a digit".into());
    }
    if first == b'~' && b.len() > 1 && b[1] != b'/' {
        return Err("'~' must be followed by '/'".into());
    }
    Ok(())
}

/// `rcl_expand_topic_name`: `~` becomes the node's fully qualified name,
/// `{node}` its name, `{ns}`/`{namespace}` its namespace, and a relative result
/// is put in the namespace.
fn expand_topic_name(name: &str, node_name: &str, namespace: &str) -> Result<String, String> {
    validate_topic_name(name)?;
    let has_substitution = name.contains('{');
    if name.starts_with('/') && !has_substitution {
        return Ok(name.to_owned());
    }
    let mut out = match name.strip_prefix('~') {
        Some(rest) => format!("{}{rest}", fqn(namespace, node_name)),
        None => name.to_owned(),
    };
    while let (Some(open), Some(close)) = (out.find('{'), out.find('}')) {
        let Some(sub) = out.get(open..=close).map(str::to_owned) else {
            return Err("unmatched '{'".into());
        };
        let replacement = match sub.as_str() {
            "{node}" => node_name,
            "{ns}" | "{namespace}" => namespace,
            other => return Err(format!("unknown substitution {other}")),
        };
        out = out.replace(&sub, replacement);
    }
    if !out.starts_with('/') {
        out = if namespace == "/" {
            format!("/{out}")
        } else {
            format!("{namespace}/{out}")
        };
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// Environment.
// ---------------------------------------------------------------------------

/// Reads `ROS_DOMAIN_ID` (`rcl_get_default_domain_id`): unset or empty means 0;
/// otherwise an integer from 0 to [`MAX_DOMAIN_ID`] (232: above it the DDS UDP
/// ports `7400 + 250 * id + offset` pass 65535), read as rcl's `strtoul(.., 0)`
/// reads it, so that a C++ node given the same value joins the same domain:
/// decimal, octal after a leading `0` (`010` is 8, `08` is refused, as rcl
/// refuses it), hexadecimal after `0x`. rcl takes a number followed by other
/// text (`5abc` is 5); this refuses it. Surrounding whitespace is allowed.
pub fn domain_id_from_env(value: Option<&str>) -> Result<u16, ArgsError> {
    let Some(raw) = value else {
        return Ok(0);
    };
    if raw.is_empty() {
        return Ok(0);
    }
    let bad = |reason: String| ArgsError::DomainId {
        value: raw.to_owned(),
        reason,
    };
    let v = raw.trim();
    let (digits, radix) = match v.strip_prefix("0x").or_else(|| v.strip_prefix("0X")) {
        Some(hex) => (hex, 16),
        None if v.len() > 1 && v.starts_with('0') => (&v[1..], 8),
        None => (v, 10),
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_digit(radix)) {
        return Err(bad(
            "not a non-negative integer as rcl reads it (decimal, octal after a leading 0, \
             hexadecimal after 0x)"
                .into(),
        ));
    }
    match u32::from_str_radix(digits, radix) {
        Ok(n) if n <= u32::from(MAX_DOMAIN_ID) => {
            u16::try_from(n).map_err(|_| bad("out of range".into()))
        }
        _ => Err(bad(format!(
            "out of range 0..={MAX_DOMAIN_ID} (higher domains put DDS UDP ports above 65535)"
        ))),
    }
}

/// `ROS_AUTOMATIC_DISCOVERY_RANGE` (`rmw_automatic_discovery_range_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// `OFF`: no automatic discovery; only static peers.
    Off,
    /// `LOCALHOST`: discover participants on this host only.
    Localhost,
    /// `SUBNET`: multicast discovery on the subnet.
    Subnet,
    /// `SYSTEM_DEFAULT`: whatever the middleware does by default, which on
    /// Jazzy is the same as `SUBNET`. Also what an unset variable means.
    SystemDefault,
}

/// How DDS discovery is to be set up, from the environment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Discovery {
    /// The automatic discovery range.
    pub range: DiscoveryRange,
    /// Hosts or IP addresses to contact directly (`ROS_STATIC_PEERS`).
    pub static_peers: Vec<String>,
    /// What reading the environment had to say, as rcl warns it (logged by
    /// the node once it can log).
    pub warnings: Vec<String>,
}

/// rcl's warnings when `ROS_LOCALHOST_ONLY` is set (Jazzy `rcl_init`).
const LOCALHOST_ONLY_DEPRECATED: &str = "ROS_LOCALHOST_ONLY is deprecated but still honored if \
     it is enabled. Use ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS instead.";

/// As [`discovery_from_env`], with `ROS_LOCALHOST_ONLY` read as Jazzy's rcl
/// still reads it (deprecated, `rcl_get_localhost_only`): exactly `1`
/// (`strcmp`) forces the `LOCALHOST` range and drops the static peers,
/// whatever the other two variables say (they are not read); any other
/// non-empty value (`10`, `1 `) leaves them in charge. Either way rcl's
/// warnings are kept in [`Discovery::warnings`].
pub fn discovery_from_env_vars(
    range: Option<&str>,
    static_peers: Option<&str>,
    localhost_only: Option<&str>,
) -> Result<Discovery, ArgsError> {
    match localhost_only.filter(|v| !v.is_empty()) {
        None => discovery_from_env(range, static_peers),
        Some("1") => Ok(Discovery {
            range: DiscoveryRange::Localhost,
            static_peers: Vec::new(),
            warnings: vec![
                LOCALHOST_ONLY_DEPRECATED.to_owned(),
                "'localhost_only' is enabled, 'automatic_discovery_range' and 'static_peers' \
                 will be ignored."
                    .to_owned(),
            ],
        }),
        Some(_) => {
            let mut d = discovery_from_env(range, static_peers)?;
            let range_warnings = std::mem::take(&mut d.warnings);
            d.warnings = vec![
                LOCALHOST_ONLY_DEPRECATED.to_owned(),
                "'localhost_only' is disabled, 'automatic_discovery_range' and 'static_peers' \
                 will be used."
                    .to_owned(),
            ];
            d.warnings.extend(range_warnings);
            Ok(d)
        }
    }
}

/// Reads `ROS_AUTOMATIC_DISCOVERY_RANGE` and `ROS_STATIC_PEERS`
/// (`rcl_get_automatic_discovery_range`, `rcl_get_discovery_static_peers`).
///
/// The range is read as rcl reads it: exactly `OFF`, `LOCALHOST`, `SUBNET`
/// or `SYSTEM_DEFAULT` (case and whitespace count); unset or empty means
/// [`DiscoveryRange::SystemDefault`]; anything else (`subnet`, `LAN`) is
/// `LOCALHOST` with rcl's warning, so that a node of ours never discovers
/// wider than a C++ node beside it would (reading `subnet` as SUBNET did).
///
/// Static peers are `;`-separated; entries are trimmed and empty ones ignored.
/// An entry longer than [`MAX_STATIC_PEER_LEN`] is an error (rcl skips it with
/// a warning).
pub fn discovery_from_env(
    range: Option<&str>,
    static_peers: Option<&str>,
) -> Result<Discovery, ArgsError> {
    let mut warnings = Vec::new();
    let range = match range.unwrap_or("") {
        "" | "SYSTEM_DEFAULT" => DiscoveryRange::SystemDefault,
        "OFF" => DiscoveryRange::Off,
        "LOCALHOST" => DiscoveryRange::Localhost,
        "SUBNET" => DiscoveryRange::Subnet,
        v => {
            warnings.push(format!(
                "Invalid value '{v}' specified for 'ROS_AUTOMATIC_DISCOVERY_RANGE', assuming \
                 localhost only"
            ));
            DiscoveryRange::Localhost
        }
    };
    let mut peers = Vec::new();
    for peer in static_peers.unwrap_or("").split(';').map(str::trim) {
        if peer.is_empty() {
            continue;
        }
        if peer.len() > MAX_STATIC_PEER_LEN {
            return Err(ArgsError::StaticPeer {
                peer: peer.to_owned(),
                reason: format!("longer than {MAX_STATIC_PEER_LEN} bytes"),
            });
        }
        peers.push(peer.to_owned());
    }
    Ok(Discovery {
        range,
        static_peers: peers,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinds(s: &str) -> Vec<Lx> {
        lex_all(s).iter().map(|l| l.kind).collect()
    }

    #[test]
    fn lexer_follows_rcl_state_machine() {
        assert_eq!(kinds("a__b"), vec![Lx::Token, Lx::Token, Lx::Eof]);
        assert_eq!(kinds("_a"), vec![Lx::Token, Lx::Eof]);
        assert_eq!(kinds("__nsx"), vec![Lx::Ns, Lx::Token, Lx::Eof]);
        assert_eq!(kinds("__name:="), vec![Lx::Node, Lx::Separator, Lx::Eof]);
        assert_eq!(kinds("__x"), vec![Lx::None]);
        assert_eq!(
            kinds("rostopic:x"),
            vec![Lx::Token, Lx::Colon, Lx::Token, Lx::Eof]
        );
        assert_eq!(
            kinds("rostopic://a"),
            vec![Lx::UrlTopic, Lx::Token, Lx::Eof]
        );
        assert_eq!(kinds("~/a"), vec![Lx::TildeSlash, Lx::Token, Lx::Eof]);
        assert_eq!(kinds("1a"), vec![Lx::None]);
    }

    #[test]
    fn expansion_matches_rcl() {
        assert_eq!(expand_topic_name("~", "n", "/").unwrap(), "/n");
        assert_eq!(expand_topic_name("~/x", "n", "/a").unwrap(), "/a/n/x");
        assert_eq!(expand_topic_name("{ns}/x", "n", "/a").unwrap(), "/a/x");
        assert_eq!(expand_topic_name("{node}/x", "n", "/a").unwrap(), "/a/n/x");
        assert!(expand_topic_name("{foo}", "n", "/a").is_err());
        assert!(expand_topic_name("~x", "n", "/a").is_err());
    }
}
