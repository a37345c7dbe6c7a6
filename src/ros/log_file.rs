//! The process's log file, as rcl's default logging library (rcl_logging_spdlog)
//! writes it: every line a node logs, in the console's format, to
//! `<directory>/<name>_<pid>_<milliseconds since the epoch>.log`, one file per
//! process however many nodes it runs (`uav_nodes`, `formation demo`).
//!
//! - The directory is `ROS_LOG_DIR`, else `ROS_HOME/log`, else `~/.ros/log`
//!   (a leading `~` is the home directory), made if missing, as rcl finds it.
//! - The name is `--log-file-name`, else (or when it is empty) the
//!   executable's name.
//! - `--disable-external-lib-logs` writes no file.
//!
//! A node never waits on the disk: the file is made and written by a thread
//! of its own, fed through a bounded queue. A line that finds the queue full
//! (the disk stalled) is counted and dropped, and the count is written once
//! the queue moves again; the line is on stderr and `/rosout` all the same.
//! What is queued reaches the file at every error or fatal line, at least
//! once a second (spdlog: every 5 s) and, waited for a bounded time, when a
//! node stops or the process exits.
//!
//! A file that cannot be made is reported (a warning, on stderr and
//! `/rosout`) and the node runs on without it: rclcpp would refuse to start,
//! but a flight computer's node should not stop flying over its log disk.

use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::OnceLock;
use std::time::Duration;
use thiserror::Error;

