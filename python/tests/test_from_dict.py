"""A controller built from code: a dict shaped as the RON spec, read by the
same serde schema, gives the spec file's controller."""

import numpy as np
import pytest

import qpstack
from checks import max_abs_diff, nan_max
from conftest import EXAMPLES, ROOT, SPECS
from pytasks import FrameDistance

# specs/ur5e_circle.ron, written as Python.
UR5E_CIRCLE = {
    "name": "ur5e_circle",
    "robot": {
        "model": "ur5e",
        "initial": {"shoulder_lift_joint": -1.5708, "elbow_joint": 1.5708,
                    "wrist_1_joint": -1.5708, "wrist_2_joint": -1.5708},
    },
    "frames": {"tool": "tool0"},
    "groups": {"arm": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                       "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]},
    "stages": [{
        "name": "arm",
        "variables": ["arm"],
        "objective_level": 1,
        "tasks": [
            {"name": "tool",
             "kind": {"Track": {"frame": {"Link": "tool"}, "target": {"circle": {
                 "centre": [-0.3919, -0.1333, 0.4879], "radius": 0.1, "period": 5.0,
                 "normal": [0, 0, 1], "start": [-1, 0, 0]}}}},
             "gain": 10, "weight": 1e3},
            {"name": "joint_limits", "kind": {"JointLimits": {"soft": False}}, "gain": 5, "margin": 0.05},
        ],
        "objectives": [{"Regularisation": {"weight": 1e-3}}],
    }],
    "scenario": {"rate": 500, "duration": 15},
}


def _worst(a, b, ticks=200, dt=0.002, wrench=None):
    """Largest |q̇_a − q̇_b| over a closed loop driven by `b`'s command."""
    q = b.initial_positions()
    np.testing.assert_array_equal(a.initial_positions(), q)
    worst = 0.0
    for k in range(ticks):
        qa = a.step(q, k * dt, wrench)["joint_velocities"]
        qb = b.step(q, k * dt, wrench)["joint_velocities"]
        worst = nan_max(worst, max_abs_diff(qa, qb))
        q = q + qb * dt
    return worst


def test_dict_equals_shipped_spec():
    a = qpstack.Controller.from_dict(UR5E_CIRCLE)
    b = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    assert a.task_names == b.task_names and a.joint_names == b.joint_names
    assert _worst(a, b) <= 1e-12


def test_dict_with_a_urdf():
    """The robot from its URDF file instead of the shipped model: the same tree."""
    spec = dict(UR5E_CIRCLE, robot=dict(UR5E_CIRCLE["robot"], model=None,
                                        urdf=str(ROOT / "robots/ur5e/ur5e.urdf")))
    a = qpstack.Controller.from_dict(spec)
    assert _worst(a, qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")) <= 1e-12


@pytest.mark.parametrize("name", ["ur5e_circle", "pr2_vkc", "pr2_constraints", "pr2_master_slave"])
def test_spec_dict_round_trip(name):
    """spec_dict(file) → from_dict is the file's controller."""
    path = SPECS / f"{name}.ron"
    d = qpstack.spec_dict(path)
    b = qpstack.Controller.from_spec(path)
    wrench = np.array([1.0, -0.5, 0.3, 0.1, 0.0, -0.2])
    assert _worst(qpstack.Controller.from_dict(d), b, ticks=20, dt=0.005, wrench=wrench) <= 1e-12


def test_dict_with_a_python_task():
    """examples/custom_task.ron from code, its Custom task a Python object."""
    d = qpstack.spec_dict(EXAMPLES / "custom_task.ron")
    assert d["stages"][0]["tasks"][0]["kind"] == {
        "Custom": {"name": "frame_distance", "params": {"a": "left", "b": "right"}}}
    d["scenario"]["duration"] = 0.5
    summary = qpstack.run(d, tasks={"frame_distance": FrameDistance})
    assert summary["ticks"] == 100 and summary["failed_ticks"] == 0
    # The motion measures of the command sent, as in summary.json.
    motion = summary["motion"]
    assert np.isfinite(motion["max_acceleration"]) and motion["max_acceleration"] >= 0.0
    assert isinstance(motion["reversals"], int) and motion["reversals"] >= 0
    assert motion["max_acceleration_joint"] in motion["joints"]
    a = qpstack.Controller.from_dict(d, tasks={"frame_distance": FrameDistance})
    b = qpstack.Controller.from_spec(EXAMPLES / "custom_task.ron", tasks={"frame_distance": FrameDistance})
    assert _worst(a, b, ticks=20, dt=0.005) <= 1e-12


def test_dict_errors():
    bad = dict(UR5E_CIRCLE, stages=[dict(UR5E_CIRCLE["stages"][0], objectve_level=1)])
    with pytest.raises(qpstack.SpecError) as e:
        qpstack.Controller.from_dict(bad)
    assert str(e.value).startswith("<dict>: stages.0.objectve_level: unknown field `objectve_level`")
    assert "`objective_level`" in str(e.value) and e.value.file == "<dict>" and e.value.line == 0

    bad = dict(UR5E_CIRCLE, stages=[dict(UR5E_CIRCLE["stages"][0], tasks=[{"name": "x", "kind": {"Trak": {}}}])])
    with pytest.raises(qpstack.SpecError, match="stages.0.tasks.0.kind: unknown variant `Trak`, expected one of `Track`"):
        qpstack.Controller.from_dict(bad)

    # Past reading, the loader's own message, located in to_ron's text.
    bad = dict(UR5E_CIRCLE, frames={"tool": "tol0"})
    with pytest.raises(qpstack.SpecError) as e:
        qpstack.Controller.from_dict(bad)
    assert "unknown link (in `frames`) `tol0`" in str(e.value)
    assert e.value.help == 'write `"tool0"` instead' and e.value.file == "<dict>"
    line = qpstack.to_ron(bad).splitlines()[e.value.line - 1]
    assert '"tol0"' in line

    with pytest.raises(ValueError, match="overrides apply to spec files"):
        qpstack.run(UR5E_CIRCLE, overrides={"scenario.duration": 1})
    with pytest.raises(TypeError):
        qpstack.Controller.from_dict(str(SPECS / "ur5e_circle.ron"))


def test_to_ron_writes_a_spec_file_that_loads_to_the_same_controller(tmp_path):
    path = tmp_path / "ur5e_circle.ron"
    path.write_text(qpstack.to_ron(UR5E_CIRCLE))
    a = qpstack.Controller.from_spec(path)
    b = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    assert _worst(a, b) <= 1e-12
