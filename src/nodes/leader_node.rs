//! `leader_assignment_node`: runs the rounds of the configured formation. Every
//! `round_period_s` it closes the open round (pooling the bearings every receiver
//! published and the displacements of their targets) and publishes the next
//! round's assignment on `/formation/leaders` (reliable, transient local),
//! each cluster's in its own slot of the period (`cluster_stagger_fraction`,
//! see [`publish_offsets_s`]), and each also on its cluster's own
//! `/formation/cluster_NN/leaders` (see [`cluster_leaders_topic`]), which the
//! followers read.
//!
//! Subscribes every member's `/fyNN/bearings` and `/fyNN/target`.
//!
//! With `viz.enabled` (the default) it also draws each round for RViz: once per
//! round, after the assignment, `/formation/markers` (`MarkerArray`: slots,
//! circle, the round's transmitters and bearing lines, each fix with its
//! covariance ellipse) and `/formation/fix_poses` (`PoseArray`), from the
//! latest valid fix of each UAV heard on `/formation/fixes` (see
//! [`crate::nodes::viz`]).

use crate::config::{ConfigError, ParamReader, PlanConfig, PACKAGE_PARAMETERS};
use crate::nodes::counts::{shutdown_line, uav_counted, SampleCounts};
use crate::nodes::leader::Leader;
use crate::nodes::trajectory_node::now_s;
use crate::nodes::viz::{
    build_fix_poses, build_markers, ClusterView, FixView, VizConfig, VizSnapshot,
};
use crate::params::{ParamMap, ParamValue};
use crate::ros::aligned::Publisher;
use crate::ros::node::{shutdown_signal, NodeSetup, RosNode, StartError};
use crate::ros::qos;
use crate::ros_args::LogLevel;
use crate::wire::{
    BearingMeasurement, EndpointTarget, LeaderAssignment, MarkerArray, PoseArray, PositionFix, Time,
};
use crate::UavId;
use futures::stream::{select_all, BoxStream, SelectAll};
use futures::{Stream, StreamExt};
use ros2_client::Subscription;
use std::collections::BTreeMap;
use std::time::Duration;

/// The node's own parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderParams {
    /// Seconds between rounds.
    pub round_period_s: f64,
    /// Fraction of the round period over which the clusters' assignments are
    /// spread: cluster `k` of `n` is published `k / n` of it after the round
    /// starts (0: all at once). See [`publish_offsets_s`].
    pub cluster_stagger_fraction: f64,
    /// 1-sigma bearing noise the pooled estimator assumes where the bearings
    /// state none (`bearing_stddev` 0), degrees.
    pub bearing_noise_deg: f64,
    /// RViz markers and fix poses (`None`: `viz.enabled` is false).
    pub viz: Option<VizConfig>,
}

/// The shortest `round_period_s` a leader takes, s.
pub const MIN_ROUND_PERIOD_S: f64 = 0.05;

impl LeaderParams {
    /// Reads and validates the parameters.
    pub fn from_params(map: &ParamMap) -> Result<Self, ConfigError> {
        let mut r = ParamReader::new(map);
        let round_period_s = r.double("round_period_s", 2.0, MIN_ROUND_PERIOD_S, 3600.0)?;
        let cluster_stagger_fraction = r.double("cluster_stagger_fraction", 0.5, 0.0, 0.9)?;
        let bearing_noise_deg = r.double("bearing_noise_deg", 0.0, 0.0, 10.0)?;
        let viz_enabled = r.boolean("viz.enabled", true)?;
        let ellipse_k_sigma = r.double("viz.ellipse_k_sigma", 3.0, 0.1, 10.0)?;
        let ellipse_points = r.integer("viz.ellipse_points", 36, 8, 720)? as usize;
        r.finish_sharing(PACKAGE_PARAMETERS)?;
        Ok(Self {
            round_period_s,
            cluster_stagger_fraction,
            bearing_noise_deg,
            viz: viz_enabled.then_some(VizConfig {
                ellipse_k_sigma,
                ellipse_points,
            }),
        })
    }

