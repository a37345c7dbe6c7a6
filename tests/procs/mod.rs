//! The node processes a test starts, each writing its stderr (where every node
//! also prints its log lines) to its own file, so that a failing test can show
//! what the nodes said; and a bounded stop: SIGTERM to all, up to
//! [`STOP_GRACE`] for each to exit, then SIGKILL for any that did not, which is
//! reported rather than waited for. A test never hangs on a node that ignores
//! SIGTERM.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long a node may take to exit after SIGTERM.
pub const STOP_GRACE: Duration = Duration::from_secs(20);

/// Runs `command` (stdout discarded, stderr captured) for a node that should
/// refuse to start; one that runs instead is killed after `limit`, so that
/// the test fails on its exit status rather than hanging.
pub fn output_refused_within(command: &mut Command, limit: Duration) -> std::process::Output {
    let mut child = command
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    child.wait_with_output().unwrap()
}

/// A UAV node's command line: `--ros-args -r __ns:=/fyNN -p uav_id:=N`, then
/// `-p` for each of `params`.
pub fn uav_args(uav: u16, params: &[&str]) -> Vec<String> {
    let mut args = vec![
        "--ros-args".to_string(),
        "-r".into(),
        format!("__ns:=/fy{uav:02}"),
        "-p".into(),
        format!("uav_id:={uav}"),
    ];
    for p in params {
        args.extend(["-p".to_string(), p.to_string()]);
    }
    args
}

/// One node process.
pub struct Proc {
    /// What the test calls it ("leader", "fy03 follower").
    pub name: String,
    /// The running process.
    pub child: Child,
    /// Its stderr.
    pub log: PathBuf,
    exe: String,
    args: Vec<String>,
    envs: Vec<(String, String)>,
}

impl Proc {
    /// The names of its threads (`/proc/<pid>/task/*/comm`). A test runs in a
    /// pid namespace of its own (tests/netns) while `/proc` is the host's, so
    /// the process is found by its parent (this test) and its pid in the
    /// namespace (the last of `NSpid`).
    pub fn thread_names(&self) -> Vec<String> {
        let me = std::fs::read_link("/proc/self")
            .map(|p| p.to_string_lossy().into_owned())
            .unwrap_or_default();
        let host_pid = std::fs::read_dir("/proc").ok().and_then(|entries| {
            entries.filter_map(|e| e.ok()).find_map(|e| {
                let status = std::fs::read_to_string(e.path().join("status")).ok()?;
                let field = |name: &str| {
                    status
                        .lines()
                        .find_map(|l| l.strip_prefix(name))
                        .map(|v| v.split_whitespace().map(str::to_string).collect::<Vec<_>>())
                };
                let parent = field("PPid:")?;
                let ns_pids = field("NSpid:")?;
                (parent.first() == Some(&me)
                    && ns_pids.last() == Some(&self.child.id().to_string()))
                .then(|| e.file_name())
            })
        });
        let Some(Ok(tasks)) =
            host_pid.map(|p| std::fs::read_dir(format!("/proc/{}/task", p.to_string_lossy())))
        else {
            return Vec::new();
        };
        tasks
            .filter_map(|t| t.ok())
            .filter_map(|t| std::fs::read_to_string(t.path().join("comm")).ok())
            .map(|c| c.trim().to_string())
            .collect()
    }
}

/// How a node ended when it was stopped.
#[derive(Debug)]
pub enum Ended {
    /// It exited by itself within the grace time.
    Exited(ExitStatus),
    /// It was still running after the grace time and got SIGKILL.
    Killed,
}

impl Ended {
    /// It exited by itself, with success.
    pub fn success(&self) -> bool {
        matches!(self, Ended::Exited(s) if s.success())
    }
}

/// The processes of one test, their logs in one directory.
pub struct Procs {
    dir: PathBuf,
    list: Vec<Proc>,
    started: u32,
}

