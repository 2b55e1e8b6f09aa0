"""A robot for `qpstack ros2`, played with Eclipse Cyclone DDS (an independent
DDS implementation, the middleware of several ROS 2 distributions), in the ROS 2
wire format: topics `rt/<name>`, types `<pkg>::msg::dds_::<Type>_`.

The robot publishes `sensor_msgs/JointState` on /joint_states at its own rate
and integrates the last `std_msgs/Float64MultiArray` received on
/forward_velocity_controller/commands, as ros2_control's
forward_velocity_controller with a perfect velocity interface would.

Run as a program it measures the loop a robot sees::

    python python/tests/ros2_robot.py specs/ur5e_circle.ron --seconds 10

starts the node (QPSTACK_BIN, else target/{release,debug}/qpstack), plays the
robot at 500 Hz for that long, stops the node with SIGINT and prints one JSON
object: the node's report (latency percentiles) and the command rate received.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_ = field(default_factory=Time_)
    frame_id: str = ""


@dataclass
class JointState_(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header_ = field(default_factory=Header_)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class MultiArrayDimension_(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout_(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension_] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float64MultiArray_(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout_ = field(default_factory=MultiArrayLayout_)
    data: sequence[float64] = field(default_factory=list)


@dataclass
class String_(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@dataclass
class Point_(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion_(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose_(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point_ = field(default_factory=Point_)
    orientation: Quaternion_ = field(default_factory=Quaternion_)


@dataclass
class PoseStamped_(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header_ = field(default_factory=Header_)
    pose: Pose_ = field(default_factory=Pose_)


@dataclass
class KeyValue_(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus_(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue_] = field(default_factory=list)


@dataclass
class DiagnosticArray_(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header_ = field(default_factory=Header_)
    status: sequence[DiagnosticStatus_] = field(default_factory=list)


def stamp(seconds):
    sec = int(seconds)
    return Time_(sec=sec, nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def ros_topics(participant, timeout=5.0, wanted=()):
    """What `ros2 topic list -t` shows, from DDS discovery: {(name, type, kind,
    reliability)}, kind "publisher" or "subscription", for every ROS topic
    (`rt/...`) of the other participants seen within `timeout` s (sooner once every `wanted` (name, type)
    pair has been seen)."""
    seen = set()
    readers = [
        ("publisher", BuiltinDataReader(participant, BuiltinTopicDcpsPublication)),
        ("subscription", BuiltinDataReader(participant, BuiltinTopicDcpsSubscription)),
    ]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for kind, reader in readers:
            for s in reader.take(100):
                if not s.topic_name.startswith("rt/") or s.participant_key == participant.guid:
                    continue  # not a ROS topic, or this participant's own
                pkg, _, rest = s.type_name.partition("::msg::dds_::")
                reliability = s.qos[Policy.Reliability]
                seen.add((
                    s.topic_name[2:],
                    f"{pkg}/msg/{rest.rstrip('_')}",
                    kind,
                    type(reliability).__name__.rsplit(".", 1)[-1],
                ))
        if wanted and set(wanted) <= {(n, t) for n, t, _, _ in seen}:
            break
        time.sleep(0.05)
    return seen


class Robot:
    """A robot at `q0` (joint `names`) on DDS `domain`, integrating the node's
    commands in a thread at `rate` Hz; `publishing` may be switched off and on."""

    def __init__(self, domain, names, q0, rate=500.0, node="ur5e_circle"):
        self.names = list(names)
        self.q = [float(v) for v in q0]
        self.rate = rate
        self.publishing = True
        self.clock = time.time  # the joint states' stamps
        self.commands = []  # (time received, data)
        self.diagnostics = []
        self.lock = threading.Lock()
        self.dp = DomainParticipant(domain)
        self.state_writer = DataWriter(self.dp, Topic(self.dp, "rt/joint_states", JointState_))
        reliable = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)))
        self.command_reader = DataReader(
            self.dp, Topic(self.dp, "rt/forward_velocity_controller/commands", Float64MultiArray_), qos=reliable
        )
        self.diagnostics_reader = DataReader(
            self.dp, Topic(self.dp, "rt/diagnostics", DiagnosticArray_), qos=reliable
        )
        self.node = node
        self.target_writers = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def start(self):
        self.thread.start()
        return self

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)

    def _loop(self):
        period = 1.0 / self.rate
        velocity = [0.0] * len(self.q)
        last = time.perf_counter()
        next_tick = last
        while not self.stop.is_set():
            now = time.perf_counter()
            with self.lock:
                for c in self.command_reader.take(100):
                    if not isinstance(c, Float64MultiArray_):
                        continue  # the node's writer went away
                    self.commands.append((now, list(c.data)))
                    velocity = list(c.data)
                for d in self.diagnostics_reader.take(100):
                    if not isinstance(d, DiagnosticArray_):
                        continue
                    self.diagnostics.append((now, d))
                dt = now - last
                self.q = [q + dt * v for q, v in zip(self.q, velocity)]
                last = now
                if self.publishing:
                    msg = JointState_(
                        header=Header_(stamp=stamp(self.clock())), name=self.names, position=self.q
                    )
                    self.state_writer.write(msg)
            next_tick += period
            time.sleep(max(0.0, next_tick - time.perf_counter()))

    def positions(self):
        with self.lock:
            return list(self.q)

    def commands_since(self, t):
        with self.lock:
            return [(at, c) for at, c in self.commands if at >= t]

    def residual(self, task):
        """The last residual /diagnostics gave for `task` ("stage/task"), or None."""
        stage, name = task.split("/")
        with self.lock:
            for _, d in reversed(self.diagnostics):
                for s in d.status:
                    if s.name.endswith(f": {stage}"):
                        for kv in s.values:
                            if kv.key == f"{name} residual":
                                return float(kv.value)
        return None

    def send_target(self, task, position, quaternion, frame="", timeout=5.0):
        """Publishes a PoseStamped on /<node>/<stage>/<task>/target once the
        node's subscription has matched."""
        topic = f"rt/{self.node}/{task}/target"
        if topic not in self.target_writers:
            w = DataWriter(self.dp, Topic(self.dp, topic, PoseStamped_))
            end = time.monotonic() + timeout
            while not w.get_matched_subscriptions() and time.monotonic() < end:
                time.sleep(0.02)
            if not w.get_matched_subscriptions():
                raise TimeoutError(f"no subscription matched {topic} in {timeout} s")
            self.target_writers[topic] = w
        x, y, z = position
        qx, qy, qz, qw = quaternion
        msg = PoseStamped_(
            header=Header_(stamp=stamp(time.time()), frame_id=frame),
            pose=Pose_(position=Point_(x=x, y=y, z=z), orientation=Quaternion_(x=qx, y=qy, z=qz, w=qw)),
        )
        self.target_writers[topic].write(msg)


