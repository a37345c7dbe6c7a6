//! `follower_node`: one UAV's passive fix and Monte Carlo target.
//!
//! Subscribes `/formation/leaders` (`LeaderAssignment`, transient local) and
//! `bearings` (`BearingMeasurement`); publishes `/formation/fixes`
//! (`PositionFix`, with a status for every round it answers) and `target`
//! (`EndpointTarget`, transient local). Run it in the UAV's namespace
//! (`-r __ns:=/fy03 -p uav_id:=3`); the formation comes from the shared
//! parameters (`formation.*`, `target.*`; the CUMCM Table A1 circle by default).

use crate::config::{ConfigError, ParamReader, PlanConfig, PACKAGE_PARAMETERS};
use crate::nodes::follower::{Follower, FollowerError, FollowerSettings};
use crate::nodes::trajectory_node::now_s;
use crate::params::{ParamMap, ParamValue};
use crate::ros::node::{shutdown_signal, NodeSetup, RosNode, StartError};
use crate::ros::qos;
use crate::ros_args::LogLevel;
use crate::wire::{BearingMeasurement, EndpointTarget, LeaderAssignment, PositionFix};
use crate::UavId;
use futures::StreamExt;

/// The node's own validated parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerParams {
    /// The UAV (required).
    pub uav_id: UavId,
    /// Seconds from a fix to the predefined arrival time.
    pub trajectory_duration_s: f64,
    /// Seed of the Monte Carlo draws.
    pub seed: u64,
    /// Frame of published points.
    pub frame_id: String,
}

impl FollowerParams {
    /// Reads and validates the parameters.
    pub fn from_params(map: &ParamMap) -> Result<Self, ConfigError> {
        let mut r = ParamReader::new(map);
        let uav_id = r.uav_id()?;
        let trajectory_duration_s = r.double("trajectory_duration_s", 5.0, 0.1, 600.0)?;
        let seed = r.integer("seed", 0, 0, i64::MAX)? as u64;
        let frame_id = r.choice("frame_id", "formation", &["formation"])?;
        r.finish_sharing(PACKAGE_PARAMETERS)?;
        Ok(Self {
            uav_id,
            trajectory_duration_s,
            seed,
            frame_id,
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
        m.insert("frame_id".into(), ParamValue::String(self.frame_id.clone()));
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
    let params = FollowerParams::from_params(map).map_err(config)?;
    let mut shared = map.clone();
    // The follower has no use for a plan's own starting positions.
    shared.retain(|k, _| !k.starts_with("formation.initial_"));
    let plan = PlanConfig::from_params(&shared).map_err(config)?;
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
        frame_id: params.frame_id.clone(),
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
    let (params, plan, mut follower) = follower_from_params(&setup.args.params)?;
    let mut ros = RosNode::start(&setup, &params.declared(&plan))?;
    let leaders = ros.subscribe::<LeaderAssignment>("/formation/leaders", &qos::LEADERS)?;
    let bearings = ros.subscribe::<BearingMeasurement>("bearings", &qos::BEARINGS)?;
    let fixes = ros.publisher::<PositionFix>("/formation/fixes", &qos::FIXES)?;
    let targets = ros.publisher::<EndpointTarget>("target", &qos::TARGET)?;
    ros.spin()?;
    ros.log(
        LogLevel::Info,
        &format!("following as FY{:02}", params.uav_id),
    );

    let mut leader_stream = Box::pin(leaders.async_stream());
    let mut bearing_stream = Box::pin(bearings.async_stream());
    tokio::pin!(stop);
    let mut refused = 0u64;
    loop {
        let outcome = tokio::select! {
            _ = &mut stop => break,
            received = leader_stream.next() => match received {
                Some(Ok((a, _))) => follower.on_assignment(a, now_s()).map_err(Refusal::Logic),
                Some(Err(e)) => Err(Refusal::Decode(format!("{e:?}"))),
                None => break,
            },
            received = bearing_stream.next() => match received {
                Some(Ok((m, _))) => follower.on_bearings(m, now_s()).map(Some).map_err(Refusal::Logic),
                Some(Err(e)) => Err(Refusal::Decode(format!("{e:?}"))),
                None => break,
            },
        };
        match outcome {
            Ok(Some(out)) => {
                if out.fix.status != PositionFix::STATUS_OK {
                    ros.log(
                        LogLevel::Warn,
                        &format!("round {}: no fix: {}", out.fix.round, out.fix.message),
                    );
                }
                if let Err(e) = fixes.publish(out.fix) {
                    ros.log(LogLevel::Warn, &format!("fix not published: {e:?}"));
                }
                if let Some(t) = out.target {
                    if let Err(e) = targets.publish(t) {
                        ros.log(LogLevel::Warn, &format!("target not published: {e:?}"));
                    }
                }
            }
            Ok(None) => {}
            Err(Refusal::Logic(FollowerError::NoAssignment(round))) => {
                ros.log(
                    LogLevel::Debug,
                    &format!("bearings of round {round} kept until its assignment arrives"),
                );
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
    ros.log(LogLevel::Info, "shutting down");
    Ok(())
}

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
