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

use formation_keeping::config::ParamReader;
use formation_keeping::nodes::{follower_node, intra, trajectory_node};
use formation_keeping::ros::node::{shutdown_signal, NodeSetup};
use formation_keeping::ros::security::SecurityPlan;
use std::process::ExitCode;

fn main() -> ExitCode {
    if let Err(e) = formation_keeping::ros::dds_log::install_from_env() {
        eprintln!("uav_nodes: {e}");
        return ExitCode::from(2);
    }
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let setup = |name: &str| NodeSetup::from_env(&argv, name);
    let (mut follower, mut trajectory) = match (setup("follower_node"), setup("trajectory_node")) {
        (Ok(f), Ok(t)) => (f, t),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("uav_nodes: {e}");
            return ExitCode::from(2);
        }
    };
    // A container's option, not either node's parameter (as in rclcpp); given
    // to either node (`-p trajectory_node:use_intra_process_comms:=false`),
    // false wins.
    const INTRA: &str = "use_intra_process_comms";
    let switch = |params| ParamReader::new(params).boolean(INTRA, true);
    let intra_process = match (
        switch(&follower.args.params),
        switch(&trajectory.args.params),
    ) {
        (Ok(f), Ok(t)) => f && t,
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("uav_nodes: {e}");
            return ExitCode::from(2);
        }
    };
    follower.args.params.remove(INTRA);
    trajectory.args.params.remove(INTRA);
    let (handing, taking) = match intra_process.then(intra::target_link) {
        Some((tx, rx)) => (Some(tx), Some(rx)),
        None => (None, None),
    };
    let context = match follower.create_context() {
        Ok((c, notes)) => {
            for w in notes.warnings {
                eprintln!("uav_nodes: {w}");
            }
            c
        }
        Err(e) => {
            eprintln!("uav_nodes: {e}");
            return ExitCode::from(2);
        }
    };
    // A secured RustDDS 0.15.1 participant never delivers its own writers'
    // samples to its own readers (tests/security.rs
    // `a_secured_participant_hears_others_but_not_itself`). The trajectory
    // node's only topic from its own follower is the target: with the target
    // handed over in the process, the nodes share one participant, secured or
    // not; secured without it, each node gets a participant of its own
    // (`run_composed` creates it).
    if intra_process || !matches!(follower.security, SecurityPlan::Enclave { .. }) {
        trajectory.context = Some(context.clone());
    }
    follower.context = Some(context);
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
    let outcome = runtime.block_on(async {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let stop = |rx: tokio::sync::watch::Receiver<bool>| async move {
            let mut rx = rx;
            let _ = rx.wait_for(|v| *v).await;
        };
        tokio::spawn(async move {
            shutdown_signal().await;
            let _ = stop_tx.send(true);
        });
        // The first node that cannot start stops the process.
        tokio::try_join!(
            follower_node::run_composed(follower, stop(stop_rx.clone()), handing),
            trajectory_node::run_composed(trajectory, stop(stop_rx), taking),
        )
    });
    match outcome {
        Ok(((), ())) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uav_nodes: {e}");
            ExitCode::from(2)
        }
    }
}
