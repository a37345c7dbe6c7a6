//! `formation`: offline planning, checks and (later) echoing for formation_keeping.
//!
//! A thin shell over `formation_keeping::cli`: parse flags, open files, call, report.

use clap::{Parser, Subcommand};
use formation_keeping::cli::{
    plan_config, run_compare, run_demo, run_fix, run_plan_with, run_seeds, run_trajectory,
    run_types, CliError, DemoOptions, PlanExtras, PlanOverrides,
};
use std::io::{self, BufWriter, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "formation",
    version,
    about = "Formation keeping with passive (bearing-only) positioning: offline tools"
)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Passive position fixes: JSON Lines requests on stdin, one JSON response per line on stdout.
    ///
    /// Request: {"transmitters":[{"id":0,"x":0.0,"y":0.0,"sigma_m":0.0},...],
    /// "bearings":[{"id":0,"rad":1.2},...] (id null: number not told) or
    /// "angles":[{"a":0,"b":1,"rad":0.7},...] (a string names an unknown transmitter),
    /// "sigma_rad":0.0017, "prior":{"x":76.6,"y":64.3}, optional "receiver_id", "max_iterations"}.
    /// Response: {"status":"ok","x","y","heading","covariance","rms_residual","gdop","iterations","ids"}
    /// or {"status":"degenerate"|"insufficient"|"invalid_input"|"not_converged"|"ambiguous","error":...}.
    Fix,
    /// Minimum-jerk quintic through waypoints: one JSON request on stdin, the plan on stdout.
    ///
    /// Request: {"times":[...],"waypoints":[[x,y],...],"start_velocity":[vx,vy],
    /// "end_velocity":[vx,vy],"rate_hz":50} (2 or 3 dimensions; velocities default to zero).
    Trajectory,
    /// The whole system over DDS on loopback: leader, a follower and a trajectory
    /// node per UAV, and the fake formation, on the built-in CUMCM data set.
    /// Exits 0 when the formation converged.
    Demo {
        /// ROS 2 parameter YAML file describing the formation (see config/); its
        /// `/**` and `/formation_plan` sections apply.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Rounds each cluster flies at most (a round held back while the
        /// cluster still flies is not one of them); the formation is judged
        /// before each and after the last, so N + 1 round lines (0: the
        /// initial formation only) [default: the configuration's
        /// `simulation.rounds`, 10].
        #[arg(long, value_name = "N")]
        rounds: Option<u32>,
        /// Seconds between rounds [default: the configuration's
        /// `round_period_s`, else 1.5].
        #[arg(long, value_name = "S")]
        round_period_s: Option<f64>,
        /// Bearing noise, 1-sigma, degrees [default: the configuration's
        /// `simulation.bearing_noise_deg`, 0].
        #[arg(long = "noise-deg", value_name = "S")]
        noise_deg: Option<f64>,
        /// Seed of every random draw [default: the configuration's
        /// `simulation.seed`, 0].
        #[arg(long, value_name = "K")]
        seed: Option<u64>,
        /// Converged when every UAV is within this of its slot, metres.
        #[arg(long, value_name = "M", default_value_t = 1e-6)]
        tolerance_m: f64,
        /// Run on this machine's loopback (127.0.0.1 only) instead of inside a
        /// private network namespace; `ros2 topic echo` on this machine then sees it.
        #[arg(long)]
        no_netns: bool,
        /// Draw the run into this SVG file: the formation plane (slots, initial
        /// and final positions, trajectories), the error per round on a log
        /// scale and the transmitters per round.
        #[arg(long, value_name = "FILE")]
        svg: Option<PathBuf>,
        /// No line a round (they show the progress: errors and elapsed time).
        #[arg(long)]
        quiet: bool,
    },
    /// Every topic we publish, its ROS type and the type's REP-2011 hash
    /// (RIHS01, as Jazzy's RMWs advertise it in USER_DATA).
    Types {
        /// One JSON object per topic: topic, type, hash, user_data, by.
        #[arg(long)]
        json: bool,
    },
    /// List the DDS topics discovered, with their ROS types (like `ros2 topic list -t`).
    Topics {
        /// Seconds to listen for discovery.
        #[arg(long, value_name = "S", default_value_t = 2.0)]
        wait_s: f64,
    },
    /// Print a topic's messages as YAML (like `ros2 topic echo`); our topics'
    /// types and QoS are known from their names.
    Echo {
        /// Topic, e.g. /formation/fixes or /fy03/setpoint.
        topic: String,
        /// ROS type (pkg/msg/Name) when the name does not tell.
        #[arg(long = "type", value_name = "TYPE")]
        type_name: Option<String>,
        /// Stop after this many messages (0: no limit).
        #[arg(long, value_name = "N", default_value_t = 0)]
        count: usize,
        /// Stop after this many seconds without a message.
        #[arg(long, value_name = "S", default_value_t = 10.0)]
        timeout_s: f64,
    },
    /// Round-by-round simulation of the formation (default data: CUMCM 1(3), Table A1).
    Plan {
        /// ROS 2 parameter YAML file describing the formation (see config/).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Number of rounds.
        #[arg(long, value_name = "N")]
        rounds: Option<usize>,
        /// Bearing noise, 1-sigma, degrees.
        #[arg(long = "noise-deg", value_name = "S")]
        noise_deg: Option<f64>,
        /// Seed of every random draw.
        #[arg(long, value_name = "K")]
        seed: Option<u64>,
        /// Probability that a receiver's bearings of a round are lost (lossy
        /// link), at most 0.9.
        #[arg(long = "drop", value_name = "P")]
        drop_probability: Option<f64>,
        /// Scheme: cooperative (pooled estimation, the default) or paper.
        #[arg(long, value_name = "NAME")]
        scheme: Option<String>,
        /// Built-in formation instead of --config: cumcm (Table A1), cone (the CUMCM
        /// cone with 10 % deviations) or random (Gaussian deviations, 5 m and 2 deg).
        #[arg(long, value_name = "NAME")]
        formation: Option<String>,
        /// Number of clusters flown at once (each a copy of the formation).
        #[arg(long, value_name = "N")]
        clusters: Option<usize>,
        /// Run the cooperative and the paper scheme on the same inputs, side by side.
        #[arg(long, conflicts_with_all = ["seeds", "scheme"])]
        compare: bool,
        /// Run N seeds from --seed on and summarise them (median, worst case).
        #[arg(long, value_name = "N")]
        seeds: Option<usize>,
        /// JSON Lines output: one object per round, then {"summary":...};
        /// with --seeds one {"seed_summary":...} per seed, then {"sweep":...};
        /// with --compare {"cooperative":...,"paper":...} per round, then
        /// both summaries.
        #[arg(long)]
        json: bool,
        /// Draw the run into this SVG file: the formation plane (slots, initial
        /// and final positions, trajectories), the error per round on a log
        /// scale and the transmitters per round.
        #[arg(long, value_name = "FILE", conflicts_with_all = ["compare", "seeds"])]
        svg: Option<PathBuf>,
        /// No progress on stderr. Otherwise a line a round (a seed with --seeds):
        /// elapsed seconds, RMS and maximum error; plain text output to a
        /// terminal shows its rounds already and skips it.
        #[arg(long)]
        quiet: bool,
    },
}

