//! Starting a node the way a ROS 2 user expects: arguments and parameter files
//! read before anything starts, the DDS context configured from the environment,
//! parameters visible to `ros2 param`, logs on stderr and `/rosout`, and a clean
//! stop on Ctrl-C or SIGTERM.

use crate::params::{ParamMap, ParamValue};
use crate::ros::aligned::{Aligned, Publisher};
use crate::ros::dds::{create_secured_context, ContextNotes, DdsError};
use crate::ros::log_file;
use crate::ros::security::{
    plan_security, security_from_env, SecurityError, SecurityPlan, BUILT_WITH_SECURITY,
};
use crate::ros_args::{
    discovery_from_env_vars, domain_id_from_env, env_text, parse_args, ArgsError, Discovery,
    LogLevel, NodeArgs,
};
use ros2_client::rosout::RosoutRaw;
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, QosProfile,
};
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use thiserror::Error;

/// Why a node could not start; printed before exiting with status 2.
#[derive(Debug, Error)]
pub enum StartError {
    /// The command line or environment is wrong.
    #[error(transparent)]
    Args(#[from] ArgsError),
    /// DDS refused.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// `ROS_SECURITY_STRATEGY=Enforce` and no usable enclave.
    #[error(transparent)]
    Security(#[from] SecurityError),
    /// A parameter failed validation.
    #[error("{0}")]
    Config(String),
    /// ros2-client refused to create a node, topic or endpoint.
    #[error("{what}: {message}")]
    Ros {
        /// What was being created.
        what: String,
        /// Why not.
        message: String,
    },
}

/// Everything read from the command line and the environment.
#[derive(Clone)]
pub struct NodeSetup {
    /// Parsed `--ros-args`.
    pub args: NodeArgs,
    /// `ROS_DOMAIN_ID`.
    pub domain_id: u16,
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` and `ROS_STATIC_PEERS`.
    pub discovery: Discovery,
    /// `ROS_SECURITY_*` and `--enclave`: the enclave the participant is secured
    /// with, if any.
    pub security: SecurityPlan,
    /// A DDS context (participant) to share with other nodes of this process,
    /// as ROS 2 composes nodes in one process; `None` creates one for the node.
    /// RTPS numbers at most 120 participants per domain and host, so many nodes
    /// on one machine must share.
    pub context: Option<Context>,
}

impl std::fmt::Debug for NodeSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NodeSetup")
            .field("args", &self.args)
            .field("domain_id", &self.domain_id)
            .field("discovery", &self.discovery)
            .field("security", &self.security)
            .field("shared_context", &self.context.is_some())
            .finish()
    }
}

impl NodeSetup {
    /// Reads `argv` (without the program name) and the process environment.
    pub fn from_env(argv: &[String], default_node_name: &str) -> Result<Self, StartError> {
        let args = parse_args(argv, default_node_name)?;
        let domain_id = domain_id_from_env(env_text("ROS_DOMAIN_ID")?.as_deref())?;
        let discovery = discovery_from_env_vars(
            env_text("ROS_AUTOMATIC_DISCOVERY_RANGE")?.as_deref(),
            env_text("ROS_STATIC_PEERS")?.as_deref(),
            env_text("ROS_LOCALHOST_ONLY")?.as_deref(),
        )?;
        let security_env = security_from_env(
            env_text("ROS_SECURITY_ENABLE")?.as_deref(),
            env_text("ROS_SECURITY_STRATEGY")?.as_deref(),
            env_text("ROS_SECURITY_KEYSTORE")?.as_deref(),
            env_text("ROS_SECURITY_ENCLAVE_OVERRIDE")?.as_deref(),
        );
        let security = plan_security(&security_env, args.enclave.as_deref(), BUILT_WITH_SECURITY)?;
        Ok(Self {
            args,
            domain_id,
            discovery,
            security,
            context: None,
        })
    }

    /// The DDS context this setup's node would create for itself: its domain,
    /// discovery range and security.
    pub fn create_context(&self) -> Result<(Context, ContextNotes), DdsError> {
        create_secured_context(self.domain_id, &self.discovery, &self.security)
    }
}

/// A running node: the ros2-client node plus what it was started with.
pub struct RosNode {
    /// The ros2-client node (create endpoints on it; spin its spinner).
    pub node: Node,
    /// Kept alive for the node's lifetime.
    _context: Context,
    args: NodeArgs,
    log_level: LogLevel,
    /// The name its `/rosout` lines carry, as rclcpp's: `fy03.follower_node`.
    logger_name: String,
    /// Secured participant: pad samples (see `crate::ros::aligned`).
    pad_samples: bool,
    /// Armed from [`RosNode::start`] until [`RosNode::spin`]: a node that
    /// cannot finish starting exits instead of hanging.
    start_deadline: Option<ExitDeadline>,
}

/// How long a node may take from [`RosNode::start`] to [`RosNode::spin`]
/// (creating its DDS node, endpoints and services) unless
/// `FORMATION_KEEPING_START_TIMEOUT_S` says otherwise. Published RustDDS
/// 0.15.1 deadlocked a participant while endpoints were created under a
/// discovery burst (its discovery thread blocked on a full notification
/// channel while holding the discovery database's read lock, and the event
/// loop that would drain the channel waited for that lock behind a writer);
/// the vendored copy this package builds has that fixed
/// (vendor/rustdds/PATCHED.md, docs/reliability.md). The deadline stays as a
/// guard against any other stall: a node whose threads never return would
/// neither run nor answer SIGTERM, so it exits, status 1, for its supervisor
/// (`ros2 launch`'s `respawn`) to start it again.
pub const START_TIMEOUT: Duration = Duration::from_secs(60);

/// [`START_TIMEOUT`], or `FORMATION_KEEPING_START_TIMEOUT_S` (seconds, > 0;
/// another value is reported and [`START_TIMEOUT`] used).
pub(crate) fn start_timeout() -> Duration {
    const VAR: &str = "FORMATION_KEEPING_START_TIMEOUT_S";
    match env_seconds(VAR) {
        None => START_TIMEOUT,
        Some(Ok(timeout)) => timeout,
        Some(Err(text)) => {
            eprintln!(
                "{VAR}={text:?} is not a number of seconds in (0, 1e6); using {} s",
                START_TIMEOUT.as_secs_f64()
            );
            START_TIMEOUT
        }
    }
}

/// An environment variable read as seconds in (0, 1e6): `None` when unset,
/// `Err` with its text when it is something else.
fn env_seconds(var: &str) -> Option<Result<Duration, String>> {
    let text = match std::env::var(var) {
        Ok(t) => t,
        Err(std::env::VarError::NotPresent) => return None,
        Err(std::env::VarError::NotUnicode(t)) => {
            return Some(Err(t.to_string_lossy().into_owned()))
        }
    };
    Some(match text.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 && s < 1e6 => Ok(Duration::from_secs_f64(s)),
        _ => Err(text),
    })
}

impl RosNode {
    /// Creates the context and the node, declaring `parameters` (the validated,
    /// defaulted values) so that `ros2 param list/get` shows them.
    pub fn start(setup: &NodeSetup, parameters: &ParamMap) -> Result<Self, StartError> {
        let timeout = start_timeout();
        let logger = setup.args.logger_name();
        let start_deadline = ExitDeadline::arm(timeout, move || {
            let message = format!(
                "did not finish starting within {} s (its DDS endpoints were still \
                 being created: RustDDS 0.15 can deadlock there under a discovery \
                 burst); exiting with status 1, to be started again",
                timeout.as_secs_f64()
            );
            let line = line_in_console_format(
                LogLevel::Fatal,
                &logger,
                &message,
                ros2_client::builtin_interfaces::Time::now().to_nanos(),
                std::panic::Location::caller(),
            );
            eprintln!("{line}");
            log_file::write_line_and_flush(&line);
            std::process::exit(1);
        });
        // Test hook, never set in use: stall the start this long
        // (tests/follower_node.rs proves the deadline above with it).
        if let Some(Ok(stall)) = env_seconds("FORMATION_KEEPING_TEST_STALL_START_S") {
            std::thread::sleep(stall);
        }
        // The log file first, as rcl opens it before any node: the context's
        // warnings below go into it too.
        let file = if setup.args.external_lib_logs {
            log_file::open_reporting_once(&log_file::file_name_for(
                setup.args.log_file_name.as_deref(),
                &setup.args.node_name,
            ))
        } else {
            Ok(())
        };
        let (context, ContextNotes { warnings, .. }) = match &setup.context {
            Some(shared) => (shared.clone(), ContextNotes::default()),
            None => setup.create_context()?,
        };
        // Every parameter is read once, at start, into the node's typed
        // configuration: a later `ros2 param set` would change the stored
        // value and nothing else, and report success. Refused instead, as
        // rclcpp refuses a read-only parameter. (ros2-client checks
        // `use_sim_time` itself and never asks this validator about it.)
        // The declared values go through the validator while the node is
        // made: it refuses only once the node exists.
        let fqn = setup.args.fqn();
        let made = Arc::new(AtomicBool::new(false));
        let refusing = Arc::clone(&made);
        let mut options = NodeOptions::new()
            .enable_rosout(setup.args.rosout_logs)
            .start_parameter_services(true)
            .parameter_validator(Box::new(move |name, _value| {
                if refusing.load(Ordering::Acquire) {
                    Err(read_only_reason(&fqn, name))
                } else {
                    Ok(())
                }
            }));
        for (name, value) in parameters {
            options = options.declare_parameter(name, to_ros(value));
        }
        let name = NodeName::new(&setup.args.namespace, &setup.args.node_name).map_err(|e| {
            StartError::Ros {
                what: format!("node name {}", setup.args.fqn()),
                message: format!("{e:?}"),
            }
        })?;
        let node = context
            .new_node(name, options)
            .map_err(|e| StartError::Ros {
                what: format!("node {}", setup.args.fqn()),
                message: format!("{e:?}"),
            })?;
        made.store(true, Ordering::Release);
        let me = Self {
            node,
            _context: context,
            args: setup.args.clone(),
            log_level: setup.args.effective_log_level(),
            logger_name: setup.args.logger_name(),
            pad_samples: matches!(setup.security, SecurityPlan::Enclave { .. }),
            start_deadline: Some(start_deadline),
        };
        if let Err(e) = &file {
            me.log(LogLevel::Warn, &format!("no log file: {e}"));
        }
        if let (true, Some(config)) = (setup.args.external_lib_logs, &setup.args.log_config_file) {
            me.log(
                LogLevel::Warn,
                &format!(
                    "--log-config-file {} ignored: these nodes' logging reads no configuration \
                     file (rcl's default spdlog library refuses one, and rclcpp then does not start)",
                    config.display()
                ),
            );
        }
        for w in warnings {
            me.log(LogLevel::Warn, &w);
        }
        Ok(me)
    }

    /// The node's fully qualified name.
    pub fn fqn(&self) -> String {
        self.args.fqn()
    }

    /// Logs to stderr and `/rosout`, if `level` is at or above the node's level.
    /// The `/rosout` line names the caller's file and line, as rclcpp's macros do.
    #[track_caller]
    pub fn log(&self, level: LogLevel, message: &str) {
        self.emit(
            &self.logger_name,
            self.log_level,
            level,
            message,
            std::panic::Location::caller(),
        );
    }

    /// A logger below the node's, as rclcpp's `get_logger().get_child(suffix)`:
    /// `fy03.follower_node.timing`. Its level is its own `--log-level
    /// NAME:=LEVEL`, else the nearest ancestor's (the node's), else the default.
    pub fn child_logger(&self, suffix: &str) -> ChildLogger {
        let name = format!("{}.{suffix}", self.logger_name);
        ChildLogger {
            level: self.args.logger_level(&name),
            name,
        }
    }

    /// Logs on a [`RosNode::child_logger`], if `level` is at or above its level.
    #[track_caller]
    pub fn log_to(&self, logger: &ChildLogger, level: LogLevel, message: &str) {
        self.emit(
            &logger.name,
            logger.level,
            level,
            message,
            std::panic::Location::caller(),
        );
    }

    fn emit(
        &self,
        logger: &str,
        threshold: LogLevel,
        level: LogLevel,
        message: &str,
        at: &std::panic::Location<'_>,
    ) {
        if rank(level) < rank(threshold) {
            return;
        }
        let now = ros2_client::builtin_interfaces::Time::now();
        let to_file = self.args.external_lib_logs && log_file::is_open();
        if self.args.stdout_logs || to_file {
            let line = line_in_console_format(level, logger, message, now.to_nanos(), at);
            if self.args.stdout_logs {
                eprintln!("{line}");
            }
            if to_file {
                log_file::write_line(&line, rank(level) >= rank(LogLevel::Error));
            }
        }
        let ros_level = match level {
            LogLevel::Debug => ros2_client::ros2::LogLevel::Debug,
            LogLevel::Info => ros2_client::ros2::LogLevel::Info,
            LogLevel::Warn => ros2_client::ros2::LogLevel::Warn,
            LogLevel::Error => ros2_client::ros2::LogLevel::Error,
            LogLevel::Fatal => ros2_client::ros2::LogLevel::Fatal,
        };
        self.node.rosout_raw(
            now,
            ros_level,
            logger,
            message,
            at.file(),
            "formation_keeping",
            at.line(),
        );
    }

    /// A topic by its name in the code (relative names are expanded against the
    /// node's namespace, then remapped as the command line says).
    pub fn topic(
        &mut self,
        name: &str,
        package: &str,
        type_name: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, StartError> {
        let resolved = self.args.resolve_topic(name)?;
        let (ns, base) = match resolved.rfind('/') {
            Some(0) => ("/", &resolved[1..]),
            Some(i) => (&resolved[..i], &resolved[i + 1..]),
            None => ("/", resolved.as_str()),
        };
        let ros_name = Name::new(ns, base).map_err(|e| StartError::Ros {
            what: format!("topic {resolved}"),
            message: format!("{e:?}"),
        })?;
        self.node
            .create_topic(&ros_name, MessageTypeName::new(package, type_name), qos)
            .map_err(|e| StartError::Ros {
                what: format!("topic {resolved}"),
                message: format!("{e:?}"),
            })
    }
}

impl RosNode {
    /// A subscription to one of our wire types on `name` (resolved and remapped).
    pub fn subscribe<T>(
        &mut self,
        name: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::Subscription<T>, StartError>
    where
        T: crate::wire::WireType + serde::de::DeserializeOwned + 'static,
    {
        let topic = self.topic(name, T::PACKAGE, T::NAME, qos)?;
        self.node
            .create_subscription::<T>(&topic, None)
            .map_err(|e| StartError::Ros {
                what: format!("subscription to {name}"),
                message: format!("{e:?}"),
            })
    }

    /// A publisher of one of our wire types on `name` (resolved and remapped).
    pub fn publisher<T>(&mut self, name: &str, qos: &QosProfile) -> Result<Publisher<T>, StartError>
    where
        T: crate::wire::WireType + serde::Serialize,
    {
        let topic = self.topic(name, T::PACKAGE, T::NAME, qos)?;
        let dds_name = ros2_client::dds::rustdds::TopicDescription::name(&topic);
        self.node
            .create_publisher::<Aligned<T>>(&topic, None)
            .map(|p| Publisher::new(p, self.pad_samples, dds_name))
            .map_err(|e| StartError::Ros {
                what: format!("publisher on {name}"),
                message: format!("{e:?}"),
            })
    }

    /// Starts the node's spinner (discovery, parameter services, rosout) on tokio.
    pub fn spin(&mut self) -> Result<(), StartError> {
        let spinner = self.node.spinner().map_err(|e| StartError::Ros {
            what: "spinner".into(),
            message: format!("{e:?}"),
        })?;
        tokio::spawn(spinner.spin());
        // Started: every endpoint and service exists.
        self.start_deadline = None;
        Ok(())
    }
}

/// The `main` of every node executable: reads the command line and environment,
/// runs `run` on a two-thread tokio runtime, and maps errors to exit codes
/// (2: bad arguments or parameters, refused before starting; 1: runtime).
pub fn node_main<F, Fut>(default_node_name: &str, run: F) -> std::process::ExitCode
where
    F: FnOnce(NodeSetup) -> Fut,
    Fut: std::future::Future<Output = Result<(), StartError>>,
{
    use std::process::ExitCode;
    if let Err(e) = crate::ros::dds_log::install_from_env() {
        eprintln!("{default_node_name}: {e}");
        return ExitCode::from(2);
    }
    let argv = match crate::ros_args::utf8_args(std::env::args_os().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{default_node_name}: {e}");
            return ExitCode::from(2);
        }
    };
    let setup = match NodeSetup::from_env(&argv, default_node_name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{default_node_name}: {e}");
            return ExitCode::from(2);
        }
    };
    // Ctrl-C and SIGTERM are handled from here on, as rclcpp::init installs
    // its handlers before any node exists: the node's start (seconds under a
    // discovery burst) no longer dies by the signal, with its queued log
    // lines, but stops within SHUTDOWN_GRACE with status 0.
    let _ = signal_watch();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{default_node_name}: cannot start the async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    let outcome = runtime.block_on(run(setup));
    match outcome {
        Ok(()) => {
            log_file::flush();
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{default_node_name}: {e}");
            log_file::write_line_and_flush(&format!("{default_node_name}: {e}"));
            ExitCode::from(2)
        }
    }
}

impl Drop for RosNode {
    /// The log file's queued lines are sent to the file as the node stops
    /// (not waited for: the process's other nodes may go on; the process
    /// waits, briefly, as it exits).
    fn drop(&mut self) {
        log_file::request_flush();
    }
}

/// A logger below a node's: see [`RosNode::child_logger`].
#[derive(Debug, Clone)]
pub struct ChildLogger {
    name: String,
    level: LogLevel,
}

/// rcutils' console format when `RCUTILS_CONSOLE_OUTPUT_FORMAT` is unset.
pub const DEFAULT_CONSOLE_FORMAT: &str = "[{severity}] [{time}] [{name}]: {message}";

/// The console format: `RCUTILS_CONSOLE_OUTPUT_FORMAT` (read once a process),
/// else rcutils' default. A value that is empty or not UTF-8 gives the
/// default, as rcutils does with an empty one.
fn console_format() -> &'static str {
    static FORMAT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    FORMAT.get_or_init(|| match std::env::var("RCUTILS_CONSOLE_OUTPUT_FORMAT") {
        Ok(f) if !f.is_empty() => expand_escapes(&f),
        _ => DEFAULT_CONSOLE_FORMAT.to_owned(),
    })
}

/// The escapes rcutils expands in `RCUTILS_CONSOLE_OUTPUT_FORMAT`: `\a`,
/// `\b`, `\n`, `\r`, `\t` and `\x1b` (escape, for colours); any other
/// backslash is kept as written.
pub fn expand_escapes(format: &str) -> String {
    let mut out = String::with_capacity(format.len());
    let mut rest = format;
    while let Some(at) = rest.find('\\') {
        out.push_str(&rest[..at]);
        let after = &rest[at + 1..];
        let (c, used) = match after.as_bytes().first() {
            Some(b'a') => ('\u{7}', 1),
            Some(b'b') => ('\u{8}', 1),
            Some(b'n') => ('\n', 1),
            Some(b'r') => ('\r', 1),
            Some(b't') => ('\t', 1),
            _ if after.starts_with("x1b") => ('\u{1b}', 3),
            _ => ('\\', 0),
        };
        out.push(c);
        rest = &after[used..];
    }
    out.push_str(rest);
    out
}

/// A node's line in the process's console format (stderr and the log file).
fn line_in_console_format(
    level: LogLevel,
    name: &str,
    message: &str,
    time_ns: i64,
    at: &std::panic::Location<'_>,
) -> String {
    console_line(
        console_format(),
        &ConsoleRecord {
            severity: level.as_str(),
            name,
            message,
            time_ns,
            file: at.file(),
            line: at.line(),
        },
    )
}

/// What one console line is made of.
#[derive(Debug, Clone, Copy)]
pub struct ConsoleRecord<'a> {
    /// `DEBUG` .. `FATAL`.
    pub severity: &'a str,
    /// The logger's name, `fy03.follower_node`.
    pub name: &'a str,
    /// The message.
    pub message: &'a str,
    /// When, nanoseconds since the Unix epoch.
    pub time_ns: i64,
    /// The calling source file.
    pub file: &'a str,
    /// The calling source line.
    pub line: u32,
}