    /// The parameters as the node declares them.
    pub fn declared(&self) -> ParamMap {
        let mut m = ParamMap::new();
        m.insert(
            "round_period_s".into(),
            ParamValue::Double(self.round_period_s),
        );
        m.insert(
            "cluster_stagger_fraction".into(),
            ParamValue::Double(self.cluster_stagger_fraction),
        );
        m.insert(
            "bearing_noise_deg".into(),
            ParamValue::Double(self.bearing_noise_deg),
        );
        let viz = self.viz.unwrap_or_default();
        m.insert("viz.enabled".into(), ParamValue::Bool(self.viz.is_some()));
        m.insert(
            "viz.ellipse_k_sigma".into(),
            ParamValue::Double(viz.ellipse_k_sigma),
        );
        m.insert(
            "viz.ellipse_points".into(),
            ParamValue::Integer(viz.ellipse_points as i64),
        );
        m
    }
}

/// When each of a round's `clusters` assignments is published, seconds after
/// the round starts: cluster `k` at `k * fraction * period_s / clusters`.
///
/// Every cluster's round is a burst of work and traffic: bearings to every
/// member, then every follower's pooled estimate and Monte Carlo target, then
/// every trajectory. Published at once, the bursts of all clusters land on
/// the same cores and links together and each cluster waits for all of them;
/// spread out, each cluster's burst has them to itself, as a radio schedule
/// that gives each cluster its own slot would. The rest of the period (at
/// least a tenth of it) is left for the last cluster's answers.
pub fn publish_offsets_s(clusters: usize, period_s: f64, fraction: f64) -> Vec<f64> {
    let spacing_s = fraction * period_s / clusters.max(1) as f64;
    (0..clusters).map(|k| k as f64 * spacing_s).collect()
}

/// A round's markers, kept until the last of its assignments has gone out
/// or been held back ([`Leader::release`]): they show what went out, and a
/// cluster held back (still flying) shows its slots but no round.
struct MarkersDue {
    stamp: Time,
    sent: Vec<LeaderAssignment>,
}

impl MarkersDue {
    /// Notes an assignment of the round that went out (`None`: held back).
    fn note(due: &mut Option<MarkersDue>, sent: Option<LeaderAssignment>) {
        if let (Some(due), Some(a)) = (due.as_mut(), sent) {
            due.sent.push(a);
        }
    }
}

/// Publishes a round's markers and fix poses, if the node draws them.
fn publish_markers(
    ros: &RosNode,
    viz: Option<(&VizConfig, &Publisher<MarkerArray>, &Publisher<PoseArray>)>,
    board: &FixBoard,
    leader: &Leader,
    due: Option<MarkersDue>,
) {
    let (Some((config, markers, poses)), Some(due)) = (viz, due) else {
        return;
    };
    let snapshot = board.snapshot(leader, &due.sent, "formation", due.stamp);
    let out = build_markers(&snapshot, config);
    for reason in &out.skipped {
        ros.log(LogLevel::Debug, &format!("marker: {reason}"));
    }
    if let Err(e) = markers.publish(out.markers) {
        ros.log(LogLevel::Warn, &format!("markers not published: {e:?}"));
    }
    if let Err(e) = poses.publish(build_fix_poses(&snapshot)) {
        ros.log(LogLevel::Warn, &format!("fix poses not published: {e:?}"));
    }
}

/// An assignment published after it was planned (in its cluster's slot):
/// stamped when it goes out, with the targets heard since it was planned.
fn going_out_late(leader: &mut Leader, mut a: LeaderAssignment) -> LeaderAssignment {
    a.header.stamp = Time::from_secs_f64(now_s()).unwrap_or(a.header.stamp);
    leader.top_up_relay(&mut a);
    a
}

/// The next item of `stream`, or never when there is none (a disabled input).
pub async fn next_or_pending<S: Stream + Unpin>(stream: &mut Option<S>) -> Option<S::Item> {
    match stream {
        Some(s) => s.next().await,
        None => std::future::pending().await,
    }
}

/// The latest valid fix of each UAV of the leader's clusters, for the markers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FixBoard {
    fixes: BTreeMap<UavId, (u32, FixView)>,
}

