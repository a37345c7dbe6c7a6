//! `uav_nodes`: one UAV's `follower_node` and `trajectory_node` composed in one
//! process on one DDS participant (two when secured: see below), as a ROS 2
//! component container composes nodes. RTPS numbers at most 120 participants
//! per domain and host, so a formation of more than about 55 UAVs on one
//! machine runs this instead of two processes per UAV. Takes the two nodes' parameters (`uav_id` and the rest) in
//! one `--ros-args`; the nodes keep their own names.
//!
//! The follower hands each target to the trajectory node in the process, as
//! rclcpp's intra-process communication does, besides publishing it on DDS
//! (`src/nodes/intra.rs`): the UAV's plan does not wait for a DDS hop.
//! `-p use_intra_process_comms:=false` leaves the trajectory node on the DDS
//! copy alone.
//!
//! Composed with `uav_ids`, the trajectory nodes also read each other's
//! planned paths (for the minimum-separation check) in the process rather
//! than over DDS (`PlanBoard` in `src/nodes/intra.rs`), as well as publishing
//! them; `use_intra_process_comms:=false` puts them back on DDS.
//!
//! Composed with `uav_ids`, the followers of one cluster pool each round once
//! between them (`formation_keeping::cooperative::SharedRounds`): their
//! estimators hold the same state to the bit, so one solves the round and the
//! others take a copy. `-p share_pooled_rounds:=false` has each solve its own.
//!
//! The followers run on two tokio workers, the trajectory nodes on a third
//! (thread `setpoints`): a 50 Hz setpoint timer then never waits for a
//! follower's pooled round and Monte Carlo target to yield a worker.
//!
//! `-p uav_ids:=[12,13,14]` (instead of `uav_id`, and without `__ns`) composes
//! several UAVs' nodes on the one participant, each UAV's pair in the
//! namespace `/fyNN`, as the demo names them:
//! a simulation of many UAVs on one machine then runs a few participants
//! instead of one per UAV (RustDDS's discovery traffic grows with the square
//! of the participants; benches/dds_notes.md). Not for more than one UAV
//! under DDS Security, whose participants do not deliver to themselves.

use formation_keeping::config::ParamReader;
use formation_keeping::cooperative::SharedRounds;
use formation_keeping::nodes::{follower_node, intra, trajectory_node};
use formation_keeping::params::ParamValue;
use formation_keeping::ros::node::{shutdown_signal, ExitDeadline, NodeSetup, SHUTDOWN_GRACE};
use formation_keeping::ros::security::SecurityPlan;
use futures::StreamExt;
use std::process::ExitCode;

/// A container's options, not the nodes' parameters (as in rclcpp); given to
/// either node (`-p trajectory_node:use_intra_process_comms:=false`).
const INTRA: &str = "use_intra_process_comms";
const UAV_IDS: &str = "uav_ids";
const SHARE: &str = "share_pooled_rounds";
/// The container's options, taken out of both nodes' parameters.
const CONTAINER_OPTIONS: [&str; 3] = [INTRA, SHARE, UAV_IDS];

/// One UAV's two nodes and the in-process link between them.
struct Uav {
    follower: NodeSetup,
    trajectory: NodeSetup,
    handing: Option<intra::TargetSender>,
    taking: Option<intra::TargetReceiver>,
    /// The pooled rounds of the followers composed in the process.
    rounds: Option<SharedRounds>,
    /// The planned paths of the trajectory nodes composed in the process.
    plans: Option<intra::PlanBoard>,
}

