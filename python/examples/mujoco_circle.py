"""The UR5e's circle on the kinematic integrator and in MuJoCo, with the default servo
(20 Hz) and a slow one (3 Hz): the tool's tracking error over time, as a figure.

    pip install "./python[mujoco]" matplotlib
    python python/examples/mujoco_circle.py            # writes docs/mujoco_circle.png

Each physics run's outputs go to out/mujoco_circle/<servo>/ (as `qpstack run`'s, plus
tracking.csv, whose `kinematic` columns are the ideal run's).
"""

import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import qpstack.mujoco as qm  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "specs" / "ur5e_circle.ron"
OUT = ROOT / "out" / "mujoco_circle"
FIGURE = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "mujoco_circle.png"


def errors(folder):
    with open(folder / "tracking.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = [float(r["t"]) for r in rows]
    return t, [float(r["arm/tool/physics"]) for r in rows], [float(r["arm/tool/kinematic"]) for r in rows]


fig, ax = plt.subplots(figsize=(8, 4))
kinematic = None
for label, bandwidth in (("20 Hz", 20.0), ("3 Hz", 3.0)):
    folder = OUT / f"servo_{bandwidth:g}hz"
    summary = qm.run(SPEC, folder, settle=5.0, physics=qm.Physics(servo=qm.Servo(bandwidth=bandwidth)))
    e = summary["physics"]["tracking"]["tasks"]["arm/tool"]
    print(f"servo {label}: max error after 5 s {e['physics']['max']:.2e} m (kinematic {e['kinematic']['max']:.2e} m)")
    t, physics, kinematic = errors(folder)
    ax.semilogy(t, physics, label=f"MuJoCo, position servo {label}")
ax.semilogy(t, kinematic, "k--", label="kinematic integrator")
ax.set_xlabel("t [s]")
ax.set_ylabel("tool position error [m]")
ax.set_title("ur5e_circle: the tool's tracking error, kinematic vs physics")
ax.grid(True, which="both", alpha=0.3)
ax.legend()
fig.tight_layout()
FIGURE.parent.mkdir(parents=True, exist_ok=True)
fig.savefig(FIGURE, dpi=110)
print(f"wrote {FIGURE}")