def binary():
    if os.environ.get("QPSTACK_BIN"):
        return os.environ["QPSTACK_BIN"]
    root = Path(__file__).resolve().parents[2]
    target = Path(os.environ.get("CARGO_TARGET_DIR", root / "target"))
    for profile in ("release", "debug"):
        if (target / profile / "qpstack").exists():
            return str(target / profile / "qpstack")
    return "qpstack"


def main():
    import argparse

    import qpstack

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("spec", type=Path)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=500.0)
    a = p.parse_args()
    controller = qpstack.Controller.from_spec(a.spec)
    domain = 100 + os.getpid() % 100
    with tempfile.TemporaryDirectory() as d:
        report = Path(d) / "report.json"
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        node = subprocess.Popen(
            [binary(), "ros2", str(a.spec), "--report", str(report)], env=env, stderr=subprocess.PIPE, text=True
        )
        robot = Robot(domain, controller.joint_names, controller.initial_positions(), rate=a.rate).start()
        try:
            end = time.monotonic() + 10
            while not robot.commands and time.monotonic() < end:
                time.sleep(0.01)
            t0 = time.perf_counter()
            time.sleep(a.seconds)
            received = len(robot.commands_since(t0))
            elapsed = time.perf_counter() - t0
        finally:
            node.send_signal(signal.SIGINT)
            node.wait(timeout=10)
            robot.close()
        print(json.dumps({
            "robot_rate_hz": a.rate,
            "commands_per_second": received / elapsed,
            "node": json.loads(report.read_text()),
        }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
