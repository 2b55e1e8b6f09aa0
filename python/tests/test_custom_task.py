"""A task written in Python, registered by name and used in a spec as
`Custom(name: ..., params: (...))`, gives the Rust task's numbers; its
failures are Python exceptions."""

import csv
import json
import subprocess
import threading

import numpy as np
import pytest

import qpstack
import checks
from conftest import EXAMPLES
from pytasks import FrameDistance

SPEC = EXAMPLES / "custom_task.ron"
TASKS = {"frame_distance": FrameDistance}


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_python_task_equals_rust_task(custom_task_example, tmp_path):
    """examples/custom_task.rs runs the spec with its Rust FrameDistance; the
    same spec with the Python FrameDistance records the same time series (every
    column but the timings: q, q̇, the squeeze value, score, residual) to 1e-12,
    and the same summary."""
    subprocess.run([custom_task_example], cwd=tmp_path, check=True, capture_output=True)
    rust = tmp_path / "out" / "custom_task"
    summary = qpstack.run(SPEC, out=tmp_path / "py", tasks=TASKS)
    want, got = _rows(rust / "timeseries.csv"), _rows(tmp_path / "py" / "timeseries.csv")
    assert len(got) == len(want) == 600
    assert list(got[0]) == list(want[0])
    assert "qd/l_shoulder_pan_joint" in got[0] and "arms/squeeze/value" in got[0]
    timing = {"kinematics_us", "tick_us", "arms/solve_us"}
    assert timing <= set(want[0])
    worst = checks.worst(abs(float(g[k]) - float(w[k])) for g, w in zip(got, want) for k in w if k not in timing)
    assert worst <= 1e-12, worst
    rust_summary = json.loads((rust / "summary.json").read_text())
    for s in (rust_summary, summary):
        s.pop("tick_time_us")
    assert summary == rust_summary
    squeeze = summary["constraints"]["squeeze"]
    assert squeeze["desired"] == 0.30
    assert abs(squeeze["final_value"] - 0.30) < 1e-3
    assert float(got[0]["arms/squeeze/value"]) > 0.32  # it had to move


def test_context_is_the_controllers_world():
    """ctx.t is the tick's time, ctx.q the world's positions (one per gradient
    column), ctx.pose the link's world pose the controller reports."""
    seen = {}

    class Spy(FrameDistance):
        def value(self, ctx):
            seen.update(t=ctx.t, q=ctx.q, width=ctx.width, left=ctx.pose("left"),
                        jacobian=ctx.jacobian("left"), wrench=ctx.wrench)
            return super().value(ctx)

    c = qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Spy})
    q = c.initial_positions()
    tick = c.step(q, 0.25, np.arange(6.0))
    assert seen["t"] == 0.25
    np.testing.assert_array_equal(seen["q"], q)  # no virtual chains: [q] alone
    assert seen["width"] == len(q) and seen["jacobian"].shape == (6, len(q))
    np.testing.assert_array_equal(seen["left"], c.frame_pose("l_gripper_tool_frame"))
    np.testing.assert_array_equal(seen["wrench"], np.arange(6.0))
    want = np.linalg.norm(c.frame_pose("l_gripper_tool_frame")[:3, 3] - c.frame_pose("r_gripper_tool_frame")[:3, 3])
    assert tick["tasks"]["arms/squeeze"]["value"][0] == pytest.approx(want, abs=1e-15)


def test_time_derivative_is_fed_forward():
    """An optional time_derivative(ctx) is ∂γ/∂t: the row J q̇ = −k(γ − γ_d) − ∂γ/∂t
    changes the command by −J⁺·∂γ/∂t; without it the command is the plain one."""

    class Moving(FrameDistance):
        calls = 0

        def time_derivative(self, ctx):
            Moving.calls += 1
            return np.array([0.01])

    plain = qpstack.Controller.from_spec(SPEC, tasks=TASKS)
    moving = qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Moving})
    q = plain.initial_positions()
    a = plain.step(q, 0.0)["joint_velocities"]
    b = moving.step(q, 0.0)["joint_velocities"]
    assert Moving.calls == 1
    assert np.max(np.abs(a - b)) > 1e-4


class _Broken(FrameDistance):
    def __init__(self, params, what):
        super().__init__(params)
        self.what = what

    def gradient(self, ctx):
        g = super().gradient(ctx)
        if self.what == "raise":
            raise RuntimeError("boom in gradient")
        if self.what == "shape":
            return g[:, :-1]
        if self.what == "dtype":
            return g.astype(np.float32)
        return g

    def value(self, ctx):
        if self.what == "nan":
            return np.array([np.nan])
        return super().value(ctx)


def _broken(what):
    return {"frame_distance": lambda p: _Broken(p, what)}


def test_raising_callable():
    c = qpstack.Controller.from_spec(SPEC, tasks=_broken("raise"))
    with pytest.raises(qpstack.ControllerError, match="boom in gradient") as e:
        c.step(c.initial_positions(), 0.0)
    assert "python task `frame_distance`: gradient: raised RuntimeError" in str(e.value)
    assert "stage `arms`, `squeeze`" in str(e.value)
    assert isinstance(e.value.__cause__, RuntimeError)
    np.testing.assert_array_equal(c.stop_command(), 0.0)


