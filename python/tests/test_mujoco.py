"""qpstack driving the UR5e in MuJoCo (qpstack.mujoco): the loop closes on the physics'
measured positions, the record is the physics', the shelf is never touched while the
collision task is on, and a slow servo tracks visibly worse."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip(
    "mujoco", reason="MuJoCo is not installed (pip install ./python[mujoco]); its loop is not tested"
)

import qpstack  # noqa: E402
import qpstack.mujoco as qm  # noqa: E402

from conftest import SPECS  # noqa: E402

CIRCLE = SPECS / "ur5e_circle.ron"
BOX = SPECS / "ur5e_box.ron"


def columns(path, names):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {n: np.array([float(r[n]) for r in rows]) for n in names}


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    """ur5e_circle in MuJoCo with the default servo (20 Hz PD on the integrated command)."""
    out = tmp_path_factory.mktemp("circle")
    return out, qm.run(CIRCLE, out, settle=5.0)


def test_the_circle_in_physics_tracks_as_the_kinematic_run_does(circle):
    out, summary = circle
    tool = summary["physics"]["tracking"]["tasks"]["arm/tool"]
    # After the first turn (5 s): kinematic 4.1e-5 m, physics 4.0e-5 m (measured).
    assert tool["kinematic"]["max"] < 1e-4, tool
    assert tool["physics"]["max"] < 2e-4, tool
    assert summary["physics"]["failed_ticks"] == 0 and summary["failed_ticks"] == 0
    assert summary["physics"]["contacts"] == {"steps": 0, "pairs": []}
    assert summary["physics"]["warnings"] == {}
    for f in ("timeseries.csv", "summary.json", "tracking.csv", "replay.html"):
        assert (out / f).exists(), f
    # summary.json on disk is the returned one, physics section included.
    assert json.loads((out / "summary.json").read_text()) == summary
    assert summary["ticks"] == 7500 and summary["physics"]["settings"]["steps_per_tick"] == 4


def integration_gap(folder, joints):
    """The largest |q[k+1] − (q[k] + q̇[k] Δt)| of a run's record (Δt = 1/500 s)."""
    s = columns(folder / "timeseries.csv", [f"q/{j}" for j in joints] + [f"qd/{j}" for j in joints])
    q = np.stack([s[f"q/{j}"] for j in joints], axis=1)
    qd = np.stack([s[f"qd/{j}"] for j in joints], axis=1)
    return np.abs(q[1:] - (q[:-1] + qd[:-1] / 500.0)).max()


def test_the_record_holds_the_physics_states_not_the_integrated_command(circle, tmp_path):
    out, _ = circle
    joints = qpstack.Controller.from_spec(CIRCLE).joint_names
    # The kinematic integrator's record is its own integration, to rounding...
    qpstack.run(CIRCLE, out=tmp_path / "kinematic")
    assert integration_gap(tmp_path / "kinematic", joints) < 1e-12
    # ...the physics' is not: the servo lags and overshoots the command.
    assert 1e-6 < integration_gap(out, joints) < 1e-2


def test_a_slow_servo_tracks_worse_in_a_way_the_error_shows(tmp_path):
    short = ["scenario.duration=6"]
    fast = qm.run(CIRCLE, tmp_path / "fast", overrides=short, settle=5.0)
    slow = qm.run(
        CIRCLE, tmp_path / "slow", overrides=short, settle=5.0,
        physics=qm.Physics(servo=qm.Servo(bandwidth=2.0)),
    )
    e = lambda s: s["physics"]["tracking"]["tasks"]["arm/tool"]["physics"]["max"]
    # 20 Hz: 4e-5 m; 2 Hz: 2.5e-3 m (measured): the loop closes on the physics.
    assert e(slow) > 20 * e(fast), (e(slow), e(fast))
    # A velocity servo alone sags under gravity; without gravity it does not.
    sag = qm.run(CIRCLE, tmp_path / "sag", overrides=short, settle=5.0,
                 physics=qm.Physics(servo=qm.Servo(kind="velocity")))
    weightless = qm.run(CIRCLE, tmp_path / "weightless", overrides=short, settle=5.0,
                        physics=qm.Physics(gravity=False, servo=qm.Servo(kind="velocity")))
    assert e(sag) > 10 * e(weightless), (e(sag), e(weightless))
    # The drives' gravity compensation takes the sag away as well.
    compensated = qm.run(CIRCLE, tmp_path / "compensated", overrides=short, settle=5.0,
                         physics=qm.Physics(gravity_compensation=True, servo=qm.Servo(kind="velocity")))
    assert e(sag) > 10 * e(compensated), (e(sag), e(compensated))


