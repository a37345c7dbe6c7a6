//! `trajectory_node`: plans the minimum-jerk quintic from the UAV's current state
//! to its endpoint target, arriving at the predefined time, and streams sampled
//! setpoints at `setpoint_rate_hz`.
//!
//! Subscribes `target` (`EndpointTarget`, reliable, transient local); publishes
//! `setpoint` (`TrajectorySetpoint`, best effort) and `planned_path`
//! (`nav_msgs/Path`, transient local). Names are relative: run it in the UAV's
//! namespace (`-r __ns:=/fy03`).
//!
//! Optional outputs (see [`crate::nodes::px4`]): with `px4.enabled`, every
//! setpoint also goes to PX4 as `px4_msgs/TrajectorySetpoint` (NED) on
//! `fmu/in/trajectory_setpoint`, with the `OffboardControlMode` heartbeat on
//! `fmu/in/offboard_control_mode` at 10 Hz once there is a plan; both in the
//! node's namespace (`/fy03/fmu/in/...`), or in `px4.namespace` (`/px4_1`, as
//! PX4's multi-vehicle bridge names them; `/` for a single PX4's
//! `/fmu/in/...`) when set. With
//! `pose_setpoint.enabled`, every setpoint also goes out as a
//! `geometry_msgs/PoseStamped` on `setpoint_pose`.

use crate::config::{ConfigError, ParamReader, PlanConfig, PACKAGE_PARAMETERS};
use crate::frames::{WorldFrame, FRAMES};
use crate::nodes::counts::{shutdown_line, SampleCounts};
use crate::nodes::intra::{PlanBoard, SeenTargets, TargetReceiver, TargetSource};
use crate::nodes::leader_node::uav_topic;
use crate::nodes::px4::{
    is_valid_namespace, offboard_heartbeat, pose_setpoint, px4_setpoint, px4_topic, timestamp_us,
    HeadingHold, HEARTBEAT_RATE_HZ, OFFBOARD_CONTROL_MODE_TOPIC, TRAJECTORY_SETPOINT_TOPIC,
};
use crate::nodes::setpoint_clock::SetpointClock;
use crate::nodes::tracker::{
    FlightClock, LimitPolicy, PeerOutcome, SeparationPolicy, SeparationSettings, SetpointLimits,
    Tracker,
};
use crate::params::{ParamMap, ParamValue};
use crate::ros::node::{shutdown_signal, NodeSetup, RosNode, StartError};
use crate::ros::qos;
use crate::ros_args::LogLevel;
use crate::separation::PeerPath;
use crate::trajectory::Limits;
use crate::wire::px4::{OffboardControlMode, TrajectorySetpoint as Px4Setpoint};
use crate::wire::{EndpointTarget, Path, PoseStamped, Time, TrajectorySetpoint};
use crate::UavId;
use futures::StreamExt;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The node's validated parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryParams {
    /// The UAV this node flies (required).
    pub uav_id: UavId,
    /// Setpoint stream rate, Hz.
    pub setpoint_rate_hz: f64,
    /// Frame of the setpoints: `formation` or `world`.
    pub frame_id: String,
    /// Where the formation frame is in the world (used when `frame_id` is `world`).
    pub world: WorldFrame,
    /// Speed and acceleration limits (`None`: not enforced).
    pub limits: Option<SetpointLimits>,
    /// Minimum separation from the cluster's other plans (`None`: not checked).
    pub separation: Option<SeparationSettings>,
    /// PX4 output: `None` when `px4.enabled` is false, else the namespace of
    /// PX4's topics (empty: the node's own).
    pub px4_namespace: Option<String>,
    /// `geometry_msgs/PoseStamped` setpoints on `setpoint_pose`.
    pub pose_setpoint: bool,
}