def test_wrong_shape_and_dtype():
    c = qpstack.Controller.from_spec(SPEC, tasks=_broken("shape"))
    n = len(c.joint_names)
    with pytest.raises(ValueError, match=rf"gradient must have shape \(1, {n}\), got \[1, {n - 1}\]"):
        c.step(c.initial_positions(), 0.0)
    c = qpstack.Controller.from_spec(SPEC, tasks=_broken("dtype"))
    with pytest.raises(ValueError, match="float64"):
        c.step(c.initial_positions(), 0.0)


def test_nan_value():
    c = qpstack.Controller.from_spec(SPEC, tasks=_broken("nan"))
    with pytest.raises(qpstack.ControllerError, match="task `squeeze`: its value is not finite"):
        c.step(c.initial_positions(), 0.0)


@pytest.mark.parametrize("raised", [KeyboardInterrupt, SystemExit])
def test_ctrl_c_and_exit_inside_a_task_are_raised_as_themselves(raised, tmp_path):
    """Not a ControllerError, which a robot loop catches and goes on: the
    loop must end. In `step`, in `run`, and from a factory."""

    class Leaving(FrameDistance):
        def value(self, ctx):
            raise raised()

    c = qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Leaving})
    with pytest.raises(raised):
        c.step(c.initial_positions(), 0.0)
    with pytest.raises(raised):
        qpstack.run(SPEC, out=tmp_path / "run", tasks={"frame_distance": Leaving},
                    overrides=["scenario.duration=0.1"])

    def leaving_factory(params):
        raise raised()

    with pytest.raises(raised):
        qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": leaving_factory})


def test_a_gradient_too_large_to_square_names_the_task():
    """1e300 is finite, but its square is not: the level's P was infinite,
    and the error said "P[0] is inf"."""

    class Huge(FrameDistance):
        def gradient(self, ctx):
            return super().gradient(ctx) * 1e300

    c = qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Huge})
    with pytest.raises(qpstack.ControllerError, match="task `squeeze`: its gradient has an entry of"):
        c.step(c.initial_positions(), 0.0)


def test_error_then_recovery():
    """A failure belongs to its tick: the next good tick raises nothing."""
    state = {"fail": True}

    class Flaky(FrameDistance):
        def value(self, ctx):
            if state["fail"]:
                raise KeyError("once")
            return super().value(ctx)

    c = qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Flaky})
    with pytest.raises(qpstack.ControllerError, match="KeyError"):
        c.step(c.initial_positions(), 0.0)
    state["fail"] = False
    c.step(c.initial_positions(), 0.1)


def test_run_stops_on_a_raising_task(tmp_path):
    """In `run` the first raised exception stops the loop at the end of the tick;
    what ran is written (complete: false) and the exception is raised."""
    calls = {"n": 0}

    class Late(FrameDistance):
        def gradient(self, ctx):
            calls["n"] += 1
            if ctx.t >= 0.5:
                raise RuntimeError("late failure")
            return super().gradient(ctx)

    with pytest.raises(qpstack.ControllerError, match="late failure") as e:
        qpstack.run(SPEC, out=tmp_path / "run", tasks={"frame_distance": Late})
    assert isinstance(e.value.__cause__, RuntimeError)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["complete"] is False and summary["failed_ticks"] == 1
    assert summary == e.value.summary
    assert summary["ticks"] == 101  # ticks 0..=100, t = 0.5 s the failed one
    assert calls["n"] == 101


def test_factory_errors():
    with pytest.raises(qpstack.SpecError, match="unknown custom task `frame_distance`"):
        qpstack.Controller.from_spec(SPEC)

    def bad_factory(params):
        raise ValueError(f"no good: {sorted(params)}")

    with pytest.raises(qpstack.SpecError, match=r"the factory raised ValueError: no good: \['a', 'b'\]") as e:
        qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": bad_factory})
    assert isinstance(e.value.__cause__, ValueError)
    assert e.value.line > 0  # located at the task in the spec

    class Misnamed(FrameDistance):
        def __init__(self, params):
            super().__init__(params)
            self.frames = ["lefft"]

    with pytest.raises(qpstack.SpecError, match="unknown frame `lefft`.*\"left\""):
        qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Misnamed})

    class NoGradient:
        dim = 1

        def __init__(self, params):
            pass

        def value(self, ctx):
            return np.zeros(1)

    with pytest.raises(qpstack.SpecError, match=r"has no `gradient\(ctx\)`"):
        qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": NoGradient})
    with pytest.raises(TypeError):
        qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": 3})


def test_unknown_frame_in_context():
    class Other(FrameDistance):
        def value(self, ctx):
            ctx.pose("r_gripper_tool_frame")  # not in its frames
            return super().value(ctx)

    c = qpstack.Controller.from_spec(SPEC, tasks={"frame_distance": Other})
    with pytest.raises(qpstack.ControllerError, match="KeyError.*not one of the task's `frames`") as e:
        c.step(c.initial_positions(), 0.0)
    assert isinstance(e.value.__cause__, KeyError)


def test_python_task_run_in_a_thread_does_not_deadlock():
    """`run` releases the GIL and its loop takes it per task call: a run with
    a Python task in a thread and a busy main thread both finish."""
    result = {}
    t = threading.Thread(target=lambda: result.update(
        s=qpstack.run(SPEC, overrides={"scenario.duration": 0.5}, tasks=TASKS)))
    t.start()
    n = 0
    while t.is_alive():
        n += 1
    t.join(timeout=60)
    assert result["s"]["ticks"] == 100 and result["s"]["complete"]
    assert n > 1000
