//! Runs a DDS test inside a private network namespace that has nothing but a
//! loopback interface, so that no DDS packet can leave the machine even if a
//! setting is wrong.
//!
//! A test calls `if !netns::enter("module::test_name") { return; }` first: outside
//! the namespace this re-runs the same test binary, filtered to that one test,
//! under `unshare -n` (loopback up, multicast on, 224.0.0.0/4 routed to lo) and
//! asserts that it passed; inside, it returns true and the test body runs.
//! The namespace has its own process ids too (`-p -f`, the test is its init), so
//! when the test ends, even by a failed assertion, every node process it started
//! is killed with it and none can hold the test's output open; if the outer
//! test process is killed (a timeout), the namespace goes with it.

use std::process::Command;

const INSIDE: &str = "FORMATION_KEEPING_PRIVATE_NETNS";

/// True inside the private namespace; outside, runs `test` there and returns false.
pub fn enter(test: &str) -> bool {
    if std::env::var_os(INSIDE).is_some() {
        // /proc/self/net/dev belongs to this process's namespace (/sys/class/net
        // would show the namespace that mounted sysfs).
        let dev = std::fs::read_to_string("/proc/self/net/dev").unwrap_or_default();
        let interfaces: Vec<String> = dev
            .lines()
            .skip(2)
            .filter_map(|l| l.split(':').next())
            .map(|n| n.trim().to_string())
            .collect();
        assert_eq!(
            interfaces,
            vec!["lo".to_string()],
            "the private namespace must have only loopback"
        );
        return true;
    }
    let exe = std::env::current_exe().expect("the test binary knows its path");
    let script = "ip link set lo up && ip link set lo multicast on && \
                  ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"";
    // setpriv: unshare gets SIGKILL when this process dies; --kill-child: the
    // namespace's init (the inner test) gets it when unshare dies. So a test
    // run killed from outside (a timeout) leaves no node processes behind.
    let out = Command::new("setpriv")
        .args(["--pdeathsig", "KILL", "--", "unshare", "--kill-child"])
        .args(["-n", "-p", "-f", "--", "sh", "-c", script])
        .arg(&exe)
        // The outer run chose this test (an #[ignore]d one only with --ignored):
        // the inner one runs it whether it is ignored or not.
        .args([
            test,
            "--exact",
            "--include-ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(INSIDE, "1")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .output()
        .expect(
            "setpriv and unshare run (util-linux; the DDS tests need root for a private network namespace, as CI has)",
        );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    print!("{stdout}");
    eprint!("{stderr}");
    assert!(
        out.status.success(),
        "{test} failed inside the private network namespace"
    );
    assert!(
        stdout.contains("1 passed"),
        "{test} did not run inside the namespace:\n{stdout}"
    );
    false
}
