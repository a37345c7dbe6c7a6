//! `fake_formation_node`: the fake formation publisher. Simulates the UAVs' true
//! positions (the configured formation, Table A1 by default), publishes every
//! receiver's bearings when a round's assignment arrives, and moves each UAV as
//! its flight controller would when it tracks its setpoints (see
//! [`crate::nodes::fake`]). Logs the formation error every round and publishes
//! the ground truth (true positions and errors) on `/formation/truth`.
//!
//! Subscribes `/formation/leaders`, `/formation/fixes` and every `/fyNN/setpoint`;
//! publishes every `/fyNN/bearings` and `/formation/truth` (`FormationTruth`,
//! reliable, transient local): at start (round 0) and when each round starts.

use crate::config::{ConfigError, ParamReader, PlanConfig};
use crate::frames::WorldFrame;
use crate::nodes::counts::{shutdown_line, uav_counted, SampleCounts};
use crate::nodes::fake::FakeFormation;
use crate::nodes::leader_node::uav_topic;
use crate::nodes::trajectory_node::now_s;
use crate::params::ParamMap;
use crate::ros::node::{shutdown_signal, NodeSetup, RosNode, StartError};
use crate::ros::qos;
use crate::ros_args::LogLevel;
use crate::simulation::FormationErrors;
use crate::wire::{
    BearingMeasurement, FormationTruth, LeaderAssignment, PositionFix, TrajectorySetpoint,
};
use crate::UavId;
use futures::stream::{select_all, BoxStream};
use futures::StreamExt;
use std::collections::BTreeMap;

/// What the fake formation reports after each round's bearings went out.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundErrors {
    /// The round whose bearings were just published.
    pub round: u32,
    /// Its cluster.
    pub cluster_id: u16,
    /// Its transmitters.
    pub transmitters: Vec<UavId>,
    /// Errors of the true positions when the round started.
    pub errors: FormationErrors,
    /// The true positions then, formation frame, metres, by UAV (ascending).
    pub true_positions_m: Vec<(UavId, [f64; 2])>,
}

enum Input {
    Leaders(Result<LeaderAssignment, String>),
    Fix(Result<PositionFix, String>),
    /// A setpoint, with the UAV whose topic it came on.
    Setpoint(UavId, Result<TrajectorySetpoint, String>),
}

/// Runs the node until Ctrl-C or SIGTERM.
pub async fn run(setup: NodeSetup) -> Result<(), StartError> {
    run_until(setup, shutdown_signal(), None).await
}

/// The simulated formation as the node starts with `map` (no DDS): what a
/// composing process checks before it starts any node.
pub fn fake_from_params(map: &ParamMap) -> Result<(PlanConfig, FakeFormation), StartError> {
    let config =
        PlanConfig::from_params(map).map_err(|e: ConfigError| StartError::Config(e.to_string()))?;
    let world = WorldFrame::from_params(&mut ParamReader::new(map))
        .map_err(|e| StartError::Config(e.to_string()))?;
    world
        .check_at(crate::nodes::trajectory_node::now_s())
        .map_err(|e| StartError::Config(e.to_string()))?;
    let fake = FakeFormation::new(&config, "formation")
        .map_err(StartError::Config)?
        .with_world(world);
    Ok((config, fake))
}