/// A console line in rcutils' format language: `{severity}`, `{name}`,
/// `{message}`, `{time}` (seconds with nine decimals), `{time_as_nanoseconds}`,
/// `{date_time_with_ms}` (local time, `2024-06-11 09:29:19.304`),
/// `{file_name}`, `{line_number}` and `{function_name}` (the package: Rust
/// gives no function name) are replaced; any other text, an unknown `{token}`
/// included, is kept as written.
pub fn console_line(format: &str, r: &ConsoleRecord<'_>) -> String {
    let mut out = String::with_capacity(format.len() + r.message.len() + r.name.len() + 32);
    let mut rest = format;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let after = &rest[open..];
        let Some(close) = after.find('}') else {
            rest = after;
            break;
        };
        let token = &after[1..close];
        let replaced = match token {
            "severity" => {
                out.push_str(r.severity);
                true
            }
            "name" => {
                out.push_str(r.name);
                true
            }
            "message" => {
                out.push_str(r.message);
                true
            }
            "time" => {
                // rcutils: the sign, then whole seconds (at least ten
                // digits) and nanoseconds (nine) of the magnitude.
                let sign = if r.time_ns < 0 { "-" } else { "" };
                let ns = r.time_ns.unsigned_abs();
                let _ = write!(
                    out,
                    "{sign}{:010}.{:09}",
                    ns / 1_000_000_000,
                    ns % 1_000_000_000
                );
                true
            }
            "time_as_nanoseconds" => {
                let sign = if r.time_ns < 0 { "-" } else { "" };
                let _ = write!(out, "{sign}{:019}", r.time_ns.unsigned_abs());
                true
            }
            "date_time_with_ms" => match date_time_with_ms(r.time_ns) {
                Some(text) => {
                    out.push_str(&text);
                    true
                }
                None => false,
            },
            "file_name" => {
                out.push_str(r.file);
                true
            }
            "line_number" => {
                let _ = write!(out, "{}", r.line);
                true
            }
            "function_name" => {
                out.push_str("formation_keeping");
                true
            }
            _ => false,
        };
        if replaced {
            rest = &after[close + 1..];
        } else {
            out.push('{');
            rest = &after[1..];
        }
    }
    out.push_str(rest);
    out
}

