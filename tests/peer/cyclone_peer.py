"""An independent DDS peer for tests/cyclone_peer.rs: Eclipse Cyclone DDS.

Everything here is written from the ROS 2 interface files in msg/ (and the
standard Jazzy interfaces they use) and from the ROS 2 conventions for mapping
them onto DDS, never from the crate's Rust code:

* a message `pkg/msg/Name` is the DDS type `pkg::msg::dds_::Name_`, a final
  struct with the .msg fields in order, written as XCDR1 (plain CDR), which is
  what every ROS 2 RMW uses;
* a ROS topic `/a/b` is the DDS topic `rt/a/b`;
* the QoS of each topic is the contract of the README's topic table; PX4's
  `fmu/in/*` topics are read as PX4's uXRCE-DDS bridge reads them (best effort,
  volatile).

The standard types are Jazzy's (visualization_msgs/Marker with its texture,
UV coordinates and mesh file), the PX4 types those of px4_msgs v1.15/v1.16.

Modes (`ROS_DOMAIN_ID` picks the domain; `CYCLONEDDS_URI` defaults to loopback only):

  echo TOPIC TYPE N [TOPIC TYPE N ...] TIMEOUT_S
      Prints the first N samples of each topic as JSON lines
      {"topic": ..., "type": ..., "sample": {field: value, ...}}, field names as
      in the .msg files (non-finite floats as the strings "nan", "inf", "-inf"),
      then exits 0; exits 1 if TIMEOUT_S passes first.

  publish-round ROUND_JSON [TOPIC TYPE N ... TIMEOUT_S]
      ROUND_JSON is {"assignment": LeaderAssignment, "bearings": BearingMeasurement}.
      Opens the echo readers given (if any), publishes the assignment on its
      cluster's rt/formation/cluster_NN/leaders, which a follower reads
      (transient local, so no wait), waits until the
      bearings writer on rt/fyNN/bearings (NN = receiver_id) and every echo
      reader are matched, publishes the bearings, then echoes as above.

  publish-round also takes, in ROUND_JSON, optional hostile input sent before
  the good messages: "bad_assignments" and "bad_bearings" (lists of samples),
  "oversized_assignment" (N: an assignment of round 1 with N transmitter ids;
  with either, the peer first waits for the leaders writer to be matched)
  and "garbage_bearings" (true: bytes that are no BearingMeasurement, written
  under its type name from a second participant).

  publish-acked TOPIC TYPE SAMPLE_JSON READERS N TIMEOUT_S
      Waits until the writer of TOPIC has READERS matched readers, then writes
      the sample N times, 20 ms apart, each time waiting (up to 2 s) until every
      matched reader has acknowledged it (`wait_for_acks`); prints
      {"written": N, "acked": K} and exits 0 if all N were acknowledged.

TYPE is a ROS interface name such as formation_keeping/msg/PositionFix.
Diagnostics go to stderr.
"""

import collections.abc
import json
import math
import os
import sys
import time
import typing
from dataclasses import dataclass, fields, is_dataclass

# Cyclone reads its configuration when the domain is created; default to the
# loopback interface only so that nothing can leave the machine.
os.environ.setdefault(
    "CYCLONEDDS_URI",
    '<CycloneDDS><Domain><General><Interfaces><NetworkInterface name="lo"/>'
    "</Interfaces></General></Domain></CycloneDDS>",
)

from cyclonedds.core import Listener, ReadCondition, SampleState, ViewState, InstanceState, WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.annotations import final  # noqa: E402
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint16, uint32, uint64  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

# ---------------------------------------------------------------------------
# Types: standard interfaces (ROS 2 Jazzy)
# ---------------------------------------------------------------------------


@final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@final
@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@final
@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@final
@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@final
@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@final
@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@final
@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header
    poses: sequence[PoseStamped]


@final
@dataclass
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32
    nanosec: uint32


@final
@dataclass
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    r: float32
    g: float32
    b: float32
    a: float32


