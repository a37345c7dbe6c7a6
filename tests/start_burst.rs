//! Processes that create hundreds of endpoints at once while they discover
//! each other all finish starting.
//!
//! RustDDS 0.15.1 deadlocked such a participant: its discovery thread sent on
//! its bounded notification channel while it held the discovery database's
//! read lock, a node thread waited for the write lock, and the event loop (the
//! channel's only reader) queued for a read lock behind it. A composed
//! `uav_nodes` then never started some of its nodes (in the pipeline bench, 3
//! of 5 two-cluster runs; here, in debug, 1 trial in 3). The vendored copy (vendor/rustdds/PATCHED.md)
//! releases the lock before it sends. The other DDS tests retry a start that
//! stalls; this one does not: every trial must start every node.

mod netns;
mod procs;

use procs::Procs;
use std::time::Duration;

const DOMAIN: u16 = 41;

/// Each trial starts the fake formation and two clusters' `uav_nodes` (eight
/// UAVs each, sixteen nodes on one participant) at the same instant.
const TRIALS: usize = 8;

#[test]
fn two_cluster_processes_started_together_start_every_node() {
    if !netns::enter("two_cluster_processes_started_together_start_every_node") {
        return;
    }
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    let domain = DOMAIN.to_string();
    let env = [("ROS_DOMAIN_ID", domain.as_str())];
    let ros = |own: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["--ros-args", "--params-file", params, "-p"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.push("formation.clusters:=2".into());
        v.extend(own.iter().map(|s| s.to_string()));
        v
    };
    for trial in 1..=TRIALS {
        let mut procs = Procs::new("start_burst");
        // Each process: its index, its name and the lines it logs once started.
        let mut expected: Vec<(usize, String, Vec<String>)> = Vec::new();
        let name = "fake formation".to_string();
        let k = procs.spawn(
            &name,
            env!("CARGO_BIN_EXE_fake_formation_node"),
            &ros(&[]),
            &env,
        );
        expected.push((k, name, vec!["simulating".to_string()]));
        for cluster in 0..2u16 {
            let ids: Vec<u16> = (2..=9).map(|i| 10 * cluster + i).collect();
            let list = ids
                .iter()
                .map(u16::to_string)
                .collect::<Vec<_>>()
                .join(", ");
            let which = format!("uav_ids:=[{list}]");
            let name = format!("cluster {cluster} uav_nodes");
            let k = procs.spawn(
                &name,
                env!("CARGO_BIN_EXE_uav_nodes"),
                &ros(&["-p", &which]),
                &env,
            );
            let lines = ids
                .iter()
                .flat_map(|id| {
                    [
                        format!("following as FY{id:02}"),
                        format!("flying FY{id:02}"),
                    ]
                })
                .collect();
            expected.push((k, name, lines));
        }
        let expected_refs: Vec<(usize, Vec<&str>)> = expected
            .iter()
            .map(|(k, _, lines)| (*k, lines.iter().map(String::as_str).collect()))
            .collect();
        let began = std::time::Instant::now();
        let missing = procs.wait_started(&expected_refs, Duration::from_secs(45));
        // The margin to the 45 s, for a slow machine's log.
        println!(
            "trial {trial}: started in {:.2} s",
            began.elapsed().as_secs_f64()
        );
        let unfinished: Vec<String> = expected_refs
            .iter()
            .zip(&expected)
            .map(|((k, lines), (_, name, _))| {
                let absent = procs::missing_lines(&procs.log(*k), lines);
                format!("{name}: {absent:?}")
            })
            .collect();
        let logs = procs.logs();
        procs.stop();
        assert!(
            missing.is_empty(),
            "trial {trial} of {TRIALS}: {missing:?} never finished starting in 45 s \
             (start lines not logged: {unfinished:?})\n{logs}"
        );
    }
}