impl TrajectoryParams {
    /// Reads and validates the parameters; names the offending one on error.
    pub fn from_params(map: &ParamMap) -> Result<Self, ConfigError> {
        let mut r = ParamReader::new(map);
        let uav_id = r.uav_id()?;
        let setpoint_rate_hz = r.double("setpoint_rate_hz", 50.0, 0.1, 1000.0)?;
        let frame_id = r.choice("frame_id", "formation", FRAMES)?;
        let world = WorldFrame::from_params(&mut r)?;
        // 0 leaves a limit off; both off (the default) enforces none.
        let max_speed_mps = r.double("limits.max_speed_mps", 0.0, 0.0, 1000.0)?;
        let max_acceleration_mps2 = r.double("limits.max_acceleration_mps2", 0.0, 0.0, 1000.0)?;
        let policy = match r
            .choice("limits.policy", "stretch", &["stretch", "refuse"])?
            .as_str()
        {
            "refuse" => LimitPolicy::Refuse,
            _ => LimitPolicy::Stretch,
        };
        let max_stretch = r.double("limits.max_stretch", 4.0, 1.0, 100.0)?;
        // 0 turns the check off.
        let min_separation_m = r.double("safety.min_separation_m", 2.0, 0.0, 1e4)?;
        let separation_policy = match r
            .choice("safety.policy", "hold", &["hold", "report"])?
            .as_str()
        {
            "report" => SeparationPolicy::Report,
            _ => SeparationPolicy::Hold,
        };
        let brake_time_s = r.double("safety.brake_time_s", 2.0, 0.1, 60.0)?;
        let separation = (min_separation_m > 0.0).then_some(SeparationSettings {
            min_separation_m,
            policy: separation_policy,
            brake_time_s,
        });
        let px4_enabled = r.boolean("px4.enabled", false)?;
        let px4_namespace = r.string(
            "px4.namespace",
            "",
            is_valid_namespace,
            "'' (the node's namespace) or an absolute namespace such as '/' or '/px4_1'",
        )?;
        let pose_setpoint = r.boolean("pose_setpoint.enabled", false)?;
        let off = |v: f64| if v == 0.0 { f64::INFINITY } else { v };
        let limits = (max_speed_mps > 0.0 || max_acceleration_mps2 > 0.0).then(|| SetpointLimits {
            limits: Limits {
                max_speed_mps: off(max_speed_mps),
                max_acceleration_mps2: off(max_acceleration_mps2),
            },
            policy,
            max_stretch,
        });
        r.finish_sharing(PACKAGE_PARAMETERS)?;
        Ok(Self {
            uav_id,
            setpoint_rate_hz,
            frame_id,
            world,
            limits,
            separation,
            px4_namespace: px4_enabled.then_some(px4_namespace),
            pose_setpoint,
        })
    }

    /// The parameters as the node declares them (visible to `ros2 param`).
    pub fn declared(&self) -> ParamMap {
        let mut m = ParamMap::new();
        m.insert("uav_id".into(), ParamValue::Integer(self.uav_id as i64));
        m.insert(
            "setpoint_rate_hz".into(),
            ParamValue::Double(self.setpoint_rate_hz),
        );
        m.insert("frame_id".into(), ParamValue::String(self.frame_id.clone()));
        let w = &self.world;
        m.insert(
            "world.origin_m".into(),
            ParamValue::DoubleArray(w.origin_m.to_vec()),
        );
        m.insert(
            "world.yaw_deg".into(),
            ParamValue::Double(w.yaw_rad.to_degrees()),
        );
        m.insert(
            "world.velocity_mps".into(),
            ParamValue::DoubleArray(w.velocity_mps.to_vec()),
        );
        m.insert("world.epoch_s".into(), ParamValue::Double(w.epoch_s));
        let l = self.limits;
        let shown = |v: f64| if v.is_finite() { v } else { 0.0 };
        m.insert(
            "limits.max_speed_mps".into(),
            ParamValue::Double(l.map_or(0.0, |l| shown(l.limits.max_speed_mps))),
        );
        m.insert(
            "limits.max_acceleration_mps2".into(),
            ParamValue::Double(l.map_or(0.0, |l| shown(l.limits.max_acceleration_mps2))),
        );
        m.insert(
            "limits.policy".into(),
            ParamValue::String(
                match l.map_or(LimitPolicy::Stretch, |l| l.policy) {
                    LimitPolicy::Stretch => "stretch",
                    LimitPolicy::Refuse => "refuse",
                }
                .into(),
            ),
        );
        m.insert(
            "limits.max_stretch".into(),
            ParamValue::Double(l.map_or(4.0, |l| l.max_stretch)),
        );
        let s = self.separation;
        m.insert(
            "safety.min_separation_m".into(),
            ParamValue::Double(s.map_or(0.0, |s| s.min_separation_m)),
        );
        m.insert(
            "safety.policy".into(),
            ParamValue::String(
                match s.map_or(SeparationPolicy::Hold, |s| s.policy) {
                    SeparationPolicy::Hold => "hold",
                    SeparationPolicy::Report => "report",
                }
                .into(),
            ),
        );
        m.insert(
            "safety.brake_time_s".into(),
            ParamValue::Double(s.map_or(2.0, |s| s.brake_time_s)),
        );
        m.insert(
            "px4.enabled".into(),
            ParamValue::Bool(self.px4_namespace.is_some()),
        );
        m.insert(
            "px4.namespace".into(),
            ParamValue::String(self.px4_namespace.clone().unwrap_or_default()),
        );
        m.insert(
            "pose_setpoint.enabled".into(),
            ParamValue::Bool(self.pose_setpoint),
        );
        m
    }
}

