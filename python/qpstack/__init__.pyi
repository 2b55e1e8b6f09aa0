"""Type stubs of the qpstack package (the compiled qpstack._qpstack)."""

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Protocol, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ArrayLike = Union[FloatArray, Sequence[float]]
Path = Union[str, "os.PathLike[str]"]
Overrides = Union[Mapping[str, Any], Sequence[str], None]
SpecDict = Dict[str, Any]

class TaskContext:
    """What a Python task's callables receive, fresh for each call (do not keep it)."""

    @property
    def t(self) -> float:
        """The tick's time (s)."""
    @property
    def q(self) -> FloatArray:
        """The world's positions [q; χ…]: robot joints, then each virtual chain's; one per gradient column."""
    @property
    def width(self) -> int:
        """The number of velocity columns (the gradient's width)."""
    @property
    def wrench(self) -> FloatArray:
        """The tick's measured wrench [f; τ] (zero when none is given)."""
    def pose(self, frame: str) -> FloatArray:
        """World pose (4×4) of ``frame``, one of the task's ``frames``; KeyError otherwise."""
    def jacobian(self, frame: str) -> FloatArray:
        """World-aligned Jacobian (6 × width: origin linear velocity, then angular) of ``frame``."""

class PythonTask(Protocol):
    """What a factory in ``tasks=`` returns. ``frames`` (optional): frame aliases or link
    names of the spec, resolved once (a misspelt one is a SpecError). ``value`` returns
    float64 of shape (dim,), ``gradient`` (dim, ctx.width), ``time_derivative``
    (optional, default zero) (dim,)."""

    dim: int
    frames: Sequence[str]
    def value(self, ctx: TaskContext) -> FloatArray: ...
    def gradient(self, ctx: TaskContext) -> FloatArray: ...

# {name: factory}: a spec's Custom(name: NAME, params: (...)) calls factory(params as a dict).
Tasks = Optional[Mapping[str, Callable[[Dict[str, Any]], PythonTask]]]

class TaskTick(TypedDict):
    value: FloatArray
    score: Optional[float]  # None for a hard constraint
    residual: float

class Tick(TypedDict):
    joint_velocities: FloatArray
    chain_velocities: Dict[str, FloatArray]
    tasks: Dict[str, TaskTick]

class QpResult(TypedDict):
    x: FloatArray
    status: str
    objective: float
    iterations: int

class QpstackError(Exception):
    """Base class of every qpstack error."""

class SpecError(QpstackError):
    """A mistake in a spec, located in its file (line and column 1-based; 0 when unplaced)."""

    file: str
    line: int
    column: int
    help: Optional[str]

class ControllerError(QpstackError):
    """A tick or a change between ticks failed: send ``stop_command()``."""

class SolveError(QpstackError):
    """A QP solve failed."""

    status: str  # "infeasible", "unbounded" or "failed"

class Controller:
    """The controller of a spec, driven tick by tick."""

    @staticmethod
    def from_spec(path: Path, overrides: Overrides = None, tasks: Tasks = None) -> "Controller":
        """The controller of the RON spec at ``path`` with ``overrides``
        (``{"stages.arms.tasks.x.weight": 50.0}`` or ``["PATH=VALUE"]``) and Python
        ``tasks`` for its ``Custom`` tasks. Raises SpecError (``__cause__``: what a factory raised)."""
    @staticmethod
    def from_dict(spec: SpecDict, tasks: Tasks = None) -> "Controller":
        """The controller of a spec written as a dict shaped as the RON file (structs as dicts,
        ``{"Custom": {...}}`` for a variant, ``"Dense"`` for one without fields; see
        ``spec_dict``). Relative paths resolve against the current directory. Raises SpecError
        (``file`` "<dict>"; a dict path in the message, or a line of ``to_ron(spec)``)."""
    def step(self, q: ArrayLike, t: float, wrench: Optional[ArrayLike] = None) -> Tick:
        """One tick at time ``t`` with the measured positions ``q`` (float64, one per joint)
        and the measured wrench (6 floats, None: zero). Raises ValueError (shape, dtype; a
        Python task's wrong shape) and ControllerError (NaN, time not increasing, failed
        solve, a Python task that raised: its exception is the ``__cause__``)."""
    def set_target(
        self,
        task: str,
        pose: Union[FloatArray, Tuple[ArrayLike, FloatArray]],
        twist: ArrayLike,
    ) -> None:
        """Target of ``task`` ("stage/task" or the task alone): a 4×4 homogeneous pose or
        (position, 3×3 rotation), moving with ``twist`` = [v; ω]. Raises ControllerError."""
    def stop_command(self) -> FloatArray:
        """Zero velocity for every joint."""
    def initial_positions(self) -> FloatArray:
        """The spec's initial joint positions."""
    def frame_pose(self, link: str) -> FloatArray:
        """World pose (4×4) of robot link ``link`` as of the last tick."""
    def set_backend(self, name: str) -> None:
        """Solve every stage with backend ``name`` from the next tick on."""
    @property
    def joint_names(self) -> List[str]: ...
    @property
    def task_names(self) -> List[str]: ...
    @property
    def backend(self) -> str: ...