fn main() -> ExitCode {
    let args = Args::parse();
    let (name, result) = match args.command {
        Command::Fix => (
            "fix",
            run_fix(io::stdin().lock(), BufWriter::new(io::stdout().lock())).map(|_| ()),
        ),
        Command::Trajectory => (
            "trajectory",
            run_trajectory(io::stdin().lock(), BufWriter::new(io::stdout().lock())),
        ),
        Command::Types { json } => ("types", run_types(io::stdout().lock(), json)),
        Command::Topics { wait_s } => (
            "topics",
            on_runtime(|| async move {
                formation_keeping::nodes::echo::topics(seconds(wait_s)?, io::stdout().lock())
                    .await
                    .map_err(|e| CliError::Input(e.to_string()))
            }),
        ),
        Command::Echo {
            topic,
            type_name,
            count,
            timeout_s,
        } => (
            "echo",
            on_runtime(|| async move {
                formation_keeping::nodes::echo::echo(
                    &topic,
                    type_name.as_deref(),
                    count,
                    seconds(timeout_s)?,
                    io::stdout().lock(),
                )
                .await
                .map(|_| ())
                .map_err(|e| CliError::Input(e.to_string()))
            }),
        ),
        Command::Demo {
            config,
            rounds,
            round_period_s,
            noise_deg,
            seed,
            tolerance_m,
            no_netns,
            svg,
            quiet,
        } => {
            if !no_netns {
                if let Some(code) = demo_in_private_netns() {
                    return code;
                }
            }
            (
                "demo",
                demo(
                    config,
                    DemoOptions {
                        rounds,
                        round_period_s,
                        noise_deg,
                        seed,
                        tolerance_m,
                        quiet,
                        record_plot: svg.is_some(),
                        ..DemoOptions::default()
                    },
                    svg,
                ),
            )
        }
        Command::Plan {
            config,
            rounds,
            noise_deg,
            seed,
            drop_probability,
            scheme,
            formation,
            clusters,
            compare,
            seeds,
            json,
            svg,
            quiet,
        } => {
            let mode = match (compare, seeds) {
                (true, _) => Mode::Compare,
                (false, Some(n)) => Mode::Seeds(n),
                (false, None) => Mode::Single,
            };
            let overrides = PlanOverrides {
                rounds,
                noise_deg,
                seed,
                drop_probability,
                scheme,
                formation,
                clusters,
            };
            // Plain rounds on a terminal are their own progress.
            let progress =
                !quiet && (json || !matches!(mode, Mode::Single) || !io::stdout().is_terminal());
            ("plan", plan(config, overrides, mode, json, progress, svg))
        }
    };
    // The nodes' log file (`demo`, `echo`, `topics`), if any, before exit.
    formation_keeping::ros::log_file::flush();
    let result = match result {
        Err(CliError::Input(m)) if m == "__demo_not_converged" => return ExitCode::from(1),
        other => other,
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`formation plan | head`) is the reader's choice, not a
        // failure; but a demo cut short has not converged (status 1).
        Err(CliError::Io(e)) if e.kind() == io::ErrorKind::BrokenPipe => {
            if name == "demo" {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("formation {name}: {e}");
            ExitCode::from(2)
        }
    }
}