/// Why a node refuses `ros2 param set <node> <name> ...`: its parameters are
/// read once, at start.
pub fn read_only_reason(node_fqn: &str, name: &str) -> String {
    format!(
        "parameter '{name}' is read-only: {node_fqn} reads its parameters once, at start; \
         restart it with -p {name}:=<value> or a --params-file"
    )
}

/// `time_ns` as rcutils' `{date_time_with_ms}` prints it: the local date and
/// time (`localtime_r`, so `TZ` applies) to the millisecond,
/// `%Y-%m-%d %H:%M:%S.mmm`. None where the C library cannot break it down.
pub fn date_time_with_ms(time_ns: i64) -> Option<String> {
    let seconds = time_ns.div_euclid(1_000_000_000);
    let ms = time_ns.rem_euclid(1_000_000_000) / 1_000_000;
    #[cfg(unix)]
    {
        let t = libc::time_t::try_from(seconds).ok()?;
        // SAFETY: an all-zero `tm` is a valid value of a plain C struct.
        let mut tm: libc::tm = unsafe { std::mem::zeroed() };
        // SAFETY: `localtime_r` reads the `time_t` and writes only the `tm`
        // it is given, both of which outlive the call; it is thread-safe,
        // but reads `TZ` from the environment (glibc on its first call), so
        // nothing may `set_var` while nodes log (no code of this crate
        // outside tests sets the environment).
        if unsafe { libc::localtime_r(&t, &mut tm) }.is_null() {
            return None;
        }
        Some(format!(
            "{:04}-{:02}-{:02} {:02}:{:02}:{:02}.{ms:03}",
            i64::from(tm.tm_year) + 1900,
            tm.tm_mon + 1,
            tm.tm_mday,
            tm.tm_hour,
            tm.tm_min,
            tm.tm_sec
        ))
    }
    #[cfg(not(unix))]
    {
        let _ = (seconds, ms);
        None
    }
}

