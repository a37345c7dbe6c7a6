//! End-to-end figures over DDS: the node executables as separate release
//! processes on loopback (one fake formation, one leader, a follower and a
//! trajectory node per UAV, the demo's parameters), measured by a probe
//! participant:
//!
//! - latency from a bearing measurement's publication (its stamp) to the first
//!   setpoint of the plan it led to, split by stage: bearings transport and
//!   waiting for the cluster's other receivers (target stamp - bearings stamp),
//!   target stamp to setpoint stamp (the follower's computation, the target's
//!   transport and the planning) and setpoint transport (probe receipt -
//!   setpoint stamp), at the demo's log level; then, from a second run with
//!   the nodes' `timing` loggers at debug, the middle stage split into the
//!   follower's computation (pooled estimate, fix, Monte Carlo; its timing
//!   line), target transport (the rest) and planning (the trajectory node's
//!   timing line);
//! - the setpoint stream's jitter at 50 Hz (receipt intervals against 20 ms),
//!   the same between the setpoints' stamps (the trajectory node's own
//!   timing, without the transport to the probe) and between their receptions
//!   by the probe's DDS reader (without the probe's own task scheduling), read
//!   on a thread of the probe's own as a flight controller's bridge reads its
//!   stream;
//! - the host's floor for any 50 Hz thread: a bare thread sleeping to each
//!   deadline, idle before the runs (`--idle-floor-s`, 20 s by default) and
//!   in the probe during each run;
//! - each node's CPU and resident memory (from /proc);
//! - a sweep over formation sizes, to see where 50 Hz cannot be sustained.
//!
//! Runs inside a private network namespace (loopback only, its own pids), like
//! the DDS tests. `cargo bench --bench pipeline -- [--clusters 1,10]
//! [--sweep 1,2,5,10,20] [--unpooled 1] [--composed 1] [--hop off] [--rounds N]
//! [--sweep-per-cluster 1,2,5,10] [--warmup-s S] [--idle-floor-s S] [--out FILE]
//! [--process-per node|uav|cluster (the `--clusters` runs)] [--node-log-level LEVEL]`
//! prints the figures (with the same run unpooled, and one hop between two idle
//! processes: the transport's floor) and
//! writes them as Markdown (default `target/benchmarks_dds.md`).

use formation_keeping::ros::{dds, qos};
use formation_keeping::ros_args::discovery_from_env;
use formation_keeping::wire::{BearingMeasurement, EndpointTarget, TrajectorySetpoint, WireType};
use futures::stream::{select_all, BoxStream};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

const INSIDE: &str = "FORMATION_KEEPING_PRIVATE_NETNS";
const DOMAIN: u16 = 61;
const ROUND_PERIOD_S: f64 = 1.5;
const SETPOINT_RATE_HZ: f64 = 50.0;

/// The setpoint rate of this run: `--setpoint-rate-hz`, by default the demo's.
fn setpoint_rate_hz() -> f64 {
    args_value("--setpoint-rate-hz")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or(SETPOINT_RATE_HZ)
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Re-runs this benchmark in a private network and pid namespace; false inside.
fn reexec_in_namespace() -> bool {
    if std::env::var_os(INSIDE).is_some() {
        return false;
    }
    let exe = std::env::current_exe().expect("the bench knows its path");
    let script = "ip link set lo up && ip link set lo multicast on && \
                  ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"";
    let status = Command::new("unshare")
        // --mount-proc: /proc shows this namespace's pids, for CPU and memory.
        .args(["-n", "-p", "-f", "--mount-proc", "--", "sh", "-c", script])
        .arg(&exe)
        .args(std::env::args().skip(1))
        .env(INSIDE, "1")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .status()
        .expect("unshare runs (root is needed for a private network namespace)");
    std::process::exit(status.code().unwrap_or(1));
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
enum Kind {
    Fake,
    Leader,
    Follower,
    Trajectory,
    Composed,
    ClusterComposed,
}

/// How the UAVs' nodes are put into processes.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
enum ProcessPer {
    /// One process (and participant) per node.
    #[default]
    Node,
    /// One `uav_nodes` per UAV: its follower and trajectory node.
    Uav,
    /// One `uav_nodes -p uav_ids:=[...]` per cluster: every flying UAV's two
    /// nodes of the cluster, on one participant.
    Cluster,
}

impl ProcessPer {
    fn describe(self) -> &'static str {
        match self {
            ProcessPer::Node => "one per node",
            ProcessPer::Uav => {
                "each UAV's follower and trajectory node composed in one uav_nodes process"
            }
            ProcessPer::Cluster => {
                "each cluster's followers and trajectory nodes composed in one uav_nodes \
                 process (`-p uav_ids:=[...]`)"
            }
        }
    }
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Fake => "fake_formation_node",
            Kind::Leader => "leader_assignment_node",
            Kind::Follower => "follower_node",
            Kind::Trajectory => "trajectory_node",
            Kind::Composed => "uav_nodes (follower + trajectory)",
            Kind::ClusterComposed => "uav_nodes (a cluster's followers + trajectories)",
        }
    }
}

struct Proc {
    kind: Kind,
    child: Child,
    /// When the measured window opened for it (the leader's start, or its own
    /// if later), and its CPU seconds then: CPU is counted over that window.
    window_s: f64,
    cpu_at_window_s: f64,
    /// Its arguments and log watch, to start it again as `ros2 launch`'s
    /// `respawn` would, when it exits by itself (a node that could not finish
    /// starting exits with status 1: `START_TIMEOUT` in src/ros/node.rs).
    args: Vec<String>,
    watch: Option<Watch>,
    restarts: u32,
}