fn main() -> ExitCode {
    if let Err(e) = formation_keeping::ros::dds_log::install_from_env() {
        eprintln!("uav_nodes: {e}");
        return ExitCode::from(2);
    }
    let argv = match formation_keeping::ros_args::utf8_args(std::env::args_os().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("uav_nodes: {e}");
            return ExitCode::from(2);
        }
    };
    let mut uavs = match compose(&argv) {
        Ok(u) => u,
        Err(e) => {
            eprintln!("uav_nodes: {e}");
            return ExitCode::from(2);
        }
    };
    let Some(first) = uavs.first() else {
        eprintln!("uav_nodes: no UAV to run");
        return ExitCode::from(2);
    };
    // Ctrl-C and SIGTERM are handled from here on, as in every node (and as
    // rclcpp::init installs its handlers before any node exists): a stop
    // while the shared participant is made (seconds when secured or under a
    // discovery burst) killed the process by the signal, its queued log
    // lines lost, where it now stops within SHUTDOWN_GRACE with status 0.
    formation_keeping::ros::node::catch_stop_signals();
    // Test hook, never set in use: stall before the shared context this long
    // (tests/follower_node.rs stops the process there).
    if let Some(stall_s) = std::env::var("FORMATION_KEEPING_TEST_STALL_CONTEXT_S")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
    {
        std::thread::sleep(std::time::Duration::from_secs_f64(stall_s.min(3600.0)));
    }
    // The process's log file before the shared context, so that its
    // warnings are in it (each node reports a file it could not make).
    if first.follower.args.external_lib_logs {
        let _ = formation_keeping::ros::log_file::open(
            &formation_keeping::ros::log_file::file_name_for(
                first.follower.args.log_file_name.as_deref(),
                "uav_nodes",
            ),
        );
    }
    let context = match first.follower.create_context() {
        Ok((c, notes)) => {
            for w in notes.warnings {
                eprintln!("uav_nodes: {w}");
                formation_keeping::ros::log_file::write_line(&format!("uav_nodes: {w}"), false);
            }
            c
        }
        Err(e) => {
            eprintln!("uav_nodes: {e}");
            formation_keeping::ros::log_file::write_line_and_flush(&format!("uav_nodes: {e}"));
            return ExitCode::from(2);
        }
    };
    for uav in &mut uavs {
        // A secured RustDDS 0.15.1 participant never delivers its own writers'
        // samples to its own readers (tests/security.rs
        // `a_secured_participant_hears_others_but_not_itself`). The trajectory
        // node's only topic from its own follower is the target: with the
        // target handed over in the process, the nodes share one participant,
        // secured or not; secured without it, each node gets a participant of
        // its own (`run_composed` creates it).
        if uav.taking.is_some() || !matches!(uav.follower.security, SecurityPlan::Enclave { .. }) {
            uav.trajectory.context = Some(context.clone());
        }
        uav.follower.context = Some(context.clone());
    }
    drop(context);
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("uav_nodes: cannot start the async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    // The trajectory nodes' 50 Hz setpoint timers on a worker of their own: on
    // the followers' two, a timer that falls due while both run a follower's
    // pooled round and Monte Carlo target (about 0.5 ms each, eight of them in
    // a cluster's burst) waits for one to finish, since tokio does not
    // preempt a task; the kernel does preempt a thread.
    //
    // The UAVs' streams keep one phase (`trajectory_node::SetpointClock`), so
    // a tick's setpoints are written in one burst on this worker; it wakes
    // RustDDS's event loop once, when the burst is over and the worker parks,
    // and the event loop then sends the burst's samples bound for one reader's
    // address in one datagram (vendor/rustdds/PATCHED.md): one datagram per
    // tick and receiver instead of one per UAV.
    let setpoint_runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("setpoints")
        .on_thread_start(formation_keeping::nodes::setpoint_clock::ask_for_short_slices_or_say_so)
        // Deferral starts at the worker's first park: the runtime's blocking
        // threads (which run `on_thread_start` too) never park, so they must
        // never defer.
        .on_thread_park(|| {
            ros2_client::dds::rustdds::flush_deferred_writer_wakes();
            ros2_client::dds::rustdds::defer_writer_wakes_on_this_thread();
        })
        .on_thread_stop(ros2_client::dds::rustdds::flush_deferred_writer_wakes)
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("uav_nodes: cannot start the setpoints' async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    let setpoints = setpoint_runtime.handle().clone();
    let outcome: Result<(), String> = runtime.block_on(async {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let stop = |rx: tokio::sync::watch::Receiver<bool>| async move {
            let mut rx = rx;
            let _ = rx.wait_for(|v| *v).await;
        };
        tokio::spawn(async move {
            shutdown_signal().await;
            let _ = stop_tx.send(true);
        });
        let mut nodes = futures::stream::FuturesUnordered::new();
        for uav in uavs {
            nodes.push(tokio::spawn(follower_node::run_composed(
                uav.follower,
                stop(stop_rx.clone()),
                uav.handing,
                uav.rounds,
            )));
            let trajectory = trajectory_node::run_composed(
                uav.trajectory,
                stop(stop_rx.clone()),
                uav.taking,
                uav.plans,
            );
            nodes.push(setpoints.spawn(trajectory));
        }
        // The first node that cannot start stops the process.
        while let Some(ended) = nodes.next().await {
            match ended {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(e.to_string()),
                Err(e) => return Err(format!("a node's task ended abnormally: {e}")),
            }
        }
        Ok(())
    });
    match outcome {
        Ok(()) => {
            formation_keeping::ros::log_file::flush();
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("uav_nodes: {e}");
            formation_keeping::ros::log_file::write_line_and_flush(&format!("uav_nodes: {e}"));
            // The other nodes are still up: dropping the runtime tears their
            // participant down, which can hang joining RustDDS's threads.
            let _deadline = ExitDeadline::arm(SHUTDOWN_GRACE, || {
                formation_keeping::ros::log_file::flush();
                std::process::exit(2)
            });
            drop(setpoint_runtime);
            drop(runtime);
            ExitCode::from(2)
        }
    }
}

/// Reads the command line into the UAVs to run: the one `uav_id` names, or
/// one per `uav_ids` entry.
fn compose(argv: &[String]) -> Result<Vec<Uav>, String> {
    let (mut follower, mut trajectory) = pair(argv)?;
    // A switch given to either node; false wins.
    let switch = |name| -> Result<bool, String> {
        let on = |params| ParamReader::new(params).boolean(name, true);
        Ok(on(&follower.args.params).map_err(|e| e.to_string())?
            && on(&trajectory.args.params).map_err(|e| e.to_string())?)
    };
    let intra_process = switch(INTRA)?;
    let share = switch(SHARE)?;
    let ids = |params| ParamReader::new(params).uav_ids();
    let follower_ids = ids(&follower.args.params).map_err(|e| e.to_string())?;
    let trajectory_ids = ids(&trajectory.args.params).map_err(|e| e.to_string())?;
    for s in [&mut follower, &mut trajectory] {
        for option in CONTAINER_OPTIONS {
            s.args.params.remove(option);
        }
    }
    let link = || match intra_process.then(intra::target_link) {
        Some((tx, rx)) => (Some(tx), Some(rx)),
        None => (None, None),
    };
    let ids = match (follower_ids, trajectory_ids) {
        (None, None) => {
            let (handing, taking) = link();
            return Ok(vec![Uav {
                follower,
                trajectory,
                handing,
                taking,
                rounds: None,
                plans: None,
            }]);
        }
        (Some(f), Some(t)) if f == t => f,
        (f, t) => {
            return Err(format!(
                "parameter '{UAV_IDS}' differs between follower_node ({f:?}) and \
                 trajectory_node ({t:?}): give it to both nodes alike"
            ))
        }
    };
    if follower.args.params.contains_key("uav_id") || trajectory.args.params.contains_key("uav_id")
    {
        return Err(format!(
            "parameters 'uav_id' and '{UAV_IDS}' are both given: '{UAV_IDS}' names every \
             UAV this process runs"
        ));
    }
    if ids.len() > 1 && matches!(follower.security, SecurityPlan::Enclave { .. }) {
        return Err(format!(
            "parameter '{UAV_IDS}' = {ids:?} composes {} UAVs on one participant, but a \
             secured RustDDS participant never delivers its own samples to its own readers \
             and pooled followers read each other: under DDS Security run one uav_nodes \
             per UAV",
            ids.len()
        ));
    }
    // The cluster's topics are absolute (`/fyNN/...`, `/formation/...`): a
    // namespace above the UAVs' would leave them talking to no one.
    for s in [&follower, &trajectory] {
        if s.args.namespace != "/" {
            return Err(format!(
                "parameter '{UAV_IDS}' puts each UAV's nodes in /fyNN, but {} was given \
                 the namespace '{}': drop the __ns remapping (or run one uav_nodes per \
                 UAV with uav_id)",
                s.args.node_name, s.args.namespace
            ));
        }
    }
    let rounds = (share && ids.len() > 1).then(SharedRounds::default);
    let plans = (intra_process && ids.len() > 1).then(|| intra::PlanBoard::new(ids.clone()));
    let mut uavs = Vec::with_capacity(ids.len());
    for id in ids {
        // Parsed again with the UAV's namespace as the first rule (the first
        // `__ns` rule wins), so that parameter files match the nodes' real
        // names (`/fy05/follower_node:`, `/fy05/**:`), as for one UAV.
        let mut own = argv.to_vec();
        let rule = ["-r".to_string(), format!("__ns:=/fy{id:02}")];
        match own.iter().position(|a| a == "--ros-args") {
            Some(i) => {
                own.splice(i + 1..i + 1, rule);
            }
            None => {
                own.push("--ros-args".into());
                own.extend(rule);
            }
        }
        let mut pair = pair(&own)?;
        for s in [&mut pair.0, &mut pair.1] {
            for option in CONTAINER_OPTIONS {
                s.args.params.remove(option);
            }
            s.args
                .params
                .insert("uav_id".into(), ParamValue::Integer(i64::from(id)));
        }
        // Every UAV's parameters are checked before any participant exists:
        // a process of several UAVs refuses at start (exit 2) as one of one does.
        follower_node::follower_from_params(&pair.0.args.params)
            .map_err(|e| format!("FY{id:02}: {e}"))?;
        trajectory_node::TrajectoryParams::from_params(&pair.1.args.params)
            .map_err(|e| format!("FY{id:02}: {e}"))?;
        let (handing, taking) = link();
        uavs.push(Uav {
            follower: pair.0,
            trajectory: pair.1,
            handing,
            taking,
            rounds: rounds.clone(),
            plans: plans.clone(),
        });
    }
    Ok(uavs)
}

/// The follower's and the trajectory node's setups from one command line.
fn pair(argv: &[String]) -> Result<(NodeSetup, NodeSetup), String> {
    let setup = |name: &str| NodeSetup::from_env(argv, name).map_err(|e| e.to_string());
    Ok((setup("follower_node")?, setup("trajectory_node")?))
}
