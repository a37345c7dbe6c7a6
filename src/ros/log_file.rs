//! The process's log file, as rcl's default logging library (rcl_logging_spdlog)
//! writes it: every line a node logs, in the console's format, to
//! `<directory>/<name>_<pid>_<milliseconds since the epoch>.log`, one file per
//! process however many nodes it runs (`uav_nodes`, `formation demo`).
//!
//! - The directory is `ROS_LOG_DIR`, else `ROS_HOME/log`, else `~/.ros/log`
//!   (a leading `~` is the home directory), made if missing, as rcl finds it.
//! - The name is `--log-file-name`, else the executable's name.
//! - `--disable-external-lib-logs` writes no file.
//! - Lines are buffered: the buffer goes to the file at every error or fatal
//!   line, at least once a second, and when the last node of the process
//!   stops, as spdlog flushes for rcl.
//!
//! A file that cannot be made or written is reported (a warning, on stderr
//! and `/rosout`) and the node runs on without it: rclcpp would refuse to
//! start, but a flight computer's node should not stop flying over a full
//! or read-only log disk.

use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use std::time::Duration;
use thiserror::Error;

/// Why no log file is written.
#[derive(Debug, Error)]
pub enum LogFileError {
    /// No directory can be named: no `ROS_LOG_DIR`, `ROS_HOME` or `HOME`.
    #[error("no log directory: ROS_LOG_DIR, ROS_HOME and HOME are all unset or empty")]
    NoDirectory,
    /// A log file name that is empty or holds a path separator.
    #[error("--log-file-name {0:?} is not a file name")]
    BadName(String),
    /// The directory or the file could not be made.
    #[error("cannot create the log file {}: {error}", path.display())]
    Create {
        /// What could not be made.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
}

/// Where rcl puts its log files, from the environment as `var` reads it:
/// `ROS_LOG_DIR`, else `ROS_HOME/log`, else `HOME/.ros/log`; a leading `~`
/// in the first two is `HOME`. Empty values count as unset, as in rcl.
pub fn log_directory(var: &dyn Fn(&str) -> Option<OsString>) -> Result<PathBuf, LogFileError> {
    let set = |name: &str| var(name).filter(|v| !v.is_empty());
    let home = set("HOME").map(PathBuf::from);
    let expand = |v: OsString| -> Result<PathBuf, LogFileError> {
        let p = PathBuf::from(v);
        match p.strip_prefix("~") {
            Ok(rest) => home
                .as_ref()
                .map(|h| h.join(rest))
                .ok_or(LogFileError::NoDirectory),
            Err(_) => Ok(p),
        }
    };
    if let Some(dir) = set("ROS_LOG_DIR") {
        return expand(dir);
    }
    if let Some(ros_home) = set("ROS_HOME") {
        return Ok(expand(ros_home)?.join("log"));
    }
    home.map(|h| h.join(".ros").join("log"))
        .ok_or(LogFileError::NoDirectory)
}

/// The file's name: `<name>_<pid>_<milliseconds>.log`, as rcl_logging_spdlog
/// names it.
pub fn log_file_name(name: &str, pid: u32, unix_ms: u128) -> Result<String, LogFileError> {
    if name.is_empty() || name.contains('/') || name == "." || name == ".." {
        return Err(LogFileError::BadName(name.to_owned()));
    }
    Ok(format!("{name}_{pid}_{unix_ms}.log"))
}

/// The process's log file, once opened.
struct Open {
    path: PathBuf,
    out: Mutex<BufWriter<File>>,
}

static FILE: OnceLock<Result<Open, String>> = OnceLock::new();

/// Opens the process's log file the first time a node asks (later nodes of
/// the process share it, whatever their own `--log-file-name`, as rcl
/// initialises its logging once): its path, or why there is none.
pub fn open(name: &str) -> Result<&'static Path, String> {
    let opened = FILE.get_or_init(|| {
        create(name)
            .map(|(path, file)| {
                start_flusher();
                Open {
                    path,
                    out: Mutex::new(BufWriter::new(file)),
                }
            })
            .map_err(|e| e.to_string())
    });
    match opened {
        Ok(open) => Ok(open.path.as_path()),
        Err(e) => Err(e.clone()),
    }
}

fn create(name: &str) -> Result<(PathBuf, File), LogFileError> {
    let dir = log_directory(&|v| std::env::var_os(v))?;
    let unix_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    let path = dir.join(log_file_name(name, std::process::id(), unix_ms)?);
    std::fs::create_dir_all(&dir).map_err(|error| LogFileError::Create {
        path: dir.clone(),
        error,
    })?;
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|error| LogFileError::Create {
            path: path.clone(),
            error,
        })?;
    Ok((path, file))
}

/// The executable's name, rcl's default log file name.
pub fn executable_name(fallback: &str) -> String {
    std::env::args_os()
        .next()
        .map(PathBuf::from)
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| fallback.to_owned())
}

/// Whether the process's log file is open.
pub fn is_open() -> bool {
    matches!(FILE.get(), Some(Ok(_)))
}

/// Appends one line, if the file is open; an error or fatal line is flushed
/// at once. A failed write is dropped (it is on stderr and `/rosout` too).
pub fn write_line(line: &str, flush: bool) {
    let Some(Ok(open)) = FILE.get() else {
        return;
    };
    if let Ok(mut out) = open.out.lock() {
        let _ = writeln!(out, "{line}");
        if flush {
            let _ = out.flush();
        }
    }
}

/// Sends what is buffered to the file.
pub fn flush() {
    if let Some(Ok(open)) = FILE.get() {
        if let Ok(mut out) = open.out.lock() {
            let _ = out.flush();
        }
    }
}

/// As [`write_line`] then [`flush`], on a path to `process::exit`: if
/// another thread holds the file (a write stuck on a hung disk), the line
/// is dropped rather than the exit held up.
pub fn write_line_before_exit(line: &str) {
    if let Some(Ok(open)) = FILE.get() {
        if let Ok(mut out) = open.out.try_lock() {
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        }
    }
}

/// As [`flush`], on a path to `process::exit`: never waits for the file.
pub fn flush_before_exit() {
    if let Some(Ok(open)) = FILE.get() {
        if let Ok(mut out) = open.out.try_lock() {
            let _ = out.flush();
        }
    }
}

/// How often buffered lines reach the file at the latest.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

fn start_flusher() {
    // Without the thread the lines still reach the file at every error line
    // and when the node stops.
    let _ = std::thread::Builder::new()
        .name("log-file-flush".into())
        .spawn(|| loop {
            std::thread::sleep(FLUSH_PERIOD);
            flush();
        });
}