impl Procs {
    /// An empty set whose logs go under the system's temporary directory.
    pub fn new(test: &str) -> Procs {
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!("formation_keeping-{test}-{stamp}"));
        std::fs::create_dir_all(&dir).unwrap();
        Procs {
            dir,
            list: Vec::new(),
            started: 0,
        }
    }

    /// Starts `exe` with `args` and `envs` (stdout discarded, stderr to its
    /// log); returns its index.
    pub fn spawn(
        &mut self,
        name: &str,
        exe: &str,
        args: &[String],
        envs: &[(&str, &str)],
    ) -> usize {
        let envs: Vec<(String, String)> = envs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        let (child, log) = self.start(name, exe, args, &envs);
        self.list.push(Proc {
            name: name.into(),
            child,
            log,
            exe: exe.into(),
            args: args.to_vec(),
            envs,
        });
        self.list.len() - 1
    }

    fn start(
        &mut self,
        name: &str,
        exe: &str,
        args: &[String],
        envs: &[(String, String)],
    ) -> (Child, PathBuf) {
        self.started += 1;
        let file: String = name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        let log = self.dir.join(format!("{:02}-{file}.log", self.started));
        let err = std::fs::File::create(&log).unwrap();
        let child = Command::new(exe)
            .args(args)
            // The tests read the nodes' lines in rcutils' default console
            // format, whatever the caller's shell exports.
            .env_remove("RCUTILS_CONSOLE_OUTPUT_FORMAT")
            // Their log files (as rcl's) beside their stderr, unless the
            // test names a directory (`envs` come after).
            .env("ROS_LOG_DIR", self.dir.join("ros_log"))
            .envs(envs.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {exe}: {e}"));
        (child, log)
    }

    /// Kills process `k` without warning (SIGKILL) and starts it again with the
    /// same command line, at once.
    pub fn kill_and_restart(&mut self, k: usize) {
        let _ = self.list[k].child.kill();
        let _ = self.list[k].child.wait();
        let (name, exe, args, envs) = {
            let p = &self.list[k];
            (
                p.name.clone(),
                p.exe.clone(),
                p.args.clone(),
                p.envs.clone(),
            )
        };
        let (child, log) = self.start(&name, &exe, &args, &envs);
        self.list[k].child = child;
        self.list[k].log = log;
    }

    /// Process `k`.
    pub fn get_mut(&mut self, k: usize) -> &mut Proc {
        &mut self.list[k]
    }

    /// The number of processes.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// SIGTERM to every process, then waits up to [`STOP_GRACE`] for each;
    /// SIGKILL for those still running. Returns how each ended, by name.
    pub fn stop(&mut self) -> Vec<(String, Ended)> {
        let all: Vec<usize> = (0..self.list.len()).collect();
        self.stop_some(&all, STOP_GRACE)
    }

    /// [`Procs::stop`] for process `k` alone, waiting up to `grace`.
    pub fn stop_one(&mut self, k: usize, grace: Duration) -> Ended {
        let mut ended = self.stop_some(&[k], grace);
        ended.remove(0).1
    }

    /// SIGTERM to the processes `which` that still run, then waits up to
    /// `grace` for each; SIGKILL for those still running.
    fn stop_some(&mut self, which: &[usize], grace: Duration) -> Vec<(String, Ended)> {
        for &k in which {
            let p = &mut self.list[k];
            if let Ok(None) = p.child.try_wait() {
                let _ = Command::new("kill")
                    .args(["-TERM", &p.child.id().to_string()])
                    .status();
            }
        }
        let deadline = Instant::now() + grace;
        let mut ended: Vec<Option<Ended>> = which.iter().map(|_| None).collect();
        while Instant::now() < deadline && ended.iter().any(Option::is_none) {
            for (&k, e) in which.iter().zip(ended.iter_mut()) {
                if e.is_none() {
                    if let Ok(Some(status)) = self.list[k].child.try_wait() {
                        *e = Some(Ended::Exited(status));
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        which
            .iter()
            .zip(ended)
            .map(|(&k, e)| {
                let p = &mut self.list[k];
                let e = e.unwrap_or_else(|| {
                    let _ = p.child.kill();
                    let _ = p.child.wait();
                    Ended::Killed
                });
                (p.name.clone(), e)
            })
            .collect()
    }

    /// [`Procs::stop`], asserting that every process exited by itself with
    /// success; on failure shows the logs.
    pub fn stop_cleanly(&mut self) {
        let ended = self.stop();
        let bad: Vec<&(String, Ended)> = ended.iter().filter(|(_, e)| !e.success()).collect();
        assert!(
            bad.is_empty(),
            "not stopped cleanly by SIGTERM: {bad:?}\n{}",
            self.logs()
        );
    }

    /// The processes whose log has a line containing `text`.
    pub fn logged(&self, text: &str) -> Vec<String> {
        self.list
            .iter()
            .filter(|p| {
                std::fs::read_to_string(&p.log)
                    .unwrap_or_default()
                    .lines()
                    .any(|l| l.contains(text))
            })
            .map(|p| p.name.clone())
            .collect()
    }

    /// The whole log of process `k`.
    pub fn log(&self, k: usize) -> String {
        std::fs::read_to_string(&self.list[k].log).unwrap_or_default()
    }

    /// Waits up to `timeout` until the log of each process `k` of `expected`
    /// has a line containing each of its texts (the lines a node logs once it
    /// has started); returns the names of those that did not.
    pub fn wait_started(&self, expected: &[(usize, Vec<&str>)], timeout: Duration) -> Vec<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let missing: Vec<String> = expected
                .iter()
                .filter(|(k, texts)| !missing_lines(&self.log(*k), texts).is_empty())
                .map(|(k, _)| self.list[*k].name.clone())
                .collect();
            if missing.is_empty() || Instant::now() >= deadline {
                return missing;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The last lines of every process's log, for a failure message.
    pub fn logs(&self) -> String {
        self.list
            .iter()
            .map(|p| log_tail(&format!("{} ({})", p.name, p.log.display()), &p.log, 12))
            .collect()
    }
}

/// The texts of `texts` that no line of `log` contains.
pub fn missing_lines<'a>(log: &str, texts: &[&'a str]) -> Vec<&'a str> {
    texts
        .iter()
        .copied()
        .filter(|t| !log.lines().any(|l| l.contains(t)))
        .collect()
}

/// The last `lines` lines of the log at `path` under a `--- title` line, for a
/// failure message.
pub fn log_tail(title: &str, path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    let mut out = format!("--- {title}\n");
    for l in &all[all.len().saturating_sub(lines)..] {
        out.push_str(l);
        out.push('\n');
    }
    out
}

impl Drop for Procs {
    /// Nothing outlives the test, even when it fails; the logs are kept when
    /// it fails.
    fn drop(&mut self) {
        for p in &mut self.list {
            if let Ok(None) = p.child.try_wait() {
                let _ = p.child.kill();
                let _ = p.child.wait();
            }
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}