/// What [`watch_log`] reads from a process's log, and for which UAV.
type Watch = (Option<u16>, Vec<(&'static str, LogTimes)>);

/// Debug-log figures: (uav, round) -> milliseconds.
type LogTimes = Arc<Mutex<BTreeMap<(u16, u32), f64>>>;

/// Reads "round R: ... <marker> ... in X ms" lines of a node's stderr, for
/// `uav`, or (`None`: a process of several UAVs) the UAV of the line's
/// logger, `[fyNN.follower_node.timing]` (rcutils' default console format:
/// the nodes are started without `RCUTILS_CONSOLE_OUTPUT_FORMAT`).
fn watch_log(p: &mut Proc, uav: Option<u16>, watched: Vec<(&'static str, LogTimes)>) {
    p.watch = Some((uav, watched.clone()));
    let child = &mut p.child;
    let Some(stderr) = child.stderr.take() else {
        return;
    };
    // FORMATION_KEEPING_BENCH_LOGS=DIR keeps every node process's log there.
    static LOGS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let mut keep = std::env::var_os("FORMATION_KEEPING_BENCH_LOGS").and_then(|dir| {
        let n = LOGS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let name = format!("{n:04}-{:?}-{}.log", p.kind, child.id());
        std::fs::File::create(std::path::Path::new(&dir).join(name)).ok()
    });
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(f) = keep.as_mut() {
                use std::io::Write as _;
                let _ = writeln!(f, "{line}");
            }
            let Some(rest) = line.split("round ").nth(1) else {
                continue;
            };
            let Some((_, into)) = watched.iter().find(|(m, _)| line.contains(m)) else {
                continue;
            };
            let round: Option<u32> = rest.split(':').next().and_then(|r| r.parse().ok());
            let ms: Option<f64> = line
                .split(" in ")
                .nth(1)
                .and_then(|r| r.split(" ms").next())
                .and_then(|v| v.parse().ok());
            // The logger name, `[fy03.follower_node.timing]`.
            let uav = uav.or_else(|| {
                line.split("[fy")
                    .nth(1)
                    .and_then(|r| r.split('.').next())
                    .and_then(|d| d.parse().ok())
            });
            if let (Some(uav), Some(r), Some(ms)) = (uav, round, ms) {
                if let Ok(mut m) = into.lock() {
                    m.insert((uav, r), ms);
                }
            }
        }
    });
}

fn cpu_and_rss(pid: u32) -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = stat.rsplit(')').next()?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 (utime, stime) are the 12th and 13th after the name.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss_kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some((ticks / 100.0, rss_kb / 1024.0))
}