fn seconds(s: f64) -> Result<std::time::Duration, CliError> {
    if (0.0..=86_400.0).contains(&s) {
        Ok(std::time::Duration::from_secs_f64(s))
    } else {
        Err(CliError::Input(format!(
            "{s} s is out of range: allowed [0, 86400]"
        )))
    }
}

fn on_runtime<F, Fut>(f: F) -> Result<(), CliError>
where
    F: FnOnce() -> Fut,
    Fut: std::future::Future<Output = Result<(), CliError>>,
{
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(f())
}

/// Marks the re-executed demo that already runs in its private namespace.
#[cfg(target_os = "linux")]
const DEMO_NETNS_ENV: &str = "FORMATION_DEMO_IN_PRIVATE_NETNS";

/// Re-runs this `formation demo` inside a private network namespace with only a
/// loopback interface (`unshare -n`, as root), so that not a packet of the
/// simulation can leave the machine. Returns its exit code, or `None` when already
/// inside or when no namespace can be made (the demo then runs on 127.0.0.1).
#[cfg(not(target_os = "linux"))]
fn demo_in_private_netns() -> Option<ExitCode> {
    eprintln!("formation demo: no private network namespace here; running on 127.0.0.1 only");
    None
}

/// Re-runs this `formation demo` inside a private network namespace with only a
/// loopback interface (`unshare -n`, as root), so that not a packet of the
/// simulation can leave the machine. Returns its exit code, or `None` when already
/// inside or when no namespace can be made (the demo then runs on 127.0.0.1).
#[cfg(target_os = "linux")]
fn demo_in_private_netns() -> Option<ExitCode> {
    if std::env::var_os(DEMO_NETNS_ENV).is_some() {
        return None;
    }
    let exe = std::env::current_exe().ok()?;
    // Can this process make a network namespace with a multicast loopback
    // (root, `unshare` and `ip` present)? Probed with the setup itself, so
    // that a machine without `ip` runs on 127.0.0.1 rather than failing.
    let setup = "ip link set lo up && ip link set lo multicast on && \
                 ip route add 224.0.0.0/4 dev lo";
    let probe = std::process::Command::new("unshare")
        .args(["-n", "--", "sh", "-c", setup])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status();
    if !probe.is_ok_and(|s| s.success()) {
        eprintln!("formation demo: no private network namespace here; running on 127.0.0.1 only");
        return None;
    }
    let script = format!("{setup} && exec \"$0\" \"$@\"");
    let mut demo = std::process::Command::new("unshare");
    demo.args(["-n", "--", "sh", "-c", &script])
        .arg(&exe)
        .args(std::env::args_os().skip(1))
        .env(DEMO_NETNS_ENV, "1");
    let status = match run_passing_on_signals(demo) {
        Ok(Some(s)) => s,
        Ok(None) => {
            eprintln!(
                "formation demo: cannot start the demo in its namespace; running on 127.0.0.1 only"
            );
            return None;
        }
        Err(e) => {
            eprintln!("formation demo: lost the demo in its namespace: {e}");
            return Some(ExitCode::from(1));
        }
    };
    use std::os::unix::process::ExitStatusExt;
    let code = status
        .code()
        .or_else(|| status.signal().map(|s| 128 + s))
        .unwrap_or(1);
    Some(ExitCode::from(code.clamp(0, 255) as u8))
}