impl FixBoard {
    /// Keeps `fix` if it is valid, `STATUS_OK`, of a member of `members`, of a
    /// round planned already (not past `newest_round`, the leader's next
    /// round number) and not older than the one kept; says why not otherwise.
    /// Without the bound, one crafted fix numbered near `u32::MAX` made every
    /// real one after it older: the UAV's marker froze until a restart.
    pub fn on_fix(
        &mut self,
        fix: &PositionFix,
        members: &[UavId],
        newest_round: u32,
    ) -> Result<(), String> {
        fix.validate().map_err(|e| e.to_string())?;
        if fix.round > newest_round {
            return Err(format!(
                "FY{:02}: fix of round {}, which is not planned yet (next: {newest_round})",
                fix.uav_id, fix.round
            ));
        }
        if !fix.is_ok() {
            return Err(format!(
                "FY{:02}: status {} is not OK",
                fix.uav_id, fix.status
            ));
        }
        if !members.contains(&fix.uav_id) {
            return Err(format!(
                "FY{:02} is not in any cluster of this leader",
                fix.uav_id
            ));
        }
        if let Some((round, _)) = self.fixes.get(&fix.uav_id) {
            if fix.round < *round {
                return Err(format!(
                    "FY{:02}: fix of round {} is older than round {round}",
                    fix.uav_id, fix.round
                ));
            }
        }
        self.fixes
            .insert(fix.uav_id, (fix.round, FixView::from(fix)));
        Ok(())
    }

    /// What the markers show: the clusters, the round's assignments and the fixes.
    pub fn snapshot(
        &self,
        leader: &Leader,
        assignments: &[LeaderAssignment],
        frame_id: &str,
        stamp: Time,
    ) -> VizSnapshot {
        VizSnapshot {
            frame_id: frame_id.to_owned(),
            stamp,
            clusters: leader
                .clusters()
                .map(|c| {
                    let a = assignments.iter().find(|a| a.cluster_id == c.cluster_id);
                    ClusterView::new(c, a)
                })
                .collect(),
            fixes: self.fixes.iter().map(|(id, (_, f))| (*id, *f)).collect(),
        }
    }
}

/// Topic name of a UAV's own topics: `/fyNN/<name>`.
pub fn uav_topic(uav: u16, name: &str) -> String {
    format!("/fy{uav:02}/{name}")
}

/// A message from one of the UAVs' topics (decoding errors as text).
pub enum UavInput {
    /// From a `bearings` topic.
    Bearings(Result<BearingMeasurement, String>),
    /// From a `target` topic.
    Target(Result<EndpointTarget, String>),
}

/// One stream of every bearings and target subscription, as they arrive.
pub fn uav_inputs<'a>(
    bearings: &'a [Subscription<BearingMeasurement>],
    targets: &'a [Subscription<EndpointTarget>],
) -> SelectAll<BoxStream<'a, UavInput>> {
    let mut streams: Vec<BoxStream<'a, UavInput>> = Vec::new();
    for s in bearings {
        streams.push(
            s.async_stream()
                .map(|r| UavInput::Bearings(r.map(|(m, _)| m).map_err(|e| format!("{e:?}"))))
                .boxed(),
        );
    }
    for s in targets {
        streams.push(
            s.async_stream()
                .map(|r| UavInput::Target(r.map(|(m, _)| m).map_err(|e| format!("{e:?}"))))
                .boxed(),
        );
    }
    select_all(streams)
}

/// The topic of one cluster's assignments, `/formation/cluster_NN/leaders`:
/// the leader publishes each assignment there as well as on
/// `/formation/leaders`, and a follower reads only its own cluster's, so an
/// assignment wakes the ten followers it is for rather than every follower
/// of the formation (each of which decoded it to drop it).
pub fn cluster_leaders_topic(cluster_id: u16) -> String {
    format!("/formation/cluster_{cluster_id:02}/leaders")
}

/// Runs the node until Ctrl-C or SIGTERM.
pub async fn run(setup: NodeSetup) -> Result<(), StartError> {
    run_until(setup, shutdown_signal()).await
}