fn rank(level: LogLevel) -> u8 {
    match level {
        LogLevel::Debug => 0,
        LogLevel::Info => 1,
        LogLevel::Warn => 2,
        LogLevel::Error => 3,
        LogLevel::Fatal => 4,
    }
}

/// A parameter in ros2-client's type.
pub fn to_ros(value: &ParamValue) -> ParameterValue {
    match value {
        ParamValue::Bool(v) => ParameterValue::Boolean(*v),
        ParamValue::Integer(v) => ParameterValue::Integer(*v),
        ParamValue::Double(v) => ParameterValue::Double(*v),
        ParamValue::String(v) => ParameterValue::String(v.clone()),
        ParamValue::BoolArray(v) => ParameterValue::BooleanArray(v.clone()),
        ParamValue::IntegerArray(v) => ParameterValue::IntegerArray(v.clone()),
        ParamValue::DoubleArray(v) => ParameterValue::DoubleArray(v.clone()),
        ParamValue::StringArray(v) => ParameterValue::StringArray(v.clone()),
    }
}

/// How long a node process may take to exit once asked to stop. Its loop ends
/// at once and logs its last lines; what can take longer is dropping the DDS
/// participant, which joins RustDDS's discovery and event-loop threads, and
/// those can wait on each other (seen rarely, with a process left running
/// minutes after SIGTERM). After this the process exits anyway, status 0 (or
/// what [`set_deadline_exit_status`] set), with a line on stderr: a flight computer's supervisor must be able to count on a
/// node that stops when told to, before `ros2 launch` escalates to SIGTERM
/// (5 s after SIGINT).
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(3);