@final
@dataclass
class PoseArray(IdlStruct, typename="geometry_msgs::msg::dds_::PoseArray_"):
    header: Header
    poses: sequence[Pose]


@final
@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header
    format: str
    data: sequence[uint8]


@final
@dataclass
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    u: float32
    v: float32


@final
@dataclass
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    filename: str
    data: sequence[uint8]


@final
@dataclass
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    header: Header
    ns: str
    id: int32
    type: int32
    action: int32
    pose: Pose
    scale: Vector3
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: sequence[Point]
    colors: sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@final
@dataclass
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    markers: sequence[Marker]


# ---------------------------------------------------------------------------
# Types: px4_msgs (PX4 v1.15 / v1.16)
# ---------------------------------------------------------------------------


@final
@dataclass
class Px4TrajectorySetpoint(IdlStruct, typename="px4_msgs::msg::dds_::TrajectorySetpoint_"):
    timestamp: uint64
    position: array[float32, 3]
    velocity: array[float32, 3]
    acceleration: array[float32, 3]
    jerk: array[float32, 3]
    yaw: float32
    yawspeed: float32


@final
@dataclass
class OffboardControlMode(IdlStruct, typename="px4_msgs::msg::dds_::OffboardControlMode_"):
    timestamp: uint64
    position: bool
    velocity: bool
    acceleration: bool
    attitude: bool
    body_rate: bool
    thrust_and_torque: bool
    direct_actuator: bool


# ---------------------------------------------------------------------------
# Types: msg/*.msg
# ---------------------------------------------------------------------------


@final
@dataclass
class Bearing(IdlStruct, typename="formation_keeping::msg::dds_::Bearing_"):
    transmitter_id: uint16
    bearing: float64


@final
@dataclass
class BearingMeasurement(IdlStruct, typename="formation_keeping::msg::dds_::BearingMeasurement_"):
    header: Header
    receiver_id: uint16
    round: uint32
    bearings: sequence[Bearing]
    bearing_stddev: float64


@final
@dataclass
class ListenPlan(IdlStruct, typename="formation_keeping::msg::dds_::ListenPlan_"):
    receiver_id: uint16
    transmitter_ids: sequence[uint16]


@final
@dataclass
class EndpointTarget(IdlStruct, typename="formation_keeping::msg::dds_::EndpointTarget_"):
    header: Header
    uav_id: uint16
    round: uint32
    start: Point
    target: Point
    arrival_time: Time
    expected_cost: float64
    constraint_probability: float64
    samples: uint32


@final
@dataclass
class LeaderAssignment(IdlStruct, typename="formation_keeping::msg::dds_::LeaderAssignment_"):
    header: Header
    round: uint32
    cluster_id: uint16
    transmitter_ids: sequence[uint16]
    transmitter_positions: sequence[Point]
    plans: sequence[ListenPlan]
    distance_weight: float64
    angle_weight: float64
    objective: float64
    transmitter_covariances: sequence[float64]
    member_targets: sequence[EndpointTarget]


@final
@dataclass
class PositionFix(IdlStruct, typename="formation_keeping::msg::dds_::PositionFix_"):
    header: Header
    uav_id: uint16
    round: uint32
    status: uint8
    position: Point
    heading: float64
    covariance: array[float64, 4]
    residual_rms: float64
    gdop: float64
    transmitter_ids: sequence[uint16]
    message: str


@final
@dataclass
class TrajectorySetpoint(IdlStruct, typename="formation_keeping::msg::dds_::TrajectorySetpoint_"):
    header: Header
    uav_id: uint16
    round: uint32
    position: Point
    velocity: Vector3
    acceleration: Vector3
    jerk: Vector3
    status: uint8


@final
@dataclass
class FormationTruth(IdlStruct, typename="formation_keeping::msg::dds_::FormationTruth_"):
    header: Header
    round: uint32
    uav_ids: sequence[uint16]
    true_positions: sequence[Point]
    max_radial_error: float64
    max_angular_error: float64
    rms_position_error: float64
    max_position_error: float64


