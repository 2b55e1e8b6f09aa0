"""Python versions of the Rust example tasks, for the tests.

`python/examples/custom_task.py` keeps its own copy of `FrameDistance`, so
that the example reads (and runs) on its own; `test_custom_task.py` checks
this one against the Rust task."""

import numpy as np


class FrameDistance:
    """`examples/custom_task.rs`'s task in Python: γ = ‖p_a − p_b‖, the
    distance between two frames' origins, with ∂γ/∂x = dᵀ(J_a − J_b)/‖d‖
    (d = p_a − p_b, the linear rows of the world-aligned Jacobians)."""

    dim = 1

    def __init__(self, params):
        self.a, self.b = params["a"], params["b"]
        self.frames = [self.a, self.b]  # resolved once, by the spec's names

    def offset(self, ctx):
        return ctx.pose(self.a)[:3, 3] - ctx.pose(self.b)[:3, 3]

    def value(self, ctx):
        return np.array([np.linalg.norm(self.offset(ctx))])

    def gradient(self, ctx):
        d = self.offset(ctx)
        rows = ctx.jacobian(self.a)[:3] - ctx.jacobian(self.b)[:3]
        return ((d / np.linalg.norm(d)) @ rows)[None, :]