/// Waits for the demo re-run in its namespace, passing SIGINT and SIGTERM on
/// to it. Without this the parent died of the signal at once: a SIGTERM
/// (a supervisor, `timeout`) left the demo flying on, orphaned, and after a
/// Ctrl-C its summary came after the shell's prompt, its status lost.
/// `unshare` and `sh` exec in place, so the child's pid is the demo's. The
/// handlers are in place before the child starts, and a child this cannot
/// wait for is killed, never left running; `None` when it cannot start.
#[cfg(target_os = "linux")]
fn run_passing_on_signals(
    mut command: std::process::Command,
) -> io::Result<Option<std::process::ExitStatus>> {
    use tokio::signal::unix::{signal, SignalKind};
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let mut interrupt = signal(SignalKind::interrupt())?;
        let mut terminate = signal(SignalKind::terminate())?;
        // Not started: the caller runs the demo here instead.
        let mut child = match command.spawn() {
            Ok(c) => c,
            Err(e) => {
                eprintln!("formation demo: cannot start `unshare`: {e}");
                return Ok(None);
            }
        };
        let Ok(pid) = libc::pid_t::try_from(child.id()) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(io::Error::other("a child pid beyond pid_t"));
        };
        let (tx, rx) = tokio::sync::oneshot::channel();
        let waiting = std::thread::Builder::new()
            .name("demo-child".into())
            .spawn(move || {
                let _ = tx.send(child.wait());
            });
        if let Err(e) = waiting {
            // No thread to wait on it (the child went with the closure):
            // the demo is stopped, not orphaned.
            // SAFETY: kill(2) with the pid of a child not reaped yet.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
            }
            return Err(e);
        }
        tokio::pin!(rx);
        let pass_on = |sig: libc::c_int| {
            // SAFETY: kill(2) takes any pid and signal number; no memory is
            // involved. The pid is the child's until the waiting thread
            // reaps it, and the loop below sees that first (`biased`): only
            // a signal in the instant between could reach a reused pid.
            unsafe {
                libc::kill(pid, sig);
            }
        };
        loop {
            tokio::select! {
                biased;
                ended = &mut rx => {
                    return ended
                        .unwrap_or_else(|_| Err(io::Error::other("the waiting thread ended")))
                        .map(Some);
                }
                // Ctrl-C reaches the whole foreground group, the child too;
                // one sent to this process alone must reach it as well (a
                // second is harmless: the demo stops once).
                _ = interrupt.recv() => pass_on(libc::SIGINT),
                _ = terminate.recv() => pass_on(libc::SIGTERM),
            }
        }
    })
}