/// The node's parameters and its logic, as it starts with `map` (no DDS):
/// what a composing process checks before it starts any node.
pub fn leader_from_params(map: &ParamMap) -> Result<(LeaderParams, Leader), StartError> {
    let config = |e: ConfigError| StartError::Config(e.to_string());
    let params = LeaderParams::from_params(map).map_err(config)?;
    let plan = PlanConfig::from_params(map).map_err(config)?;
    let leader = Leader::new(plan, params.bearing_noise_deg.to_radians(), "formation")
        .map_err(StartError::Config)?;
    Ok((params, leader))
}

/// Runs the node until `stop` resolves.
pub async fn run_until(
    setup: NodeSetup,
    stop: impl std::future::Future<Output = ()>,
) -> Result<(), StartError> {
    let (params, mut leader) = leader_from_params(&setup.args.params)?;
    let mut ros = RosNode::start(&setup, &params.declared())?;
    let leaders = ros.publisher::<LeaderAssignment>(
        "/formation/leaders",
        &qos::leaders(leader.clusters().count()),
    )?;
    // Keep last 1 each: RustDDS drops no sample a matched reliable reader has
    // not acknowledged (so two of one cluster's assignments sent back to back,
    // as an overloaded tick can, both reach its followers), and a late joiner
    // needs only the cluster's newest.
    let mut cluster_leaders = BTreeMap::new();
    for c in leader.clusters() {
        let topic = cluster_leaders_topic(c.cluster_id);
        let publisher = ros.publisher::<LeaderAssignment>(&topic, &qos::LEADERS)?;
        cluster_leaders.insert(c.cluster_id, (topic, publisher));
    }
    let viz = match params.viz {
        Some(config) => Some((
            config,
            ros.publisher::<MarkerArray>("/formation/markers", &qos::MARKERS)?,
            ros.publisher::<PoseArray>("/formation/fix_poses", &qos::MARKERS)?,
            ros.subscribe::<PositionFix>("/formation/fixes", &qos::FIXES)?,
        )),
        None => None,
    };
    let members = leader.uav_ids();
    let mut board = FixBoard::default();
    let mut bearing_subs = Vec::new();
    let mut target_subs = Vec::new();
    for uav in leader.uav_ids() {
        bearing_subs.push(
            ros.subscribe::<BearingMeasurement>(&uav_topic(uav, "bearings"), &qos::BEARINGS)?,
        );
        target_subs.push(ros.subscribe::<EndpointTarget>(&uav_topic(uav, "target"), &qos::TARGET)?);
    }
    ros.spin()?;
    let mut inputs = uav_inputs(&bearing_subs, &target_subs);
    let mut fix_stream = viz
        .as_ref()
        .map(|(_, _, _, fixes)| Box::pin(fixes.async_stream()));
    ros.log(
        LogLevel::Info,
        &format!(
            "leading {} UAVs, a round every {} s",
            leader.uav_ids().len(),
            params.round_period_s
        ),
    );
    let mut tick = tokio::time::interval(Duration::from_secs_f64(params.round_period_s));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // The first tick fires at once; let discovery settle first.
    tick.tick().await;
    tokio::pin!(stop);
    let mut refused = 0u64;
    let mut counted_in = SampleCounts::new();
    let mut counted_out = SampleCounts::new();
    // Assignments of the round waiting for their cluster's slot (see
    // `publish_offsets_s`), in publishing order.
    let mut waiting: std::collections::VecDeque<(tokio::time::Instant, LeaderAssignment)> =
        Default::default();
    let publish = |a: LeaderAssignment, counted_out: &mut SampleCounts| {
        let tx: Vec<String> = a
            .transmitter_ids
            .iter()
            .map(|id| format!("FY{id:02}"))
            .collect();
        ros.log(
            LogLevel::Info,
            &format!(
                "round {} cluster {}: transmitters {}",
                a.round,
                a.cluster_id,
                tx.join(" ")
            ),
        );
        // Its own cluster's topic first: the followers wait for it, while
        // the fake formation's bearings wait for the formation-wide copy.
        match cluster_leaders.get(&a.cluster_id) {
            Some((topic, publisher)) => match publisher.publish(a.clone()) {
                Ok(()) => counted_out.add(topic),
                Err(e) => ros.log(
                    LogLevel::Warn,
                    &format!("assignment not published on {topic}: {e:?}"),
                ),
            },
            None => ros.log(
                LogLevel::Warn,
                &format!("cluster {} has no assignment topic", a.cluster_id),
            ),
        }
        match leaders.publish(a) {
            Ok(()) => counted_out.add("/formation/leaders"),
            Err(e) => ros.log(LogLevel::Warn, &format!("assignment not published: {e:?}")),
        }
    };
    // Assignments not sent because their cluster was still flying.
    let mut held_back = 0u64;
    let send = |leader: &mut Leader,
                a: LeaderAssignment,
                counted_out: &mut SampleCounts,
                held_back: &mut u64| {
        match leader.release(a, now_s()) {
            Ok(a) => {
                let sent = a.clone();
                publish(a, counted_out);
                Some(sent)
            }
            Err(held) => {
                *held_back += 1;
                ros.log(LogLevel::Warn, &format!("{held} ({held_back} so far)"));
                None
            }
        }
    };
    let drawing = viz
        .as_ref()
        .map(|(config, markers, poses, _)| (config, markers, poses));
    // The markers of the round whose assignments are still going out.
    let mut markers_due: Option<MarkersDue> = None;
    loop {
        let slot = waiting.front().map(|(at, _)| *at);
        tokio::select! {
            _ = &mut stop => break,
            _ = tokio::time::sleep_until(slot.unwrap_or_else(tokio::time::Instant::now)), if slot.is_some() => {
                if let Some((_, a)) = waiting.pop_front() {
                    let a = going_out_late(&mut leader, a);
                    let sent = send(&mut leader, a, &mut counted_out, &mut held_back);
                    MarkersDue::note(&mut markers_due, sent);
                }
                if waiting.is_empty() {
                    publish_markers(&ros, drawing, &board, &leader, markers_due.take());
                }
            },
            _ = tick.tick() => {
                // A round still waiting goes out first: it relays moves the
                // followers need, and the next round supersedes it.
                for (_, a) in waiting.drain(..) {
                    let a = going_out_late(&mut leader, a);
                    let sent = send(&mut leader, a, &mut counted_out, &mut held_back);
                    MarkersDue::note(&mut markers_due, sent);
                }
                publish_markers(&ros, drawing, &board, &leader, markers_due.take());
                let started = tokio::time::Instant::now();
                let planned = leader.next_round(now_s());
                for refusal in leader.take_refusals() {
                    ros.log(LogLevel::Warn, &refusal);
                }
                match planned {
                    Ok(assignments) => {
                        let offsets_s = publish_offsets_s(
                            assignments.len(),
                            params.round_period_s,
                            params.cluster_stagger_fraction,
                        );
                        let mut due = MarkersDue {
                            stamp: assignments.first().map(|a| a.header.stamp).unwrap_or_default(),
                            sent: Vec::new(),
                        };
                        for (a, offset_s) in assignments.iter().zip(offsets_s) {
                            if offset_s > 0.0 {
                                waiting.push_back((started + Duration::from_secs_f64(offset_s), a.clone()));
                            } else if let Some(a) = send(&mut leader, a.clone(), &mut counted_out, &mut held_back) {
                                due.sent.push(a);
                            }
                        }
                        markers_due = drawing.is_some().then_some(due);
                        if waiting.is_empty() {
                            publish_markers(&ros, drawing, &board, &leader, markers_due.take());
                        }
                    }
                    Err(e) => ros.log(LogLevel::Error, &format!("round {} not planned: {e}", leader.next_round_number())),
                }
            },
            Some(received) = next_or_pending(&mut fix_stream) => match received {
                // Fixes only feed the markers: a bad one is skipped quietly.
                Ok((fix, _)) => if let Err(reason) = board.on_fix(&fix, &members, leader.next_round_number()) {
                    ros.log(LogLevel::Debug, &format!("fix not drawn: {reason}"));
                },
                Err(e) => ros.log(LogLevel::Debug, &format!("undecodable fix: {e:?}")),
            },
            Some(input) = inputs.next() => {
                let outcome = match input {
                    UavInput::Bearings(Ok(m)) => {
                        counted_in.add(&uav_counted(m.receiver_id, &members, "bearings"));
                        leader.on_bearings(&m).map_err(|e| e.to_string())
                    }
                    UavInput::Target(Ok(t)) => {
                        counted_in.add(&uav_counted(t.uav_id, &members, "target"));
                        leader.on_target(&t, now_s()).map_err(|e| e.to_string())
                    }
                    UavInput::Bearings(Err(e)) | UavInput::Target(Err(e)) => Err(format!("undecodable: {e}")),
                };
                if let Err(reason) = outcome {
                    refused += 1;
                    ros.log(LogLevel::Warn, &format!("message refused ({refused} so far): {reason}"));
                }
            }
        }
    }
    ros.log(LogLevel::Info, &shutdown_line(&counted_in, &counted_out));
    ros.log(LogLevel::Info, "shutting down");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clusters_are_spread_evenly_over_the_fraction_of_the_period() {
        assert_eq!(publish_offsets_s(1, 1.5, 0.5), [0.0]);
        assert_eq!(publish_offsets_s(4, 2.0, 0.5), [0.0, 0.25, 0.5, 0.75]);
        assert_eq!(publish_offsets_s(3, 1.5, 0.0), [0.0, 0.0, 0.0]);
        assert!(publish_offsets_s(0, 1.5, 0.5).is_empty());
        // The last cluster leaves at least a tenth of the period for answers.
        let last = *publish_offsets_s(1000, 1.5, 0.9).last().unwrap();
        assert!(last < 0.9 * 1.5, "{last}");
    }

    /// Test idea: one crafted fix of round 4e9 was kept, and every real fix
    /// after it was older: FY03's marker froze until the leader restarted.
    #[test]
    fn a_fix_of_a_round_not_planned_yet_is_not_drawn() {
        use crate::wire::Point;
        let fix = |round: u32| PositionFix {
            uav_id: 3,
            round,
            status: PositionFix::STATUS_OK,
            position: Point::new(1.0, 2.0, 0.0),
            heading: 0.0,
            covariance: [1e-4, 0.0, 0.0, 1e-4],
            residual_rms: 0.0,
            gdop: 1.0,
            transmitter_ids: vec![0, 1, 4],
            ..PositionFix::default()
        };
        let members = [0, 1, 2, 3, 4];
        let mut board = FixBoard::default();
        fix(2).validate().unwrap();
        let e = board.on_fix(&fix(4_000_000_000), &members, 3).unwrap_err();
        assert!(e.contains("not planned yet"), "{e}");
        assert_eq!(
            board.on_fix(&fix(2), &members, 3),
            Ok(()),
            "the real fix is drawn"
        );
        assert_eq!(
            board.on_fix(&fix(3), &members, 3),
            Ok(()),
            "up to the next round"
        );
        assert!(
            board.on_fix(&fix(2), &members, 3).is_err(),
            "older than the kept one"
        );
    }

    #[test]
    fn the_stagger_fraction_is_read_and_checked() {
        let params = |v: ParamValue| {
            let mut m = ParamMap::new();
            m.insert("cluster_stagger_fraction".into(), v);
            LeaderParams::from_params(&m)
        };
        assert_eq!(
            LeaderParams::from_params(&ParamMap::new())
                .unwrap()
                .cluster_stagger_fraction,
            0.5
        );
        assert_eq!(
            params(ParamValue::Double(0.0))
                .unwrap()
                .cluster_stagger_fraction,
            0.0
        );
        for bad in [0.95, -0.1, f64::NAN] {
            let e = params(ParamValue::Double(bad)).unwrap_err().to_string();
            assert!(e.contains("cluster_stagger_fraction"), "{e}");
        }
    }
}