@final
@dataclass
class Garbage(IdlStruct, typename="formation_keeping::msg::dds_::BearingMeasurement_"):
    """Not a BearingMeasurement: three bytes under its type name."""
    junk: sequence[uint8]


TYPES = {
    "formation_keeping/msg/BearingMeasurement": BearingMeasurement,
    "formation_keeping/msg/LeaderAssignment": LeaderAssignment,
    "formation_keeping/msg/PositionFix": PositionFix,
    "formation_keeping/msg/EndpointTarget": EndpointTarget,
    "formation_keeping/msg/TrajectorySetpoint": TrajectorySetpoint,
    "nav_msgs/msg/Path": Path,
    "formation_keeping/msg/FormationTruth": FormationTruth,
    "visualization_msgs/msg/MarkerArray": MarkerArray,
    "geometry_msgs/msg/PoseArray": PoseArray,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "px4_msgs/msg/TrajectorySetpoint": Px4TrajectorySetpoint,
    "px4_msgs/msg/OffboardControlMode": OffboardControlMode,
}

# ---------------------------------------------------------------------------
# QoS: the README's topic table (reliability, durability, keep-last depth)
# ---------------------------------------------------------------------------

TOPIC_QOS = {
    "leaders": (True, True, 1),  # keep last one per cluster; the peer plays one cluster
    "bearings": (True, False, 10),
    "fixes": (True, False, 100),
    "target": (True, True, 1),
    "setpoint": (False, False, 5),
    "planned_path": (True, True, 1),
    "truth": (True, True, 1),
    "markers": (True, False, 1),
    "fix_poses": (True, False, 1),
    # As RViz and most pose-taking stacks read it: reliable, volatile.
    "setpoint_pose": (True, False, 1),
    # As PX4's uXRCE-DDS bridge reads its inputs: best effort, volatile.
    "trajectory_setpoint": (False, False, 1),
    "offboard_control_mode": (False, False, 1),
}


def qos_for(topic: str) -> Qos:
    reliable, transient_local, depth = TOPIC_QOS[topic.rsplit("/", 1)[-1]]
    return Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if reliable
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        # XCDR1 only, as ROS 2 RMWs write and expect.
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


# ---------------------------------------------------------------------------
# JSON <-> samples
# ---------------------------------------------------------------------------


