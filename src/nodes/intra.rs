//! Intra-process hand-off of a UAV's endpoint target from its follower node to
//! its trajectory node, when both run in one process (`uav_nodes`,
//! `formation demo`), as rclcpp's intra-process communication passes a message
//! between composed nodes without DDS.
//!
//! The follower still publishes the target on DDS (other members, the leader and
//! tools read it); the trajectory node takes whichever copy comes first and
//! drops the other as the same target (see [`SeenTargets`]). Like the target
//! topic's QoS (keep last 1), only the latest target is kept.

use crate::wire::EndpointTarget;
use tokio::sync::watch;

/// The follower's end.
#[derive(Debug)]
pub struct TargetSender(watch::Sender<Option<EndpointTarget>>);

/// The trajectory node's end.
#[derive(Debug)]
pub struct TargetReceiver(watch::Receiver<Option<EndpointTarget>>);

/// A link between one UAV's follower and trajectory node in one process.
pub fn target_link() -> (TargetSender, TargetReceiver) {
    let (tx, rx) = watch::channel(None);
    (TargetSender(tx), TargetReceiver(rx))
}

impl TargetSender {
    /// Hands `target` over, replacing one not yet taken. Never blocks; a
    /// trajectory node that has stopped is not an error (the DDS copy remains).
    pub fn send(&self, target: &EndpointTarget) {
        self.0.send_replace(Some(target.clone()));
    }
}

impl TargetReceiver {
    /// The next target handed over; `None` once the follower has stopped.
    pub async fn next(&mut self) -> Option<EndpointTarget> {
        loop {
            self.0.changed().await.ok()?;
            if let Some(t) = self.0.borrow_and_update().clone() {
                return Some(t);
            }
        }
    }
}

/// Where a trajectory node got a target from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetSource {
    /// The DDS `target` topic.
    Dds,
    /// The follower in the same process.
    IntraProcess,
}

impl TargetSource {
    /// For log lines.
    pub fn describe(self) -> &'static str {
        match self {
            TargetSource::Dds => "over DDS",
            TargetSource::IntraProcess => "intra-process",
        }
    }
}

/// Drops the second copy of a target that came both ways (and a target that
/// DDS delivers again, as after a reader is matched anew): replanning the same
/// target would restart the plan from the target's start point. Remembers the
/// last [`SeenTargets::DEPTH`] targets, so that a DDS copy that arrives after
/// the next round's target is still known as a copy.
#[derive(Debug, Default)]
pub struct SeenTargets {
    recent: std::collections::VecDeque<EndpointTarget>,
}

impl SeenTargets {
    /// Targets remembered.
    pub const DEPTH: usize = 4;

    /// True the first time `target` is seen among the last [`Self::DEPTH`].
    pub fn is_new(&mut self, target: &EndpointTarget) -> bool {
        if self.recent.contains(target) {
            return false;
        }
        if self.recent.len() == Self::DEPTH {
            self.recent.pop_front();
        }
        self.recent.push_back(target.clone());
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(round: u32) -> EndpointTarget {
        EndpointTarget {
            uav_id: 3,
            round,
            ..EndpointTarget::default()
        }
    }

    #[tokio::test]
    async fn the_latest_target_is_handed_over_and_the_link_ends_with_the_follower() {
        let (tx, mut rx) = target_link();
        tx.send(&target(1));
        tx.send(&target(2));
        assert_eq!(rx.next().await.map(|t| t.round), Some(2));
        tx.send(&target(3));
        assert_eq!(rx.next().await.map(|t| t.round), Some(3));
        drop(tx);
        assert_eq!(rx.next().await, None);
    }

    #[test]
    fn a_second_copy_is_not_new_but_a_changed_target_is() {
        let mut seen = SeenTargets::default();
        assert!(seen.is_new(&target(1)));
        assert!(!seen.is_new(&target(1)));
        assert!(seen.is_new(&target(2)));
        let mut moved = target(2);
        moved.target.x = 1.0;
        assert!(seen.is_new(&moved));
    }

    #[test]
    fn a_copy_that_comes_after_the_next_target_is_still_a_copy() {
        let mut seen = SeenTargets::default();
        // Rounds 1 and 2 in the process, then their DDS copies, late.
        assert!(seen.is_new(&target(1)));
        assert!(seen.is_new(&target(2)));
        assert!(!seen.is_new(&target(1)));
        assert!(!seen.is_new(&target(2)));
        // Forgotten only DEPTH targets later.
        for round in 3..3 + SeenTargets::DEPTH as u32 {
            assert!(seen.is_new(&target(round)));
        }
        assert!(seen.is_new(&target(1)));
    }
}