/// Runs the node until `stop` resolves; sends each round's errors to `report`.
pub async fn run_until(
    setup: NodeSetup,
    stop: impl std::future::Future<Output = ()>,
    report: Option<tokio::sync::mpsc::UnboundedSender<RoundErrors>>,
) -> Result<(), StartError> {
    let (_, mut fake) = fake_from_params(&setup.args.params)?;
    let mut ros = RosNode::start(&setup, &ParamMap::new())?;
    let leaders = ros
        .subscribe::<LeaderAssignment>("/formation/leaders", &qos::leaders(fake.cluster_count()))?;
    let fixes = ros.subscribe::<PositionFix>("/formation/fixes", &qos::FIXES)?;
    let truth = ros.publisher::<FormationTruth>("/formation/truth", &qos::TRUTH)?;
    let mut bearing_pubs = BTreeMap::new();
    let mut setpoint_subs = Vec::new();
    for uav in fake.uav_ids() {
        bearing_pubs.insert(
            uav,
            ros.publisher::<BearingMeasurement>(&uav_topic(uav, "bearings"), &qos::BEARINGS)?,
        );
        setpoint_subs.push((
            uav,
            ros.subscribe::<TrajectorySetpoint>(&uav_topic(uav, "setpoint"), &qos::SETPOINT)?,
        ));
    }
    ros.spin()?;
    let mut streams: Vec<BoxStream<'_, Input>> = vec![
        leaders
            .async_stream()
            .map(|r| Input::Leaders(r.map(|(m, _)| m).map_err(|e| format!("{e:?}"))))
            .boxed(),
        fixes
            .async_stream()
            .map(|r| Input::Fix(r.map(|(m, _)| m).map_err(|e| format!("{e:?}"))))
            .boxed(),
    ];
    for (uav, s) in &setpoint_subs {
        let uav = *uav;
        streams.push(
            s.async_stream()
                .map(move |r| Input::Setpoint(uav, r.map(|(m, _)| m).map_err(|e| format!("{e:?}"))))
                .boxed(),
        );
    }
    let mut inputs = select_all(streams);
    ros.log(
        LogLevel::Info,
        &format!("simulating {} UAVs", fake.uav_ids().len()),
    );
    if let Err(e) = truth.publish(fake.truth(0, now_s())) {
        ros.log(LogLevel::Warn, &format!("truth not published: {e:?}"));
    }
    let mut refused_setpoints = 0u64;
    let mut refused_rounds = 0u64;
    let mut undecodable = 0u64;
    let uav_ids = fake.uav_ids();
    let mut counted_in = SampleCounts::new();
    let mut counted_out = SampleCounts::new();
    tokio::pin!(stop);
    loop {
        tokio::select! {
            _ = &mut stop => break,
            Some(input) = inputs.next() => match input {
                Input::Leaders(Ok(a)) => {
                    counted_in.add("/formation/leaders");
                    // Only the formation's clusters: each admits its own rounds,
                    // and the bearings kept for the fixes to come are bounded
                    // by them.
                    if let Err(e) = a.validate() {
                        ros.log(LogLevel::Warn, &format!("assignment refused: {e}"));
                        continue;
                    }
                    // Each cluster's round once: transient local redelivers the latest.
                    match fake.admit_round(a.cluster_id, a.round) {
                        Ok(true) => {}
                        Ok(false) => continue,
                        Err(e) => {
                            // A stale or crafted leader's every round: the 1st,
                            // 2nd, 4th, 8th... refusal is said.
                            refused_rounds += 1;
                            if refused_rounds.is_power_of_two() {
                                ros.log(LogLevel::Warn, &format!(
                                    "assignment refused ({refused_rounds} so far): {e}"
                                ));
                            }
                            continue;
                        }
                    }
                    let errors = fake.errors();
                    ros.log(LogLevel::Info, &format!(
                        "round {}: max position error {:.3e} m, rms {:.3e} m",
                        a.round, errors.max_position_error_m, errors.rms_position_error_m
                    ));
                    let t = fake.truth(a.round, now_s());
                    if let Some(tx) = &report {
                        let true_positions_m = t.uav_ids.iter().zip(&t.true_positions).map(|(&id, p)| (id, [p.x, p.y])).collect();
                        let _ = tx.send(RoundErrors { round: a.round, cluster_id: a.cluster_id, transmitters: a.transmitter_ids.clone(), errors, true_positions_m });
                    }
                    match truth.publish(t) {
                        Ok(()) => counted_out.add("/formation/truth"),
                        Err(e) => ros.log(LogLevel::Warn, &format!("truth not published: {e:?}")),
                    }
                    for m in fake.measure(&a, now_s()) {
                        if let Some(p) = bearing_pubs.get(&m.receiver_id) {
                            let topic = uav_topic(m.receiver_id, "bearings");
                            match p.publish(m) {
                                Ok(()) => counted_out.add(&topic),
                                Err(e) => ros.log(LogLevel::Warn, &format!("bearings not published: {e:?}")),
                            }
                        }
                    }
                }
                Input::Fix(Ok(f)) => {
                    counted_in.add("/formation/fixes");
                    fake.on_fix(&f)
                }
                Input::Setpoint(uav, Ok(s)) => {
                    counted_in.add(&uav_counted(uav, &uav_ids, "setpoint"));
                    if let Err(e) = fake.on_setpoint_from(uav, &s) {
                        // At 50 Hz a miswired publisher would flood the log:
                        // the 1st, 2nd, 4th, 8th... refusal is said.
                        refused_setpoints += 1;
                        if refused_setpoints.is_power_of_two() {
                            ros.log(LogLevel::Warn, &format!(
                                "setpoint refused ({refused_setpoints} so far): {e}"
                            ));
                        }
                    }
                }
                Input::Leaders(Err(e)) | Input::Fix(Err(e)) | Input::Setpoint(_, Err(e)) => {
                    // A publisher of another layout under our type name, at 50 Hz
                    // on a setpoint topic: throttled as the refusals are.
                    undecodable += 1;
                    if undecodable.is_power_of_two() {
                        ros.log(LogLevel::Warn, &format!(
                            "undecodable message ({undecodable} so far): {e}"
                        ));
                    }
                }
            }
        }
    }
    ros.log(LogLevel::Info, &shutdown_line(&counted_in, &counted_out));
    ros.log(LogLevel::Info, "shutting down");
    Ok(())
}