class Viewer:
    """The live page of ``controller`` on ``host:port`` (0: a free port), as ``qpstack
    live`` serves it: ``update(q)`` after each tick draws the robot and applies what was
    done in the page since (targets dropped or released, weights, gains, phases);
    ``targets()`` gives the targets dropped since its last call. A host other than
    127.0.0.1 warns (RuntimeWarning)."""

    def __init__(
        self, controller: Controller, port: int = 0, host: str = "127.0.0.1", title: str = "qpstack"
    ) -> None: ...
    @property
    def url(self) -> str: ...
    @property
    def clients(self) -> int: ...
    def update(self, q: ArrayLike) -> None:
        """Draw the robot at ``q`` with the last tick's residuals (before any ``step``: the
        robot alone); never waits for a page (at most 60 frames a second). Raises ValueError
        (shape), ControllerError (NaN)."""
    def targets(self) -> Dict[str, FloatArray]:
        """``{"stage/task": position}`` of the targets dropped since the last call."""

def run(
    spec: Union[Path, SpecDict],
    out: Optional[Path] = None,
    overrides: Overrides = None,
    solver: Optional[str] = None,
    tasks: Tasks = None,
    states: Optional[Path] = None,
) -> Dict[str, Any]:
    """Run the spec's scenario (a file, or a dict without ``overrides``) as ``qpstack run``
    does; the summary as a dict. ``states``: a CSV of measured states (``t``, ``q/<joint>``)
    fed to the controller instead of its integrated command, as ``qpstack run --states``.
    The loop runs without the GIL. Ctrl-C stops it at the end
    of a tick, writes what ran (``"complete": false``) and raises KeyboardInterrupt with the
    partial summary as ``.summary``; a Python task that raises or returns a wrong shape stops
    it the same way (ControllerError / ValueError, ``.summary``, ``__cause__``)."""

def robot_description(spec: Union[Path, SpecDict], overrides: Overrides = None) -> Dict[str, Any]:
    """The spec's robot and world for a physics engine: ``urdf`` (text), ``joints`` (``q``
    order), ``mobile_base``, ``locked``, ``robot_bodies`` (``link``, ``pose`` 4×4 in the
    link, ``shape``) and ``world_bodies`` (``name``, ``moving``, ``pose`` in the world,
    ``shape``); a shape is ``{"sphere": {"centre", "radius"}}``, ``{"capsule": {"a", "b",
    "radius"}}`` or ``{"box": {"half_extents"}}``. Raises SpecError."""

def spec_dict(path: Path, overrides: Overrides = None) -> SpecDict:
    """The spec file as the dict ``Controller.from_dict`` and ``run`` take. Raises SpecError."""

def to_ron(spec: SpecDict) -> str:
    """The dict spec as RON text, where a ``from_dict`` SpecError's line and column
    point; written to a file, it loads again with ``Controller.from_spec``."""

def kinematics(
    robot: Optional[str] = None,
    urdf: Optional[Path] = None,
    config: Optional[Mapping[str, float]] = None,
    frames: Optional[Sequence[str]] = None,
    mobile_base: bool = False,
) -> Dict[str, Any]:
    """The ``qpstack kinematics`` report as a dict."""

def solve_qp(
    P: FloatArray,
    q: ArrayLike,
    A: Optional[FloatArray] = None,
    l: Optional[ArrayLike] = None,
    u: Optional[ArrayLike] = None,
    solver: str = "dense",
) -> QpResult:
    """min ½xᵀPx + qᵀx s.t. l ≤ Ax ≤ u. Raises ValueError, SolveError."""

def backends() -> List[str]:
    """The backends built into this module."""
