"""A world body moved from Python moves as one the spec gives a motion."""

import numpy as np
import pytest

import qpstack
from conftest import SPECS


def ball_spec(tmp_path, motion):
    """ur5e_box with its box replaced by a named ball crossing past the still tool."""
    text = (SPECS / "ur5e_box.ron").read_text()
    box = "world: [(position: [-0.49, -0.13, 0.25], box: (half_extents: [0.15, 0.15, 0.05]))],"
    target = "target: (\n                    position: [-0.49, -0.13, 0.10],\n                )),"
    assert box in text and target in text
    ball = 'world: [(name: "ball", position: [-0.49, -0.6, 0.55], sphere: (radius: 0.05)%s)],' % (
        ", motion: " + motion if motion else "")
    path = tmp_path / ("moving.ron" if motion else "fixed.ron")
    path.write_text(text.replace(box, ball).replace(target, "target: ()),"))
    return path


def test_set_body_pose_moves_the_ball_as_its_motion_does(tmp_path):
    by_spec = qpstack.Controller.from_spec(ball_spec(tmp_path, "(velocity: [0, 0.1, 0, 0, 0, 0])"))
    by_api = qpstack.Controller.from_spec(ball_spec(tmp_path, None))
    q1 = by_spec.initial_positions()
    q2 = by_api.initial_positions()
    dt, worst, moved = 0.002, 0.0, 0.0
    for k in range(2500):
        t = k * dt
        if k % 100 == 0:
            pose = np.eye(4)
            pose[:3, 3] = [-0.49, -0.6 + 0.1 * t, 0.55]
            by_api.set_body_pose("ball", pose, [0, 0.1, 0, 0, 0, 0])
        a = by_spec.step(q1, t)["joint_velocities"]
        b = by_api.step(q2, t)["joint_velocities"]
        worst = max(worst, float(np.max(np.abs(a - b))))
        moved = max(moved, float(np.max(np.abs(a))))
        q1, q2 = q1 + a * dt, q2 + b * dt
    assert moved > 1e-3 and worst < 1e-9, (moved, worst)


def test_an_unknown_body_or_a_nan_pose_is_refused(tmp_path):
    c = qpstack.Controller.from_spec(ball_spec(tmp_path, None))
    with pytest.raises(qpstack.ControllerError, match="did you mean `ball`"):
        c.set_body_pose("bal", np.eye(4), np.zeros(6))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(qpstack.ControllerError):
        c.set_body_pose("ball", bad, np.zeros(6))
