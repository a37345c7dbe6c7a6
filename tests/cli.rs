//! The `formation` tool as a user runs it: a process, stdin, stdout, exit code.

use serde_json::Value;
use std::io::Write;
use std::process::{Command, Output, Stdio};

fn formation(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the formation binary starts");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn json_lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// Bearings a receiver at `p` with heading `psi` measures to `(id, x, y)` transmitters.
fn bearings(p: (f64, f64), psi: f64, tx: &[(u16, f64, f64)]) -> Vec<f64> {
    tx.iter()
        .map(|&(_, x, y)| {
            let b = (y - p.1).atan2(x - p.0) - psi;
            b.sin().atan2(b.cos())
        })
        .collect()
}

fn polar(rho: f64, deg: f64) -> (f64, f64) {
    (rho * deg.to_radians().cos(), rho * deg.to_radians().sin())
}

#[test]
fn fix_answers_every_line_and_survives_a_malformed_one() {
    let fy01 = polar(100.0, 0.0);
    let fy05 = polar(100.0, 160.0);
    let tx = [(0u16, 0.0, 0.0), (1, fy01.0, fy01.1), (5, fy05.0, fy05.1)];
    let truth = polar(98.0, 40.10);
    let b = bearings(truth, 0.3, &tx);
    let transmitters = r#"[{"id":0,"x":0.0,"y":0.0},{"id":1,"x":100.0,"y":0.0},{"id":5,"x":-93.96926207859083,"y":34.20201433256688}]"#;
    let signed = format!(
        r#"{{"transmitters":{transmitters},"bearings":[{{"id":0,"rad":{}}},{{"id":1,"rad":{}}},{{"id":5,"rad":{}}}],"sigma_rad":0.0,"prior":{{"x":76.6,"y":64.3}}}}"#,
        b[0], b[1], b[2]
    );
    let angle = |i: usize, j: usize| {
        let d = b[i] - b[j];
        d.sin().atan2(d.cos()).abs()
    };
    let unsigned = format!(
        r#"{{"transmitters":{transmitters},"angles":[{{"a":0,"b":1,"rad":{}}},{{"a":0,"b":5,"rad":{}}},{{"a":1,"b":5,"rad":{}}}],"prior":{{"x":76.6,"y":64.3}}}}"#,
        angle(0, 1),
        angle(0, 2),
        angle(1, 2)
    );
    let input = format!("{signed}\nthis is not json\n\n{unsigned}\n{{\"transmitters\":[]}}\n");
    let out = formation(&["fix"], &input);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json_lines(&out);
    assert_eq!(r.len(), 4, "one response per non-blank line");
    assert_eq!(r[0]["status"], "ok", "{}", r[0]);
    assert!((r[0]["x"].as_f64().unwrap() - truth.0).abs() < 1e-6);
    assert!((r[0]["y"].as_f64().unwrap() - truth.1).abs() < 1e-6);
    assert!((r[0]["heading"].as_f64().unwrap() - 0.3).abs() < 1e-9);
    assert_eq!(r[0]["ids"], serde_json::json!([0, 1, 5]));
    assert_eq!(r[0]["covariance"].as_array().unwrap().len(), 4);
    assert_eq!(r[1]["status"], "invalid_input");
    assert!(r[1]["error"].as_str().unwrap().len() > 5);
    assert_eq!(r[2]["status"], "ok", "{}", r[2]);
    assert!(
        r[2]["heading"].is_null(),
        "unsigned angles carry no heading"
    );
    assert!((r[2]["x"].as_f64().unwrap() - truth.0).abs() < 1e-6);
    assert_eq!(r[3]["status"], "invalid_input");
}

#[test]
fn fix_reports_statuses_by_name() {
    // Two bearings cannot fix three unknowns.
    let insufficient = r#"{"transmitters":[{"id":0,"x":0,"y":0},{"id":1,"x":100,"y":0}],"bearings":[{"id":0,"rad":1.0},{"id":1,"rad":2.0}],"prior":{"x":50,"y":50}}"#;
    // A bearing from a transmitter nobody listed.
    let unknown = r#"{"transmitters":[{"id":0,"x":0,"y":0},{"id":1,"x":100,"y":0},{"id":2,"x":0,"y":100}],"bearings":[{"id":0,"rad":1.0},{"id":1,"rad":2.0},{"id":7,"rad":3.0}],"prior":{"x":50,"y":50}}"#;
    let nan = r#"{"transmitters":[{"id":0,"x":0,"y":0},{"id":1,"x":100,"y":0},{"id":2,"x":0,"y":100}],"bearings":[{"id":0,"rad":1.0},{"id":1,"rad":2.0},{"id":2,"rad":3.0}],"sigma_rad":-1.0,"prior":{"x":50,"y":50}}"#;
    let out = formation(&["fix"], &format!("{insufficient}\n{unknown}\n{nan}\n"));
    let r = json_lines(&out);
    assert_eq!(r[0]["status"], "insufficient", "{}", r[0]);
    assert_eq!(r[1]["status"], "invalid_input", "{}", r[1]);
    assert!(r[1]["error"].as_str().unwrap().contains('7'), "{}", r[1]);
    assert_eq!(r[2]["status"], "invalid_input", "{}", r[2]);
}

#[test]
fn trajectory_plans_samples_and_reports_limits() {
    let out = formation(
        &["trajectory"],
        r#"{"times":[0,2,4.05],"waypoints":[[0,0],[10,5],[20,0]],"start_velocity":[1,0],"end_velocity":[1,0],"rate_hz":10}"#,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = &json_lines(&out)[0];
    let segments = v["segments"].as_array().unwrap();
    assert_eq!(segments.len(), 2);
    assert_eq!(segments[1]["t0"], 2.0);
    let coefficients = segments[0]["coefficients"].as_array().unwrap();
    assert_eq!(coefficients.len(), 2, "one row per axis");
    assert_eq!(coefficients[0].as_array().unwrap().len(), 6);
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.first().unwrap()["t"], 0.0);
    assert_eq!(
        samples.last().unwrap()["t"],
        4.05,
        "the arrival time is the last sample"
    );
    assert_eq!(samples.len(), 42, "0.0, 0.1, ..., 4.0 and the arrival 4.05");
    let last = samples.last().unwrap();
    assert!((last["p"][0].as_f64().unwrap() - 20.0).abs() < 1e-9);
    assert!((last["v"][0].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!(v["max_speed"].as_f64().unwrap() >= 1.0);
    assert!(v["max_accel"].as_f64().unwrap() > 0.0);
}

#[test]
fn trajectory_rejects_bad_input_with_a_reason() {
    let out = formation(
        &["trajectory"],
        r#"{"times":[0,0],"waypoints":[[0,0],[1,1]]}"#,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(!String::from_utf8_lossy(&out.stderr).is_empty());
}

#[test]
fn plan_json_has_the_promised_fields_and_a_summary() {
    let out = formation(&["plan", "--json", "--rounds", "3"], "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 4, "three rounds and a summary");
    for (k, l) in lines[..3].iter().enumerate() {
        assert_eq!(l["round"], k as u64 + 1);
        for field in [
            "transmitters",
            "max_radial_error_m",
            "max_angular_error_deg",
            "rms_position_error_m",
            "max_position_error_m",
        ] {
            assert!(!l[field].is_null(), "round {k} lacks {field}: {l}");
        }
        let tx = l["transmitters"].as_array().unwrap();
        assert_eq!(tx[0], 0, "FY00 always transmits");
        assert!(tx.len() <= 4, "FY00 and at most K = 3 ring UAVs");
    }
    let s = &lines[3]["summary"];
    assert_eq!(s["rounds"], 3);
    assert_eq!(s["scheme"], "cooperative", "the default scheme");
    assert!(
        s["final"]["rms_position_error_m"].as_f64().unwrap()
            < s["initial"]["rms_position_error_m"].as_f64().unwrap()
    );
}

#[test]
fn plan_flags_are_validated_as_the_parameters_they_set() {
    let out = formation(&["plan", "--noise-deg=-1"], "");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("simulation.bearing_noise_deg") && err.contains("-1"),
        "{err}"
    );
    let out = formation(&["plan", "--scheme", "nope"], "");
    assert_eq!(out.status.code(), Some(2));
    // --compare runs both schemes: a --scheme beside it was silently ignored.
    let out = formation(&["plan", "--compare", "--scheme", "paper"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot be used with"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = formation(&["plan", "--config", "/nonexistent.yaml"], "");
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.yaml"));
    // Read through a limit, and only a regular file: /dev/zero never ends.
    let out = formation(&["plan", "--config", "/dev/zero"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not a regular file"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A file of which no section applies to `formation plan` flew the
    // built-in defaults without a word.
    let dir = std::env::temp_dir().join(format!("formation_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (file, text) in [
        ("empty.yaml", ""),
        (
            "other_node.yaml",
            "/fake_formation_node:\n  ros__parameters:\n    formation:\n      ring_size: 5\n",
        ),
    ] {
        let path = dir.join(file);
        std::fs::write(&path, text).unwrap();
        let out = formation(&["plan", "--config", path.to_str().unwrap(), "--quiet"], "");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains("/formation_plan"), "{file}: {err}");
    }
    let path = dir.join("own.yaml");
    std::fs::write(
        &path,
        "/formation_plan:\n  ros__parameters:\n    formation:\n      ring_size: 5\n",
    )
    .unwrap();
    let out = formation(
        &[
            "plan",
            "--config",
            path.to_str().unwrap(),
            "--rounds",
            "1",
            "--quiet",
        ],
        "",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
    // A sweep's seeds must replay with --seed: none past i64::MAX.
    let out = formation(
        &[
            "plan",
            "--seed",
            "9223372036854775807",
            "--seeds",
            "3",
            "--quiet",
        ],
        "",
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("9223372036854775807"), "{err}");
    // A seed count is a count of whole simulations, not an allocation size.
    for n in ["0", "100001", "18446744073709551615"] {
        let out = formation(&["plan", "--seeds", n, "--quiet"], "");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--seeds {n}: {err}");
        assert!(err.contains("1 to 100000"), "--seeds {n}: {err}");
    }
}

#[test]
fn demo_flags_are_checked_before_any_node_starts() {
    for (flag, value, says) in [
        ("--tolerance-m", "NaN", "--tolerance-m"),
        ("--tolerance-m", "-1", "--tolerance-m"),
        (
            "--seed",
            "18446744073709551615",
            "at most 9223372036854775807",
        ),
    ] {
        let arg = format!("{flag}={value}");
        let out = formation(&["demo", "--no-netns", "--quiet", &arg], "");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(says), "{flag} {value}: {err}");
    }
}

#[test]
fn every_command_has_help() {
    for cmd in [
        vec!["--help"],
        vec!["fix", "--help"],
        vec!["trajectory", "--help"],
        vec!["plan", "--help"],
    ] {
        let out = formation(&cmd, "");
        assert!(out.status.success(), "{cmd:?}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("Usage"),
            "{cmd:?}"
        );
    }
}

#[test]
fn fix_identifies_unnamed_transmitters_and_reports_ambiguity() {
    // FY04 at (101, 121 deg) hears FY00, FY01 by number and two others unnamed.
    let slot = |k: u16| polar(100.0, 40.0 * (k as f64 - 1.0));
    let truth = polar(101.0, 121.0);
    let ring: Vec<(u16, f64, f64)> = (1..=9).map(|k| (k, slot(k).0, slot(k).1)).collect();
    let mut tx = vec![(0u16, 0.0, 0.0)];
    tx.extend(ring.iter().copied().filter(|t| t.0 != 4));
    let transmitters: Vec<String> = tx
        .iter()
        .map(|t| format!(r#"{{"id":{},"x":{},"y":{}}}"#, t.0, t.1, t.2))
        .collect();
    let heard = [(0u16, 0.0, 0.0), ring[0], ring[2], ring[6]];
    let b = bearings(truth, 0.2, &heard);
    let request = |ids: [&str; 4]| {
        let bs: Vec<String> = ids
            .iter()
            .zip(&b)
            .map(|(id, r)| format!(r#"{{"id":{id},"rad":{r}}}"#))
            .collect();
        format!(
            r#"{{"transmitters":[{}],"bearings":[{}],"sigma_rad":1e-9,"prior":{{"x":{},"y":{}}},"receiver_id":4}}"#,
            transmitters.join(","),
            bs.join(","),
            slot(4).0,
            slot(4).1
        )
    };
    let two_unnamed = request(["0", "1", "null", "null"]);
    let one_unnamed = {
        let bs: Vec<String> = ["0", "1", "null"]
            .iter()
            .zip(&b)
            .map(|(id, r)| format!(r#"{{"id":{id},"rad":{r}}}"#))
            .collect();
        format!(
            r#"{{"transmitters":[{}],"bearings":[{}],"sigma_rad":1e-9,"prior":{{"x":{},"y":{}}},"receiver_id":4}}"#,
            transmitters.join(","),
            bs.join(","),
            slot(4).0,
            slot(4).1
        )
    };
    let out = formation(&["fix"], &format!("{two_unnamed}\n{one_unnamed}\n"));
    let r = json_lines(&out);
    assert_eq!(r[0]["status"], "ok", "{}", r[0]);
    assert_eq!(
        r[0]["ids"],
        serde_json::json!([0, 1, 3, 7]),
        "identified FY03 and FY07"
    );
    assert!((r[0]["x"].as_f64().unwrap() - truth.0).abs() < 1e-6);
    // FY00, FY01 and one unnamed transmitter: three bearings, three unknowns, and
    // every candidate explains them.
    assert_eq!(r[1]["status"], "ambiguous", "{}", r[1]);
    assert!(r[1]["assignments"].as_array().unwrap().len() > 1);
}

#[test]
fn fix_reports_a_receiver_on_the_danger_circle_as_degenerate() {
    // Transmitters on the unit circle and the receiver on it too.
    let tx = [(0u16, 1.0, 0.0), (1, 0.0, 1.0), (2, -1.0, 0.0)];
    let at = (0.0, -1.0);
    let b = bearings(at, 0.0, &tx);
    let line = format!(
        r#"{{"transmitters":[{{"id":0,"x":1,"y":0}},{{"id":1,"x":0,"y":1}},{{"id":2,"x":-1,"y":0}}],"bearings":[{{"id":0,"rad":{}}},{{"id":1,"rad":{}}},{{"id":2,"rad":{}}}],"sigma_rad":0.001,"prior":{{"x":0.0,"y":-1.0}}}}"#,
        b[0], b[1], b[2]
    );
    let r = json_lines(&formation(&["fix"], &format!("{line}\n")));
    assert_eq!(r[0]["status"], "degenerate", "{}", r[0]);
    assert!(
        r[0]["error"].as_str().unwrap().contains("danger"),
        "{}",
        r[0]
    );
}

#[test]
fn fix_accepts_null_ends_in_angles_as_unnamed_transmitters() {
    let line = r#"{"transmitters":[{"id":0,"x":0,"y":0},{"id":1,"x":100,"y":0},{"id":2,"x":0,"y":100}],"angles":[{"a":0,"b":null,"rad":0.5},{"a":1,"b":"u","rad":0.7}],"prior":{"x":50,"y":50}}"#;
    let r = json_lines(&formation(&["fix"], &format!("{line}\n")));
    assert_ne!(
        r[0]["error"].as_str().unwrap_or(""),
        "",
        "answered with a reason: {}",
        r[0]
    );
    assert!(
        !r[0]["error"].as_str().unwrap().contains("untagged"),
        "{}",
        r[0]
    );
}

#[test]
fn trajectory_refuses_other_than_two_or_three_dimensions() {
    let out = formation(&["trajectory"], r#"{"times":[0,1],"waypoints":[[0],[1]]}"#);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("2 or 3 dimensions"));
}

/// Test idea: the progress lines on stderr failed the run when stderr was
/// closed (`plan --json 2>&1 >out | head -1`): the JSON on stdout lost its
/// summary and the exit was 0. And `plan --svg f | head` exited 0 without
/// drawing `f`. Progress is best effort now; a picture not drawn is an error.
#[test]
fn a_closed_stream_neither_cuts_the_output_nor_passes_for_a_picture() {
    let dir = std::env::temp_dir().join(format!("formation_pipes_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // stderr's reading end closed at once: every progress line fails.
    let json = dir.join("out.jsonl");
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["plan", "--json", "--rounds", "30"])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&json).unwrap())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    let text = std::fs::read_to_string(&json).unwrap();
    assert!(status.success(), "{status:?}");
    assert!(
        text.lines()
            .last()
            .is_some_and(|l| l.starts_with("{\"summary\"")),
        "the summary is written: {}",
        text.lines().last().unwrap_or("")
    );
    // stdout's reading end closed: the picture is not drawn, and says so.
    let svg = dir.join("run.svg");
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        // Far more output than a pipe holds: the child writes after the drop.
        .args(["plan", "--json", "--rounds", "2000", "--quiet", "--svg"])
        .arg(&svg)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("not written"), "{err}");
    assert!(!svg.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Test idea: `formation fix` kept a line without a newline in memory however
/// long (`< /dev/zero` grew until the OOM killer). A line past 16 MiB is
/// answered `invalid_input` and its rest skipped; the next line is served.
#[test]
fn an_endless_request_line_is_answered_not_kept() {
    let mut input = "x".repeat(17 << 20);
    input.push('\n');
    input.push_str("not json\n");
    let out = formation(&["fix"], &input);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(
        lines[0].contains("invalid_input") && lines[0].contains("longer than"),
        "{}",
        lines[0]
    );
    assert!(
        lines[1].contains("invalid_input") && !lines[1].contains("longer than"),
        "{}",
        lines[1]
    );
    // A line that never ends (`< /dev/zero`) is answered at once, then
    // skipped for as long as it lasts.
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .arg("fix")
        .stdin(std::fs::File::open("/dev/zero").unwrap())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line);
        let _ = tx.send(line);
    });
    let answer = rx.recv_timeout(std::time::Duration::from_secs(60));
    let _ = child.kill();
    let _ = child.wait();
    let answer = answer.expect("an answer while the line goes on");
    assert!(answer.contains("longer than"), "{answer}");
    // `trajectory` stops reading past the bound: the rest of the write fails.
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .arg("trajectory")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _ = child
        .stdin
        .take()
        .unwrap()
        .write_all("x".repeat(17 << 20).as_bytes());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("longer than"));
}

/// Test idea: `plan --svg` into a folder that does not exist ran the whole
/// simulation first (a million rounds) and failed only then.
#[test]
fn an_svg_path_with_no_folder_is_refused_before_the_run() {
    let started = std::time::Instant::now();
    let out = formation(
        &[
            "plan",
            "--rounds",
            "100000000",
            "--quiet",
            "--svg",
            "/nonexistent/run.svg",
        ],
        "",
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--svg /nonexistent/run.svg"), "{err}");
    // Refused at once, not after 1e8 rounds.
    assert!(started.elapsed() < std::time::Duration::from_secs(60));
    let out = formation(&["plan", "--rounds", "1", "--quiet", "--svg", "/tmp"], "");
    assert_eq!(out.status.code(), Some(2), "a folder is no file to write");
}