def test_the_tool_never_touches_the_shelf_while_the_collision_task_is_on(tmp_path):
    summary = qm.run(BOX, tmp_path / "box")
    assert summary["physics"]["contacts"] == {"steps": 0, "pairs": []}
    assert summary["failed_ticks"] == 0
    # The check can fail: a soft collision task lets the arm into the shelf, and the
    # physics reports which geoms touched, when and how deep.
    soft = qm.run(BOX, tmp_path / "soft", overrides=["stages.arm.tasks.box.weight=1"])
    pairs = soft["physics"]["contacts"]["pairs"]
    assert soft["physics"]["contacts"]["steps"] > 0 and pairs
    assert all(p["geoms"][1].startswith("world/") and p["deepest"] < 0 for p in pairs), pairs


def test_the_command_line_exit_code_says_whether_the_physics_touched(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "qpstack.mujoco", str(BOX), *a],
                                    capture_output=True, text=True)
    ok = run("--out", str(tmp_path / "ok"))
    assert ok.returncode == 0, ok.stderr
    assert "no contact between the robot and the world" in ok.stdout
    touched = run("--out", str(tmp_path / "touched"), "--set", "stages.arm.tasks.box.weight=1")
    assert touched.returncode == 3, touched.stderr
    assert "CONTACT" in touched.stdout
    bad = run("--out", str(tmp_path / "bad"), "--rate", "1234")
    assert bad.returncode == 1 and "whole multiple" in bad.stderr


def test_what_it_cannot_simulate_is_refused_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match="fixed-base robots"):
        qm.run(SPECS / "pr2_two_grippers.ron", tmp_path / "pr2")
    with pytest.raises(ValueError, match="whole multiple"):
        qm.run(CIRCLE, tmp_path / "rate", physics=qm.Physics(rate=1234.0))
    with pytest.raises(ValueError, match="bandwidth"):
        qm.run(CIRCLE, tmp_path / "bw", physics=qm.Physics(servo=qm.Servo(bandwidth=-1.0)))
    with pytest.raises(ValueError, match="position"):
        qm.Physics(servo=qm.Servo(kind="torque")).check()
    with pytest.raises(ValueError, match="settle"):
        qm.run(CIRCLE, tmp_path / "settle", settle=float("nan"))


def test_gains_given_outright_are_the_actuators_gains():
    kp, kd = [4000.0, 5000.0, 3000.0, 200.0, 150.0, 20.0], [80.0, 90.0, 60.0, 4.0, 3.0, 0.5]
    sim = qm.model(CIRCLE, qm.Physics(servo=qm.Servo(kp=kp, kd=kd)))
    m = sim.model
    assert [m.actuator_gainprm[a][0] for a in sim.position_actuators] == kp
    assert [-m.actuator_biasprm[a][1] for a in sim.position_actuators] == kp
    assert [m.actuator_gainprm[a][0] for a in sim.velocity_actuators] == kd
    # From the bandwidth: kp = ω² M_jj, kd = 2ζω M_jj on each joint's own inertia.
    derived = qm.model(CIRCLE)
    d = derived.model
    ratio = [d.actuator_gainprm[p][0] / d.actuator_gainprm[v][0]
             for p, v in zip(derived.position_actuators, derived.velocity_actuators)]
    assert ratio == pytest.approx([2 * np.pi * 20.0 / 2] * 6)
    with pytest.raises(ValueError, match="6 joints"):
        qm.model(CIRCLE, qm.Physics(servo=qm.Servo(kd=[1.0, 2.0])))
    with pytest.raises(ValueError, match="no position gain"):
        qm.Physics(servo=qm.Servo(kind="velocity", kp=kp)).check()