/// A deadline for whatever follows it: unless the value is dropped first,
/// `on_expiry` runs on its own thread once `grace` has passed.
#[must_use = "dropping the deadline disarms it"]
pub struct ExitDeadline {
    _disarm: std::sync::mpsc::Sender<()>,
}

impl ExitDeadline {
    /// Arms the deadline.
    pub fn arm(grace: Duration, on_expiry: impl FnOnce() + Send + 'static) -> ExitDeadline {
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let spawned = std::thread::Builder::new()
            .name("exit-deadline".into())
            .spawn(move || {
                if let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(grace) {
                    on_expiry();
                }
            });
        if let Err(e) = spawned {
            eprintln!("cannot start a deadline thread: {e}");
        }
        ExitDeadline { _disarm: tx }
    }
}

/// The status the process exits with when [`SHUTDOWN_GRACE`] runs out: 0
/// for a node (it stopped because it was told to), what the command's own
/// outcome would have been for a tool such as `formation demo`.
static DEADLINE_EXIT_STATUS: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Sets the status the process exits with if, after a stop signal, it has not
/// exited by itself within [`SHUTDOWN_GRACE`]. A command whose exit status
/// carries a result (the demo: 0 only when the formation converged) keeps it
/// here, so that a stop cut short by the deadline does not report success.
/// Process-wide: a caller that runs nodes afterwards in the same process
/// sets it again.
pub fn set_deadline_exit_status(status: u8) {
    DEADLINE_EXIT_STATUS.store(status, std::sync::atomic::Ordering::SeqCst);
}

