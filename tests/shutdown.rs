//! Test idea: the deadline every node arms when it is told to stop
//! (`shutdown_signal`) fires once its grace time has passed unless what it
//! guards finished first (the deadline dropped), and never fires early. In the
//! nodes it exits the process, so that a node whose DDS teardown hangs still
//! stops; here it reports on a channel instead.

use formation_keeping::ros::node::{ExitDeadline, SHUTDOWN_GRACE};
use std::sync::mpsc;
use std::time::{Duration, Instant};

#[test]
fn an_armed_deadline_fires_after_its_grace_time() {
    let (tx, rx) = mpsc::channel();
    let armed = Instant::now();
    let _deadline = ExitDeadline::arm(Duration::from_millis(200), move || {
        let _ = tx.send(Instant::now());
    });
    let fired = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the deadline fired");
    assert!(
        fired - armed >= Duration::from_millis(200),
        "fired early: {:?}",
        fired - armed
    );
}

#[test]
fn a_dropped_deadline_never_fires() {
    let (tx, rx) = mpsc::channel();
    let deadline = ExitDeadline::arm(Duration::from_millis(200), move || {
        let _ = tx.send(());
    });
    drop(deadline);
    // Well past the grace time: the thread has seen the drop and ended, which
    // drops the sender, so the channel reports disconnection, not a message.
    assert_eq!(
        rx.recv_timeout(Duration::from_secs(30)),
        Err(mpsc::RecvTimeoutError::Disconnected)
    );
}

#[test]
fn the_nodes_grace_time_ends_before_ros2_launch_escalates() {
    // ros2 launch sends SIGINT, then SIGTERM after its sigterm_timeout (5 s by
    // default), then SIGKILL: a node exits, one way or the other, before that.
    assert!(SHUTDOWN_GRACE >= Duration::from_secs(1));
    assert!(SHUTDOWN_GRACE < Duration::from_secs(5));
}

/// Test idea: the exit the deadline forces after a stop signal exited 0
/// whatever the command's outcome, so an interrupted `formation demo` whose
/// nodes were slow to stop reported a converged formation. It now exits with
/// the status the command set. The child (this test binary again, in the mode
/// below) sets 7, signals itself and then never returns by itself.
#[test]
fn the_deadline_after_a_stop_signal_exits_with_the_status_set() {
    let started = Instant::now();
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_process_stuck_after_its_stop_signal",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env("FORMATION_SHUTDOWN_CHILD", "1")
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(7), "{status:?}");
    let took = started.elapsed();
    assert!(
        took >= SHUTDOWN_GRACE,
        "exited before the grace time: {took:?}"
    );
    assert!(took < Duration::from_secs(30), "{took:?}");
}

/// The child of the test above; does nothing unless run as that child.
#[test]
fn a_process_stuck_after_its_stop_signal() {
    if std::env::var_os("FORMATION_SHUTDOWN_CHILD").is_none() {
        return;
    }
    use formation_keeping::ros::node::{set_deadline_exit_status, shutdown_signal};
    set_deadline_exit_status(7);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let stop = shutdown_signal();
        tokio::pin!(stop);
        // The first poll installs the handlers (and waits until they are).
        assert!(futures::poll!(&mut stop).is_pending());
        std::process::Command::new("kill")
            .args(["-INT", &std::process::id().to_string()])
            .status()
            .unwrap();
        stop.await;
    });
    // Stuck: only the deadline ends the process.
    std::thread::sleep(Duration::from_secs(60));
    panic!("the deadline did not exit the process");
}