def test_the_model_carries_the_urdf_masses_and_the_spec_geometry():
    sim = qm.model(BOX)
    m = sim.model
    masses = {m.body(i).name: m.body_mass[i] for i in range(m.nbody)}
    assert masses["upper_arm_link"] == pytest.approx(8.058) and masses["wrist_3_link"] == pytest.approx(0.365)
    # The collision geoms add no mass: the robot weighs what the URDF says.
    assert sum(masses.values()) == pytest.approx(3.761 + 8.058 + 2.846 + 1.37 + 1.3 + 0.365)
    assert len(sim.world_geoms) == 1 and len(sim.robot_geoms) == 6
    shelf = sim.world_geoms[0]
    assert list(m.geom_size[shelf]) == pytest.approx([0.15, 0.15, 0.05])
    assert list(m.geom_pos[shelf]) == pytest.approx([-0.49, -0.13, 0.25])
    # Effort limits from the URDF: 150 N·m at the shoulder, 28 at the wrists.
    assert list(m.jnt_actfrcrange[m.joint("shoulder_pan_joint").id]) == [-150, 150]
    assert list(m.jnt_actfrcrange[m.joint("wrist_3_joint").id]) == [-28, 28]


def test_a_urdf_s_own_collision_elements_take_no_part_in_contact(tmp_path):
    # The UR5e with a big collision sphere on its wrist in the URDF: the spec's
    # capsules are the contact model, the URDF's element is not.
    urdf = (SPECS.parent / "robots" / "ur5e" / "ur5e.urdf").read_text().replace(
        '<link name="wrist_3_link">',
        '<link name="wrist_3_link"><collision><geometry><sphere radius="0.5"/></geometry></collision>',
    )
    (tmp_path / "arm.urdf").write_text(urdf)
    spec = BOX.read_text().replace('model: "ur5e",', f'urdf: "{tmp_path / "arm.urdf"}",')
    spec = spec.replace("shipped: true,", "shipped: false, bodies: [(link: \"wrist_3_link\", sphere: (radius: 0.05))],")
    (tmp_path / "box.ron").write_text(spec)
    sim = qm.model(tmp_path / "box.ron")
    m = sim.model
    # Made non-colliding, MuJoCo discards it as a visual geom: only the spec's remain.
    assert len(sim.robot_geoms) == 1 and len(sim.world_geoms) == 1 and m.ngeom == 2
    assert m.geom_size[sim.robot_geoms[0]][0] == pytest.approx(0.05)
    # Without that step the URDF's sphere would be a colliding geom of its own.
    import mujoco as mj
    raw = mj.MjModel.from_xml_string(urdf)
    assert raw.ngeom == 1 and raw.geom_size[0][0] == pytest.approx(0.5) and raw.geom_contype[0] == 1


def test_a_pick_and_place_program_runs_in_physics_with_its_part_a_marker(tmp_path):
    # The part and the place are markers (no collision task keeps the arm out of
    # them: the tool goes to 3 cm of the part); the box is kept out of and simulated.
    sim = qm.model(SPECS / "ur5e_pick_place.ron")
    assert sim.markers == ["part", "place"] and len(sim.world_geoms) == 1
    summary = qm.run(SPECS / "ur5e_pick_place.ron", tmp_path / "pp")
    assert summary["program"]["finished"] and summary["program"]["final_phase"] == "retreat"
    assert summary["failed_ticks"] == 0 and summary["physics"]["contacts"]["steps"] == 0
    assert summary["physics"]["markers"] == ["part", "place"]
    # The tool follows the phases' moving targets in physics within 1 cm (3.6 mm measured).
    assert summary["physics"]["tracking"]["tasks"]["arm/tool"]["physics"]["max"] < 1e-2


def test_a_python_task_runs_in_the_physics_loop(tmp_path):
    from pytasks import FrameDistance

    # ur5e_circle with a Python task holding the tool 0.6 m from the shoulder.
    spec = qpstack.spec_dict(CIRCLE, ["scenario.duration=2"])
    spec["stages"][0]["tasks"].append({
        "name": "reach", "kind": {"Custom": {"name": "frame_distance", "params": {"a": "tool0", "b": "shoulder_link"}}},
        "desired": [0.6], "gain": 2.0, "weight": 1.0,
    })
    with pytest.raises(qpstack.SpecError, match="frame_distance"):
        qm.run(spec, tmp_path / "none")
    summary = qm.run(spec, tmp_path / "py", tasks={"frame_distance": FrameDistance})
    assert summary["failed_ticks"] == 0 and summary["physics"]["failed_ticks"] == 0
    # The Python task is in the physics run's record, evaluated on the measured states.
    reach = columns(tmp_path / "py" / "timeseries.csv", ["arm/reach/value"])["arm/reach/value"]
    assert len(reach) == 1000 and np.all(np.isfinite(reach)) and abs(reach[-1] - 0.6) < abs(reach[0] - 0.6)
