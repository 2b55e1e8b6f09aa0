"""qpstack driving a robot in MuJoCo: the loop closed on a physics engine.

    import qpstack.mujoco as qm
    summary = qm.run("specs/ur5e_circle.ron", out="out/mujoco_circle", settle=5.0)
    print(summary["physics"]["tracking"])

or, from a shell, ``python -m qpstack.mujoco specs/ur5e_circle.ron --out out/mujoco_circle``.

The spec's robot is loaded into MuJoCo from its URDF (``qpstack.robot_description``:
masses and inertias from the URDF, the spec's collision bodies as geoms: the robot's,
and the world bodies a collision task keeps it out of; the other world bodies are
markers, not simulated). Each joint
gets a servo that tracks qpstack's velocity command the way a real arm's joint servo
does (:class:`Servo`). MuJoCo steps at its own rate (:class:`Physics`, 2 kHz by default);
qpstack ticks at the spec's rate on MuJoCo's *measured* joint positions and its command
is held between ticks.

The run is recorded by the same recorder as ``qpstack run``: the measured states are
written as a CSV and the spec is run again on them (``qpstack.run(states=...)``, as
``qpstack run --states``), which writes ``timeseries.csv``, ``summary.json``, the figures
and ``replay.html``. The controller is deterministic, so the replay gives the commands
the physics received; :func:`run` checks that it does, tick by tick. ``summary.json``
gets a ``physics`` section: the engine and its settings, the contacts the physics saw
(robot against world; never hidden) and MuJoCo's warnings, the wall time per control tick (controller and
physics apart) and each tracking task's error against the ideal kinematic run
(``tracking.csv`` holds both per tick).

This module needs the optional ``mujoco`` package: ``pip install ./python[mujoco]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

try:
    import mujoco
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "qpstack.mujoco needs MuJoCo: pip install ./python[mujoco] (or pip install mujoco)"
    ) from e

from . import Controller, ControllerError, QpstackError, SolveError, robot_description, spec_dict
from . import run as run_spec

SpecLike = Union[str, os.PathLike, Dict[str, Any]]


@dataclass
class Servo:
    """The joint servo that turns qpstack's velocity command ``v`` into torque.

    ``kind="position"`` (the default): a PD servo on the integrated command, with the
    command as its velocity reference, ``τ = kp (q_ref − q) + kd (v − q̇)``,
    ``q_ref = q(0) + ∫ v dt``. ``kind="velocity"``: ``τ = kd (v − q̇)`` alone.

    The gains are set per joint from a bandwidth ``ω = 2π·bandwidth`` (Hz) and a damping
    ratio ``ζ`` on the joint's own inertia ``M_jj`` (MuJoCo's joint-space inertia at the
    start, armature included): ``kp = ω² M_jj``, ``kd = 2ζω M_jj`` for the position servo
    (a critically damped second-order loop at ``ζ = 1``), ``kd = ω M_jj`` for the velocity
    servo (a first-order lag of time constant ``1/ω``). ``kp`` and ``kd``, one per joint in
    ``q`` order (N·m/rad, N·m·s/rad), give the gains outright instead (``kp`` only for the
    position servo). The torque is limited to the URDF's ``effort`` of each joint (MuJoCo's
    joint ``actfrcrange``).
    """

    kind: str = "position"
    bandwidth: float = 20.0
    damping_ratio: float = 1.0
    kp: Optional[Sequence[float]] = None
    kd: Optional[Sequence[float]] = None

    def check(self) -> None:
        if self.kind not in ("position", "velocity"):
            raise ValueError(f'servo kind {self.kind!r}: write "position" or "velocity"')
        for name in ("bandwidth", "damping_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"servo {name} {v!r}: a positive number")
        if self.kp is not None and self.kind == "velocity":
            raise ValueError("servo kp: a velocity servo has no position gain")
        for name in ("kp", "kd"):
            gains = getattr(self, name)
            if gains is not None and not all(math.isfinite(g) and g >= 0 for g in gains):
                raise ValueError(f"servo {name} {list(gains)!r}: one number ≥ 0 per joint")

    def gains(self, inertia: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``(kp, kd)`` per joint for the joints' inertias ``M_jj`` (``kp`` zero for the
        velocity servo)."""
        omega = 2 * math.pi * self.bandwidth
        if self.kind == "position":
            kp, kd = omega**2 * inertia, 2 * self.damping_ratio * omega * inertia
        else:
            kp, kd = np.zeros_like(inertia), omega * inertia
        for name, given in (("kp", self.kp), ("kd", self.kd)):
            if given is not None:
                if len(given) != len(inertia):
                    raise ValueError(f"servo {name}: {len(given)} gains for {len(inertia)} joints")
                if name == "kp":
                    kp = np.asarray(given, dtype=float)
                else:
                    kd = np.asarray(given, dtype=float)
        return kp, kd


