//! `follower_node`: one UAV's passive fix and Monte Carlo target.
//!
//! Subscribes its cluster's `/formation/cluster_NN/leaders` (`LeaderAssignment`,
//! transient local; see [`cluster_leaders_topic`]) and
//! `bearings` (`BearingMeasurement`), and with `pooled: true` (the default) also
//! every other cluster member's `/fyNN/bearings`, to run the pooled estimator
//! with the members' moves that the assignments relay (`member_targets`; see
//! [`crate::nodes::follower`]); publishes
//! `/formation/fixes` (`PositionFix`, with a status for every round it answers)
//! and `target` (`EndpointTarget`, transient local). Run it in the UAV's namespace
//! (`-r __ns:=/fy03 -p uav_id:=3`); the formation comes from the shared
//! parameters (`formation.*`, `target.*`; the CUMCM Table A1 circle by default).

use crate::config::{ConfigError, ParamReader, PlanConfig, PACKAGE_PARAMETERS};
use crate::cooperative::SharedRounds;
use crate::nodes::counts::{shutdown_line, uav_counted, SampleCounts};
use crate::nodes::follower::{
    Follower, FollowerError, FollowerSettings, MAX_ANSWER_DELAY_S, MAX_POOL_TIMEOUT_S,
    MAX_TRAJECTORY_DURATION_S,
};
use crate::nodes::intra::TargetSender;
use crate::nodes::leader_node::{cluster_leaders_topic, uav_inputs, uav_topic, UavInput};
use crate::nodes::trajectory_node::now_s;
use crate::params::{ParamMap, ParamValue};
use crate::ros::node::{shutdown_signal, NodeSetup, RosNode, StartError};
use crate::ros::qos;
use crate::ros_args::LogLevel;
use crate::wire::{BearingMeasurement, EndpointTarget, LeaderAssignment, PositionFix};
use crate::UavId;
use futures::StreamExt;
use std::time::Duration;

/// The node's own validated parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerParams {
    /// The UAV (required).
    pub uav_id: UavId,
    /// Seconds from a fix to the predefined arrival time.
    pub trajectory_duration_s: f64,
    /// Seed of the Monte Carlo draws.
    pub seed: u64,
    /// Pool the cluster's bearings (the cooperative scheme) or fix alone.
    pub pooled: bool,
    /// Seconds to wait for the other receivers' bearings of a round.
    pub pool_timeout_s: f64,
    /// Seconds past `pool_timeout_s` after its bearings' measurement that a
    /// round is still answered.
    pub max_answer_delay_s: f64,
}

impl FollowerParams {
    /// Reads and validates the parameters; `seed` defaults to `default_seed`
    /// (the plan's `simulation.seed`, so the nodes replay `formation plan`).
    pub fn from_params(map: &ParamMap, default_seed: u64) -> Result<Self, ConfigError> {
        let mut r = ParamReader::new(map);
        let uav_id = r.uav_id()?;
        let trajectory_duration_s =
            r.double("trajectory_duration_s", 5.0, 0.1, MAX_TRAJECTORY_DURATION_S)?;
        let seed = r.integer(
            "seed",
            default_seed.min(i64::MAX as u64) as i64,
            0,
            i64::MAX,
        )? as u64;
        // `frame_id` is the trajectory node's (its setpoints may be in
        // `world`): fixes and targets are always in the formation frame,
        // where the cluster is estimated, so a shared `frame_id: world`
        // leaves the follower as it is.
        let pooled = r.boolean("pooled", true)?;
        let pool_timeout_s = r.double("pool_timeout_s", 0.25, 0.0, MAX_POOL_TIMEOUT_S)?;
        let max_answer_delay_s = r.double("max_answer_delay_s", 1.0, 0.0, MAX_ANSWER_DELAY_S)?;
        r.finish_sharing(PACKAGE_PARAMETERS)?;
        Ok(Self {
            uav_id,
            trajectory_duration_s,
            seed,
            pooled,
            pool_timeout_s,
            max_answer_delay_s,
        })
    }

