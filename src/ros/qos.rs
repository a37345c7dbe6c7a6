//! The QoS of every topic, in one place, each with why it matches the other side.
//!
//! A ROS 2 subscriber only receives from a publisher whose QoS is compatible
//! (reliable readers need reliable writers; transient-local readers need
//! transient-local writers). These profiles are the contract the README's topic
//! table states; publishers and subscribers of a topic use the same one.

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::QosProfile;
use std::time::Duration;

/// How long a reliable writer may block when its history is full before the
/// sample is dropped: short, so a slow peer never stalls a control loop.
const WHEN_FULL: WhenFull = WhenFull::Wait(Duration::from_millis(100));

const fn reliable(durability: Durability, depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WHEN_FULL)
        .durability(durability)
        .history(History::KeepLast { depth })
}

/// `/formation/leaders` of a one-cluster formation: [`leaders`]`(1)`.
pub const LEADERS: QosProfile = leaders(1);

/// `/formation/leaders`: reliable, transient local, keep last one per cluster —
/// the leader publishes every cluster's assignment each round, so a follower
/// that starts late (or restarts) gets the current round of its own cluster at
/// once, and a reader never loses a cluster's assignment to the next one's in
/// the same burst. With keep last 1, a late joiner of a 2-cluster formation got
/// only the last-published cluster's assignment (once RustDDS had trimmed the
/// writer's history, which it does every 6 s) and sat out the round
/// (tests/follower_node.rs). Depths never make ROS 2 QoS incompatible: a Jazzy
/// subscriber of any depth matches.
pub const fn leaders(clusters: usize) -> QosProfile {
    reliable(
        Durability::TransientLocal,
        if clusters > 1 { clusters } else { 1 },
    )
}

/// `/fyNN/bearings`: reliable, volatile, keep last 10 — every measurement counts,
/// but a stale one is of no use to a late joiner.
pub const BEARINGS: QosProfile = reliable(Durability::Volatile, 10);

/// `/formation/fixes`: reliable, volatile, keep last 100 — a fix per UAV per round
/// from a whole formation without loss.
pub const FIXES: QosProfile = reliable(Durability::Volatile, 100);

/// `/fyNN/target`: reliable, transient local, keep last 1 — a trajectory node
/// (re)starting mid-round still learns where to go.
pub const TARGET: QosProfile = reliable(Durability::TransientLocal, 1);

/// `/fyNN/setpoint`: best effort, volatile, keep last 5 — a 50 Hz stream where a
/// late sample is worse than a lost one (as with PX4 offboard setpoints).
pub const SETPOINT: QosProfile = QosProfile::publisher_default()
    .reliability_best_effort()
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 5 });

/// `formation echo` of a topic whose QoS it cannot know: best effort,
/// volatile, keep last 100. A best-effort reader matches a reliable writer
/// as well as a best-effort one, and a volatile reader matches any
/// durability, so it hears every publisher (without a transient-local
/// writer's history).
pub const ECHO_ANY: QosProfile = QosProfile::publisher_default()
    .reliability_best_effort()
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 100 });

/// `/fyNN/planned_path`: reliable, transient local, keep last 1 — RViz opened
/// later still draws the current plan.
pub const PLANNED_PATH: QosProfile = reliable(Durability::TransientLocal, 1);

/// `/formation/truth` (fake formation only): reliable, transient local, keep
/// last 1 — a test or plot that joins late sees the latest state at once.
pub const TRUTH: QosProfile = reliable(Durability::TransientLocal, 1);

/// `/formation/markers`, `/formation/fix_poses`: reliable, volatile, keep last 1
/// — as RViz subscribes by default (reliable, volatile); an RViz opened later
/// draws from the next round on (one a round). Not transient local: RustDDS
/// 0.15's durable writers evict nothing while no reader is matched (until
/// 8192 samples), and markers are the one durable topic that usually has no
/// reader — 6 KB a round, which grew the leader's memory without bound in the
/// soak (docs/soak.md). A volatile writer keeps only its depth then.
pub const MARKERS: QosProfile = reliable(Durability::Volatile, 1);

/// `/fyNN/setpoint_pose`: reliable, volatile, keep last 1 — a reliable writer
/// matches reliable readers (RViz's default, most pose-taking stacks) and
/// best-effort ones alike, and with keep last 1 it never waits: a newer pose
/// replaces an unsent one.
pub const SETPOINT_POSE: QosProfile = reliable(Durability::Volatile, 1);

/// `fmu/in/trajectory_setpoint`, `fmu/in/offboard_control_mode` (PX4): reliable,
/// volatile, keep last 1. PX4's uXRCE-DDS bridge reads them best effort and
/// volatile (as px4_ros_com's examples); a reliable writer matches a
/// best-effort reader as well as a reliable one, and keep last 1 never waits.
pub const PX4_INPUT: QosProfile = reliable(Durability::Volatile, 1);
