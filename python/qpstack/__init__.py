"""qpstack from Python: the same specs, controller and solvers as the Rust crates.

    import numpy as np, qpstack
    c = qpstack.Controller.from_spec("specs/ur5e_circle.ron")
    q = c.initial_positions()
    for k in range(1000):
        tick = c.step(q, k * 0.002)
        q = q + tick["joint_velocities"] * 0.002

A spec file or a dict (``Controller.from_dict``), tasks written in Python
(``tasks={"name": factory}`` for a spec's ``Custom(name: "name", ...)``).
Everything here is the compiled extension ``qpstack._qpstack``; see the type
stubs (``__init__.pyi``) for the signatures.
"""

from ._qpstack import (
    Controller,
    ControllerError,
    QpstackError,
    SolveError,
    SpecError,
    TaskContext,
    Viewer,
    backends,
    kinematics,
    robot_description,
    run,
    solve_qp,
    spec_dict,
    to_ron,
)

__all__ = [
    "Controller",
    "ControllerError",
    "QpstackError",
    "SolveError",
    "SpecError",
    "TaskContext",
    "Viewer",
    "backends",
    "kinematics",
    "robot_description",
    "run",
    "solve_qp",
    "spec_dict",
    "to_ron",
]