    fn declared(&self, plan: &PlanConfig) -> ParamMap {
        let mut m = ParamMap::new();
        m.insert("uav_id".into(), ParamValue::Integer(self.uav_id as i64));
        m.insert(
            "trajectory_duration_s".into(),
            ParamValue::Double(self.trajectory_duration_s),
        );
        m.insert(
            "seed".into(),
            ParamValue::Integer(self.seed.min(i64::MAX as u64) as i64),
        );
        m.insert("pooled".into(), ParamValue::Bool(self.pooled));
        m.insert(
            "pool_timeout_s".into(),
            ParamValue::Double(self.pool_timeout_s),
        );
        m.insert(
            "max_answer_delay_s".into(),
            ParamValue::Double(self.max_answer_delay_s),
        );
        m.insert("target.k1".into(), ParamValue::Double(plan.target.k1));
        m.insert("target.k2".into(), ParamValue::Double(plan.target.k2));
        m.insert(
            "target.samples".into(),
            ParamValue::Integer(plan.target.samples as i64),
        );
        m
    }
}

/// Builds the follower's logic from the node's parameters.
pub fn follower_from_params(
    map: &ParamMap,
) -> Result<(FollowerParams, PlanConfig, Follower), StartError> {
    let config = |e: ConfigError| StartError::Config(e.to_string());
    let mut shared = map.clone();
    // The follower has no use for a plan's own starting positions.
    shared.retain(|k, _| !k.starts_with("formation.initial_"));
    let plan = PlanConfig::from_params(&shared).map_err(config)?;
    let params = FollowerParams::from_params(map, plan.simulation.seed).map_err(config)?;
    let formation = plan.formation.build().map_err(config)?;
    let cluster = formation.cluster_of(params.uav_id).ok_or_else(|| {
        StartError::Config(format!(
            "uav_id = {} is not a member of the formation",
            params.uav_id
        ))
    })?;
    let settings = FollowerSettings {
        uav_id: params.uav_id,
        trajectory_duration_s: params.trajectory_duration_s,
        k1: plan.target.k1,
        k2: plan.target.k2,
        constraint_probability: plan.target.constraint_probability,
        samples: plan.target.samples,
        seed: params.seed,
        frame_id: "formation".into(),
        pooled: params.pooled,
        pool_timeout_s: params.pool_timeout_s,
        max_answer_delay_s: params.max_answer_delay_s,
        initial_stddev_m: plan.estimator.initial_stddev_m,
        window_rounds: plan.estimator.window_rounds,
        max_residual_sigmas: plan.estimator.max_residual_sigmas,
    };
    let follower = Follower::new(settings, cluster).map_err(StartError::Config)?;
    Ok((params, plan, follower))
}

/// Runs the node until Ctrl-C or SIGTERM.
pub async fn run(setup: NodeSetup) -> Result<(), StartError> {
    run_until(setup, shutdown_signal()).await
}

/// Runs the node until `stop` resolves (the demo runs many nodes in one process).
pub async fn run_until(
    setup: NodeSetup,
    stop: impl std::future::Future<Output = ()>,
) -> Result<(), StartError> {
    run_composed(setup, stop, None, None).await
}

