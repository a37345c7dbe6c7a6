//! `fake_formation_node`: the simulated formation for tests and the demo.
//! See `formation_keeping::nodes::fake_formation_node`.

fn main() -> std::process::ExitCode {
    formation_keeping::ros::node::node_main(
        "fake_formation_node",
        formation_keeping::nodes::fake_formation_node::run,
    )
}
