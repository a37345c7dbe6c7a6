//! `follower_node`: one UAV's passive fix and Monte Carlo target.
//! See `formation_keeping::nodes::follower_node`.

fn main() -> std::process::ExitCode {
    formation_keeping::ros::node::node_main(
        "follower_node",
        formation_keeping::nodes::follower_node::run,
    )
}
