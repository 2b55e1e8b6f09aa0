"""Every error path raises the right Python exception, with the Rust message."""

import numpy as np
import pytest

import qpstack
from conftest import SPECS


def test_misspelt_spec_field(tmp_path):
    text = (SPECS / "ur5e_circle.ron").read_text()
    bad = tmp_path / "bad.ron"
    bad.write_text(text.replace("objective_level:", "objectve_level:"))
    with pytest.raises(qpstack.SpecError) as e:
        qpstack.Controller.from_spec(bad)
    lines = bad.read_text().splitlines()
    line = next(i for i, l in enumerate(lines, 1) if "objectve_level" in l)
    assert e.value.line == line and e.value.column > 0
    assert e.value.file == str(bad)
    assert "objectve_level" in str(e.value) and "objective_level" in str(e.value)
    assert str(e.value).startswith(f"{bad}:{line}:")
    with pytest.raises(qpstack.SpecError):
        qpstack.run(bad)
    assert issubclass(qpstack.SpecError, qpstack.QpstackError)


def test_bad_override():
    with pytest.raises(qpstack.SpecError) as e:
        qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron", overrides={"scenario.durration": 1.0})
    assert "--set scenario.durration=1.0" in str(e.value)
    assert e.value.line == 0


def test_nan_q():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    q = c.initial_positions()
    q[2] = np.nan
    with pytest.raises(qpstack.ControllerError, match="bad joint positions"):
        c.step(q, 0.0)
    # The controller still works afterwards.
    c.step(c.initial_positions(), 0.0)


def test_time_backwards_and_nan_wrench():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    q = c.initial_positions()
    c.step(q, 1.0)
    with pytest.raises(qpstack.ControllerError, match="is not after"):
        c.step(q, 0.5)
    with pytest.raises(qpstack.ControllerError, match="wrench is not finite"):
        c.step(q, 2.0, np.full(6, np.nan))


@pytest.mark.parametrize(
    "q",
    [np.zeros(5), np.zeros((6, 1)), np.zeros(6, dtype=np.int64), np.zeros(6, dtype=np.float32), "abc", None],
)
def test_wrong_q(q):
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    with pytest.raises(ValueError):
        c.step(q, 0.0)


def test_wrong_wrench_and_pose_shapes():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    with pytest.raises(ValueError):
        c.step(c.initial_positions(), 0.0, np.zeros(5))
    with pytest.raises(ValueError):
        c.set_target("tool", np.eye(3), np.zeros(6))
    with pytest.raises(ValueError):
        c.set_target("tool", np.eye(4), np.zeros(5))


def test_set_target_errors():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    with pytest.raises(qpstack.ControllerError, match="no task `toool`"):
        c.set_target("toool", np.eye(4), np.zeros(6))
    pose = np.eye(4)
    pose[0, 3] = np.nan
    with pytest.raises(qpstack.ControllerError, match="task `arm/tool`"):
        c.set_target("tool", pose, np.zeros(6))
    with pytest.raises(qpstack.ControllerError):
        c.set_target("tool", np.diag([2.0, 1.0, 1.0, 1.0]), np.zeros(6))


def test_solve_qp_infeasible():
    # x ≥ 1 and x ≤ 0.
    with pytest.raises(qpstack.SolveError) as e:
        qpstack.solve_qp(np.eye(1), np.zeros(1), np.array([[1.0], [1.0]]),
                         np.array([1.0, -np.inf]), np.array([np.inf, 0.0]))
    assert e.value.status == "infeasible"
    assert "infeasible" in str(e.value)


def test_solve_qp_malformed():
    with pytest.raises(ValueError):
        qpstack.solve_qp(np.eye(2), np.zeros(3))
    with pytest.raises(ValueError):
        qpstack.solve_qp(np.eye(2), np.zeros(2), np.ones((1, 2)), np.zeros(2), np.zeros(1))
    with pytest.raises(ValueError, match="no solver backend"):
        qpstack.solve_qp(np.eye(2), np.zeros(2), solver="gurobi")


def test_run_replaces_nothing_of_the_users(tmp_path):
    """`out=` an existing file or a folder of the user's own files: refused
    before the run, both left as they were (as `/dev/null` once was not)."""
    mine = tmp_path / "mine.txt"
    mine.write_text("mine")
    own = tmp_path / "own"
    own.mkdir()
    (own / "notes.txt").write_text("mine")
    for target, what in [(mine, "it is a file"), (own, "it is a folder of other files")]:
        with pytest.raises(qpstack.QpstackError, match=what):
            qpstack.run(SPECS / "ur5e_circle.ron", out=target, overrides=["scenario.duration=0.1"])
    assert mine.read_text() == "mine"
    assert [p.name for p in own.iterdir()] == ["notes.txt"]


def test_nesting_sizes_and_big_ints_from_python_are_errors_not_crashes():
    """A dict nested 10⁵ deep overflowed the reader's stack; a `dim` of 2⁶²
    aborted the interpreter; 10**30 raised a bare OverflowError."""
    deep = {}
    at = deep
    for _ in range(100_000):
        at["a"] = {}
        at = at["a"]
    with pytest.raises(qpstack.SpecError, match="nested more than 64 deep"):
        qpstack.Controller.from_dict(deep)
    spec = qpstack.spec_dict(SPECS / "ur5e_circle.ron")
    inner = spec
    for _ in range(100):
        inner = [inner]
    with pytest.raises(ValueError, match="nested more than 64 deep"):
        qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron", overrides={"frames": inner})
    with pytest.raises(qpstack.SpecError, match="more than the 10000000 a run may have"):
        qpstack.run(SPECS / "ur5e_circle.ron", overrides={"scenario.duration": 10**30})

    class Huge:
        dim = 2**62
        frames = []

        def __init__(self, params):
            pass

        def value(self, ctx):
            return np.zeros(1)

        def gradient(self, ctx):
            return np.zeros((1, 1))

    from conftest import EXAMPLES
    with pytest.raises(qpstack.SpecError, match=r"`dim` must be an int from 0 to 100000"):
        qpstack.Controller.from_spec(EXAMPLES / "custom_task.ron", tasks={"frame_distance": Huge})