/// [`run_until`], also handing every target to the UAV's trajectory node in
/// this process through `link` (see [`crate::nodes::intra`]), and pooling
/// each round through `rounds`, which the other followers composed in this
/// process hold too (see [`SharedRounds`]).
pub async fn run_composed(
    setup: NodeSetup,
    stop: impl std::future::Future<Output = ()>,
    link: Option<TargetSender>,
    rounds: Option<SharedRounds>,
) -> Result<(), StartError> {
    let (params, plan, mut follower) = follower_from_params(&setup.args.params)?;
    let sharing = rounds.is_some() && follower.is_pooled();
    if let Some(rounds) = rounds {
        follower.share_rounds(rounds);
    }
    let clusters = plan
        .formation
        .build()
        .map_err(|e| StartError::Config(e.to_string()))?
        .clusters
        .len();
    let mut ros = RosNode::start(&setup, &params.declared(&plan))?;
    let timing = ros.child_logger("timing");
    // Its own cluster's assignments only. The depth is the formation-wide
    // topic's, so that a follower remapped to `/formation/leaders` (`-r
    // /formation/cluster_NN/leaders:=/formation/leaders` with its cluster's
    // NN, as before there were cluster topics) still gets its cluster's from a
    // burst of them all. Counted, as every topic in the shutdown line, by the
    // name subscribed (before remapping).
    let leaders_topic = cluster_leaders_topic(follower.cluster_id());
    let leaders = ros.subscribe::<LeaderAssignment>(&leaders_topic, &qos::leaders(clusters))?;
    // Its own bearings first, then (pooled) every other member's bearings. The
    // members' moves come relayed in the assignments (`member_targets`), not
    // from each member's target topic: that would be n(n-1) deliveries in every
    // round's burst, while the moves are only needed by the next round.
    let mut shared_subs = vec![ros.subscribe::<BearingMeasurement>("bearings", &qos::BEARINGS)?];
    if follower.is_pooled() {
        for uav in follower.cluster_ids() {
            if uav == params.uav_id {
                continue;
            }
            shared_subs.push(
                ros.subscribe::<BearingMeasurement>(&uav_topic(uav, "bearings"), &qos::BEARINGS)?,
            );
        }
    }
    let fixes = ros.publisher::<PositionFix>("/formation/fixes", &qos::FIXES)?;
    let targets = ros.publisher::<EndpointTarget>("target", &qos::TARGET)?;
    ros.spin()?;
    ros.log(
        LogLevel::Info,
        &format!(
            "following as FY{:02} ({})",
            params.uav_id,
            if params.pooled {
                "pooling the cluster's bearings"
            } else {
                "own bearings only"
            }
        ),
    );

    let mut leader_stream = Box::pin(leaders.async_stream());
    let mut inputs = uav_inputs(&shared_subs, &[]);
    let mut tick = tokio::time::interval(Duration::from_millis(TICK_MS));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(stop);
    let mut refused = 0u64;
    let mut restarts_logged = 0u32;
    let mut refusals_logged = 0u32;
    let mut dropped_logged = 0u64;
    let members = follower.cluster_ids();
    let mut counted_in = SampleCounts::new();
    let mut counted_out = SampleCounts::new();
    // The silence before a round far ahead is timed on the monotonic clock,
    // which no step of the system clock moves.
    let started = std::time::Instant::now();
    let monotonic_s = move || started.elapsed().as_secs_f64();
    loop {
        let mut received_s = 0.0;
        let outcome = tokio::select! {
            _ = &mut stop => break,
            received = leader_stream.next() => match received {
                Some(Ok((a, _))) => {
                    received_s = now_s();
                    counted_in.add(&leaders_topic);
                    follower
                        .on_assignment_at(a, received_s, monotonic_s())
                        .map_err(Refusal::Logic)
                }
                Some(Err(e)) => Err(Refusal::Decode(format!("{e:?}"))),
                None => break,
            },
            Some(input) = inputs.next() => match input {
                UavInput::Bearings(Ok(m)) => {
                    received_s = now_s();
                    counted_in.add(&uav_counted(m.receiver_id, &members, "bearings"));
                    follower
                        .on_bearings_at(m, received_s, monotonic_s())
                        .map_err(Refusal::Logic)
                }
                UavInput::Target(Ok(t)) => {
                    counted_in.add(&uav_counted(t.uav_id, &members, "target"));
                    follower.on_target(&t).map(|()| None).map_err(Refusal::Logic)
                }
                UavInput::Bearings(Err(e)) | UavInput::Target(Err(e)) => Err(Refusal::Decode(e)),
            },
            _ = tick.tick() => {
                received_s = now_s();
                follower.on_tick(received_s).map_err(Refusal::Logic)
            }
        };
        if follower.refused_rounds() > refusals_logged {
            refusals_logged = follower.refused_rounds();
            ros.log(
                LogLevel::Warn,
                &format!(
                    "pooled estimator, {} ({refusals_logged} so far)",
                    follower.last_refusal()
                ),
            );
        }
        if follower.dropped_moves() > dropped_logged {
            let new = follower.dropped_moves() - dropped_logged;
            dropped_logged = follower.dropped_moves();
            ros.log(
                LogLevel::Warn,
                &format!(
                    "pooled estimator: {new} member move(s) dropped, each taking an estimate out of range when applied in round order ({dropped_logged} so far)"
                ),
            );
        }
        if follower.estimator_restarts() > restarts_logged {
            restarts_logged = follower.estimator_restarts();
            ros.log(
                LogLevel::Warn,
                &format!(
                    "rounds were flown without this UAV (a lost link?): pooled estimator restarted from the slots ({restarts_logged} so far)"
                ),
            );
        }
        match outcome {
            Ok(Some(out)) => {
                let answered_ms = (now_s() - received_s) * 1e3;
                let samples = out.target.as_ref().map_or(0, |t| t.samples);
                let round = out.fix.round;
                let no_fix = (out.fix.status != PositionFix::STATUS_OK)
                    .then(|| format!("round {round}: no fix: {}", out.fix.message));
                // The target first: the trajectory node waits for it (in
                // this process, without DDS, when composed with it). Logging
                // comes after, off the round's path: each line is also a
                // `/rosout` sample through the participant's event loop.
                if let Some(t) = out.target {
                    if let Some(link) = &link {
                        link.send(&t);
                    }
                    match targets.publish(t) {
                        Ok(()) => counted_out.add(&uav_topic(params.uav_id, "target")),
                        Err(e) => ros.log(LogLevel::Warn, &format!("target not published: {e:?}")),
                    }
                }
                match fixes.publish(out.fix) {
                    Ok(()) => counted_out.add("/formation/fixes"),
                    Err(e) => ros.log(LogLevel::Warn, &format!("fix not published: {e:?}")),
                }
                // On `<node>.timing`, as the trajectory node's: `--log-level
                // fy03.follower_node.timing:=debug` shows a round's cost
                // without the per-message debug lines.
                ros.log_to(
                    &timing,
                    LogLevel::Debug,
                    &format!(
                        "round {round}: answered in {answered_ms:.3} ms (pooled fix and {samples} Monte Carlo samples)"
                    ),
                );
                if let Some(line) = no_fix {
                    ros.log(LogLevel::Warn, &line);
                }
            }
            Ok(None) => {}
            Err(Refusal::Logic(FollowerError::NoAssignment(round))) => {
                ros.log(
                    LogLevel::Debug,
                    &format!("bearings of round {round} kept until its assignment arrives"),
                );
            }
            Err(Refusal::Logic(e @ FollowerError::Waiting { .. })) => {
                ros.log(LogLevel::Debug, &e.to_string());
            }
            Err(reason) => {
                refused += 1;
                ros.log(
                    LogLevel::Warn,
                    &format!("message refused ({refused} so far): {reason}"),
                );
            }
        }
    }
    if sharing {
        ros.log(
            LogLevel::Info,
            &format!(
                "pooled rounds taken, solved, from another follower in this process: {}",
                follower.rounds_shared()
            ),
        );
    }
    ros.log(LogLevel::Info, &shutdown_line(&counted_in, &counted_out));
    ros.log(LogLevel::Info, "shutting down");
    Ok(())
}

/// How often a round waiting for other receivers is checked for its timeout.
const TICK_MS: u64 = 20;

/// Why a received message was not used.
#[derive(Debug)]
enum Refusal {
    Logic(FollowerError),
    Decode(String),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Logic(e) => write!(f, "{e}"),
            Refusal::Decode(e) => write!(f, "undecodable: {e}"),
        }
    }
}