@dataclass
class Physics:
    """The simulated robot: MuJoCo's step rate (Hz; a whole number of steps per control
    tick), gravity on or off, the drives' gravity compensation (MuJoCo's ``gravcomp``
    through the actuators, within their torque limits, as a robot controller's own
    feed-forward), viscous joint damping (N·m·s/rad, every joint), the joints' armature
    (reflected rotor inertia, kg·m², every joint) and the servo."""

    rate: float = 2000.0
    gravity: bool = True
    gravity_compensation: bool = False
    damping: float = 0.0
    armature: float = 0.0
    servo: Servo = field(default_factory=Servo)

    def check(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"physics rate {self.rate!r}: a positive number of steps per second")
        for name in ("damping", "armature"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"physics {name} {v!r}: a number ≥ 0")
        self.servo.check()


@dataclass
class Model:
    """A spec's robot in MuJoCo: the compiled model, the controller's joints' addresses
    (``qpos`` and ``qvel``) in ``q`` order, the two actuators of each joint (position,
    velocity; ``None`` where the servo has none), the geoms of the robot and of the world
    bodies a collision task keeps it out of, and the names of the other world bodies
    (markers such as a part to pick or a place: not simulated, the robot may reach them)."""

    model: Any
    joints: List[str]
    qpos: np.ndarray
    qvel: np.ndarray
    position_actuators: Optional[np.ndarray]
    velocity_actuators: np.ndarray
    robot_geoms: List[int]
    world_geoms: List[int]
    markers: List[str]


def _controller(spec: SpecLike, as_dict: Dict[str, Any], overrides, tasks) -> Controller:
    if isinstance(spec, dict):
        return Controller.from_dict(as_dict, tasks)
    return Controller.from_spec(spec, overrides, tasks)


def _refuse_unsupported(description: Dict[str, Any], spec: Dict[str, Any]) -> None:
    if description["mobile_base"]:
        raise ValueError(
            "qpstack.mujoco drives fixed-base robots: this spec's robot stands on qpstack's "
            "planar base (base_x, base_y, base_yaw), which its URDF does not describe"
        )
    if description["locked"]:
        raise ValueError(
            f"qpstack.mujoco does not simulate locked joints ({', '.join(description['locked'])}): "
            "remove `locked` from the spec's robot"
        )
    moving = [b["name"] for b in description["world_bodies"] if b["moving"] and b["kept_out"]]
    if moving:
        raise ValueError(
            f"qpstack.mujoco simulates fixed world bodies only; {', '.join(moving)} has a `motion`"
        )
    if spec.get("scenario", {}).get("wrench"):
        raise ValueError(
            "qpstack.mujoco does not apply a scenario's wrench: remove `wrench` from the scenario"
        )


def _efforts(urdf: str) -> Dict[str, float]:
    """Each joint's effort limit in the URDF (N·m or N; absent: none)."""
    efforts = {}
    for joint in ET.fromstring(urdf).iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            effort = float(limit.get("effort"))
            if effort > 0:
                efforts[joint.get("name")] = effort
    return efforts


def _add_geom(body: Any, pose: np.ndarray, shape: Dict[str, Any], *, robot: bool) -> Any:
    """One collision body as a massless geom of ``body``, ``pose`` in the body's frame."""
    rotation, translation = pose[:3, :3], pose[:3, 3]
    geom = body.add_geom()
    # Robot geoms collide with world geoms only: contype 1 meets conaffinity 1.
    geom.contype, geom.conaffinity = (1, 0) if robot else (0, 1)
    geom.density = 0.0
    if "sphere" in shape:
        s = shape["sphere"]
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.pos = rotation @ np.asarray(s["centre"]) + translation
        geom.size = [s["radius"], 0, 0]
    elif "capsule" in shape:
        s = shape["capsule"]
        a = rotation @ np.asarray(s["a"]) + translation
        b = rotation @ np.asarray(s["b"]) + translation
        if np.allclose(a, b):
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.pos = a
            geom.size = [s["radius"], 0, 0]
        else:
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            geom.fromto = np.concatenate([a, b])
            geom.size = [s["radius"], 0, 0]
    else:
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.pos = translation
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation).ravel())
        geom.quat = quat
        geom.size = shape["box"]["half_extents"]
    return geom