/// The text and name of a `--config` file, if one was given.
fn read_config(config: Option<&PathBuf>) -> Result<Option<(String, String)>, CliError> {
    config
        .map(|path| {
            formation_keeping::ros_args::read_text_file(
                path,
                formation_keeping::ros_args::PARAMS_FILE_MAX_BYTES,
            )
            .map(|text| (text, path.display().to_string()))
            .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
        })
        .transpose()
}

fn demo(
    config: Option<PathBuf>,
    options: DemoOptions,
    svg: Option<PathBuf>,
) -> Result<(), CliError> {
    check_svg_path(svg.as_deref())?;
    let file = read_config(config.as_ref())?;
    let outcome = run_demo(
        file.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
        &options,
        io::stdout().lock(),
    )?;
    // A demo stopped before every UAV was reported has no track to draw for
    // some: it has not converged (status 1), which an error here would hide
    // as 2; it says the picture is not written.
    if let (Some(path), Some(data)) = (svg, outcome.plot.as_ref()) {
        match data.tracks.iter().find(|t| t.positions_m.is_empty()) {
            Some(t) if !outcome.converged => eprintln!(
                "formation demo: {} not written: no report of FY{:02}",
                path.display(),
                t.uav_id
            ),
            _ => write_plot(&path, data)?,
        }
    }
    if outcome.converged {
        Ok(())
    } else {
        Err(CliError::Input("__demo_not_converged".into()))
    }
}

fn write_plot(
    path: &std::path::Path,
    data: &formation_keeping::plot::PlotData,
) -> Result<(), CliError> {
    Ok(formation_keeping::plot::write_svg(path, data)?)
}

/// Refuses, before anything runs, an `--svg` path whose folder does not
/// exist (a million rounds ran first, then the picture failed).
fn check_svg_path(path: Option<&std::path::Path>) -> Result<(), CliError> {
    let Some(path) = path else {
        return Ok(());
    };
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => std::path::Path::new("."),
    };
    if folder.is_dir() && !path.is_dir() {
        Ok(())
    } else {
        Err(CliError::Input(format!(
            "--svg {}: no folder to write it in, or a folder by that name",
            path.display()
        )))
    }
}

enum Mode {
    Single,
    Compare,
    Seeds(usize),
}

fn plan(
    config: Option<PathBuf>,
    overrides: PlanOverrides,
    mode: Mode,
    json: bool,
    progress: bool,
    svg: Option<PathBuf>,
) -> Result<(), CliError> {
    check_svg_path(svg.as_deref())?;
    let file = read_config(config.as_ref())?;
    let cfg = plan_config(
        file.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
        &overrides,
    )?;
    let out = BufWriter::new(io::stdout().lock());
    let mut stderr = io::stderr().lock();
    let progress: Option<&mut dyn io::Write> = if progress { Some(&mut stderr) } else { None };
    match mode {
        Mode::Single => {
            let mut extras = PlanExtras {
                progress,
                record_plot: svg.is_some(),
            };
            let plot = match run_plan_with(cfg, json, &mut extras, out) {
                // `| head`: the reader's choice, but the picture asked for
                // is not drawn, and an older one would be taken for it.
                Err(CliError::Io(e)) if e.kind() == io::ErrorKind::BrokenPipe => {
                    return Err(match &svg {
                        Some(path) => CliError::Input(format!(
                            "standard output closed before the run ended: {} not written",
                            path.display()
                        )),
                        None => CliError::Io(e),
                    })
                }
                other => other?,
            };
            match (svg, plot) {
                (Some(path), Some(data)) => write_plot(&path, &data),
                _ => Ok(()),
            }
        }
        Mode::Compare => run_compare(cfg, json, progress, out),
        Mode::Seeds(n) => run_seeds(cfg, n, json, progress, out).map(|_| ()),
    }
}
