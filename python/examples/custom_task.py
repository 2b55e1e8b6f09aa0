"""examples/custom_task.rs's task written in Python, registered by name and
used by examples/custom_task.ron as `Custom(name: "frame_distance", ...)`;
with the Rust example program it also measures the slowdown per tick.

    python python/examples/custom_task.py [target/release/examples/custom_task]

Both runs time each tick inside the Rust loop (`tick_time_us` of
summary.json: the whole controller tick, the task's calls included), one run
of the spec's 600 ticks each, the median printed.
"""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import qpstack

SPEC = Path(__file__).resolve().parents[2] / "examples/custom_task.ron"


class FrameDistance:
    """γ = ‖p_a − p_b‖, ∂γ/∂x = dᵀ(J_a − J_b)/‖d‖ (d = p_a − p_b)."""

    dim = 1

    def __init__(self, params):  # the spec's params: {"a": "left", "b": "right"}
        self.a, self.b = params["a"], params["b"]
        self.frames = [self.a, self.b]  # ctx.pose / ctx.jacobian of these

    def offset(self, ctx):
        return ctx.pose(self.a)[:3, 3] - ctx.pose(self.b)[:3, 3]

    def value(self, ctx):
        return np.array([np.linalg.norm(self.offset(ctx))])

    def gradient(self, ctx):
        d = self.offset(ctx)
        rows = ctx.jacobian(self.a)[:3] - ctx.jacobian(self.b)[:3]
        return ((d / np.linalg.norm(d)) @ rows)[None, :]


summary = qpstack.run(SPEC, tasks={"frame_distance": FrameDistance})
squeeze = summary["constraints"]["squeeze"]
python_us = summary["tick_time_us"]["p50"]
print(f"Python task: squeeze {squeeze['final_value']:.4f} m (desired {squeeze['desired']}) "
      f"over {summary['ticks']} ticks, tick median {python_us:.1f} µs")
if len(sys.argv) > 1:
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([sys.argv[1]], cwd=d, check=True, capture_output=True)
        rust = json.loads((Path(d) / "out/custom_task/summary.json").read_text())
    rust_us = rust["tick_time_us"]["p50"]
    print(f"Rust task:   squeeze {rust['constraints']['squeeze']['final_value']:.4f} m, "
          f"tick median {rust_us:.1f} µs")
    print(f"the Python task costs {python_us - rust_us:.1f} µs per tick ({python_us / rust_us:.2f}×)")
