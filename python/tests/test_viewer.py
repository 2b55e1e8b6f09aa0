"""qpstack.Viewer in a Python robot loop, the MeshCat habit: update(q) after
each tick draws the robot; a page's dropped target reaches the controller
and targets() reports it; the loop's clock is its own; bad input is refused."""

import json
import time

import numpy as np
import pytest
import qpstack

from conftest import SPECS

websockets = pytest.importorskip("websockets.sync.client")

DT = 0.002


def page(viewer):
    return websockets.connect(viewer.url.replace("http://", "ws://") + "ws", open_timeout=10)


def next_of(socket, kind, timeout=20.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        message = json.loads(socket.recv(timeout=max(0.01, deadline - time.time())))
        if message["type"] == kind:
            return message
    raise AssertionError("no %s message" % kind)


def latest(socket):
    """The last frame the page has been sent."""
    frame = next_of(socket, "frame")
    while True:
        try:
            message = json.loads(socket.recv(timeout=0.2))
        except TimeoutError:
            return frame
        if message["type"] == "frame":
            frame = message


class Loop:
    """The user's loop: step, integrate, update the viewer."""

    def __init__(self, controller, viewer):
        self.c, self.v = controller, viewer
        self.q, self.t, self.tick = controller.initial_positions(), 0.0, None

    def run(self, ticks):
        for _ in range(ticks):
            self.tick = self.c.step(self.q, self.t)
            self.q = self.q + self.tick["joint_velocities"] * DT
            self.t += DT
            self.v.update(self.q)


def test_a_dropped_target_reaches_the_controller_and_is_reported():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    v = qpstack.Viewer(c)
    assert v.url.startswith("http://127.0.0.1:")
    loop = Loop(c, v)
    with page(v) as s:
        scene = next_of(s, "scene")
        assert scene["targets"] == ["arm/tool"]
        assert scene["clock"] is False
        # Before any tick: the robot drawn, no residual, nothing failed.
        v.update(c.initial_positions())
        before = next_of(s, "frame")
        assert len(before["positions"]) == 3 * len(scene["links"])
        assert before["failed"] is False and before["series"][0] is None
        time.sleep(0.02)  # a frame period
        loop.run(20)
        frame = next_of(s, "frame")
        assert len(frame["positions"]) == 3 * len(scene["links"])
        assert frame["series"][0] is not None, "the tool's residual is shown"
        target = np.array(frame["targets"][0]) / 1e4
        dropped = target + [0.0, 0.05, -0.03]
        s.send(json.dumps({"type": "target", "task": "arm/tool", "position": dropped.tolist()}))
        # The loop keeps its own clock: a page cannot pause it.
        s.send(json.dumps({"type": "pause"}))
        assert "clock" in next_of(s, "refused")["reason"]
        got, deadline = {}, time.time() + 10
        while not got and time.time() < deadline:
            loop.run(1)
            time.sleep(0.002)
            got = v.targets()
        assert set(got) == {"arm/tool"}
        np.testing.assert_allclose(got["arm/tool"], dropped)
        loop.run(1500)  # 3 s of the loop's time
        assert loop.tick["tasks"]["arm/tool"]["residual"] < 1e-3
        time.sleep(0.02)  # a frame period: the next update is sent
        loop.run(1)
        held = latest(s)
        assert held["held"][0]
        np.testing.assert_allclose(np.array(held["targets"][0]) / 1e4, dropped, atol=2e-4)
    assert v.targets() == {}, "targets() reports each drop once"


def test_bad_input_is_refused():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    v = qpstack.Viewer(c)
    with pytest.raises(ValueError):
        v.update(np.zeros(3))
    with pytest.raises(qpstack.ControllerError):
        v.update(np.full(6, np.nan))
    with pytest.raises(ValueError):
        qpstack.Viewer(c, host="localhost:80")
    with pytest.warns(RuntimeWarning, match="other machines"):
        wide = qpstack.Viewer(c, host="0.0.0.0")
    assert wide.url.startswith("http://0.0.0.0:")