def model(
    spec: SpecLike,
    physics: Optional[Physics] = None,
    overrides: Optional[Sequence[str]] = None,
    q0: Optional[Sequence[float]] = None,
    tasks: Optional[Dict[str, Any]] = None,
) -> Model:
    """The spec's robot and world in MuJoCo, with the servo of ``physics`` on each joint,
    its gains set at ``q0`` (default: the spec's initial positions)."""
    physics = physics or Physics()
    physics.check()
    description = robot_description(spec, overrides)
    as_dict = spec if isinstance(spec, dict) else spec_dict(spec, overrides)
    _refuse_unsupported(description, as_dict)
    urdf = description["urdf"]
    # Keep every URDF link a body (tool frames too) and read no meshes.
    compiler = '<mujoco><compiler fusestatic="false" discardvisual="true" balanceinertia="false"/></mujoco>'
    root = ET.fromstring(urdf)
    root.insert(0, ET.fromstring(compiler))
    mj = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    # The URDF's own collision elements take no part in contact (non-colliding,
    # MuJoCo discards them as visual geoms): the spec's collision bodies, added
    # below, are the model qpstack keeps its distances on.
    for g in mj.geoms:
        g.contype, g.conaffinity = 0, 0
    mj.option.timestep = 1.0 / physics.rate
    mj.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if not physics.gravity:
        mj.option.gravity = [0.0, 0.0, 0.0]
    joints = list(description["joints"])
    efforts = _efforts(urdf)
    for name in joints:
        j = mj.joint(name)
        if j is None:
            raise ValueError(f"joint {name} of the controller is not in MuJoCo's model")
        # MuJoCo 4's damping is a polynomial in q̇: its linear coefficient.
        j.damping = [physics.damping, 0.0, 0.0]
        j.armature = physics.armature
        if name in efforts:
            j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
            j.actfrcrange = [-efforts[name], efforts[name]]
        # Gravity compensated by the joint's drive, not by a force from nowhere.
        j.actgravcomp = physics.gravity_compensation
    if physics.gravity_compensation:
        for body in mj.bodies:
            if body.name != "world":
                body.gravcomp = 1.0
    robot_geoms, world_geoms, markers = [], [], []
    for b in description["robot_bodies"]:
        body = mj.body(b["link"])
        g = _add_geom(body, np.asarray(b["pose"]), b["shape"], robot=True)
        g.name = f"robot/{b['link']}/{len(robot_geoms)}"
        robot_geoms.append(g.name)
    for i, b in enumerate(description["world_bodies"]):
        if not b["kept_out"]:
            markers.append(b["name"] or f"world body {i + 1}")
            continue
        g = _add_geom(mj.worldbody, np.asarray(b["pose"]), b["shape"], robot=False)
        g.name = f"world/{b['name'] or i}"
        world_geoms.append(g.name)
    # Placeholder actuators, gains set below once the inertia is known.
    for name in joints:
        if physics.servo.kind == "position":
            a = mj.add_actuator()
            a.name, a.target = f"position/{name}", name
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a = mj.add_actuator()
        a.name, a.target = f"velocity/{name}", name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
    m = mj.compile()
    qpos = np.array([m.joint(n).qposadr[0] for n in joints])
    qvel = np.array([m.joint(n).dofadr[0] for n in joints])
    # The joint-space inertia at the start, for the gains.
    d = mujoco.MjData(m)
    if q0 is None:
        q0 = _controller(spec, as_dict, overrides, tasks).initial_positions()
    d.qpos[qpos] = q0
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    kps, kds = physics.servo.gains(full[qvel, qvel])
    pos_ids = []
    vel_ids = []
    for name, kp, kd in zip(joints, kps, kds):
        if physics.servo.kind == "position":
            a = m.actuator(f"position/{name}")
            # force = kp·ctrl − kp·q: a position servo on ctrl = q_ref.
            a.gainprm[0], a.biasprm[:3] = kp, [0.0, -kp, 0.0]
            a.gaintype, a.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_AFFINE
            pos_ids.append(a.id)
        a = m.actuator(f"velocity/{name}")
        # force = kd·ctrl − kd·q̇: a velocity servo on ctrl = v (q̇ taken implicitly).
        a.gainprm[0], a.biasprm[:3] = kd, [0.0, 0.0, -kd]
        a.gaintype, a.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_AFFINE
        vel_ids.append(a.id)
    return Model(
        model=m,
        joints=joints,
        qpos=qpos,
        qvel=qvel,
        position_actuators=np.array(pos_ids) if pos_ids else None,
        velocity_actuators=np.array(vel_ids),
        robot_geoms=[m.geom(n).id for n in robot_geoms],
        world_geoms=[m.geom(n).id for n in world_geoms],
        markers=markers,
    )