/// The other members of `uav_id`'s cluster in the formation the parameters
/// describe (none when the UAV is not in it: then nothing is checked), and
/// of them the anchors, at their slots (they never fly, so publish no plan).
pub fn cluster_peers(
    map: &ParamMap,
    uav_id: UavId,
) -> Result<(Vec<UavId>, Vec<PeerPath>), StartError> {
    let config = |e: ConfigError| StartError::Config(e.to_string());
    let mut shared = map.clone();
    shared.retain(|k, _| !k.starts_with("formation.initial_"));
    let plan = PlanConfig::from_params(&shared).map_err(config)?;
    let formation = plan.formation.build().map_err(config)?;
    let Some(c) = formation.cluster_of(uav_id) else {
        return Ok((Vec::new(), Vec::new()));
    };
    let others: Vec<_> = c.members().filter(|s| s.id != uav_id).collect();
    let anchors = others
        .iter()
        .filter(|s| c.is_anchor(s.id))
        .map(|s| PeerPath::stationary(s.id, [s.position_m.x, s.position_m.y]))
        .collect();
    Ok((others.iter().map(|s| s.id).collect(), anchors))
}

/// Farthest from PX4's local origin, m per axis, that world setpoints go to
/// PX4: its positions are float32, whose step there is 7.8 mm (1 m at 1e7 m,
/// where a 50 Hz stream would move in metre jumps).
pub const PX4_MAX_ORIGIN_M: f64 = 1e5;

impl TrajectoryParams {
    /// With PX4 output in the world frame, refuses a world origin (at `now_s`)
    /// beyond [`PX4_MAX_ORIGIN_M`] on an axis: PX4's local NED frame is
    /// centred at its EKF origin, so such setpoints are both imprecise in
    /// float32 and far outside any local frame (UTM or Earth-centred
    /// coordinates, say, meant for another consumer).
    pub fn check_px4_frame(&self, now_s: f64) -> Result<(), ConfigError> {
        if self.px4_namespace.is_none() || self.frame_id != "world" {
            return Ok(());
        }
        let origin = self.world.position_to_world(now_s, [0.0; 3]);
        match origin
            .iter()
            .find(|v| v.is_nan() || v.abs() > PX4_MAX_ORIGIN_M)
        {
            None => Ok(()),
            Some(v) => Err(ConfigError::OutOfRange {
                name: "world.origin_m".into(),
                value: format!("{origin:?}"),
                allowed: format!(
                    "with px4.enabled, within {PX4_MAX_ORIGIN_M:e} m of PX4's local origin on \
                     each axis: {v:e} m is where PX4's float32 positions step by {:.3} m",
                    f64::from(f32_step(*v))
                ),
            }),
        }
    }
}

/// The spacing of float32 values at `v`.
fn f32_step(v: f64) -> f32 {
    let x = (v.abs() as f32).min(f32::MAX);
    f32::from_bits(x.to_bits() + 1) - x
}

