//! `leader_assignment_node`: the rounds: who transmits, who listens to whom.
//! See `formation_keeping::nodes::leader_node`.

fn main() -> std::process::ExitCode {
    formation_keeping::ros::node::node_main(
        "leader_assignment_node",
        formation_keeping::nodes::leader_node::run,
    )
}