def _tracking_columns(header: Sequence[str]) -> List[str]:
    """The tracking tasks' error columns of a timeseries (``<stage>/<task>/value`` of the
    tasks that record a target)."""
    out = []
    for h in header:
        if h.endswith("/target_x"):
            out.append(h[: -len("target_x")] + "value")
    return out


def _read_series(path: Path) -> Tuple[List[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return header, np.array([[float(v) if v != "" else math.nan for v in r] for r in body])


def _percentile(values: List[float], p: float) -> Optional[float]:
    return float(np.percentile(values, p)) if values else None


def run(
    spec: SpecLike,
    out: Optional[Union[str, os.PathLike]] = None,
    *,
    physics: Optional[Physics] = None,
    overrides: Optional[Sequence[str]] = None,
    solver: Optional[str] = None,
    tasks: Optional[Dict[str, Any]] = None,
    settle: float = 0.0,
) -> Dict[str, Any]:
    """Runs the spec's scenario with the robot in MuJoCo and returns the summary (the
    content of ``summary.json``, with its ``physics`` section). ``out``: the folder of the
    outputs (as ``qpstack run``'s, plus ``tracking.csv``); none: a temporary one, removed.
    ``tasks``: Python tasks, as ``Controller.from_spec``. ``settle``: the tracking errors
    are measured from this time on (s)."""
    physics = physics or Physics()
    physics.check()
    if not (math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle {settle!r}: a time ≥ 0 in seconds")
    as_dict = spec if isinstance(spec, dict) else spec_dict(spec, overrides)
    controller = _controller(spec, as_dict, overrides, tasks)
    if solver is not None:
        controller.set_backend(solver)
    q = controller.initial_positions()
    sim = model(spec, physics, overrides, q0=q, tasks=tasks)
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[sim.qpos] = q
    mujoco.mj_forward(m, d)
    rate = float(as_dict["scenario"]["rate"])
    duration = float(as_dict["scenario"]["duration"])
    dt = 1.0 / rate
    substeps = round(physics.rate / rate)
    if substeps < 1 or abs(substeps * rate - physics.rate) > 1e-9 * physics.rate:
        raise ValueError(
            f"physics rate {physics.rate} Hz is not a whole multiple of the spec's {rate} Hz"
        )
    h = m.opt.timestep
    ticks = int(round(duration * rate))
    q_ref = q.copy()
    robot_geoms, world_geoms = set(sim.robot_geoms), set(sim.world_geoms)
    times: List[float] = []
    states: List[np.ndarray] = []
    commands: List[np.ndarray] = []
    failed: List[Tuple[float, str]] = []
    controller_us: List[float] = []
    physics_us: List[float] = []
    contacts: Dict[Tuple[str, str], Dict[str, float]] = {}
    contact_steps = 0
    for k in range(ticks):
        t = k * dt
        q = d.qpos[sim.qpos].copy()
        started = time.perf_counter()
        try:
            v = controller.step(q, t)["joint_velocities"]
        except (SolveError, ControllerError) as e:
            # A failed tick stops the robot, as `qpstack run` does.
            v = controller.stop_command()
            failed.append((t, str(e)))
        stepped = time.perf_counter()
        times.append(t)
        states.append(q)
        commands.append(np.array(v))
        for _ in range(substeps):
            q_ref += v * h
            if sim.position_actuators is not None:
                d.ctrl[sim.position_actuators] = q_ref
            d.ctrl[sim.velocity_actuators] = v
            mujoco.mj_step(m, d)
            touching = False
            for i in range(d.ncon):
                pair = {int(g) for g in d.contact.geom[i]}
                if pair & robot_geoms and pair & world_geoms:
                    touching = True
                    names = tuple(sorted(m.geom(g).name for g in pair))
                    seen = contacts.setdefault(names, {"first": d.time, "deepest": 0.0})
                    seen["deepest"] = min(seen["deepest"], float(d.contact.dist[i]))
            contact_steps += touching
        physics_us.append((time.perf_counter() - stepped) * 1e6)
        controller_us.append((stepped - started) * 1e6)
    # MuJoCo's own alarms (a diverging simulation is reset by MuJoCo: never hidden).
    warnings = {
        name: int(d.warning[int(w)].number)
        for name, w in mujoco.mjtWarning.__members__.items()
        if w != mujoco.mjtWarning.mjNWARNING and d.warning[int(w)].number
    }
    temporary = out is None
    folder = Path(tempfile.mkdtemp(prefix="qpstack-mujoco-")) if temporary else Path(out)
    scratch = Path(tempfile.mkdtemp(prefix="qpstack-mujoco-states-"))
    try:
        states_csv = scratch / "states.csv"
        with open(states_csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t"] + [f"q/{j}" for j in sim.joints])
            for t, q in zip(times, states):
                w.writerow([repr(t)] + [repr(float(x)) for x in q])
        # The record: the spec run again on the measured states.
        run_spec(spec, out=str(folder), overrides=overrides, solver=solver, tasks=tasks, states=str(states_csv))
        header, series = _read_series(folder / "timeseries.csv")
        replayed = series[:, [header.index(f"qd/{j}") for j in sim.joints]]
        live = np.array(commands)
        mismatch = float(np.max(np.abs(replayed - live))) if len(live) else 0.0
        if not mismatch <= 1e-9 * (1.0 + float(np.max(np.abs(live)))):
            raise RuntimeError(
                f"the record does not reproduce the commands the physics received "
                f"(largest difference {mismatch:e})"
            )
        # The ideal run: the same spec on its kinematic integrator.
        kinematic_dir = scratch / "kinematic"
        run_spec(spec, out=str(kinematic_dir), overrides=overrides, solver=solver, tasks=tasks)
        k_header, k_series = _read_series(kinematic_dir / "timeseries.csv")
        tracking = {}
        columns = _tracking_columns(header)
        t_col = series[:, header.index("t")]
        with open(folder / "tracking.csv", "w", newline="") as f:
            w = csv.writer(f)
            # `<stage>/<task>/physics` and `/kinematic`: the error of each run.
            w.writerow(
                ["t"] + [f"{c[: -len('/value')]}/{which}" for c in columns for which in ("physics", "kinematic")]
            )
            kin = {c: k_series[:, k_header.index(c)] for c in columns}
            phys = {c: series[:, header.index(c)] for c in columns}
            for i, t in enumerate(t_col):
                w.writerow([repr(float(t))] + [repr(float(x[c][i])) for c in columns for x in (phys, kin)])
        after = t_col >= settle - 1e-12
        for c in columns:
            entry = {}
            for which, values in (("physics", phys[c]), ("kinematic", kin[c])):
                v = values[after]
                v = v[np.isfinite(v)]
                entry[which] = {
                    "max": float(np.max(v)) if len(v) else None,
                    "rms": float(np.sqrt(np.mean(v**2))) if len(v) else None,
                }
            tracking[c[: -len("/value")]] = entry
        summary_path = folder / "summary.json"
        with open(summary_path) as f:
            summary = json.load(f)
        summary["physics"] = {
            "engine": f"mujoco {mujoco.__version__}",
            "settings": {
                "rate": physics.rate,
                "gravity": physics.gravity,
                "gravity_compensation": physics.gravity_compensation,
                "damping": physics.damping,
                "armature": physics.armature,
                "servo": {k: (list(map(float, v)) if isinstance(v, (list, tuple, np.ndarray)) else v)
                          for k, v in asdict(physics.servo).items()},
                "steps_per_tick": substeps,
            },
            "markers": sim.markers,
            "warnings": warnings,
            "failed_ticks": len(failed),
            "first_failure": (f"t = {failed[0][0]:.3f} s: {failed[0][1]}" if failed else None),
            "contacts": {
                "steps": contact_steps,
                "pairs": [
                    {"geoms": list(p), "first": v["first"], "deepest": v["deepest"]}
                    for p, v in sorted(contacts.items())
                ],
            },
            "tracking": {"from": settle, "tasks": tracking},
            "wall_time_us": {
                "controller_p50": _percentile(controller_us, 50),
                "controller_p99": _percentile(controller_us, 99),
                "physics_p50": _percentile(physics_us, 50),
                "physics_p99": _percentile(physics_us, 99),
            },
        }
        written = summary_path.with_suffix(".json.tmp")
        with open(written, "w") as f:
            json.dump(summary, f, indent=2)
        os.replace(written, summary_path)
        return summary
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
        if temporary:
            shutil.rmtree(folder, ignore_errors=True)


def _main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m qpstack.mujoco",
        description="Run a spec's scenario with the robot in MuJoCo: qpstack ticks on the "
        "physics' measured joint positions; the outputs are those of `qpstack run` plus "
        "tracking.csv and summary.json's `physics` section.",
    )
    parser.add_argument("spec", help="the spec (a RON file)")
    parser.add_argument("--out", required=True, help="the output folder")
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="override a spec value")
    parser.add_argument("--solver", help="a backend instead of the spec's")
    parser.add_argument("--rate", type=float, default=2000.0, help="MuJoCo steps per second (default 2000)")
    parser.add_argument("--no-gravity", action="store_true", help="switch gravity off")
    parser.add_argument(
        "--gravity-compensation", action="store_true", help="the drives compensate gravity (within their torque limits)"
    )
    parser.add_argument("--damping", type=float, default=0.0, help="joint damping, N·m·s/rad (default 0)")
    parser.add_argument("--armature", type=float, default=0.0, help="joint armature, kg·m² (default 0)")
    parser.add_argument("--servo", choices=["position", "velocity"], default="position")
    parser.add_argument("--bandwidth", type=float, default=20.0, help="servo bandwidth, Hz (default 20)")
    parser.add_argument("--damping-ratio", type=float, default=1.0, help="servo damping ratio (default 1)")
    parser.add_argument("--settle", type=float, default=0.0, help="measure tracking errors from this time on (s)")
    args = parser.parse_args(argv)
    physics = Physics(
        rate=args.rate,
        gravity=not args.no_gravity,
        gravity_compensation=args.gravity_compensation,
        damping=args.damping,
        armature=args.armature,
        servo=Servo(kind=args.servo, bandwidth=args.bandwidth, damping_ratio=args.damping_ratio),
    )
    try:
        summary = run(args.spec, args.out, physics=physics, overrides=args.set, solver=args.solver, settle=args.settle)
    except (QpstackError, ValueError, RuntimeError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    p = summary["physics"]
    print(f"{summary['spec']} in {p['engine']}: {summary['ticks']} ticks, {p['settings']['steps_per_tick']} physics steps each")
    for task, e in p["tracking"]["tasks"].items():
        print(
            f"  {task}: error from t = {p['tracking']['from']} s max {e['physics']['max']:.3e} m "
            f"(kinematic {e['kinematic']['max']:.3e}), rms {e['physics']['rms']:.3e} (kinematic {e['kinematic']['rms']:.3e})"
        )
    w = p["wall_time_us"]
    print(f"  wall time per tick: controller p50 {w['controller_p50']:.0f} µs, physics p50 {w['physics_p50']:.0f} µs")
    contacts = p["contacts"]
    if contacts["pairs"]:
        for c in contacts["pairs"]:
            print(f"  CONTACT {c['geoms'][0]} – {c['geoms'][1]} from t = {c['first']:.3f} s, deepest {c['deepest']:.2e} m")
    else:
        print("  no contact between the robot and the world")
    for name, count in p["warnings"].items():
        print(f"  MUJOCO WARNING {name} ×{count}")
    if p["markers"]:
        print(f"  not simulated (no collision task keeps the robot out of them): {', '.join(p['markers'])}")
    print(f"  failed ticks {p['failed_ticks']}; wrote {args.out}")
    # As `qpstack run`: a program that did not finish, or failed, is a failed run too.
    program = summary.get("program") or {}
    unfinished = bool(program) and (not program.get("finished") or program.get("failure"))
    trouble = p["failed_ticks"] or contacts["pairs"] or p["warnings"] or unfinished
    trouble = trouble or not summary.get("complete", True)
    return 3 if trouble else 0


if __name__ == "__main__":
    sys.exit(_main())
