//! `formation topics` and `formation echo`: list what DDS discovered and print
//! our topics as YAML, like `ros2 topic list -t` and `ros2 topic echo`, for
//! machines without ROS.

use crate::ros::dds::create_context;
use crate::ros::qos;
use crate::ros_args::{
    discovery_from_env_vars, domain_id_from_env, env_text, ArgsError, Discovery,
};
use crate::wire::{
    BearingMeasurement, EndpointTarget, FormationTruth, LeaderAssignment, Path, PositionFix,
    TrajectorySetpoint, WireType,
};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::time::Duration;
use thiserror::Error;

/// Errors of the echo tools.
#[derive(Debug, Error)]
pub enum EchoError {
    /// Environment or arguments.
    #[error("{0}")]
    Setup(String),
    /// The topic is not one of ours and no type was given.
    #[error("unknown topic '{0}': give --type (one of {1})")]
    UnknownTopic(String, String),
    /// Writing the output failed.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}

/// The ROS type names this tool can print, `pkg/msg/Name`.
pub const KNOWN_TYPES: &[&str] = &[
    "formation_keeping/msg/LeaderAssignment",
    "formation_keeping/msg/BearingMeasurement",
    "formation_keeping/msg/PositionFix",
    "formation_keeping/msg/EndpointTarget",
    "formation_keeping/msg/TrajectorySetpoint",
    "nav_msgs/msg/Path",
    "formation_keeping/msg/FormationTruth",
];

/// The echo does not know the formation: its reader of `/formation/leaders`
/// keeps up to this many assignments (one round of 100 clusters), so the
/// transient-local history a leader sends on matching is shown whole.
const ECHO_LEADERS_DEPTH: usize = 100;

/// The type and QoS of one of our topics, from its name.
pub fn topic_type(topic: &str) -> Option<(&'static str, QosProfile)> {
    let last = topic.rsplit('/').next().unwrap_or("");
    Some(match (topic, last) {
        ("/formation/leaders", _) => (KNOWN_TYPES[0], qos::leaders(ECHO_LEADERS_DEPTH)),
        (t, "leaders") if t.starts_with("/formation/cluster_") => (KNOWN_TYPES[0], qos::LEADERS),
        (_, "bearings") => (KNOWN_TYPES[1], qos::BEARINGS),
        ("/formation/fixes", _) => (KNOWN_TYPES[2], qos::FIXES),
        (_, "target") => (KNOWN_TYPES[3], qos::TARGET),
        (_, "setpoint") => (KNOWN_TYPES[4], qos::SETPOINT),
        (_, "planned_path") => (KNOWN_TYPES[5], qos::PLANNED_PATH),
        ("/formation/truth", _) => (KNOWN_TYPES[6], qos::TRUTH),
        _ => return None,
    })
}

/// `pkg::msg::dds_::Name_` as `pkg/msg/Name`.
pub fn ros_type_of_dds(dds: &str) -> String {
    let parts: Vec<&str> = dds.split("::").collect();
    match parts.as_slice() {
        [pkg, kind, "dds_", name] => format!("{pkg}/{kind}/{}", name.trim_end_matches('_')),
        _ => dds.to_owned(),
    }
}

/// The ROS name of a DDS topic, as `ros2 topic list` shows it: `rt/a/b` is
/// `/a/b`; services (`rq/`, `rr/`) and DDS topics of no ROS topic
/// (`ros_discovery_info`) are none.
fn ros_topic_of_dds(dds: &str) -> Option<String> {
    dds.strip_prefix("rt/").map(|name| format!("/{name}"))
}

/// The context's warnings, on stderr (where rcl prints its own): the
/// command's output stays what it reads.
fn warn_all(warnings: &[String]) {
    for w in warnings {
        eprintln!("[WARN] {w}");
    }
}

fn discovery() -> Result<(u16, Discovery), EchoError> {
    let setup = |e: ArgsError| EchoError::Setup(e.to_string());
    let domain =
        domain_id_from_env(env_text("ROS_DOMAIN_ID").map_err(setup)?.as_deref()).map_err(setup)?;
    let d = discovery_from_env_vars(
        env_text("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .map_err(setup)?
            .as_deref(),
        env_text("ROS_STATIC_PEERS").map_err(setup)?.as_deref(),
        env_text("ROS_LOCALHOST_ONLY").map_err(setup)?.as_deref(),
    )
    .map_err(setup)?;
    Ok((domain, d))
}

/// `formation topics`: every topic discovered within `wait`, with its ROS type.
pub async fn topics(wait: Duration, mut out: impl Write) -> Result<(), EchoError> {
    let (domain, d) = discovery()?;
    let (ctx, notes) = create_context(domain, &d).map_err(|e| EchoError::Setup(e.to_string()))?;
    warn_all(&notes.warnings);
    let mut node = ctx
        .new_node(
            NodeName::new("/", &format!("formation_topics_{}", std::process::id()))
                .map_err(|e| EchoError::Setup(format!("{e:?}")))?,
            NodeOptions::new(),
        )
        .map_err(|e| EchoError::Setup(format!("{e:?}")))?;
    let spinner = node
        .spinner()
        .map_err(|e| EchoError::Setup(format!("{e:?}")))?;
    tokio::spawn(spinner.spin());
    tokio::time::sleep(wait).await;
    let mut found: Vec<(String, String)> = ctx
        .discovered_topics()
        .into_iter()
        .filter_map(|t| Some((ros_topic_of_dds(&t.name)?, ros_type_of_dds(&t.type_name))))
        .collect();
    found.sort();
    found.dedup();
    for (name, ty) in found {
        writeln!(out, "{name} [{ty}]")?;
    }
    out.flush()?;
    Ok(())
}

/// `formation echo TOPIC`: prints each message as YAML, `---` between them, until
/// `count` messages (0: no limit) or `timeout` without one.
pub async fn echo(
    topic: &str,
    type_override: Option<&str>,
    count: usize,
    timeout: Duration,
    out: impl Write,
) -> Result<usize, EchoError> {
    let known = topic_type(topic);
    let ros_type = match (type_override, &known) {
        (Some(t), _) => t.to_owned(),
        (None, Some((t, _))) => (*t).to_owned(),
        (None, None) => {
            return Err(EchoError::UnknownTopic(
                topic.to_owned(),
                KNOWN_TYPES.join(", "),
            ))
        }
    };
    // A topic not ours by name (`--type` given): a best-effort, volatile
    // reader, which matches reliable and best-effort writers alike, as
    // `ros2 topic echo` adapts to what it finds (a reliable reader would never
    // match a best-effort stream such as a remapped setpoint topic).
    let q = known.map(|(_, q)| q).unwrap_or(qos::ECHO_ANY);
    match ros_type.as_str() {
        "formation_keeping/msg/LeaderAssignment" => {
            echo_typed::<LeaderAssignment>(topic, &q, count, timeout, out).await
        }
        "formation_keeping/msg/BearingMeasurement" => {
            echo_typed::<BearingMeasurement>(topic, &q, count, timeout, out).await
        }
        "formation_keeping/msg/PositionFix" => {
            echo_typed::<PositionFix>(topic, &q, count, timeout, out).await
        }
        "formation_keeping/msg/EndpointTarget" => {
            echo_typed::<EndpointTarget>(topic, &q, count, timeout, out).await
        }
        "formation_keeping/msg/TrajectorySetpoint" => {
            echo_typed::<TrajectorySetpoint>(topic, &q, count, timeout, out).await
        }
        "nav_msgs/msg/Path" => echo_typed::<Path>(topic, &q, count, timeout, out).await,
        "formation_keeping/msg/FormationTruth" => {
            echo_typed::<FormationTruth>(topic, &q, count, timeout, out).await
        }
        other => Err(EchoError::UnknownTopic(
            format!("{topic} of type {other}"),
            KNOWN_TYPES.join(", "),
        )),
    }
}

async fn echo_typed<T: WireType + Serialize + DeserializeOwned + 'static>(
    topic: &str,
    q: &QosProfile,
    count: usize,
    timeout: Duration,
    mut out: impl Write,
) -> Result<usize, EchoError> {
    let (domain, d) = discovery()?;
    let (ctx, notes) = create_context(domain, &d).map_err(|e| EchoError::Setup(e.to_string()))?;
    warn_all(&notes.warnings);
    let mut node = ctx
        .new_node(
            NodeName::new("/", &format!("formation_echo_{}", std::process::id()))
                .map_err(|e| EchoError::Setup(format!("{e:?}")))?,
            NodeOptions::new(),
        )
        .map_err(|e| EchoError::Setup(format!("{e:?}")))?;
    let (ns, base) = match topic.rfind('/') {
        Some(0) | None => ("/", topic.trim_start_matches('/')),
        Some(i) => (&topic[..i], &topic[i + 1..]),
    };
    let name =
        Name::new(ns, base).map_err(|e| EchoError::Setup(format!("topic {topic}: {e:?}")))?;
    let t = node
        .create_topic(&name, MessageTypeName::new(T::PACKAGE, T::NAME), q)
        .map_err(|e| EchoError::Setup(format!("{e:?}")))?;
    let sub = node
        .create_subscription::<T>(&t, None)
        .map_err(|e| EchoError::Setup(format!("{e:?}")))?;
    let spinner = node
        .spinner()
        .map_err(|e| EchoError::Setup(format!("{e:?}")))?;
    tokio::spawn(spinner.spin());
    let mut stream = Box::pin(sub.async_stream());
    let mut printed = 0;
    while count == 0 || printed < count {
        match tokio::time::timeout(timeout, stream.next()).await {
            Ok(Some(Ok((m, _)))) => {
                let yaml =
                    serde_yaml_ng::to_string(&m).map_err(|e| EchoError::Setup(e.to_string()))?;
                writeln!(out, "{yaml}---")?;
                out.flush()?;
                printed += 1;
            }
            Ok(Some(Err(e))) => writeln!(out, "# undecodable sample: {e:?}")?,
            Ok(None) | Err(_) => break,
        }
    }
    Ok(printed)
}