/// The node's parameters, and its cluster's other members and anchors, as
/// it starts with `map` (no DDS): what a composing process checks before it
/// starts any node.
pub fn trajectory_from_params(
    map: &ParamMap,
) -> Result<(TrajectoryParams, Vec<UavId>, Vec<PeerPath>), StartError> {
    let params =
        TrajectoryParams::from_params(map).map_err(|e| StartError::Config(e.to_string()))?;
    params
        .world
        .check_at(now_s())
        .and_then(|()| params.check_px4_frame(now_s()))
        .map_err(|e| StartError::Config(e.to_string()))?;
    let (peers, anchors) = cluster_peers(map, params.uav_id)?;
    Ok((params, peers, anchors))
}

/// Seconds since the Unix epoch on this machine's clock (the ROS clock without
/// simulated time).
pub fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn stamp(t_s: f64) -> Time {
    Time::from_secs_f64(t_s).unwrap_or_default()
}

/// Where every setpoint goes: our own topic, and the optional PX4 and pose outputs.
struct Outputs {
    setpoints: crate::ros::aligned::Publisher<TrajectorySetpoint>,
    px4: Option<(
        crate::ros::aligned::Publisher<Px4Setpoint>,
        crate::ros::aligned::Publisher<OffboardControlMode>,
    )>,
    poses: Option<crate::ros::aligned::Publisher<PoseStamped>>,
    heading: HeadingHold,
}

impl Outputs {
    /// Publishes `sp` (taken at `now_s`) on every output. Best effort: a
    /// setpoint that cannot go out now is superseded by the next one anyway.
    /// Sends `sp` everywhere; true when it went out on our own topic.
    fn send(&mut self, sp: TrajectorySetpoint, now_s: f64) -> bool {
        if self.px4.is_some() || self.poses.is_some() {
            let yaw = self
                .heading
                .update([sp.velocity.x, sp.velocity.y, sp.velocity.z]);
            if let Some((px4, _)) = &self.px4 {
                let _ = px4.publish(px4_setpoint(&sp, yaw, timestamp_us(now_s)));
            }
            if let Some(poses) = &self.poses {
                let _ = poses.publish(pose_setpoint(&sp, yaw));
            }
        }
        self.setpoints.publish(sp).is_ok()
    }

    /// The offboard heartbeat (PX4 output only).
    fn heartbeat(&self, now_s: f64) {
        if let Some((_, mode)) = &self.px4 {
            let _ = mode.publish(offboard_heartbeat(timestamp_us(now_s)));
        }
    }
}

/// What the node's loop acts on, besides its timers.
enum Incoming {
    /// A target, and where it came from.
    Target(EndpointTarget, TargetSource),
    /// A peer's new plan, over DDS or from the board of this process.
    PeerPlan(UavId, std::sync::Arc<Path>),
}

/// Where the node's planned paths go: the `planned_path` topic, and the board
/// of the trajectory nodes composed in this process.
struct PathOutput {
    publisher: crate::ros::aligned::Publisher<Path>,
    board: Option<PlanBoard>,
    uav_id: UavId,
    /// The topic, as counted in the shutdown line.
    topic: String,
}

impl PathOutput {
    /// Posts `path` on the board and publishes it, counting it when published.
    fn publish(
        &self,
        path: Path,
        counted_out: &mut SampleCounts,
    ) -> Result<(), crate::ros::aligned::PublishError> {
        if let Some(board) = &self.board {
            board.post(self.uav_id, &path);
        }
        self.publisher.publish(path)?;
        counted_out.add(&self.topic);
        Ok(())
    }
}

