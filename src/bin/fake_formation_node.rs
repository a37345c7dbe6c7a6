//! `fake_formation_node`: see `formation_keeping::nodes::fake_formation_node`.

use formation_keeping::nodes::fake_formation_node::run;
use formation_keeping::ros::node::NodeSetup;
use std::process::ExitCode;

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let setup = match NodeSetup::from_env(&argv, "fake_formation_node") {
        Ok(s) => s,
        Err(e) => {
            eprintln!("fake_formation_node: {e}");
            return ExitCode::from(2);
        }
    };
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("fake_formation_node: cannot start the async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    match runtime.block_on(run(setup)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fake_formation_node: {e}");
            ExitCode::from(2)
        }
    }
}