/// The status [`set_deadline_exit_status`] last set (0 unless set).
pub fn deadline_exit_status() -> u8 {
    DEADLINE_EXIT_STATUS.load(std::sync::atomic::Ordering::SeqCst)
}

/// The deadline [`shutdown_signal`] arms; never dropped.
static SHUTDOWN_DEADLINE: std::sync::OnceLock<ExitDeadline> = std::sync::OnceLock::new();

/// Resolves when the process is asked to stop: Ctrl-C (SIGINT) or SIGTERM.
/// From then on the process has [`SHUTDOWN_GRACE`] to exit by itself before
/// it is exited.
///
/// The signals are awaited on a thread and runtime of their own, not on the
/// nodes' runtime: a node stuck inside RustDDS (the start deadlock, see
/// [`START_TIMEOUT`]) blocks the tokio workers that would otherwise handle
/// the signal, and the process would then ignore SIGTERM.
pub async fn shutdown_signal() {
    let mut stopped = signal_watch();
    if stopped.wait_for(|v| *v).await.is_err() {
        // The signal thread could not start (reported); never stop on it.
        std::future::pending::<()>().await;
    }
}

/// Installs the handlers of SIGINT and SIGTERM now (they are otherwise
/// installed when [`shutdown_signal`] is first awaited): from here on a stop
/// signal arms the shutdown deadline instead of killing the process.
pub fn catch_stop_signals() {
    let _ = signal_watch();
}

