"""The controller from Python gives the Rust controller's numbers."""

import csv
import math
import subprocess

import numpy as np
import pytest

import qpstack
from checks import max_abs_diff, nan_max
from conftest import SPECS


def test_tick_equals_rust_run(cli, tmp_path):
    """0.2 s of ur5e_circle: the `qd/` columns `qpstack run` records equal a
    Python loop integrating the same way (q += qd·dt at time k·dt) to 1e-12."""
    out = tmp_path / "run"
    subprocess.run(
        [cli, "run", str(SPECS / "ur5e_circle.ron"), "--set", "scenario.duration=0.2",
         "--out", str(out), "--no-replay"],
        check=True, capture_output=True,
    )
    with open(out / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    names = c.joint_names
    dt = 1.0 / 500.0
    q = c.initial_positions()
    assert len(rows) == 100
    worst = 0.0
    for k, row in enumerate(rows):
        t = k * dt
        assert float(row["t"]) == t
        rust_q = np.array([float(row[f"q/{n}"]) for n in names])
        rust_qd = np.array([float(row[f"qd/{n}"]) for n in names])
        np.testing.assert_allclose(q, rust_q, rtol=0, atol=1e-12)
        tick = c.step(q, t)
        qd = tick["joint_velocities"]
        assert qd.dtype == np.float64 and qd.shape == (6,)
        worst = nan_max(worst, max_abs_diff(qd, rust_qd))
        q = q + qd * dt
    assert worst <= 1e-12, worst


def test_tick_dict_shape():
    c = qpstack.Controller.from_spec(SPECS / "pr2_vkc.ron")
    tick = c.step(c.initial_positions(), 0.0, np.zeros(6))
    assert tick["joint_velocities"].shape == (len(c.joint_names),)
    assert set(tick["chain_velocities"]) == {"vkc"}
    assert tick["chain_velocities"]["vkc"].shape == (6,)
    assert set(tick["tasks"]) == set(c.task_names)
    r = tick["tasks"]["arms/closed_loop_translation"]
    assert isinstance(r["score"], float) and isinstance(r["residual"], float)
    # The hard joint limits have no score: None, not 0.
    hard = [n for n, t in tick["tasks"].items() if t["score"] is None]
    assert hard and all(n.endswith("/joint_limits") for n in hard), hard
    assert r["value"].dtype == np.float64
    assert np.all(c.stop_command() == 0.0) and c.stop_command().shape == (len(c.joint_names),)


def _relative(c, a, b):
    ta, tb = c.frame_pose(a), c.frame_pose(b)
    return np.linalg.inv(ta) @ tb


def _rotation_angle(r):
    """|log R| by atan2 (accurate near 0, unlike acos of the trace)."""
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    return math.atan2(np.linalg.norm(v), (np.trace(r) - 1.0) / 2.0)


def test_pr2_vkc_20s_loop_reproduces_run():
    """20 s of pr2_vkc driven from Python (the spec's sinusoidal wrench, Euler
    integration) gives `qpstack.run`'s closed-loop error to 1e-9."""
    summary = qpstack.run(SPECS / "pr2_vkc.ron")
    assert summary["complete"] and summary["failed_ticks"] == 0
    c = qpstack.Controller.from_spec(SPECS / "pr2_vkc.ron")
    amplitude = [2.0] * 6
    period = [8.0, 10.0, 12.0, 9.0, 11.0, 13.0]
    dt = 1.0 / 200.0
    left, right = "l_gripper_tool_frame", "r_gripper_tool_frame"
    q = c.initial_positions()
    start = _relative(c, left, right)
    translation = rotation = 0.0
    for k in range(summary["ticks"]):
        t = k * dt
        h = np.array([a * math.sin(2.0 * math.pi * t / p) for a, p in zip(amplitude, period)])
        tick = c.step(q, t, h)
        now = _relative(c, left, right)
        translation = nan_max(translation, float(np.linalg.norm(now[:3, 3] - start[:3, 3])))
        rotation = nan_max(rotation, _rotation_angle(start[:3, :3].T @ now[:3, :3]))
        q = q + tick["joint_velocities"] * dt
    assert summary["ticks"] == 4000
    err = summary["closed_loop_error"]
    assert abs(translation - err["translation_max"]) <= 1e-9
    assert abs(rotation - err["rotation_max"]) <= 1e-9


def test_set_target_moves_the_tool():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    q = c.initial_positions()
    tool = c.frame_pose("tool0")
    goal = tool.copy()
    goal[2, 3] += 0.05
    dt = 0.002
    for k in range(1500):
        c.set_target("tool", goal, np.zeros(6))
        q = q + c.step(q, k * dt)["joint_velocities"] * dt
    c.step(q, 1500 * dt)
    assert np.linalg.norm(c.frame_pose("tool0")[:3, 3] - goal[:3, 3]) < 1e-4
    # (position, rotation) is the same target.
    c.set_target("arm/tool", (goal[:3, 3], goal[:3, :3]), [0.0] * 6)
    # A 4x4 pose that is not homogeneous is refused, not half-read.
    skewed = goal.copy()
    skewed[3, 0] = 0.5
    with pytest.raises(qpstack.ControllerError, match=r"bottom row must be \[0, 0, 0, 1\]"):
        c.set_target("tool", skewed, np.zeros(6))


def test_overrides_dict():
    base = qpstack.run(SPECS / "ur5e_circle.ron", overrides={"scenario.duration": 0.1})
    assert base["ticks"] == 50
    assert base["overrides"] == ["scenario.duration=0.1"]
    c = qpstack.Controller.from_spec(
        SPECS / "ur5e_circle.ron", overrides={"stages.arm.tasks.tool.weight": 50.0}
    )
    c.step(c.initial_positions(), 0.0)


def test_a_controller_works_from_another_thread():
    """Made in one thread, stepped in another (it raised a Rust panic):
    one call at a time, from any thread."""
    import threading
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    q = c.initial_positions()
    out = {}

    def drive():
        try:
            out["v"] = c.step(q, 0.0)["joint_velocities"]
            out["names"] = c.joint_names
        except BaseException as e:  # noqa: BLE001 - reported below
            out["error"] = e

    t = threading.Thread(target=drive)
    t.start()
    t.join(timeout=60)
    assert "error" not in out, out.get("error")
    assert out["v"].shape == (6,) and np.all(np.isfinite(out["v"]))
    assert len(out["names"]) == 6
    c.step(q, 0.01)  # and back on this thread
