//! Intra-process hand-off of a UAV's endpoint target from its follower node to
//! its trajectory node, when both run in one process (`uav_nodes`,
//! `formation demo`), as rclcpp's intra-process communication passes a message
//! between composed nodes without DDS.
//!
//! The follower still publishes the target on DDS (other members, the leader and
//! tools read it); the trajectory node takes whichever copy comes first and
//! drops the other as the same target (see [`SeenTargets`]). Like the target
//! topic's QoS (keep last 1), only the latest target is kept.
//!
//! The trajectory nodes composed in one process also share their planned
//! paths through a [`PlanBoard`], for the cluster's minimum-separation check:
//! a node reads the paths of the peers in its process there and subscribes
//! over DDS only to those of peers elsewhere. Each path is still published on
//! DDS (RViz, peers in other processes).

use crate::wire::{EndpointTarget, Path};
use crate::UavId;
use std::collections::BTreeMap;
use std::sync::Arc;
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
        next_value(&mut self.0).await
    }
}

/// The next value sent on a watch that starts empty; `None` once its sender
/// is gone.
async fn next_value<T: Clone>(rx: &mut watch::Receiver<Option<T>>) -> Option<T> {
    loop {
        rx.changed().await.ok()?;
        if let Some(v) = rx.borrow_and_update().clone() {
            return Some(v);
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

/// The latest planned path of each trajectory node composed in one process,
/// as the `planned_path` topic's QoS keeps it (transient local, keep last 1):
/// a node that starts, or looks, later gets its peers' latest at once.
///
/// Each of a Table A1 cluster's 8 flying UAVs reads up to 7 peers' paths a
/// round. Over DDS on one participant that is up to 56 deliveries (and their
/// acknowledgements) in the event loop during the round's burst, which the
/// setpoints of the process wait behind (benches/dds_notes.md, session 20).
#[derive(Debug, Clone, Default)]
pub struct PlanBoard {
    plans: Arc<BTreeMap<UavId, watch::Sender<Option<Arc<Path>>>>>,
}

impl PlanBoard {
    /// A board for the trajectory nodes of these UAVs.
    pub fn new(uavs: impl IntoIterator<Item = UavId>) -> Self {
        Self {
            plans: Arc::new(
                uavs.into_iter()
                    .map(|uav| (uav, watch::channel(None).0))
                    .collect(),
            ),
        }
    }

    /// Whether `uav`'s trajectory node runs in this process.
    pub fn holds(&self, uav: UavId) -> bool {
        self.plans.contains_key(&uav)
    }

    /// Posts `uav`'s new plan, replacing its last; false when `uav` is not on
    /// the board.
    pub fn post(&self, uav: UavId, path: &Path) -> bool {
        match self.plans.get(&uav) {
            Some(tx) => {
                tx.send_replace(Some(Arc::new(path.clone())));
                true
            }
            None => false,
        }
    }

    /// `uav`'s plans from its latest on (`None` when `uav` is not on the board).
    pub fn watch(&self, uav: UavId) -> Option<PlanWatch> {
        let mut rx = self.plans.get(&uav)?.subscribe();
        // The plan posted before this node looked is its first.
        rx.mark_changed();
        Some(PlanWatch { uav, rx })
    }
}

/// One peer's plans on a [`PlanBoard`].
#[derive(Debug)]
pub struct PlanWatch {
    uav: UavId,
    rx: watch::Receiver<Option<Arc<Path>>>,
}

impl PlanWatch {
    /// The peer.
    pub fn uav(&self) -> UavId {
        self.uav
    }

    /// The peer's next plan (its latest, if several were posted since the
    /// last); never `None` while the board lives.
    pub async fn next(&mut self) -> Option<Arc<Path>> {
        next_value(&mut self.rx).await
    }

    /// The peer's plans as a stream of (peer, plan).
    pub fn into_stream(self) -> impl futures::Stream<Item = (UavId, Arc<Path>)> + Send {
        futures::stream::unfold(self, |mut w| async move {
            let path = w.next().await?;
            Some(((w.uav, path), w))
        })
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

    fn path(stamp_s: f64) -> Path {
        let mut p = Path::default();
        p.header.stamp = crate::wire::Time::from_secs_f64(stamp_s).unwrap();
        p
    }

    #[tokio::test]
    async fn a_peer_that_looks_late_gets_the_latest_plan_then_each_new_one() {
        let board = PlanBoard::new([1, 2]);
        assert!(board.holds(2) && !board.holds(3));
        assert!(!board.post(3, &path(1.0)));
        assert!(board.watch(3).is_none());
        assert!(board.post(2, &path(1.0)));
        assert!(board.post(2, &path(2.0)));
        // What must come comes at once: a lost plan fails here, not hangs.
        async fn next_stamp(w: &mut PlanWatch) -> Option<f64> {
            let next = tokio::time::timeout(std::time::Duration::from_secs(5), w.next());
            next.await
                .ok()
                .flatten()
                .map(|p| p.header.stamp.as_secs_f64())
        }
        let mut w = board.watch(2).unwrap();
        assert_eq!(w.uav(), 2);
        assert_eq!(next_stamp(&mut w).await, Some(2.0));
        board.post(2, &path(3.0));
        assert_eq!(next_stamp(&mut w).await, Some(3.0));
        // Nothing new: nothing to take.
        let waited = tokio::time::timeout(std::time::Duration::from_millis(20), w.next()).await;
        assert!(waited.is_err());
        // A peer with no plan yet is waited for, not taken as empty.
        let mut none_yet = board.watch(1).unwrap();
        let waited = tokio::time::timeout(std::time::Duration::from_millis(20), none_yet.next());
        assert!(waited.await.is_err());
        board.post(1, &path(4.0));
        assert_eq!(next_stamp(&mut none_yet).await, Some(4.0));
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