/// Whether a stop signal has come since the handlers were installed (see
/// [`catch_stop_signals`]); installs nothing itself.
pub fn stop_requested() -> bool {
    SIGNAL_WATCH.get().is_some_and(|w| *w.borrow())
}

/// The receiver of the one signal thread (see [`signal_watch`]).
static SIGNAL_WATCH: std::sync::OnceLock<tokio::sync::watch::Receiver<bool>> =
    std::sync::OnceLock::new();

/// The receiver of the one signal thread, started on first use.
fn signal_watch() -> tokio::sync::watch::Receiver<bool> {
    SIGNAL_WATCH
        .get_or_init(|| {
            let (tx, rx) = tokio::sync::watch::channel(false);
            let (ready, installed) = std::sync::mpsc::sync_channel::<()>(1);
            let spawned = std::thread::Builder::new()
                .name("signals".into())
                .spawn(move || {
                    let runtime = match tokio::runtime::Builder::new_current_thread()
                        .enable_all()
                        .build()
                    {
                        Ok(r) => r,
                        Err(e) => {
                            eprintln!("cannot start the signal thread's runtime: {e}");
                            return;
                        }
                    };
                    runtime.block_on(wait_for_signal(ready));
                    SHUTDOWN_DEADLINE.get_or_init(|| {
                        ExitDeadline::arm(SHUTDOWN_GRACE, || {
                            eprintln!(
                                "shutdown did not finish within {} s of the stop signal \
                                 (DDS threads still joining, or a node stuck inside DDS); \
                                 exiting now",
                                SHUTDOWN_GRACE.as_secs_f64()
                            );
                            crate::ros::log_file::flush();
                            std::process::exit(i32::from(deadline_exit_status()));
                        })
                    });
                    let _ = tx.send(true);
                    // Keep the sender (and so the watch) alive.
                    loop {
                        std::thread::park();
                    }
                });
            match spawned {
                // The handlers are in place when this returns (or the thread
                // could not install them within a second).
                Ok(_) => {
                    let _ = installed.recv_timeout(Duration::from_secs(1));
                }
                Err(e) => eprintln!("cannot start the signal thread: {e}"),
            }
            rx
        })
        .clone()
}

/// Installs the handlers of SIGINT and SIGTERM, says so on `ready`, then
/// waits for either.
async fn wait_for_signal(ready: std::sync::mpsc::SyncSender<()>) {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        // `signal` installs its handler when called (`ctrl_c` only when
        // first polled).
        match (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
        ) {
            (Ok(mut interrupt), Ok(mut terminate)) => {
                let _ = ready.try_send(());
                tokio::select! {
                    _ = interrupt.recv() => {}
                    _ = terminate.recv() => {}
                }
            }
            _ => {
                let _ = ready.try_send(());
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ready.try_send(());
        let _ = tokio::signal::ctrl_c().await;
    }
}
