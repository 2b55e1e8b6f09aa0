"""`qpstack ros2` without ROS 2: the robot is played with Cyclone DDS
(tests/ros2_robot.py) in the ROS 2 wire format, against the UR5e circle spec
(500 Hz). Each test starts its own node on its own DDS domain."""

import ctypes
import json
import math
import os
import random
import signal
import subprocess
import time

import numpy as np
import pytest

from conftest import SPECS

ros2_robot = pytest.importorskip("ros2_robot", reason="cyclonedds is not installed (pip install cyclonedds)")
import qpstack  # noqa: E402

SPEC = SPECS / "ur5e_circle.ron"
TASK = "arm/tool"
STALE_TICKS = 5
DOMAINS = iter(random.Random().sample(range(1, 230), 200))


def die_with_parent():
    """The node is killed if pytest dies first (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)
    except OSError:
        pass


@pytest.fixture
def ros2_cli(cli):
    """The program, which must have been built with the `ros2` feature."""
    help_text = subprocess.run([cli, "--help"], capture_output=True, text=True).stdout
    if "ros2" not in help_text:
        if os.environ.get("QPSTACK_REQUIRE_ROS2"):
            pytest.fail(f"{cli} has no ros2 command: build it with --features ros2")
        pytest.skip("the qpstack program was built without the ros2 feature")
    return cli


class Node:
    """`qpstack ros2 SPEC` on a fresh domain, its log in a file."""

    def __init__(self, cli, tmp_path, *args):
        self.domain = next(DOMAINS)
        self.report = tmp_path / "report.json"
        self.log_path = tmp_path / "node.log"
        self.log_file = open(self.log_path, "w")
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain))
        self.process = subprocess.Popen(
            [cli, "ros2", str(SPEC), "--report", str(self.report), "--stale-ticks", str(STALE_TICKS), *args],
            env=env,
            stderr=self.log_file,
            preexec_fn=die_with_parent,
        )

    def log(self):
        return self.log_path.read_text()

    def interrupt(self):
        self.process.send_signal(signal.SIGINT)
        code = self.process.wait(timeout=10)
        self.log_file.close()
        return code

    def kill(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.log_file.close()


@pytest.fixture
def controller():
    return qpstack.Controller.from_spec(SPEC)


@pytest.fixture
def running(ros2_cli, tmp_path, controller):
    """A node and a robot at the spec's initial positions, commands flowing."""
    node = Node(ros2_cli, tmp_path)
    robot = ros2_robot.Robot(node.domain, controller.joint_names, controller.initial_positions()).start()
    wait_for(lambda: len(robot.commands) > 10, 15, "no command within 15 s", node)
    yield node, robot
    robot.close()
    node.kill()


def wait_for(condition, seconds, message, node=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.01)
    log = f"\nnode log:\n{node.log()}" if node else ""
    pytest.fail(message + log)


def tool(controller, q, t=[0.0]):
    """The tool's world pose (4×4) at `q`, by qpstack's own kinematics."""
    t[0] += 1.0
    controller.step(np.array(q), t[0])
    return controller.frame_pose("tool0")


