//! Test idea: `formation demo`, as the README's main job, runs the whole system
//! over DDS (the fake formation, the leader, a follower and a trajectory node per
//! ring UAV) on the built-in Table A1 data set, converges, and exits 0 — here in a
//! private network namespace. A bad parameter is refused before any node starts.

mod netns;

use std::process::Command;

#[test]
fn the_demo_converges_on_table_a1_over_dds() {
    if !netns::enter("the_demo_converges_on_table_a1_over_dds") {
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--no-netns", "--rounds", "8"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("summary: converged"), "{stdout}");
    assert!(
        stdout.lines().filter(|l| l.starts_with("round")).count() >= 3,
        "{stdout}"
    );
}

#[test]
fn a_bad_demo_parameter_is_refused_before_anything_starts() {
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--no-netns", "--round-period-s", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("round_period_s"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "no node started: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}