def to_json(value):
    if is_dataclass(value):
        return {f.name: to_json(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def from_json(tp, value, path="sample"):
    """Builds a value of IDL type `tp` from JSON, strictly (no missing or extra fields)."""
    if typing.get_origin(tp) is typing.Annotated:
        return from_json(typing.get_args(tp)[0], value, path)
    if typing.get_origin(tp) is collections.abc.Sequence:
        (elem,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ValueError(f"{path}: expected a list, got {value!r}")
        return [from_json(elem, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(tp, type) and issubclass(tp, IdlStruct):
        hints = typing.get_type_hints(tp, include_extras=True)
        if not isinstance(value, dict) or set(value) != set(hints):
            raise ValueError(f"{path}: expected the fields {list(hints)} of {tp.__name__}, got {value!r}")
        return tp(**{k: from_json(h, value[k], f"{path}.{k}") for k, h in hints.items()})
    if tp is float:
        return float(value)
    if tp is int:
        if not isinstance(value, int):
            raise ValueError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is str:
        return str(value)
    raise ValueError(f"{path}: unsupported type {tp!r}")


def log(text: str) -> None:
    print(f"cyclone_peer: {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------
# Peer
# ---------------------------------------------------------------------------


class Peer:
    def __init__(self) -> None:
        self.domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0"))
        self.participant = DomainParticipant(self.domain_id)
        self.topics = {}
        # "writer rt/..." / "reader rt/..." -> current matched count. Keyed by name:
        # the first callback may come while the entity is still being created.
        self.matched = {}

    def topic(self, name: str, type_name: str) -> Topic:
        if name not in self.topics:
            self.topics[name] = Topic(self.participant, name, TYPES[type_name], qos=qos_for(name))
        return self.topics[name]

    def _listener(self, what: str) -> Listener:
        def matched(_entity, status):
            self.matched[what] = status.current_count
            log(f"{what}: {status.current_count} matched")

        def incompatible(entity, status):
            log(f"{what}: incompatible QoS, policy id {status.last_policy_id}")

        if what.startswith("writer"):
            return Listener(on_publication_matched=matched, on_offered_incompatible_qos=incompatible)
        return Listener(on_subscription_matched=matched, on_requested_incompatible_qos=incompatible)

    def writer(self, name: str, type_name: str) -> DataWriter:
        return DataWriter(self.participant, self.topic(name, type_name), qos=qos_for(name),
                          listener=self._listener(f"writer {name}"))

    def reader(self, name: str, type_name: str) -> DataReader:
        return DataReader(self.participant, self.topic(name, type_name), qos=qos_for(name),
                          listener=self._listener(f"reader {name}"))

    def wait_matched(self, names, deadline: float) -> bool:
        """Waits until every named endpoint ("writer rt/...", "reader rt/...") has a match."""
        while time.monotonic() < deadline:
            if all(self.matched.get(n, 0) > 0 for n in names):
                return True
            time.sleep(0.02)
        return False


def parse_echo(args):
    if len(args) % 3 != 1:
        raise SystemExit("expected TOPIC TYPE N [TOPIC TYPE N ...] TIMEOUT_S")
    specs = [(args[i], args[i + 1], int(args[i + 2])) for i in range(0, len(args) - 1, 3)]
    for topic, type_name, _ in specs:
        if type_name not in TYPES:
            raise SystemExit(f"unknown type {type_name}; known: {sorted(TYPES)}")
        if topic.rsplit("/", 1)[-1] not in TOPIC_QOS:
            raise SystemExit(f"no QoS known for topic {topic}")
    return specs, float(args[-1])


def echo(peer: Peer, readers, deadline: float) -> int:
    waitset = WaitSet(peer.participant)
    for reader, _, _, _ in readers:
        waitset.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
    remaining = {id(r): n for r, _, _, n in readers}
    while any(remaining.values()):
        now = time.monotonic()
        if now >= deadline:
            missing = [(t, remaining[id(r)]) for r, t, _, _ in readers if remaining[id(r)]]
            log(f"timed out; still missing {missing}")
            return 1
        waitset.wait(duration(seconds=min(0.1, deadline - now)))
        for reader, topic, type_name, _ in readers:
            want = remaining[id(reader)]
            if not want:
                continue
            for sample in reader.take(N=want):
                if sample is None or not isinstance(sample, TYPES[type_name]):
                    continue  # e.g. an invalid sample (dispose/unregister)
                print(json.dumps({"topic": topic, "type": type_name, "sample": to_json(sample)}), flush=True)
                remaining[id(reader)] -= 1
    return 0


def publish_acked(peer: Peer, args, start: float) -> int:
    if len(args) != 6:
        raise SystemExit("expected TOPIC TYPE SAMPLE_JSON READERS N TIMEOUT_S")
    topic, type_name, sample_json, readers, count, timeout = args
    if type_name not in TYPES:
        raise SystemExit(f"unknown type {type_name}; known: {sorted(TYPES)}")
    deadline = start + float(timeout)
    sample = from_json(TYPES[type_name], json.loads(sample_json), "sample")
    writer = peer.writer(topic, type_name)
    while peer.matched.get(f"writer {topic}", 0) < int(readers):
        if time.monotonic() >= deadline:
            log(f"timed out with {peer.matched.get(f'writer {topic}', 0)} readers matched")
            return 1
        time.sleep(0.02)
    # A match seen here may not yet be seen by the other side.
    time.sleep(0.5)
    acked = 0
    for _ in range(int(count)):
        writer.write(sample)
        if writer.wait_for_acks(duration(seconds=2)):
            acked += 1
        time.sleep(0.02)
    print(json.dumps({"written": int(count), "acked": acked}), flush=True)
    return 0 if acked == int(count) else 1


def main(argv) -> int:
    if len(argv) < 2 or argv[1] not in ("echo", "publish-round", "publish-acked"):
        print(__doc__, file=sys.stderr)
        return 2
    start = time.monotonic()
    peer = Peer()
    if argv[1] == "publish-acked":
        return publish_acked(peer, argv[2:], start)
    if argv[1] == "echo":
        specs, timeout = parse_echo(argv[2:])
        readers = [(peer.reader(t, ty), t, ty, n) for t, ty, n in specs]
        return echo(peer, readers, start + timeout)

    round_json = json.loads(argv[2])
    hostile = {"bad_assignments", "bad_bearings", "oversized_assignment", "garbage_bearings"}
    if not {"assignment", "bearings"} <= set(round_json) <= {"assignment", "bearings"} | hostile:
        raise SystemExit(f"ROUND_JSON must have the keys assignment and bearings, and optionally {sorted(hostile)}")
    specs, timeout = parse_echo(argv[3:]) if len(argv) > 3 else ([], 10.0)
    deadline = start + timeout
    assignment = from_json(LeaderAssignment, round_json["assignment"], "assignment")
    bearings = from_json(BearingMeasurement, round_json["bearings"], "bearings")
    readers = [(peer.reader(t, ty), t, ty, n) for t, ty, n in specs]
    leaders_topic = f"rt/formation/cluster_{assignment.cluster_id:02d}/leaders"
    leaders = peer.writer(leaders_topic, "formation_keeping/msg/LeaderAssignment")
    bearings_topic = f"rt/fy{bearings.receiver_id:02d}/bearings"
    bearing_writer = peer.writer(bearings_topic, "formation_keeping/msg/BearingMeasurement")
    if round_json.get("bad_assignments") or round_json.get("oversized_assignment"):
        # Keep last 1: a reader that matches after these writes gets only the
        # last of them from the transient-local history, so wait for the match.
        if not peer.wait_matched([f"writer {leaders_topic}"], deadline):
            log(f"timed out waiting for a match of writer {leaders_topic}")
            return 1
        time.sleep(0.5)
    for i, bad in enumerate(round_json.get("bad_assignments", [])):
        leaders.write(from_json(LeaderAssignment, bad, f"bad_assignments[{i}]"))
    oversized = round_json.get("oversized_assignment")
    if oversized:
        big = from_json(LeaderAssignment, round_json["assignment"], "assignment")
        big.transmitter_ids = [i % 65535 for i in range(oversized)]
        leaders.write(big)
        log(f"an assignment with {oversized} transmitter ids published")
    leaders.write(assignment)
    log("assignment published")
    endpoints = [f"writer {bearings_topic}"] + [f"reader {t}" for _, t, _, _ in readers]
    if not peer.wait_matched(endpoints, deadline):
        log(f"timed out waiting for a match of {[e for e in endpoints if not peer.matched.get(e)]}")
        return 1
    # A match seen here may not yet be seen by the other side: let discovery settle.
    time.sleep(0.5)
    if round_json.get("garbage_bearings"):
        # A second participant: one participant cannot have two types on a topic.
        other = DomainParticipant(peer.domain_id)
        garbage_topic = Topic(other, bearings_topic, Garbage, qos=qos_for(bearings_topic))
        garbage_matched = {}
        garbage = DataWriter(other, garbage_topic, qos=qos_for(bearings_topic),
                             listener=Listener(on_publication_matched=lambda _e, st: garbage_matched.update(n=st.current_count)))
        while garbage_matched.get("n", 0) == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.5)
        garbage.write(Garbage(junk=[1, 2, 3]))
        log("garbage published")
    for i, bad in enumerate(round_json.get("bad_bearings", [])):
        bearing_writer.write(from_json(BearingMeasurement, bad, f"bad_bearings[{i}]"))
    if round_json.get("bad_bearings"):
        log(f"{len(round_json['bad_bearings'])} bad bearings published")
    bearing_writer.write(bearings)
    log(f"bearings published on {bearings_topic}")
    return echo(peer, readers, deadline)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