def quaternion(r):
    """(x, y, z, w) of a rotation matrix (its trace is well above -1 here)."""
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    return ((r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w)


def test_the_tool_reaches_a_target_sent_as_a_pose(running, controller):
    node, robot = running
    start = tool(controller, robot.positions())
    target = start[:3, 3] + np.array([0.05, -0.04, 0.06])
    robot.send_target(TASK, target, quaternion(start[:3, :3]))
    sent = time.monotonic()
    # Stated: within 3 s the tool is within 1 mm of the target and 1 mrad of its orientation.
    error = lambda: np.linalg.norm(tool(controller, robot.positions())[:3, 3] - target)
    wait_for(lambda: error() < 1e-3, 3.0, f"the tool is still {error():.4f} m from the target after 3 s", node)
    print(f"reached the target to 1 mm in {time.monotonic() - sent:.2f} s")
    time.sleep(0.5)
    end = tool(controller, robot.positions())
    assert np.linalg.norm(end[:3, 3] - target) < 1e-3, "it holds there"
    rotation = end[:3, :3].T @ start[:3, :3]
    assert math.acos(min(1.0, (np.trace(rotation) - 1) / 2)) < 1e-3
    # The controller's own record: the task's residual on /diagnostics.
    wait_for(lambda: (robot.residual(TASK) or 1.0) < 1e-3, 2.0, f"residual {robot.residual(TASK)}", node)
    assert "target of arm/tool set" in node.log()
    assert node.interrupt() == 0
    report = json.loads(node.report.read_text())
    assert report["failed_ticks"] == 0
    assert report["refused_messages"] == 0


def test_stale_joint_states_give_the_stop_command_and_fresh_ones_resume(running):
    node, robot = running
    time.sleep(0.5)
    assert any(any(v != 0.0 for v in c) for _, c in robot.commands_since(time.perf_counter() - 0.2)), (
        "the circle is moving"
    )
    with robot.lock:
        robot.publishing = False
        stopped = time.perf_counter()
    time.sleep(0.5)
    after = robot.commands_since(stopped)
    moving = [c for _, c in after if any(v != 0.0 for v in c)]
    # A tick is 2 ms: the last state in flight, then STALE_TICKS ticks on it, then stops.
    assert len(moving) <= STALE_TICKS + 3, f"{len(moving)} moving commands after the states stopped"
    assert len(after) > 100, "the stop command is sent every tick"
    assert all(v == 0.0 for _, c in after[-100:] for v in c)
    with robot.lock:
        robot.publishing = True
        resumed = time.perf_counter()
    wait_for(
        lambda: any(any(v != 0.0 for v in c) for _, c in robot.commands_since(resumed)), 2.0, "no resume", node
    )
    assert node.interrupt() == 0
    assert "no joint state for 5 ticks: the stop command until one arrives" in node.log()


def test_bad_messages_are_refused_and_the_node_keeps_running(running, controller):
    node, robot = running
    start = tool(controller, robot.positions())
    q = quaternion(start[:3, :3])
    # The node keeps the latest target (depth 1): one at a time.
    bad = [
        ([math.nan, 0.0, 0.3], q, "", "finite numbers"),
        (start[:3, 3], (0.0, 0.0, 0.0, 0.0), "", "not a unit quaternion"),
        ([3.0, 0.0, 0.3], q, "", "out of the robot's reach"),
        (start[:3, 3], q, "camera", "frame `camera` is unknown"),
    ]
    for i, (position, orientation, frame, why) in enumerate(bad):
        robot.send_target(TASK, position, orientation, frame=frame)
        wait_for(lambda: node.log().count("target of arm/tool refused") > i, 3.0, f"no refusal: {why}", node)
        assert why in node.log()
    # A joint state with a NaN, and one of the wrong size.
    names = list(controller.joint_names)
    bad = ros2_robot.JointState_(name=names, position=[math.nan] * len(names))
    short = ros2_robot.JointState_(name=names, position=[0.0] * (len(names) - 1))
    with robot.lock:
        robot.state_writer.write(bad)
        robot.state_writer.write(short)
    wait_for(lambda: "joint state refused" in node.log(), 3.0, "joint state refusals", node)
    # Still on its circle: commands keep coming and the tool keeps moving.
    before = time.perf_counter()
    p0 = tool(controller, robot.positions())[:3, 3]
    time.sleep(0.5)
    assert len(robot.commands_since(before)) > 100
    assert np.linalg.norm(tool(controller, robot.positions())[:3, 3] - p0) > 0.01
    assert node.interrupt() == 0
    report = json.loads(node.report.read_text())
    assert report["refused_messages"] >= 5
    assert report["failed_ticks"] == 0


def test_missing_joints_are_named_once_and_stop_the_robot(ros2_cli, tmp_path, controller):
    node = Node(ros2_cli, tmp_path)
    names = list(controller.joint_names)
    robot = ros2_robot.Robot(node.domain, names[:-1] + ["gripper_joint"], list(controller.initial_positions()))
    try:
        robot.start()
        wait_for(lambda: len(robot.commands) > 50, 15, "no command", node)
        assert all(v == 0.0 for _, c in robot.commands for v in c)
        log = node.log()
        assert log.count(f"joint states lack {names[-1]}") == 1, log
        assert log.count("ignored: gripper_joint") == 1, log
    finally:
        robot.close()
        node.kill()


def test_ctrl_c_sends_the_stop_command_before_the_node_exits(running):
    node, robot = running
    time.sleep(0.3)
    assert any(v != 0.0 for v in robot.commands[-1][1])
    sent = time.perf_counter()
    assert node.interrupt() == 0
    time.sleep(0.2)
    after = robot.commands_since(sent)
    assert after and all(v == 0.0 for v in after[-1][1]), "the last command is the stop"
    report = json.loads(node.report.read_text())
    assert report["latency_us"]["p50"] > 0 and report["commands"] > 0


def test_the_topics_and_types_are_those_a_ros2_user_sees(running):
    node, robot = running
    wanted = {
        ("/joint_states", "sensor_msgs/msg/JointState", "subscription", "BestEffort"),
        ("/forward_velocity_controller/commands", "std_msgs/msg/Float64MultiArray", "publisher", "Reliable"),
        ("/ur5e_circle/arm/tool/target", "geometry_msgs/msg/PoseStamped", "subscription", "Reliable"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "publisher", "Reliable"),
    }
    seen = ros2_robot.ros_topics(robot.dp, timeout=5.0, wanted={(n, t) for n, t, _, _ in wanted})
    assert wanted <= seen, sorted(seen)
    # The spec has no admittance task and no program: no wrench, no phase.
    names = {n for n, *_ in seen}
    assert "/ur5e_circle/wrench" not in names and "/ur5e_circle/phase" not in names


def test_a_wrench_topic_where_the_spec_uses_one_and_the_phase_of_a_program(ros2_cli, tmp_path):
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    # The PR2 carrying the table: an admittance task, so a wrench input.
    global SPEC
    saved = SPEC
    try:
        SPEC = SPECS / "pr2_vkc.ron"
        (tmp_path / "pr2").mkdir()
        node = Node(ros2_cli, tmp_path / "pr2")
        dp = DomainParticipant(node.domain)
        wanted = {("/pr2_vkc/wrench", "geometry_msgs/msg/WrenchStamped", "subscription", "BestEffort")}
        seen = ros2_robot.ros_topics(dp, timeout=10.0, wanted={(n, t) for n, t, _, _ in wanted})
        node.kill()
        assert wanted <= seen, sorted(seen)
        # The pick-and-place program: its phase, latched for a late subscriber.
        SPEC = SPECS / "ur5e_pick_place.ron"
        (tmp_path / "pick").mkdir()
        node = Node(ros2_cli, tmp_path / "pick")
        first = qpstack.spec_dict(SPEC)["phases"][0]["name"]
        time.sleep(1.0)
        dp = DomainParticipant(node.domain)
        latched = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.TransientLocal)
        reader = DataReader(dp, Topic(dp, "rt/ur5e_pick_place/phase", ros2_robot.String_), qos=latched)
        phases = []
        wait_for(lambda: phases.extend(s.data for s in reader.take(10) if hasattr(s, "data")) or phases, 10, "no phase", node)
        assert phases == [first]
        assert node.interrupt() == 0
    finally:
        SPEC = saved