/// The next target from the follower in this process; never, without a link
/// or once the follower has stopped.
async fn next_handed(link: &mut Option<TargetReceiver>) -> Option<EndpointTarget> {
    let Some(rx) = link else {
        return std::future::pending().await;
    };
    let handed = rx.next().await;
    if handed.is_none() {
        *link = None;
    }
    handed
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

/// [`run_until`], also taking targets from the UAV's follower in this process
/// through `link` (see [`crate::nodes::intra`]; a target that comes both ways
/// is planned once), and sharing planned paths with the trajectory nodes
/// composed in this process through `plans`: the paths of the peers on the
/// board are read there instead of over DDS.
pub async fn run_composed(
    setup: NodeSetup,
    stop: impl std::future::Future<Output = ()>,
    mut link: Option<TargetReceiver>,
    plans: Option<PlanBoard>,
) -> Result<(), StartError> {
    let (params, peers, anchors) = trajectory_from_params(&setup.args.params)?;
    let mut ros = RosNode::start(&setup, &params.declared())?;
    // Its per-plan timing line, apart from the node's other debug lines.
    let timing = ros.child_logger("timing");
    let targets = ros.subscribe::<EndpointTarget>("target", &qos::TARGET)?;
    let setpoints = ros.publisher::<TrajectorySetpoint>("setpoint", &qos::SETPOINT)?;
    let paths = PathOutput {
        publisher: ros.publisher::<Path>("planned_path", &qos::PLANNED_PATH)?,
        board: plans.clone(),
        uav_id: params.uav_id,
        topic: uav_topic(params.uav_id, "planned_path"),
    };
    // The other members' plans, for the minimum-separation check: from the
    // board for those composed in this process, over DDS for the rest.
    let mut peer_subs = Vec::new();
    let mut composed_peers = Vec::new();
    if params.separation.is_some() {
        for &uav in &peers {
            match plans.as_ref().and_then(|b| b.watch(uav)) {
                Some(w) => composed_peers.push(Box::pin(w.into_stream())),
                None => {
                    let topic = uav_topic(uav, "planned_path");
                    peer_subs.push((uav, ros.subscribe::<Path>(&topic, &qos::PLANNED_PATH)?));
                }
            }
        }
    }
    let mut peer_streams = futures::stream::select_all(
        peer_subs
            .iter()
            .map(|(uav, sub)| Box::pin(sub.async_stream().map(move |m| (*uav, m)))),
    );
    let mut composed_streams = futures::stream::select_all(composed_peers);
    let composed_peer_count = composed_streams.len();
    let px4 = match &params.px4_namespace {
        Some(ns) => Some((
            ros.publisher::<Px4Setpoint>(
                &px4_topic(ns, TRAJECTORY_SETPOINT_TOPIC),
                &qos::PX4_INPUT,
            )?,
            ros.publisher::<OffboardControlMode>(
                &px4_topic(ns, OFFBOARD_CONTROL_MODE_TOPIC),
                &qos::PX4_INPUT,
            )?,
        )),
        None => None,
    };
    let poses = if params.pose_setpoint {
        Some(ros.publisher::<PoseStamped>("setpoint_pose", &qos::SETPOINT_POSE)?)
    } else {
        None
    };
    let mut outputs = Outputs {
        setpoints,
        px4,
        poses,
        heading: HeadingHold::default(),
    };
    ros.spin()?;
    ros.log(
        LogLevel::Info,
        &format!(
            "flying FY{:02}: setpoints at {} Hz in frame '{}'",
            params.uav_id, params.setpoint_rate_hz, params.frame_id
        ),
    );

    let mut tracker = if params.frame_id == "world" {
        Tracker::in_world(params.uav_id, params.world)
    } else {
        Tracker::new(params.uav_id, &params.frame_id)
    };
    tracker = tracker.with_min_duration(1.0 / params.setpoint_rate_hz);
    if let Some(l) = params.limits {
        tracker = tracker.with_limits(l);
    }
    if let Some(s) = params.separation {
        tracker = tracker.with_separation(s);
        for anchor in anchors {
            tracker = tracker.with_peer(anchor);
        }
        ros.log(
            LogLevel::Info,
            &format!(
                "keeping {:.3} m from the plans of {} other UAVs of the cluster",
                s.min_separation_m,
                peers.len()
            ),
        );
    }
    let mut target_stream = Box::pin(targets.async_stream());
    let mut tick = SetpointClock::new(Duration::from_secs_f64(1.0 / params.setpoint_rate_hz));
    let mut heartbeat = tokio::time::interval(Duration::from_secs_f64(1.0 / HEARTBEAT_RATE_HZ));
    heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let px4_enabled = outputs.px4.is_some();
    tokio::pin!(stop);
    let mut refused = 0u64;
    let mut counted_in = SampleCounts::new();
    let mut counted_out = SampleCounts::new();
    let target_topic = uav_topic(params.uav_id, "target");
    let setpoint_topic = uav_topic(params.uav_id, "setpoint");
    let mut seen = SeenTargets::default();
    // Targets planned, by where they came from, and second copies dropped.
    let (mut taken_intra, mut taken_dds, mut copies) = (0u64, 0u64, 0u64);
    // Peers' plans taken from the board of this process.
    let mut composed_plans = 0u64;
    // Plans are flown on the monotonic clock from when they are made, so
    // that a step of the system clock never moves a setpoint (FlightClock).
    let started = Instant::now();
    let monotonic_s = move || started.elapsed().as_secs_f64();
    let mut clock = FlightClock::new(now_s(), monotonic_s());
    let (mut missed_said, mut missed_said_at_s) = (0u64, f64::NEG_INFINITY);
    loop {
        // In this order: the stream's ticks (rarely ready, and never starved
        // by a flood of messages), then a target handed over in the process
        // before its DDS copy, which is then dropped, and last the peers'
        // plans (over DDS, then from the board of this process).
        let incoming = tokio::select! {
            biased;
            _ = &mut stop => break,
            _ = tick.tick() => {
                // Ticks skipped (the stream woke a period late or more):
                // said at most once a second, and counted at shutdown.
                if tick.missed_ticks() > missed_said && monotonic_s() >= missed_said_at_s + 1.0 {
                    ros.log(
                        LogLevel::Warn,
                        &format!(
                            "{} setpoint tick(s) missed so far: the stream woke a period late \
                             or more (an overloaded core)",
                            tick.missed_ticks()
                        ),
                    );
                    missed_said = tick.missed_ticks();
                    missed_said_at_s = monotonic_s();
                }
                let now = clock.now_s(monotonic_s());
                if let Some(sp) = tracker.setpoint(now, stamp(now)) {
                    // Best effort: a setpoint that cannot go out now is superseded
                    // by the next one anyway.
                    if outputs.send(sp, now) {
                        counted_out.add(&setpoint_topic);
                    }
                }
                None
            }
            // No plan, no offboard claim: PX4 needs a setpoint to fly anyway.
            _ = heartbeat.tick(), if px4_enabled && tracker.round().is_some() => {
                outputs.heartbeat(clock.now_s(monotonic_s()));
                None
            }
            handed = next_handed(&mut link) => handed.map(|t| Incoming::Target(t, TargetSource::IntraProcess)),
            received = target_stream.next() => match received {
                Some(Ok((target, _info))) => {
                    counted_in.add(&target_topic);
                    Some(Incoming::Target(target, TargetSource::Dds))
                }
                Some(Err(e)) => {
                    refused += 1;
                    ros.log(LogLevel::Warn, &format!("undecodable target ({refused} so far): {e:?}"));
                    None
                }
                None => break,
            },
            Some((uav, received)) = peer_streams.next(), if !peer_streams.is_empty() => match received {
                Ok((path, _info)) => {
                    counted_in.add(&uav_topic(uav, "planned_path"));
                    Some(Incoming::PeerPlan(uav, std::sync::Arc::new(path)))
                }
                Err(e) => {
                    ros.log(LogLevel::Warn, &format!("undecodable planned_path of FY{uav:02}: {e:?}"));
                    None
                }
            },
            Some((uav, path)) = composed_streams.next(), if !composed_streams.is_empty() => {
                composed_plans += 1;
                Some(Incoming::PeerPlan(uav, path))
            }
        };
        let (target, source) = match incoming {
            None => continue,
            Some(Incoming::PeerPlan(uav, path)) => {
                match tracker.on_peer_path(uav, &path, clock.now_s(monotonic_s())) {
                    Ok(PeerOutcome::Clear) => {}
                    Ok(PeerOutcome::Stopping(a)) => {
                        ros.log(LogLevel::Warn, &format!(
                            "FY{:02}'s new plan passes {:.3} m from this UAV's at {:.3} s: stopping",
                            a.peer, a.distance_m, a.time_s
                        ));
                        let now = clock.now_s(monotonic_s());
                        if let Some(sp) = tracker.setpoint(now, stamp(now)) {
                            if outputs.send(sp, now) {
                                counted_out.add(&setpoint_topic);
                            }
                        }
                        if let Some(path) = tracker.path(10.0, stamp(now)) {
                            let _ = paths.publish(path, &mut counted_out);
                        }
                    }
                    Ok(PeerOutcome::Conflict(a)) => ros.log(LogLevel::Warn, &format!(
                        "FY{:02}'s plan passes {:.3} m from this UAV's at {:.3} s, closer than the minimum separation",
                        a.peer, a.distance_m, a.time_s
                    )),
                    Err(e) => ros.log(LogLevel::Warn, &format!("peer path ignored: {e}")),
                }
                continue;
            }
            Some(Incoming::Target(target, source)) => (target, source),
        };
        // The same target twice (both ways when composed, or delivered again)
        // is planned once. The one being flown is known however many others
        // came since (refused ones included, which could push it out of
        // `seen`): replanning it would restart the plan from its start.
        if tracker.flies(&target) || !seen.is_new(&target) {
            copies += 1;
            continue;
        }
        // A new plan starts on the system clock (the target's arrival is on
        // it), from the state the UAV has on its flight's clock.
        let (now, at) = (now_s(), monotonic_s());
        let flown = clock.now_s(at);
        let outcome = target.validate().map_err(|e| e.to_string()).and_then(|()| {
            tracker
                .on_target_at(&target, now, flown)
                .map_err(|e| e.to_string())
        });
        match outcome {
            Ok(()) => {
                let step_s = clock.offset_s(now, at);
                clock.anchor(now, at);
                if step_s.abs() > FlightClock::STEP_WARNING_S {
                    ros.log(
                        LogLevel::Warn,
                        &format!(
                        "the system clock moved {step_s:+.3} s against the monotonic clock since \
                         the last plan: the flight went on on the monotonic clock, and round {}'s \
                         plan starts on the system clock",
                        target.round
                    ),
                    );
                }
                match source {
                    TargetSource::IntraProcess => taken_intra += 1,
                    TargetSource::Dds => taken_dds += 1,
                }
                // The new plan's first setpoint goes out now, not at the
                // next tick (up to a period later); the stream keeps its
                // rate from here.
                let planned = clock.now_s(monotonic_s());
                if let Some(sp) = tracker.setpoint(planned, stamp(planned)) {
                    if outputs.send(sp, planned) {
                        counted_out.add(&setpoint_topic);
                    }
                }
                tick.reset();
                ros.log_to(
                    &timing,
                    LogLevel::Debug,
                    &format!(
                        "round {}: planned to ({:.3}, {:.3}) in {:.3} ms, target {}",
                        target.round,
                        target.target.x,
                        target.target.y,
                        (planned - now) * 1e3,
                        source.describe()
                    ),
                );
                if let Some(arrival) = tracker.arrival_s() {
                    let asked = target.arrival_time.as_secs_f64();
                    if arrival > asked {
                        ros.log(LogLevel::Warn, &format!(
                                        "round {}: stretched {:.3} s past the predefined arrival to stay within the limits",
                                        target.round, arrival - asked
                                    ));
                    }
                }
                if let Some(path) = tracker.path(10.0, stamp(now)) {
                    if let Err(e) = paths.publish(path, &mut counted_out) {
                        ros.log(
                            LogLevel::Warn,
                            &format!("planned_path not published: {e:?}"),
                        );
                    }
                }
            }
            Err(reason) => {
                refused += 1;
                ros.log(
                    LogLevel::Warn,
                    &format!("target refused ({refused} so far): {reason}"),
                );
            }
        }
    }
    ros.log(LogLevel::Info, &shutdown_line(&counted_in, &counted_out));
    ros.log(
        LogLevel::Info,
        &format!(
            "targets taken: {taken_intra} intra-process, {taken_dds} over DDS; {copies} copies of a target already taken dropped; {} setpoint tick(s) missed",
            tick.missed_ticks()
        ),
    );
    if composed_peer_count > 0 {
        ros.log(
            LogLevel::Info,
            &format!(
                "peers composed in this process: {composed_peer_count}; planned paths taken in-process: {composed_plans}"
            ),
        );
    }
    ros.log(LogLevel::Info, "shutting down");
    Ok(())
}
