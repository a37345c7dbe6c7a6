//! Test idea: `formation demo`, as the README's main job, runs the whole system
//! over DDS (the fake formation, the leader, a follower and a trajectory node per
//! ring UAV) on the built-in Table A1 data set, converges, and exits 0 — here in a
//! private network namespace — with a line a round (none with `--quiet`) and, with
//! `--svg`, the picture of the run. A bad parameter is refused before any node
//! starts.

mod netns;

use std::process::Command;

#[test]
fn the_demo_converges_on_table_a1_over_dds() {
    if !netns::enter("the_demo_converges_on_table_a1_over_dds") {
        return;
    }
    let svg = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo.svg");
    let _ = std::fs::remove_file(&svg);
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--no-netns", "--rounds", "8", "--svg"])
        .arg(&svg)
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
    let rounds = stdout.lines().filter(|l| l.starts_with("round")).count();
    assert!(rounds >= 3, "{stdout}");
    // The picture of the run: the demo's title, a trajectory polyline for each
    // UAV the nodes moved (all but the two anchors), a transmitter mark for each
    // transmitter of the rounds printed.
    let svg = std::fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let texts: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| Some(n.text()?.trim()))
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("formation demo over DDS: 10 UAVs")),
        "{texts:?}"
    );
    assert!(
        texts.contains(&"position error (m), log scale"),
        "{texts:?}"
    );
    let stroke = |rgb: (u8, u8, u8), tag: &str, attr: &str| {
        let c = format!("#{:02X}{:02X}{:02X}", rgb.0, rgb.1, rgb.2);
        doc.descendants()
            .filter(|n| n.has_tag_name(tag) && n.attribute(attr) == Some(c.as_str()))
            .count()
    };
    use formation_keeping::plot::{TRAJECTORY_RGB, TRANSMITTER_RGB};
    assert_eq!(stroke(TRAJECTORY_RGB, "polyline", "stroke"), 8 + 1);
    let transmitters: usize = stdout
        .lines()
        .filter(|l| l.starts_with("round"))
        .map(|l| l.split_whitespace().filter(|w| w.starts_with("FY")).count())
        .sum();
    assert_eq!(stroke(TRANSMITTER_RGB, "rect", "fill"), transmitters);
}