/// RustDDS refuses a new reader while its discovery channel is full (many
/// readers created at once): wait a moment and try again.
fn retry<T, E: std::fmt::Debug>(mut make: impl FnMut() -> Result<T, E>) -> T {
    let mut last = None;
    for _ in 0..200 {
        match make() {
            Ok(v) => return v,
            Err(e) => last = Some(e),
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("cannot create a reader: {last:?}");
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

#[derive(Default)]
struct Report {
    clusters: usize,
    uavs: usize,
    processes: usize,
    composition: ProcessPer,
    rounds: u32,
    /// Per (UAV, round) with a setpoint: end-to-end and stage latencies, ms.
    total_ms: Vec<f64>,
    bearings_ms: Vec<f64>,
    /// Target stamp to setpoint stamp: the follower's computation, the
    /// target's transport and the planning, together (no log needed).
    middle_ms: Vec<f64>,
    compute_ms: Vec<f64>,
    target_ms: Vec<f64>,
    /// The same hop to the probe: its receipt - target stamp - computation.
    target_probe_ms: Vec<f64>,
    planning_ms: Vec<f64>,
    setpoint_ms: Vec<f64>,
    /// |interval - 20 ms| between setpoints of one plan, ms.
    jitter_ms: Vec<f64>,
    /// The same between their stamps: the trajectory node's own timing,
    /// without the transport to the probe.
    stamp_jitter_ms: Vec<f64>,
    /// The same between the times the probe's DDS reader took them in (the
    /// sample's reception time, stamped by its participant's event loop):
    /// the transport without the probe's own task scheduling.
    reader_jitter_ms: Vec<f64>,
    /// The same for a bare thread of the probe process that only sleeps to
    /// each 50 Hz deadline, over the same window: the host's own floor.
    floor_jitter_ms: Vec<f64>,
    /// Setpoints received per UAV per second while streaming.
    rate_hz: Vec<f64>,
    /// Receivers that answered / receivers asked, over the measured rounds.
    answered: usize,
    asked: usize,
    /// Per UAV, the measured rounds it was asked (sent bearings) and did not
    /// answer with a target.
    unanswered: BTreeMap<u16, Vec<u32>>,
    /// Processes started again after exiting by themselves.
    restarts: u32,
    /// Per node kind: (CPU %, RSS MiB) of each process.
    usage: BTreeMap<Kind, Vec<(f64, f64)>>,
    /// The nodes logged their per-round timing lines (`timing_log_args`).
    timing: bool,
}

/// The log levels of a UAV's nodes: the default level (`--node-log-level`,
/// info unless given, as the demo runs), and with `timing` the follower's and
/// the trajectory node's `timing` loggers at debug, whose per-round lines give
/// the compute and planning stages. Each line costs the round (it is written
/// to stderr and published on `/rosout` in the cluster's burst), so the
/// figures come from a run without them and the split from a second run with
/// them. Before session 24 every UAV node ran at debug in one run, its
/// per-message debug lines measured with the round: `--node-log-level debug`
/// runs that way.
fn timing_log_args(uav: u16, timing: bool) -> Vec<String> {
    let mut v = vec![
        "--log-level".to_string(),
        args_value("--node-log-level").unwrap_or_else(|| "info".into()),
    ];
    if !timing {
        return v;
    }
    for node in ["follower_node", "trajectory_node"] {
        v.push("--log-level".into());
        v.push(format!("fy{uav:02}.{node}.timing:=debug"));
    }
    v
}

fn args_value(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn list(name: &str, default: &[usize]) -> Vec<usize> {
    args_value(name)
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

/// `intra_process` applies to composed runs: the follower hands its target to
/// the trajectory node in the process, as well as over DDS, and (one process
/// per cluster) the trajectory nodes read each other's plans in the process.
fn run(
    clusters: usize,
    rounds: u32,
    composition: ProcessPer,
    pooled: bool,
    intra_process: bool,
    timing: bool,
) -> Report {
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    let common = |own: &[String]| -> Vec<String> {
        let mut v: Vec<String> = ["--ros-args", "--params-file", params, "-p"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.push(format!("formation.clusters:={clusters}"));
        // 0.1 deg bearings: the Monte Carlo target draws all its samples.
        for p in [
            "simulation.bearing_noise_deg:=0.1",
            "bearing_noise_deg:=0.1",
        ] {
            v.push("-p".into());
            v.push(p.into());
        }
        v.extend(own.iter().cloned());
        v
    };
    let spawn = |kind: Kind, args: Vec<String>| -> Proc {
        let exe = match kind {
            Kind::Fake => env!("CARGO_BIN_EXE_fake_formation_node"),
            Kind::Leader => env!("CARGO_BIN_EXE_leader_assignment_node"),
            Kind::Follower => env!("CARGO_BIN_EXE_follower_node"),
            Kind::Trajectory => env!("CARGO_BIN_EXE_trajectory_node"),
            Kind::Composed | Kind::ClusterComposed => env!("CARGO_BIN_EXE_uav_nodes"),
        };
        // `--trajectory-wrap "chrt -f 10"`: run the trajectory nodes under a
        // command (a scheduling priority, as a flight computer would give the
        // setpoint stream). One process per node only: composed trajectory
        // nodes share their process with the followers.
        let wrap: Vec<String> = args_value("--trajectory-wrap")
            .filter(|_| kind == Kind::Trajectory)
            .map(|w| w.split_whitespace().map(str::to_owned).collect())
            .unwrap_or_default();
        let mut command = match wrap.split_first() {
            Some((program, rest)) => {
                let mut c = Command::new(program);
                c.args(rest).arg(exe);
                c
            }
            None => Command::new(exe),
        };
        // The nodes' log files (as rcl's) go under target/, unless asked.
        if std::env::var_os("ROS_LOG_DIR").is_none() {
            command.env(
                "ROS_LOG_DIR",
                concat!(env!("CARGO_MANIFEST_DIR"), "/target/bench_ros_log"),
            );
        }
        let child = command
            .args(&args)
            .env("ROS_DOMAIN_ID", DOMAIN.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env_remove("RCUTILS_CONSOLE_OUTPUT_FORMAT")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the node executables are built with the bench");
        Proc {
            kind,
            child,
            window_s: now_s(),
            cpu_at_window_s: 0.0,
            args,
            watch: None,
            restarts: 0,
        }
    };
    // Table A1's cluster per cluster: FY00/FY01 anchors, FY02..FY09 fly; cluster
    // c numbers its UAVs from 10 c.
    let config = formation_keeping::config::PlanConfig::from_params(&{
        let mut m = formation_keeping::params::ParamMap::new();
        formation_keeping::params::read_params_yaml(
            formation_keeping::config::TABLE_A1_YAML,
            "table_a1",
            "/bench",
            &mut m,
        )
        .expect("Table A1 parses");
        m.insert(
            "formation.clusters".into(),
            formation_keeping::params::ParamValue::Integer(clusters as i64),
        );
        m
    })
    .expect("the configuration is valid");
    let formation = config.formation.build().expect("the formation builds");
    let mut flying: Vec<u16> = Vec::new();
    let mut by_cluster: Vec<Vec<u16>> = Vec::new();
    for c in &formation.clusters {
        let mut ids = Vec::new();
        for s in c.members() {
            if !c.is_anchor(s.id) {
                flying.push(s.id);
                ids.push(s.id);
            }
        }
        by_cluster.push(ids);
    }
    let compute: LogTimes = Arc::default();
    let planning: LogTimes = Arc::default();
    let mut procs = vec![spawn(Kind::Fake, common(&[]))];
    let pooling = format!("pooled:={pooled}");
    let rate = format!("setpoint_rate_hz:={}", setpoint_rate_hz());
    let intra = format!("use_intra_process_comms:={intra_process}");
    if composition == ProcessPer::Cluster {
        for ids in &by_cluster {
            let list: Vec<String> = ids.iter().map(|id| id.to_string()).collect();
            let own: Vec<String> = [
                "-p".to_string(),
                format!("uav_ids:=[{}]", list.join(",")),
                "-p".into(),
                "trajectory_duration_s:=0.8".into(),
                "-p".into(),
                pooling.clone(),
                "-p".into(),
                rate.clone(),
                "-p".into(),
                intra.clone(),
            ]
            .into_iter()
            .chain(ids.iter().flat_map(|&id| timing_log_args(id, timing)))
            .collect();
            let mut u = spawn(Kind::ClusterComposed, common(&own));
            watch_log(
                &mut u,
                None,
                vec![("answered", compute.clone()), ("planned", planning.clone())],
            );
            procs.push(u);
        }
    }
    for &id in flying.iter().filter(|_| composition != ProcessPer::Cluster) {
        let own = |extra: &[&str]| -> Vec<String> {
            let mut v = vec![
                "-r".to_string(),
                format!("__ns:=/fy{id:02}"),
                "-p".into(),
                format!("uav_id:={id}"),
            ];
            v.extend(extra.iter().map(|s| s.to_string()));
            v.extend(timing_log_args(id, timing));
            v
        };
        let follower_args = ["-p", "trajectory_duration_s:=0.8", "-p", &pooling];
        if composition == ProcessPer::Uav {
            let mut u = spawn(
                Kind::Composed,
                common(&own(&[
                    follower_args[0],
                    follower_args[1],
                    follower_args[2],
                    follower_args[3],
                    "-p",
                    &rate,
                    "-p",
                    &intra,
                ])),
            );
            watch_log(
                &mut u,
                Some(id),
                vec![("answered", compute.clone()), ("planned", planning.clone())],
            );
            procs.push(u);
            continue;
        }
        let mut f = spawn(Kind::Follower, common(&own(&follower_args)));
        watch_log(&mut f, Some(id), vec![("answered", compute.clone())]);
        procs.push(f);
        let mut t = spawn(Kind::Trajectory, common(&own(&["-p", &rate])));
        watch_log(&mut t, Some(id), vec![("planned", planning.clone())]);
        procs.push(t);
    }
    let leader_args = common(&["-p".into(), format!("round_period_s:={ROUND_PERIOD_S}")]);

    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    let duration_s = ROUND_PERIOD_S * (rounds as f64 + 2.0) + 2.0;
    // Rounds start once every node and the probe have had time to discover one
    // another, as a swarm is up before its mission starts: with many processes
    // on 2 cores, discovery alone takes tens of seconds.
    let warmup_s = args_value("--warmup-s")
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(0.25 * (2 + 2 * flying.len()) as f64)
        .max(0.0);
    // (uav, round) -> bearings stamp; target stamp; first setpoint (stamp, receipt).
    let (bearings, targets, setpoints, floor, answered_rounds) = runtime.block_on(async {
        let discovery = discovery_from_env(Some("LOCALHOST"), None).expect("discovery");
        let (ctx, _) = dds::create_context(DOMAIN, &discovery).expect("a DDS context");
        let mut node = ctx
            .new_node(
                NodeName::new("/", "bench_probe").expect("name"),
                NodeOptions::new(),
            )
            .expect("a node");
        // The setpoints on a participant of their own, as a flight controller's
        // bridge reads them: its event loop does not also carry the round's
        // bearings and targets.
        let (setpoint_ctx, _) = dds::create_context(DOMAIN, &discovery).expect("a DDS context");
        let mut setpoint_node = setpoint_ctx
            .new_node(
                NodeName::new("/", "bench_setpoint_probe").expect("name"),
                NodeOptions::new(),
            )
            .expect("a node");
        let mut bearing_subs = Vec::new();
        let mut target_subs = Vec::new();
        let mut setpoint_subs = Vec::new();
        for &id in &flying {
            let ns = format!("/fy{id:02}");
            let topic = |node: &mut ros2_client::Node, name: &str, t: MessageTypeName, q| {
                node.create_topic(&Name::new(&ns, name).expect("name"), t, q)
                    .expect("a topic")
            };
            let b = topic(
                &mut node,
                "bearings",
                MessageTypeName::new(BearingMeasurement::PACKAGE, BearingMeasurement::NAME),
                &qos::BEARINGS,
            );
            let t = topic(
                &mut node,
                "target",
                MessageTypeName::new(EndpointTarget::PACKAGE, EndpointTarget::NAME),
                &qos::TARGET,
            );
            let s = topic(
                &mut setpoint_node,
                "setpoint",
                MessageTypeName::new(TrajectorySetpoint::PACKAGE, TrajectorySetpoint::NAME),
                &qos::SETPOINT,
            );
            bearing_subs.push(retry(|| {
                node.create_subscription::<BearingMeasurement>(&b, None)
            }));
            target_subs.push(retry(|| {
                node.create_subscription::<EndpointTarget>(&t, None)
            }));
            setpoint_subs.push(retry(|| {
                setpoint_node.create_subscription::<TrajectorySetpoint>(&s, None)
            }));
        }
        tokio::spawn(node.spinner().expect("a spinner").spin());
        tokio::spawn(setpoint_node.spinner().expect("a spinner").spin());
        tokio::time::sleep(Duration::from_secs_f64(warmup_s)).await;
        let window_s = now_s();
        for p in procs.iter_mut() {
            p.window_s = window_s;
            p.cpu_at_window_s = cpu_and_rss(p.child.id()).map_or(0.0, |(cpu_s, _)| cpu_s);
        }
        procs.push(spawn(Kind::Leader, leader_args));
        // The setpoints are read on a thread of their own, as a flight
        // controller's bridge reads its stream, not in the task that also
        // takes the rounds' bearings and targets.
        let setpoint_reader = std::thread::Builder::new()
            .name("probe_setpoints".into())
            .spawn(move || {
                let rt = tokio::runtime::Builder::new_current_thread()
                    .enable_time()
                    .build()
                    .expect("a runtime");
                rt.block_on(read_setpoints(&setpoint_subs, duration_s))
            })
            .expect("a thread");
        let floor = spawn_floor(duration_s);
        enum In {
            B(BearingMeasurement),
            T(EndpointTarget),
        }
        let mut streams: Vec<BoxStream<'_, In>> = Vec::new();
        for s in &bearing_subs {
            streams.push(
                s.async_stream()
                    .filter_map(|r| async move { r.ok().map(|(m, _)| In::B(m)) })
                    .boxed(),
            );
        }
        for s in &target_subs {
            streams.push(
                s.async_stream()
                    .filter_map(|r| async move { r.ok().map(|(m, _)| In::T(m)) })
                    .boxed(),
            );
        }
        let mut inputs = select_all(streams);
        let mut bearings: BTreeMap<(u16, u32), f64> = BTreeMap::new();
        let mut targets: BTreeMap<(u16, u32), (f64, f64)> = BTreeMap::new();
        let mut answered_rounds: BTreeMap<u32, (usize, usize)> = BTreeMap::new();
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(duration_s);
        let mut check = tokio::time::interval(Duration::from_secs(1));
        loop {
            let next = tokio::select! {
                _ = check.tick() => {
                    respawn_exited(&mut procs, &spawn);
                    continue;
                }
                next = tokio::time::timeout_at(deadline, inputs.next()) => next,
            };
            let Ok(Some(input)) = next else { break };
            let at = now_s();
            match input {
                In::B(m) => {
                    bearings.insert((m.receiver_id, m.round), m.header.stamp.as_secs_f64());
                    answered_rounds.entry(m.round).or_default().0 += 1;
                }
                In::T(t) => {
                    targets.insert((t.uav_id, t.round), (t.header.stamp.as_secs_f64(), at));
                    answered_rounds.entry(t.round).or_default().1 += 1;
                }
            }
        }
        let setpoints = setpoint_reader.join().expect("the setpoint reader");
        let floor = floor.join().expect("the floor thread");
        (bearings, targets, setpoints, floor, answered_rounds)
    });
    let mut report = Report {
        clusters,
        uavs: formation.clusters.iter().map(|c| c.members().count()).sum(),
        processes: procs.len(),
        composition,
        rounds,
        timing,
        ..Report::default()
    };
    let end_s = now_s();
    report.restarts = procs.iter().map(|p| p.restarts).sum();
    for p in &procs {
        if let Some((cpu_s, rss)) = cpu_and_rss(p.child.id()) {
            report.usage.entry(p.kind).or_default().push((
                100.0 * (cpu_s - p.cpu_at_window_s) / (end_s - p.window_s),
                rss,
            ));
        }
    }
    for p in &mut procs {
        let _ = Command::new("kill")
            .args(["-TERM", &p.child.id().to_string()])
            .status();
    }
    // A node stuck in RustDDS (its discovery channel full under load) ignores
    // SIGTERM: after 5 s it is killed.
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    for p in &mut procs {
        while matches!(p.child.try_wait(), Ok(None)) && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        if matches!(p.child.try_wait(), Ok(None)) {
            eprintln!(
                "{} (pid {}) did not stop on SIGTERM: killed",
                p.kind.name(),
                p.child.id()
            );
            let _ = p.child.kill();
        }
        let _ = p.child.wait();
    }
    let compute = compute.lock().map(|m| m.clone()).unwrap_or_default();
    let planning = planning.lock().map(|m| m.clone()).unwrap_or_default();
    for (&(uav, round), &b_stamp) in &bearings {
        // Round 1 includes discovery; it is not a steady-state figure.
        if round < 2 {
            continue;
        }
        let (Some(&(t_stamp, t_at)), Some(&(s_stamp, s_at))) = (
            targets.get(&(uav, round)),
            setpoints.firsts.get(&(uav, round)),
        ) else {
            continue;
        };
        let c = compute.get(&(uav, round)).copied().unwrap_or(f64::NAN);
        let p = planning.get(&(uav, round)).copied().unwrap_or(f64::NAN);
        report.total_ms.push((s_at - b_stamp) * 1e3);
        report.bearings_ms.push((t_stamp - b_stamp) * 1e3);
        report.middle_ms.push((s_stamp - t_stamp) * 1e3);
        report.compute_ms.push(c);
        report.target_ms.push((s_stamp - t_stamp) * 1e3 - c - p);
        report.target_probe_ms.push((t_at - t_stamp) * 1e3 - c);
        report.planning_ms.push(p);
        report.setpoint_ms.push((s_at - s_stamp) * 1e3);
    }
    for &(uav, round) in bearings.keys() {
        if round >= 2 && round <= rounds && !targets.contains_key(&(uav, round)) {
            report.unanswered.entry(uav).or_default().push(round);
        }
    }
    for (round, (asked, answered)) in &answered_rounds {
        if *round >= 2 && *round <= rounds {
            report.asked += asked;
            report.answered += answered;
        }
    }
    report.jitter_ms = setpoints.intervals.iter().map(|i| i.0).collect();
    report.stamp_jitter_ms = setpoints.intervals.iter().map(|i| i.1).collect();
    report.reader_jitter_ms = setpoints.intervals.iter().filter_map(|i| i.2).collect();
    report.floor_jitter_ms = floor;
    report.rate_hz = setpoints
        .counts
        .values()
        .filter(|(n, a, b)| *n > 1 && b > a)
        .map(|(n, a, b)| (*n as f64 - 1.0) / (b - a))
        .collect();
    report
}

/// A thread of its own whose result is |interval - period| in ms between
/// its wakes, sleeping to each deadline of the setpoint rate for `duration_s`, with the
/// time slice the nodes' setpoint threads ask for: what the host's scheduler
/// (and, on a VM, its hypervisor) gives any 50 Hz thread, with nothing sent
/// or received. Missed deadlines are skipped, as the nodes' `SetpointClock`
/// skips them (a stall is one long interval, not a burst of short ones). On a
/// spawned thread: the slice it asks for is inherited by every thread and
/// process started from the one that asks.
fn spawn_floor(duration_s: f64) -> std::thread::JoinHandle<Vec<f64>> {
    std::thread::Builder::new()
        .name("floor".into())
        .spawn(move || {
            formation_keeping::nodes::setpoint_clock::ask_for_short_slices_or_say_so();
            let period = Duration::from_secs_f64(1.0 / setpoint_rate_hz());
            let period_ns = period.as_nanos();
            let start = std::time::Instant::now();
            let since = |t: std::time::Instant| t.saturating_duration_since(start).as_nanos();
            let mut out = Vec::new();
            let mut due_ns = period_ns;
            let mut prev: Option<std::time::Instant> = None;
            while due_ns as f64 * 1e-9 <= duration_s {
                let due = start + Duration::from_nanos(u64::try_from(due_ns).unwrap_or(u64::MAX));
                std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
                let now = std::time::Instant::now();
                if let Some(p) = prev {
                    out.push(
                        (now.duration_since(p).as_secs_f64() - period.as_secs_f64()).abs() * 1e3,
                    );
                }
                prev = Some(now);
                due_ns = formation_keeping::nodes::setpoint_clock::next_deadline_ns(
                    due_ns,
                    since(now),
                    period_ns,
                    0,
                );
            }
            out
        })
        .expect("a thread")
}

/// What the probe's setpoint thread saw.
#[derive(Default)]
struct SetpointLog {
    /// (uav, round) -> the plan's first setpoint (stamp, receipt), s.
    firsts: BTreeMap<(u16, u32), (f64, f64)>,
    /// |interval - 20 ms| between consecutive setpoints of one plan: between
    /// receipts, between stamps and between the DDS reader's receptions.
    intervals: Vec<(f64, f64, Option<f64>)>,
    /// uav -> (setpoints, first receipt, last receipt).
    counts: BTreeMap<u16, (usize, f64, f64)>,
}

/// Reads every UAV's setpoint stream for `duration_s`.
async fn read_setpoints(
    subs: &[ros2_client::Subscription<TrajectorySetpoint>],
    duration_s: f64,
) -> SetpointLog {
    let mut inputs = select_all(subs.iter().map(|s| {
        s.async_stream()
            .filter_map(|r| async move {
                r.ok().map(|(m, info)| {
                    let received_s = info
                        .received_timestamp()
                        .map(|t| t.to_nanos() as f64 * 1e-9);
                    (m, received_s)
                })
            })
            .boxed()
    }));
    let mut log = SetpointLog::default();
    let mut last: BTreeMap<u16, (u32, f64, f64, Option<f64>)> = BTreeMap::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(duration_s);
    // Once: `setpoint_rate_hz` reads the command line.
    let period_ms = 1e3 / setpoint_rate_hz();
    while let Ok(Some((s, received_s))) = tokio::time::timeout_at(deadline, inputs.next()).await {
        let at = now_s();
        let c = log.counts.entry(s.uav_id).or_insert((0, at, at));
        c.0 += 1;
        c.2 = at;
        let stamp = s.header.stamp.as_secs_f64();
        log.firsts.entry((s.uav_id, s.round)).or_insert((stamp, at));
        if let Some(&(round, prev, prev_stamp, prev_received)) = last.get(&s.uav_id) {
            if round == s.round {
                let off = |dt_s: f64| (dt_s * 1e3 - period_ms).abs();
                let received = match (received_s, prev_received) {
                    (Some(now), Some(before)) => Some(off(now - before)),
                    _ => None,
                };
                log.intervals
                    .push((off(at - prev), off(stamp - prev_stamp), received));
            }
        }
        last.insert(s.uav_id, (s.round, at, stamp, received_s));
    }
    log
}

/// Starts again every process that exited by itself (at most 3 times each).
fn respawn_exited(procs: &mut [Proc], spawn: &dyn Fn(Kind, Vec<String>) -> Proc) {
    for p in procs.iter_mut() {
        let Ok(Some(status)) = p.child.try_wait() else {
            continue;
        };
        if p.restarts >= 3 {
            continue;
        }
        eprintln!(
            "{} (pid {}) exited by itself ({status}): starting it again",
            p.kind.name(),
            p.child.id()
        );
        let mut again = spawn(p.kind, p.args.clone());
        if let Some((uav, watched)) = p.watch.clone() {
            watch_log(&mut again, uav, watched);
        }
        again.restarts = p.restarts + 1;
        *p = again;
    }
}

fn line(name: &str, v: &[f64]) -> String {
    let v = sorted(v.iter().copied().filter(|x| x.is_finite()).collect());
    format!(
        "| {name} | {:.3} | {:.3} | {:.3} | {} |",
        percentile(&v, 0.5),
        percentile(&v, 0.99),
        v.last().copied().unwrap_or(f64::NAN),
        v.len()
    )
}

fn markdown(r: &Report, split: &Report) -> String {
    let p50 = |v: &[f64]| percentile(&sorted(v.to_vec()), 0.5);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### {} cluster(s), {} UAVs, {} processes ({}), rounds 2..{} measured\n",
        r.clusters,
        r.uavs,
        r.processes,
        if r.composition != ProcessPer::Node {
            r.composition.describe()
        } else {
            "one per node"
        },
        r.rounds
    );
    let _ = writeln!(s, "| latency, ms | p50 | p99 | max | samples |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    let _ = writeln!(
        s,
        "{}",
        line(
            "bearings published -> first setpoint of the new plan received",
            &r.total_ms
        )
    );
    let _ = writeln!(
        s,
        "{}",
        line(
            "  bearings transport and waiting for the cluster's receivers",
            &r.bearings_ms
        )
    );
    let _ = writeln!(
        s,
        "{}",
        line(
            "  follower, target transport and planning (target stamp -> setpoint stamp)",
            &r.middle_ms
        )
    );
    let _ = writeln!(s, "{}", line("  setpoint transport", &r.setpoint_ms));
    let _ = writeln!(
        s,
        "{}",
        line(
            "setpoint jitter at 50 Hz, abs(interval - 20 ms)",
            &r.jitter_ms
        )
    );
    let _ = writeln!(
        s,
        "{}",
        line(
            "  the same between the setpoints' stamps (the node's own timing)",
            &r.stamp_jitter_ms
        )
    );
    let _ = writeln!(
        s,
        "{}",
        line(
            "  the same between their receptions by the probe's DDS reader",
            &r.reader_jitter_ms
        )
    );
    let _ = writeln!(
        s,
        "{}",
        line(
            "  a bare thread of the probe sleeping to each 50 Hz deadline (the host's floor)",
            &r.floor_jitter_ms
        )
    );
    let rates = sorted(r.rate_hz.clone());
    let _ = writeln!(
        s,
        "\nSetpoints received per UAV: median {:.2} Hz, lowest {:.2} Hz. Receivers that published a target: {} of {} asked.\n",
        percentile(&rates, 0.5),
        rates.first().copied().unwrap_or(f64::NAN),
        r.answered,
        r.asked
    );
    let _ = writeln!(
        s,
        "The middle stage split, from a second run of the same formation with the \
         follower's and the trajectory node's `timing` loggers at debug (`--log-level \
         fyNN.follower_node.timing:=debug`): their per-round lines give the computation \
         and the planning, and cost the round what they add (its own end-to-end p50 \
         {:.3} ms, against {:.3} ms above).\n",
        p50(&split.total_ms),
        p50(&r.total_ms)
    );
    let _ = writeln!(s, "| the split run, ms | p50 | p99 | max | samples |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (name, v) in [
        ("follower, target transport and planning", &split.middle_ms),
        (
            "  follower: pooled estimate, fix and Monte Carlo target",
            &split.compute_ms,
        ),
        ("  target transport", &split.target_ms),
        (
            "    (the same target's hop to the probe)",
            &split.target_probe_ms,
        ),
        ("  trajectory planning", &split.planning_ms),
    ] {
        let _ = writeln!(s, "{}", line(name, v));
    }
    if split.restarts > 0 || !split.unanswered.is_empty() {
        let _ = writeln!(
            s,
            "In the split run, processes started again: {}; receivers that did not \
             answer some measured rounds: {}.\n",
            split.restarts,
            split.unanswered.len()
        );
    }
    s.push('\n');
    if r.restarts > 0 {
        let _ = writeln!(
            s,
            "Processes that exited by themselves (a node that could not finish starting \
             within its start timeout) and were started again, as `ros2 launch`'s `respawn` \
             does: {}.\n",
            r.restarts
        );
    }
    if !r.unanswered.is_empty() {
        let list: Vec<String> = r
            .unanswered
            .iter()
            .map(|(uav, rounds)| format!("FY{uav:02} ({} of them)", rounds.len()))
            .collect();
        let _ = writeln!(
            s,
            "Receivers that did not answer some measured rounds: {}.\n",
            list.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "| node | processes | CPU % mean | CPU % max | RSS MiB mean | RSS MiB max |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (kind, v) in &r.usage {
        let n = v.len() as f64;
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
            kind.name(),
            v.len(),
            v.iter().map(|x| x.0).sum::<f64>() / n,
            v.iter().map(|x| x.0).fold(0.0, f64::max),
            v.iter().map(|x| x.1).sum::<f64>() / n,
            v.iter().map(|x| x.1).fold(0.0, f64::max),
        );
    }
    let total_cpu: f64 = r.usage.values().flatten().map(|x| x.0).sum();
    let total_rss: f64 = r.usage.values().flatten().map(|x| x.1).sum();
    let _ = writeln!(
        s,
        "\nAll nodes together: {total_cpu:.0} % CPU (of 200 % on 2 cores), {total_rss:.0} MiB resident.\n"
    );
    s
}

/// DDS participants of `clusters` in processes of `per`: the fake formation,
/// the leader and the probe's two, plus the flying UAVs' (8 per cluster).
fn participants(per: ProcessPer, clusters: usize) -> usize {
    4 + clusters
        * match per {
            ProcessPer::Node => 2 * 8,
            ProcessPer::Uav => 8,
            ProcessPer::Cluster => 1,
        }
}

/// Whether `clusters` in processes of `per` stay within the RTPS limit of 120
/// participants per domain and host.
fn fits_rtps(per: ProcessPer, clusters: usize) -> bool {
    participants(per, clusters) <= 120
}

/// Whether one process per node would exceed the RTPS participant limit.
fn needs_composition(clusters: usize) -> bool {
    !fits_rtps(ProcessPer::Node, clusters)
}

/// One process per node while that fits; beyond, one process per cluster.
fn composition_for(clusters: usize) -> ProcessPer {
    if needs_composition(clusters) {
        ProcessPer::Cluster
    } else {
        ProcessPer::Node
    }
}

fn sustained(r: &Report) -> bool {
    let rates = sorted(r.rate_hz.clone());
    let jitter = sorted(r.jitter_ms.clone());
    rates
        .first()
        .is_some_and(|&lo| lo >= 0.95 * setpoint_rate_hz())
        && percentile(&jitter, 0.99) <= 2.0
        && r.asked > 0
        && r.answered == r.asked
}

/// The same run with `pooled: false`: each follower fixes itself from its own
/// bearings, so no follower reads another's bearings or target.
fn unpooled_markdown(r: &Report) -> String {
    let p50 = |v: &[f64]| percentile(&sorted(v.to_vec()), 0.5);
    let total = sorted(r.total_ms.clone());
    format!(
        "### The same {} cluster(s) with `pooled: false`\n\n\
         Each follower fixes itself from its own bearings: it reads no other \
         member's bearings or target, so a round's burst carries a fraction of the \
         samples and acknowledgements.{}\n\n\
         | latency, ms | p50 | p99 | samples |\n|---|---|---|---|\n\
         | bearings published -> first setpoint of the new plan received | {:.3} | {:.3} | {} |\n\
         | stages at p50: bearings / follower / target / planning / setpoint | {:.3} / {:.3} / {:.3} / {:.3} / {:.3} | | |\n\n",
        r.clusters,
        timing_note(r),
        percentile(&total, 0.5),
        percentile(&total, 0.99),
        total.len(),
        p50(&r.bearings_ms),
        p50(&r.compute_ms),
        p50(&r.target_ms),
        p50(&r.planning_ms),
        p50(&r.setpoint_ms),
    )
}

/// Says when a run's nodes logged their timing lines, which its figures include.
fn timing_note(r: &Report) -> &'static str {
    if r.timing {
        " With the timing lines logged, as the split runs above (compare it with their p50)."
    } else {
        ""
    }
}

fn composed_markdown(on: &Report, off: &Report) -> String {
    let p50 = |v: &[f64]| percentile(&sorted(v.to_vec()), 0.5);
    let row = |what: &str, r: &Report| {
        let total = sorted(r.total_ms.clone());
        let jitter = sorted(r.jitter_ms.clone());
        format!(
            "| {what} | {} | {:.3} | {:.3} | {:.3} / {:.3} / {:.3} / {:.3} / {:.3} | {:.3} | {} |\n",
            r.processes,
            percentile(&total, 0.5),
            percentile(&total, 0.99),
            p50(&r.bearings_ms),
            p50(&r.compute_ms),
            p50(&r.target_ms),
            p50(&r.planning_ms),
            p50(&r.setpoint_ms),
            percentile(&jitter, 0.99),
            total.len(),
        )
    };
    format!(
        "### The same {} cluster(s), each UAV's two nodes in one `uav_nodes` process\n\n\
         Pooled, the default parameters; one process per UAV, as on a UAV's own flight \
         computer. With intra-process communication (the default of `uav_nodes`) the \
         follower hands its target to the trajectory node in the process as well as \
         publishing it on DDS.{}\n\n\
         | target to the trajectory node | processes | p50, ms | p99, ms | stages at p50: bearings / follower / target / planning / setpoint | jitter p99, ms | samples |\n\
         |---|---|---|---|---|---|---|\n{}{}\n",
        on.clusters,
        timing_note(on),
        row("intra-process (`use_intra_process_comms: true`)", on),
        row("over DDS only (`use_intra_process_comms: false`)", off),
    )
}

/// Samples and spacing of the hop measurement.
const HOP_SAMPLES: u32 = 100;
const HOP_PERIOD_MS: u64 = 50;
const HOP_DOMAIN: u16 = 62;

/// One side of the hop measurement: `pub` writes `HOP_SAMPLES` targets stamped
/// when written, `sub` prints `samples p50 p99 max` of receipt - stamp, ms.
fn hop_role(role: &str, reliable: bool) {
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    runtime.block_on(async move {
        let discovery = discovery_from_env(Some("LOCALHOST"), None).expect("discovery");
        let (ctx, _) = dds::create_context(HOP_DOMAIN, &discovery).expect("a DDS context");
        let mut node = ctx
            .new_node(
                NodeName::new("/", &format!("hop_{role}")).expect("name"),
                NodeOptions::new(),
            )
            .expect("a node");
        let q = if reliable { qos::TARGET } else { qos::SETPOINT };
        let topic = node
            .create_topic(
                &Name::new("/", "hop").expect("name"),
                MessageTypeName::new(EndpointTarget::PACKAGE, EndpointTarget::NAME),
                &q,
            )
            .expect("a topic");
        if role == "pub" {
            let publisher = node
                .create_publisher::<EndpointTarget>(&topic, None)
                .expect("a writer");
            tokio::spawn(node.spinner().expect("a spinner").spin());
            // Discovery first: the reader is up before the first sample.
            tokio::time::sleep(Duration::from_secs(3)).await;
            for round in 0..HOP_SAMPLES {
                let mut m = EndpointTarget {
                    round,
                    ..EndpointTarget::default()
                };
                m.header.stamp = formation_keeping::wire::Time::from_secs_f64(now_s())
                    .expect("now is a valid stamp");
                let _ = publisher.publish(m);
                tokio::time::sleep(Duration::from_millis(HOP_PERIOD_MS)).await;
            }
        } else {
            let sub = retry(|| node.create_subscription::<EndpointTarget>(&topic, None));
            tokio::spawn(node.spinner().expect("a spinner").spin());
            let mut stream = Box::pin(sub.async_stream());
            let mut latency_ms = Vec::new();
            let deadline = tokio::time::Instant::now()
                + Duration::from_secs(5)
                + Duration::from_millis(HOP_PERIOD_MS * u64::from(HOP_SAMPLES));
            while let Ok(Some(Ok((m, _)))) = tokio::time::timeout_at(deadline, stream.next()).await
            {
                latency_ms.push((now_s() - m.header.stamp.as_secs_f64()) * 1e3);
                if latency_ms.len() == HOP_SAMPLES as usize {
                    break;
                }
            }
            let l = sorted(latency_ms);
            println!(
                "{} {} {} {}",
                l.len(),
                percentile(&l, 0.5),
                percentile(&l, 0.99),
                l.last().copied().unwrap_or(f64::NAN)
            );
        }
    });
}

/// The transport's floor: one hop between two otherwise idle processes, for
/// the target's QoS and the setpoint's.
fn hop_floor() -> String {
    let exe = std::env::current_exe().expect("the bench knows its path");
    let mut s = format!(
        "### One hop between two idle processes\n\n\
         The same RustDDS stack and QoS, one writer and one reader process and \
         nothing else running: {HOP_SAMPLES} targets {HOP_PERIOD_MS} ms apart, latency \
         from the stamp (written) to the reader's receipt.\n\n\
         | QoS | p50, ms | p99, ms | max, ms | samples |\n|---|---|---|---|---|\n"
    );
    for (label, q) in [
        (
            "reliable, transient local, keep last 1 (`/fyNN/target`)",
            "reliable",
        ),
        ("best effort, keep last 5 (`/fyNN/setpoint`)", "best"),
    ] {
        let side = |role: &str, out: Stdio| {
            Command::new(&exe)
                .args(["--hop-role", role, "--hop-qos", q])
                .stdout(out)
                .stderr(Stdio::null())
                .spawn()
                .expect("the bench starts itself")
        };
        let reader = side("sub", Stdio::piped());
        let mut writer = side("pub", Stdio::null());
        let _ = writer.wait();
        let line = reader
            .wait_with_output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default();
        let f: Vec<f64> = line
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        let at = |i: usize| f.get(i).copied().unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "| {label} | {:.3} | {:.3} | {:.3} | {} |",
            at(1),
            at(2),
            at(3),
            at(0)
        );
    }
    s.push('\n');
    s
}

/// The host's timer floor with nothing else running: [`spawn_floor`]
/// for `duration_s` before any node starts.
fn idle_floor_markdown(duration_s: f64) -> String {
    let floor = spawn_floor(duration_s).join().expect("the floor thread");
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### The host's own timer, idle\n\n\
         A bare thread of the bench sleeps to each deadline of a {} Hz grid for {duration_s:.0} s \
         before any node starts, with the time slice the nodes' setpoint threads ask for (since \
         session 25). Its |interval - period| is the floor any setpoint stream on this machine \
         starts from: on a VM it includes the hypervisor's wake of an idle vCPU.\n\n\
         | the host's timer, idle, ms | p50 | p99 | max | samples |\n|---|---|---|---|---|\n{}\n",
        setpoint_rate_hz(),
        line("abs(interval - period) of a bare 50 Hz thread", &floor)
    );
    s
}

fn main() {
    if reexec_in_namespace() {
        return;
    }
    if let Some(role) = args_value("--hop-role") {
        hop_role(
            &role,
            args_value("--hop-qos").as_deref() == Some("reliable"),
        );
        return;
    }
    let rounds: u32 = args_value("--rounds")
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    // `--process-per`: the composition of the main runs (`--clusters`), checked
    // before anything runs.
    let forced = match args_value("--process-per").as_deref() {
        None => None,
        Some("node") => Some(ProcessPer::Node),
        Some("uav") => Some(ProcessPer::Uav),
        Some("cluster") => Some(ProcessPer::Cluster),
        Some(other) => {
            eprintln!("--process-per {other}: expected node, uav or cluster");
            std::process::exit(2);
        }
    };
    let out = args_value("--out").unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/target/benchmarks_dds.md").to_string()
    });
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Over DDS: separate processes on loopback\n\n\
         `cargo bench --bench pipeline` (benches/pipeline.rs): release node executables, \
         one process per node, the demo's parameters (round every {ROUND_PERIOD_S} s, \
         the clusters' assignments spread over half of it (`cluster_stagger_fraction`, since \
         session 11), trajectories of 0.8 s, setpoints at {} Hz, 1000 Monte Carlo samples, \
         Table A1 clusters with 0.1 deg bearing noise), inside a private network namespace. A probe \
         subscribes every bearings and target topic on one participant, and every setpoint \
         topic on a second one, as a flight controller's bridge reads only setpoints (since \
         session 8; before, one participant read all three). Latency runs \
         from a bearing measurement's stamp (when the fake formation published it) to the \
         probe's receipt of the first setpoint of the plan it led to. The leader starts \
         the rounds after a warm-up for discovery (`--warmup-s`, by default 0.25 s per node; \
         since session 9), and CPU is counted from then on.\n",
        setpoint_rate_hz()
    );
    // The floor and the unpooled comparison first, before the large runs load
    // the machine; their sections follow the pooled runs in the report.
    let mut comparisons = String::new();
    let idle_floor_s = args_value("--idle-floor-s")
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(20.0);
    if idle_floor_s > 0.0 {
        let text = idle_floor_markdown(idle_floor_s);
        print!("{text}");
        md.push_str(&text);
    }
    if args_value("--hop").as_deref() != Some("off") {
        comparisons.push_str(&hop_floor());
    }
    for clusters in list("--unpooled", &[1]) {
        let unpooled = run(
            clusters,
            rounds,
            composition_for(clusters),
            false,
            true,
            true,
        );
        comparisons.push_str(&unpooled_markdown(&unpooled));
    }
    for clusters in list("--composed", &[1]) {
        let on = run(clusters, rounds, ProcessPer::Uav, true, true, true);
        let off = run(clusters, rounds, ProcessPer::Uav, true, false, true);
        comparisons.push_str(&composed_markdown(&on, &off));
    }
    for clusters in list("--clusters", &[1, 10]) {
        // Two participants per UAV fit the RTPS limit of 120 per host only for
        // small formations; beyond, each cluster's nodes share one process.
        let composition = match forced {
            Some(asked) if !fits_rtps(asked, clusters) => {
                eprintln!(
                    "{clusters} clusters as {} need more participants than RTPS allows: \
                     one process per cluster instead",
                    asked.describe()
                );
                composition_for(clusters)
            }
            Some(forced) => forced,
            None => composition_for(clusters),
        };
        // The figures without the timing lines, then the split with them.
        let r = run(clusters, rounds, composition, true, true, false);
        let split = run(clusters, rounds, composition, true, true, true);
        let text = markdown(&r, &split);
        print!("{text}");
        md.push_str(&text);
    }
    print!("{comparisons}");
    md.push_str(&comparisons);
    let sweep: Vec<(usize, ProcessPer)> = list("--sweep", &[1, 2, 3])
        .into_iter()
        .map(|c| (c, composition_for(c)))
        .chain(
            list("--sweep-per-cluster", &[1, 2, 5, 10])
                .into_iter()
                .map(|c| (c, ProcessPer::Cluster)),
        )
        .collect();
    if !sweep.is_empty() {
        let _ = writeln!(
            md,
            "### Scale: formations the 2-core machine sustains\n\n\
             Sustained means every UAV receives at least 95 % of 50 Hz, the jitter p99 is \
             at most 2 ms, and every receiver answers every round.\n\n\
             | clusters | UAVs | processes | latency p50 / p99, ms | jitter p99, ms | the host's floor p99, ms | lowest setpoint rate, Hz | answered | CPU % (all) | RSS MiB (all) | sustained |\n\
             |---|---|---|---|---|---|---|---|---|---|---|"
        );
        for (clusters, composition) in sweep {
            let r = run(clusters, rounds.min(5), composition, true, true, false);
            let total = sorted(r.total_ms.clone());
            let jitter = sorted(r.jitter_ms.clone());
            let floor = sorted(r.floor_jitter_ms.clone());
            let rates = sorted(r.rate_hz.clone());
            let cpu: f64 = r.usage.values().flatten().map(|x| x.0).sum();
            let rss: f64 = r.usage.values().flatten().map(|x| x.1).sum();
            let row = format!(
                "| {} | {} | {} ({}) | {:.2} / {:.2} | {:.2} | {:.2} | {:.1} | {} / {} | {:.0} | {:.0} | {} |",
                r.clusters,
                r.uavs,
                r.processes,
                match composition {
                    ProcessPer::Node => "one per node",
                    ProcessPer::Uav => "one per UAV",
                    ProcessPer::Cluster => "one per cluster",
                },
                percentile(&total, 0.5),
                percentile(&total, 0.99),
                percentile(&jitter, 0.99),
                percentile(&floor, 0.99),
                rates.first().copied().unwrap_or(f64::NAN),
                r.answered,
                r.asked,
                cpu,
                rss,
                if sustained(&r) { "yes" } else { "no" }
            );
            println!("{row}");
            let _ = writeln!(md, "{row}");
        }
        md.push('\n');
    }
    if let Err(e) = std::fs::write(&out, &md) {
        eprintln!("cannot write {out}: {e}");
        std::process::exit(1);
    }
    println!("written to {out}");
}