def test_with_clock_stamps_time_is_the_joint_states_stamps(ros2_cli, tmp_path, controller):
    node = Node(ros2_cli, tmp_path, "--clock", "stamps")
    robot = ros2_robot.Robot(node.domain, controller.joint_names, controller.initial_positions())
    try:
        robot.start()
        wait_for(lambda: len(robot.commands) > 50, 15, "no command", node)
        time.sleep(0.3)
        assert any(any(v != 0.0 for v in c) for _, c in robot.commands_since(time.perf_counter() - 0.1))
        # Simulated time stops: a state with the same stamp is no new state, so
        # after the stated ticks only the stop command comes.
        with robot.lock:
            frozen = robot.clock()
            robot.clock = lambda: frozen
            stopped = time.perf_counter()
        time.sleep(0.5)
        after = robot.commands_since(stopped)
        assert len([c for _, c in after if any(v != 0.0 for v in c)]) <= STALE_TICKS + 3
        assert after and all(v == 0.0 for v in after[-1][1])
        # It goes on: the stamps move again.
        with robot.lock:
            robot.clock = time.time
            resumed = time.perf_counter()
        wait_for(lambda: any(any(v != 0.0 for v in c) for _, c in robot.commands_since(resumed)), 2.0, "no resume", node)
        assert node.interrupt() == 0
        assert json.loads(node.report.read_text())["failed_ticks"] == 0
    finally:
        robot.close()
        node.kill()