#[test]
fn a_quiet_demo_prints_no_round_lines() {
    if !netns::enter("a_quiet_demo_prints_no_round_lines") {
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--no-netns", "--rounds", "8", "--quiet"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("summary: converged"), "{stdout}");
    assert!(!stdout.lines().any(|l| l.starts_with("round")), "{stdout}");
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
    // A bad value in one UAV's own section of the file, too: that node
    // would have failed alone, the demo going on without it.
    let dir = std::env::temp_dir().join(format!("demo-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.yaml");
    std::fs::write(
        &file,
        format!(
            "{}/fy03/follower_node:\n  ros__parameters:\n    pool_timeout_s: -1.0\n",
            formation_keeping::config::TABLE_A1_YAML
        ),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--no-netns", "--config"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("pool_timeout_s"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    // One the node checks only as it starts: a travelling world frame whose
    // epoch is long past, in one trajectory node's section.
    std::fs::write(
        &file,
        format!(
            "{}/fy04/trajectory_node:\n  ros__parameters:\n    world:\n      \
             velocity_mps: [1000.0, 0.0, 0.0]\n      epoch_s: 1.0\n",
            formation_keeping::config::TABLE_A1_YAML
        ),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--no-netns", "--config"])
        .arg(&file)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("world.epoch_s"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

/// Test idea: with rounds every 0.3 s and flights of 0.8 s, the leader holds
/// the cluster back while it flies, so round numbers go by that the cluster
/// never flies. `--rounds 4` still runs 4 rounds of the cluster: 5 round
/// lines (each shows the formation before its round: the fifth, after the
/// fourth flown; before, the demo stopped at the fourth line, after 3 rounds
/// flown), the last numbered past 5 (before that, the demo stopped at round
/// number 4, after 2 rounds flown). Under noise the formation does not reach the
/// 1e-6 m tolerance, so the run is not converged and exits non-zero.
#[test]
fn the_demo_counts_the_rounds_a_cluster_flies_not_the_round_numbers() {
    if !netns::enter("the_demo_counts_the_rounds_a_cluster_flies_not_the_round_numbers") {
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args([
            "demo",
            "--no-netns",
            "--rounds",
            "4",
            "--round-period-s",
            "0.3",
            "--noise-deg",
            "0.1",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    let numbers: Vec<u32> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("round"))
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect();
    assert_eq!(numbers.len(), 5, "{stdout}");
    assert!(numbers[4] > 5, "no round was held: {stdout}");
    assert!(stdout.contains("summary: NOT converged"), "{stdout}");
    assert!(!out.status.success(), "{stdout}");
}

/// Test idea: the demo did not handle Ctrl-C: the signal killed it, with no
/// summary and its nodes' last log lines lost. It now stops its nodes and
/// gives the summary, within the shutdown grace.
#[test]
fn an_interrupted_demo_stops_its_nodes_and_gives_the_summary() {
    if !netns::enter("an_interrupted_demo_stops_its_nodes_and_gives_the_summary") {
        return;
    }
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args([
            "demo",
            "--no-netns",
            "--rounds",
            "1000",
            "--tolerance-m",
            "0",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let mut seen = until_the_first_round(&mut lines);
    let interrupted_at = std::time::Instant::now();
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    seen.extend(lines.map(Result::unwrap));
    let status = child.wait().unwrap();
    let text = seen.join("\n");
    println!("{text}");
    assert!(status.code().is_some(), "exited by itself: {status:?}");
    assert!(
        interrupted_at.elapsed() < std::time::Duration::from_secs(5),
        "{:?}",
        interrupted_at.elapsed()
    );
    assert!(text.contains("interrupted: stopping the nodes"), "{text}");
    assert!(text.contains("summary: NOT converged"), "{text}");
    assert!(!text.contains("did not stop"), "{text}");
    // Not converged, so not success, however the stop ended.
    assert_eq!(status.code(), Some(1), "{status:?}");
}

/// Test idea: the demo re-runs itself in a private network namespace, and
/// the parent waited for it without handling signals: a SIGTERM killed the
/// parent at once and left the demo flying on, orphaned, its summary and
/// status lost. The parent now passes the signal on and exits with the
/// demo's status.
#[test]
fn a_signal_to_the_demo_reaches_it_in_its_namespace() {
    if !netns::enter("a_signal_to_the_demo_reaches_it_in_its_namespace") {
        return;
    }
    use std::io::BufRead;
    use std::os::unix::process::CommandExt;
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["demo", "--rounds", "1000", "--tolerance-m", "0"])
        .env_remove("FORMATION_DEMO_IN_PRIVATE_NETNS")
        // Its own process group, which the demo in the namespace inherits.
        .process_group(0)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let mut seen = until_the_first_round(&mut lines);
    let signalled_at = std::time::Instant::now();
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    // Should the signal not reach the demo, it would fly its 1000 rounds on
    // (the pipe held open): stopped here after 20 s, and the test fails.
    let group = format!("-{}", child.id());
    std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_secs(20));
        let _ = Command::new("kill").args(["-KILL", "--", &group]).status();
    });
    seen.extend(lines.map(Result::unwrap));
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    let text = seen.join("\n");
    println!("{text}\n{stderr}");
    assert!(
        !stderr.contains("no private network namespace"),
        "ran in its namespace: {stderr}"
    );
    assert!(text.contains("interrupted: stopping the nodes"), "{text}");
    assert!(text.contains("summary: NOT converged"), "{text}");
    assert_eq!(status.code(), Some(1), "the demo's own status: {status:?}");
    assert!(
        signalled_at.elapsed() < std::time::Duration::from_secs(5),
        "{:?}",
        signalled_at.elapsed()
    );
}

/// Test idea: `demo --config` put the flags' defaults over the file (noise 0,
/// seed 0, a 1.5 s period), and read only the file's `/**` section: a file
/// asking for noise ran noise-free and "converged", and a node's own section
/// never applied. A flag now overrides the file only when given, and each
/// node reads its own section as with `--params-file`.
#[test]
fn the_demo_takes_its_configuration_from_the_file_unless_a_flag_says_otherwise() {
    if !netns::enter("the_demo_takes_its_configuration_from_the_file_unless_a_flag_says_otherwise")
    {
        return;
    }
    let table = formation_keeping::config::TABLE_A1_YAML;
    assert!(table.contains("bearing_noise_deg: 0.0"));
    let text = format!(
        "{}/leader_assignment_node:\n  ros__parameters:\n    round_period_s: 0.7\n",
        table.replace("bearing_noise_deg: 0.0", "bearing_noise_deg: 0.2")
    );
    let dir = std::env::temp_dir().join(format!("demo-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("noisy.yaml");
    std::fs::write(&file, text).unwrap();
    let run = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_formation"))
            .args(["demo", "--no-netns", "--quiet", "--rounds", "6", "--config"])
            .arg(&file)
            .args(extra)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        println!("{stdout}");
        (out.status.code(), stdout)
    };
    // The file's noise and the leader's own period.
    let (code, stdout) = run(&[]);
    assert!(stdout.contains("a round every 0.7 s"), "{stdout}");
    assert!(stdout.contains("summary: NOT converged"), "{stdout}");
    assert_eq!(code, Some(1));
    // Flags given win.
    let (code, stdout) = run(&["--noise-deg", "0", "--round-period-s", "1.2"]);
    assert!(stdout.contains("a round every 1.2 s"), "{stdout}");
    assert!(stdout.contains("summary: converged"), "{stdout}");
    assert_eq!(code, Some(0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The demo's output lines up to and with its first round line.
fn until_the_first_round(lines: &mut impl Iterator<Item = std::io::Result<String>>) -> Vec<String> {
    let mut seen = Vec::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        let first_round = line.starts_with("round");
        seen.push(line);
        if first_round {
            break;
        }
    }
    seen
}