/// Why no log file is written.
#[derive(Debug, Error)]
pub enum LogFileError {
    /// No directory can be named: no `ROS_LOG_DIR`, `ROS_HOME` or `HOME`.
    #[error("no log directory: ROS_LOG_DIR and ROS_HOME are unset or empty, and so is HOME (or one of them begins with ~ and HOME is unset)")]
    NoDirectory,
    /// A log file name that holds a path separator or is `.` or `..`.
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
/// component in the first two is `HOME`. Empty values count as unset, as in
/// rcl.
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
/// names it. `name` must be a plain file name (rcl would also take
/// `flights/fy04` and make the subdirectory; here that is refused).
pub fn log_file_name(name: &str, pid: u32, unix_ms: u128) -> Result<String, LogFileError> {
    if name.is_empty() || name.contains('/') || name == "." || name == ".." {
        return Err(LogFileError::BadName(name.to_owned()));
    }
    Ok(format!("{name}_{pid}_{unix_ms}.log"))
}

/// What the writer thread is asked.
enum Job {
    /// A line; flushed at once when `true`.
    Line(String, bool),
    /// Flush, then say so.
    Flush(SyncSender<()>),
}

/// Lines queued for the file at most; past that they are dropped.
pub const QUEUE_LINES: usize = 4096;

/// How often queued lines reach the file at the latest.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

/// How long opening the file may take before the first node goes on
/// without knowing (its lines are queued meanwhile).
pub const OPEN_WAIT: Duration = Duration::from_secs(1);

/// How long a stopping node or an exiting process waits for the file.
pub const FLUSH_WAIT: Duration = Duration::from_millis(200);

/// How the file's opening went, as the first node saw it.
enum Opened {
    /// Open, at this path.
    Yes(PathBuf),
    /// Not yet after [`OPEN_WAIT`]: lines are queued for it.
    Pending,
    /// It cannot be made; the writer thread has ended.
    Failed(String),
}

struct Writer {
    jobs: SyncSender<Job>,
    opened: Opened,
}

static WRITER: OnceLock<Option<Writer>> = OnceLock::new();
static DROPPED: AtomicU64 = AtomicU64::new(0);

/// Starts the process's log file the first time a node asks (later nodes
/// of the process share it, whatever their own `--log-file-name`, as rcl
/// initialises its logging once): its path, or why there is none (also
/// when it is still being made after [`OPEN_WAIT`]).
pub fn open(name: &str) -> Result<PathBuf, String> {
    let writer = WRITER.get_or_init(|| start(name));
    match writer {
        Some(Writer {
            opened: Opened::Yes(path),
            ..
        }) => Ok(path.clone()),
        Some(Writer {
            opened: Opened::Pending,
            ..
        }) => Err(format!(
            "still being made after {} s (a slow log disk?); lines are queued for it",
            OPEN_WAIT.as_secs_f64()
        )),
        Some(Writer {
            opened: Opened::Failed(e),
            ..
        }) => Err(e.clone()),
        None => Err("the log file's thread could not be started".to_owned()),
    }
}

fn start(name: &str) -> Option<Writer> {
    let (jobs, queue) = sync_channel::<Job>(QUEUE_LINES);
    let (told, opened) = sync_channel::<Result<PathBuf, String>>(1);
    let name = name.to_owned();
    std::thread::Builder::new()
        .name("log-file".into())
        .spawn(move || match create(&name) {
            Ok((path, file)) => {
                let _ = told.send(Ok(path));
                write_jobs(queue, BufWriter::new(file));
            }
            Err(e) => {
                let _ = told.send(Err(e.to_string()));
            }
        })
        .ok()?;
    let opened = match opened.recv_timeout(OPEN_WAIT) {
        Ok(Ok(path)) => Opened::Yes(path),
        Ok(Err(e)) => Opened::Failed(e),
        Err(_) => Opened::Pending,
    };
    Some(Writer { jobs, opened })
}

fn write_jobs(queue: Receiver<Job>, mut out: BufWriter<File>) {
    loop {
        match queue.recv_timeout(FLUSH_PERIOD) {
            Ok(Job::Line(line, flush)) => {
                let _ = writeln!(out, "{line}");
                if flush {
                    let _ = out.flush();
                }
            }
            Ok(Job::Flush(done)) => {
                let _ = out.flush();
                let _ = done.try_send(());
            }
            Err(RecvTimeoutError::Timeout) => {
                let _ = out.flush();
            }
            Err(RecvTimeoutError::Disconnected) => {
                let _ = out.flush();
                return;
            }
        }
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

/// rcl's default log file name: `--log-file-name` unless empty, else the
/// executable's name (`fallback` if it has none).
pub fn file_name_for(asked: Option<&str>, fallback: &str) -> String {
    if let Some(name) = asked.filter(|n| !n.is_empty()) {
        return name.to_owned();
    }
    std::env::args_os()
        .next()
        .map(PathBuf::from)
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| fallback.to_owned())
}

/// Whether lines are taken for a log file (it is open or being opened).
pub fn is_open() -> bool {
    matches!(WRITER.get(), Some(Some(w)) if !matches!(w.opened, Opened::Failed(_)))
}

/// Queues one line for the file, if there is one; an error or fatal line
/// (`flush`) is flushed as soon as the writer takes it. Never waits: with
/// the queue full, the line is counted and dropped.
pub fn write_line(line: &str, flush: bool) {
    let Some(Some(w)) = WRITER.get() else {
        return;
    };
    let dropped = DROPPED.load(Ordering::Relaxed);
    if dropped > 0 {
        let note = format!(
            "[WARN] [log-file]: {dropped} line(s) not written here: the log file's queue was full (a slow disk?); they went to stderr and /rosout"
        );
        if w.jobs.try_send(Job::Line(note, false)).is_ok() {
            DROPPED.fetch_sub(dropped, Ordering::Relaxed);
        }
    }
    match w.jobs.try_send(Job::Line(line.to_owned(), flush)) {
        Ok(()) | Err(TrySendError::Disconnected(_)) => {}
        Err(TrySendError::Full(_)) => {
            DROPPED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Sends what is queued to the file, waiting at most [`FLUSH_WAIT`]: for a
/// stopping node and on the way to `process::exit`.
pub fn flush() {
    let Some(Some(w)) = WRITER.get() else {
        return;
    };
    let (done, flushed) = sync_channel(1);
    if w.jobs.try_send(Job::Flush(done)).is_ok() {
        let _ = flushed.recv_timeout(FLUSH_WAIT);
    }
}

/// As [`write_line`] then [`flush`]: a last line before `process::exit`.
pub fn write_line_and_flush(line: &str) {
    write_line(line, true);
    flush();
}
