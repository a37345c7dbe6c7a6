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
//! A node does not wait on the disk: the file is made and written by a
//! thread of its own, fed through a bounded queue (only the process's first
//! node waits, at most [`OPEN_WAIT`], for the file to be made). A line that
//! finds the queue full (the disk stalled) is counted and dropped from the
//! file, and the count is written once the queue moves again; the line
//! still goes to stderr and `/rosout` unless those are disabled. What is
//! queued reaches the file at every error or fatal line, at least once a
//! second (spdlog: every 5 s), when a node stops (asked, not waited for) and
//! as the process exits (waited for at most [`FLUSH_WAIT`]).
//!
//! A file that cannot be made is reported (a warning, on stderr and
//! `/rosout`) and the node runs on without it: rclcpp would refuse to start,
//! but a flight computer's node should not stop flying over its log disk.

use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why no log file is written.
#[derive(Debug, Error)]
pub enum LogFileError {
    /// No directory can be named: no `ROS_LOG_DIR`, `ROS_HOME` or `HOME`.
    #[error("no log directory: ROS_LOG_DIR and ROS_HOME are unset or empty, and so is HOME (or one of them begins with ~ and HOME is unset)")]
    NoDirectory,
    /// An empty log file name (`file_name_for` never makes one).
    #[error("an empty log file name")]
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
/// names it. A `name` with a `/` (`flights/fy04`) puts the file in that
/// subdirectory of the log directory, made if need be, as spdlog makes it.
pub fn log_file_name(name: &str, pid: u32, unix_ms: u128) -> Result<String, LogFileError> {
    if name.is_empty() {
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

/// How long the first node of a process waits for the file to be made
/// before it goes on (its lines are queued for the file meanwhile).
pub const OPEN_WAIT: Duration = Duration::from_secs(1);

/// How long an exiting process waits for its lines to reach the file.
pub const FLUSH_WAIT: Duration = Duration::from_millis(200);

static JOBS: OnceLock<Option<SyncSender<Job>>> = OnceLock::new();
/// Set by the writer thread once the file is made, or could not be.
static OPENED: OnceLock<Result<PathBuf, String>> = OnceLock::new();
static DROPPED: AtomicU64 = AtomicU64::new(0);
static REPORTED: AtomicBool = AtomicBool::new(false);

/// Starts the process's log file the first time a node asks (later nodes
/// of the process share it, whatever their own `--log-file-name`, as rcl
/// initialises its logging once), waiting at most [`OPEN_WAIT`] for it:
/// its path, or why there is none yet or at all.
pub fn open(name: &str) -> Result<PathBuf, String> {
    let jobs = JOBS.get_or_init(|| start(name));
    if jobs.is_none() {
        return Err("the log file's thread could not be started".to_owned());
    }
    match OPENED.get() {
        Some(result) => result.clone(),
        None => Err(format!(
            "still being made after {} s (a slow log disk?); lines are queued for it",
            OPEN_WAIT.as_secs_f64()
        )),
    }
}

/// As [`open`], but an error only the first time it is asked in the
/// process, so that the nodes of one process warn once between them.
pub fn open_reporting_once(name: &str) -> Result<(), String> {
    match open(name) {
        Ok(_) => Ok(()),
        Err(e) if !REPORTED.swap(true, Ordering::Relaxed) => Err(e),
        Err(_) => Ok(()),
    }
}

fn start(name: &str) -> Option<SyncSender<Job>> {
    let (jobs, queue) = sync_channel::<Job>(QUEUE_LINES);
    let (told, opened) = sync_channel::<()>(1);
    let name = name.to_owned();
    let spawned = std::thread::Builder::new()
        .name("log-file".into())
        .spawn(move || {
            let made = create(&name);
            let out = match made {
                Ok((path, file)) => {
                    let _ = OPENED.set(Ok(path));
                    Some(BufWriter::new(file))
                }
                Err(e) => {
                    let _ = OPENED.set(Err(e.to_string()));
                    None
                }
            };
            let _ = told.try_send(());
            match out {
                Some(out) => write_jobs(queue, out),
                // Too late for the first node to say (it gave up waiting):
                // said here.
                None => {
                    if REPORTED.load(Ordering::Relaxed) {
                        if let Some(Err(e)) = OPENED.get() {
                            eprintln!("no log file: {e}");
                        }
                    }
                }
            }
        });
    if let Err(e) = spawned {
        let _ = OPENED.set(Err(format!(
            "the log file's thread could not be started: {e}"
        )));
        return None;
    }
    let _ = opened.recv_timeout(OPEN_WAIT);
    Some(jobs)
}

/// The writer thread: each line as it comes, flushed at error lines, when
/// asked, and whenever [`FLUSH_PERIOD`] has passed since the last flush
/// (lines coming steadily included). A write that fails is said once on
/// stderr.
fn write_jobs(queue: Receiver<Job>, mut out: BufWriter<File>) {
    let mut flushed_at = Instant::now();
    let mut failed = false;
    loop {
        let wait = FLUSH_PERIOD.saturating_sub(flushed_at.elapsed());
        let mut flush_now = wait.is_zero();
        match queue.recv_timeout(wait) {
            Ok(Job::Line(line, flush)) => {
                check(writeln!(out, "{line}"), &mut failed);
                flush_now |= flush;
            }
            Ok(Job::Flush(done)) => {
                check(out.flush(), &mut failed);
                flushed_at = Instant::now();
                let _ = done.try_send(());
                continue;
            }
            Err(RecvTimeoutError::Timeout) => flush_now = true,
            Err(RecvTimeoutError::Disconnected) => {
                check(out.flush(), &mut failed);
                return;
            }
        }
        if flush_now || flushed_at.elapsed() >= FLUSH_PERIOD {
            check(out.flush(), &mut failed);
            flushed_at = Instant::now();
        }
    }
}

/// Says a failed write on stderr, the first time.
fn check(r: std::io::Result<()>, failed: &mut bool) {
    if let Err(e) = r {
        if !*failed {
            *failed = true;
            eprintln!("log file: a write failed ({e}); lines may be missing from it");
        }
    }
}

fn create(name: &str) -> Result<(PathBuf, File), LogFileError> {
    let dir = log_directory(&|v| std::env::var_os(v))?;
    let unix_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    // `<directory>/<name>_<pid>_<ms>.log` as rcl writes it, by text: a name
    // that starts with `/` stays under the directory (where `join` would
    // replace it); one with `..` may leave it, as with rcl.
    let mut text = dir.into_os_string();
    text.push("/");
    text.push(log_file_name(name, std::process::id(), unix_ms)?);
    let path = PathBuf::from(text);
    let parent = path.parent().map(Path::to_path_buf).unwrap_or_default();
    std::fs::create_dir_all(&parent).map_err(|error| LogFileError::Create {
        path: parent.clone(),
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

/// Whether lines are taken for a log file (it is open or being made).
pub fn is_open() -> bool {
    matches!(JOBS.get(), Some(Some(_))) && !matches!(OPENED.get(), Some(Err(_)))
}

/// Queues, ahead of what comes next, how many lines found the queue full
/// since the last such note (kept for the next if it does not fit either):
/// whether nothing is left to note.
fn note_dropped(jobs: &SyncSender<Job>, count: &AtomicU64) -> bool {
    let dropped = count.swap(0, Ordering::Relaxed);
    if dropped > 0 {
        let note = format!(
            "[WARN] [log-file]: {dropped} line(s) missing here: the log file's queue was full (a slow disk?)"
        );
        if jobs.try_send(Job::Line(note, false)).is_err() {
            count.fetch_add(dropped, Ordering::Relaxed);
            return false;
        }
    }
    true
}

/// Held while the note of a gap and the line after it are queued: between
/// another thread's taking the count (to note it) and queuing its note, a
/// line of this one would find the count at 0 and go ahead of that note.
/// Neither waits on the queue, so it is held for two `try_send`s at most.
static QUEUING: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// [`QUEUING`], held (a thread that panicked holding it left nothing half
/// done).
fn queuing() -> std::sync::MutexGuard<'static, ()> {
    QUEUING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Queues `job` without waiting; a line that finds the queue full is
/// counted in `count` (the process's [`DROPPED`]), and so is one that comes
/// while the note of lines missing before it does not fit yet: a line never
/// reaches the file ahead of the note of the gap before it, whichever
/// threads log them.
fn queue(jobs: &SyncSender<Job>, job: Job, count: &AtomicU64) {
    let _queuing = queuing();
    if !note_dropped(jobs, count) {
        if let Job::Line(..) = job {
            count.fetch_add(1, Ordering::Relaxed);
        }
        return;
    }
    if let Err(TrySendError::Full(Job::Line(..))) = jobs.try_send(job) {
        count.fetch_add(1, Ordering::Relaxed);
    }
}

/// Queues one line for the file, if there is one; an error or fatal line
/// (`flush`) is flushed as soon as the writer takes it. Never waits.
pub fn write_line(line: &str, flush: bool) {
    if let Some(Some(jobs)) = JOBS.get() {
        queue(jobs, Job::Line(line.to_owned(), flush), &DROPPED);
    }
}

/// Asks for what is queued to reach the file, without waiting (a node
/// that stops: others of the process may go on).
pub fn request_flush() {
    if let Some(Some(jobs)) = JOBS.get() {
        let (done, _) = sync_channel(1);
        queue(jobs, Job::Flush(done), &DROPPED);
    }
}

/// Sends what is queued to the file, waiting at most [`FLUSH_WAIT`]
/// (also for room in a full queue): on the way out of the process.
pub fn flush() {
    if let Some(Some(jobs)) = JOBS.get() {
        flush_within(jobs, &DROPPED, FLUSH_WAIT);
    }
}

/// [`flush`] on `jobs`, the dropped lines counted in `count`, waiting at
/// most `wait`: whether the writer said it flushed in time.
fn flush_within(jobs: &SyncSender<Job>, count: &AtomicU64, wait: Duration) -> bool {
    let deadline = Instant::now() + wait;
    let (done, flushed) = sync_channel(1);
    let mut job = Job::Flush(done);
    loop {
        // Under the lock as in `queue`: another thread's line must not pass
        // the note taken here. Released before the sleep.
        let sent = {
            let _queuing = queuing();
            if note_dropped(jobs, count) {
                jobs.try_send(job)
            } else {
                Err(TrySendError::Full(job))
            }
        };
        match sent {
            Ok(()) => break,
            Err(TrySendError::Full(back)) if Instant::now() < deadline => {
                job = back;
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(_) => return false,
        }
    }
    flushed
        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        .is_ok()
}

/// As [`write_line`] then [`flush`]: a last line before the process exits.
pub fn write_line_and_flush(line: &str) {
    write_line(line, true);
    flush();
}

// `libc` (for the FIFO) is a dependency on Linux only.
#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;
    use std::io::Read;
    use std::os::unix::ffi::OsStrExt;

    /// A log disk that stalls: the file is a FIFO that nobody reads until
    /// the test says, so the writer thread blocks once the pipe and its
    /// buffer are full. Logging must not wait for it, every line that found
    /// the queue full must be counted, and once the disk moves the file must
    /// hold the lines that got in, whole and in order, then the count.
    #[test]
    fn a_stalled_disk_drops_and_counts_lines_and_never_blocks_the_logger() {
        const LINES: usize = 1000;
        const CAPACITY: usize = 16;
        let dir = std::env::temp_dir().join(format!("log_file_fifo_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("stalled.log");
        let c_path = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
        // Read and write: opening does not wait for a reader.
        let fifo = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .unwrap();
        let mut reader = std::fs::File::open(&path).unwrap();

        let (jobs, queued) = sync_channel::<Job>(CAPACITY);
        let writer = std::thread::spawn(move || write_jobs(queued, BufWriter::new(fifo)));
        let count = std::sync::Arc::new(AtomicU64::new(0));
        let (logged, logging_done) = sync_channel::<SyncSender<Job>>(1);
        let logger_count = count.clone();
        std::thread::spawn(move || {
            for i in 0..LINES {
                let line = format!("line {i:04} {}", "x".repeat(990));
                queue(&jobs, Job::Line(line, false), &logger_count);
            }
            let _ = logged.send(jobs);
        });
        // 1,000 lines of 1 kB against a 64 kB pipe, an 8 kB buffer and 16
        // queued lines: a logger that waited for the disk would still be
        // waiting.
        let jobs = logging_done
            .recv_timeout(Duration::from_secs(20))
            .expect("the logger went on while the disk was stalled");
        let dropped = count.load(Ordering::Relaxed);
        assert!(dropped > 0, "lines were dropped while the disk stalled");

        // The disk moves again.
        let read = std::thread::spawn(move || {
            let mut text = String::new();
            reader.read_to_string(&mut text).map(|_| text)
        });
        assert!(flush_within(&jobs, &count, Duration::from_secs(20)));
        assert_eq!(count.load(Ordering::Relaxed), 0, "the count was written");
        drop(jobs);
        writer.join().unwrap();
        let text = read.join().unwrap().unwrap();
        let _ = std::fs::remove_dir_all(&dir);

        // Lines whole and in order, each gap of them where a note says how
        // many are missing (the queue can also fill before the writer first
        // runs, and a note then comes early), and every line either kept or
        // counted.
        let (mut next, mut noted, mut last_noted) = (0u64, 0u64, 0u64);
        for line in text.lines() {
            if let Some(rest) = line.strip_prefix("[WARN] [log-file]: ") {
                let (n, why) = rest.split_once(' ').unwrap();
                assert_eq!(
                    why,
                    "line(s) missing here: the log file's queue was full (a slow disk?)"
                );
                last_noted = n.parse().unwrap();
                noted += last_noted;
                next += last_noted;
            } else {
                assert_eq!(line, format!("line {next:04} {}", "x".repeat(990)));
                next += 1;
            }
        }
        assert_eq!(next, LINES as u64, "every line kept or counted");
        assert_eq!(
            last_noted, dropped,
            "the last note counts what the stall dropped"
        );
        assert!(noted > 800, "only {noted} lines counted as dropped");
        assert!(
            text.ends_with("(a slow disk?)\n"),
            "the stall's note comes last"
        );
    }
}
