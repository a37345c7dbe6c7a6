//! `trajectory_node`: minimum-jerk setpoints to the UAV's endpoint target.
//! See `formation_keeping::nodes::trajectory_node`.

fn main() -> std::process::ExitCode {
    formation_keeping::ros::node::node_main(
        "trajectory_node",
        formation_keeping::nodes::trajectory_node::run,
    )
}
