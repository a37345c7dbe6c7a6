//! RustDDS's and ros2-client's own diagnostics on stderr.
//!
//! Both libraries report through the `log` crate, and without a logger every
//! one of their warnings and errors (a failed handshake, a refused sample, a
//! full channel) is dropped unseen. `FORMATION_KEEPING_DDS_LOG` makes a node
//! print them: `error`, `warn`, `info`, `debug` or `trace` (that level and
//! above), `off` or unset for none. Lines look like
//! `[WARN rustdds::discovery::secure_discovery secure_discovery.rs:1607] ...`.
//! The nodes' own log lines still go to stderr and `/rosout` as before.

use thiserror::Error;

/// The environment variable read by [`install_from_env`].
pub const DDS_LOG_ENV: &str = "FORMATION_KEEPING_DDS_LOG";

/// A value of [`DDS_LOG_ENV`] that names no level.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{DDS_LOG_ENV}={value:?} is not a log level: allowed off, error, warn, info, debug, trace")]
pub struct DdsLogLevelError {
    /// The value given.
    pub value: String,
}

/// The level filter a value of [`DDS_LOG_ENV`] asks for (`None`: unset).
pub fn parse_level(value: Option<&str>) -> Result<log::LevelFilter, DdsLogLevelError> {
    let Some(v) = value else {
        return Ok(log::LevelFilter::Off);
    };
    match v.trim().to_ascii_lowercase().as_str() {
        "" | "off" => Ok(log::LevelFilter::Off),
        "error" => Ok(log::LevelFilter::Error),
        "warn" => Ok(log::LevelFilter::Warn),
        "info" => Ok(log::LevelFilter::Info),
        "debug" => Ok(log::LevelFilter::Debug),
        "trace" => Ok(log::LevelFilter::Trace),
        _ => Err(DdsLogLevelError {
            value: v.to_owned(),
        }),
    }
}

/// Whether a record of `target` comes from the DDS stack.
fn from_dds(target: &str) -> bool {
    ["rustdds", "ros2_client"].iter().any(|c| {
        target
            .strip_prefix(c)
            .is_some_and(|rest| rest.is_empty() || rest.starts_with("::"))
    })
}

/// One record as a line.
pub fn format_record(record: &log::Record<'_>) -> String {
    let file = record
        .file()
        .map(|f| f.rsplit('/').next().unwrap_or(f))
        .unwrap_or("?");
    format!(
        "[{} {} {}:{}] {}",
        record.level(),
        record.target(),
        file,
        record.line().unwrap_or(0),
        record.args()
    )
}

struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::max_level() && from_dds(m.target())
    }
    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            eprintln!("{}", format_record(record));
        }
    }
    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

/// Installs the stderr logger at the level [`DDS_LOG_ENV`] asks for; nothing
/// when it is unset or `off`. A second call, or a logger already set by the
/// embedding program, leaves the first in place.
pub fn install_from_env() -> Result<(), DdsLogLevelError> {
    // Not UTF-8: no level's name, so refused as any other value is.
    let value = std::env::var_os(DDS_LOG_ENV).map(|v| v.to_string_lossy().into_owned());
    let level = parse_level(value.as_deref())?;
    if level != log::LevelFilter::Off && log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(level);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_level_parses_and_anything_else_is_refused_by_name() {
        assert_eq!(parse_level(None), Ok(log::LevelFilter::Off));
        assert_eq!(parse_level(Some("off")), Ok(log::LevelFilter::Off));
        assert_eq!(parse_level(Some(" Warn ")), Ok(log::LevelFilter::Warn));
        assert_eq!(parse_level(Some("DEBUG")), Ok(log::LevelFilter::Debug));
        assert_eq!(parse_level(Some("trace")), Ok(log::LevelFilter::Trace));
        assert_eq!(parse_level(Some("error")), Ok(log::LevelFilter::Error));
        assert_eq!(parse_level(Some("info")), Ok(log::LevelFilter::Info));
        let e = parse_level(Some("1")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "FORMATION_KEEPING_DDS_LOG=\"1\" is not a log level: allowed off, error, warn, info, debug, trace"
        );
    }

    #[test]
    fn only_the_dds_stack_is_printed() {
        assert!(from_dds("rustdds"));
        assert!(from_dds("rustdds::discovery::secure_discovery"));
        assert!(from_dds("ros2_client::node"));
        assert!(!from_dds("rustdds_other"));
        assert!(!from_dds("mio::poll"));
    }

    #[test]
    fn a_record_names_its_level_module_and_line() {
        let args = format_args!("handshake with {} failed", 7);
        let record = log::Record::builder()
            .args(args)
            .level(log::Level::Warn)
            .target("rustdds::discovery::secure_discovery")
            .file(Some("/x/rustdds-0.15.1/src/discovery/secure_discovery.rs"))
            .line(Some(1607))
            .build();
        assert_eq!(
            format_record(&record),
            "[WARN rustdds::discovery::secure_discovery secure_discovery.rs:1607] handshake with 7 failed"
        );
    }
}
