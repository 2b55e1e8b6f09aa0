"""Comparisons a NaN cannot pass (the Python side of `qpstack_core::numeric`).

Python's `max(0.0, nan)` is 0.0, so a worst error folded with `max` reads 0
for a NaN answer; these propagate it instead."""

import math

import numpy as np


def nan_max(a, b):
    """The larger of `a` and `b`, NaN if either is."""
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return max(a, b)


def worst(errors):
    """The largest of non-negative error measures, 0 for none, NaN if any is NaN."""
    w = 0.0
    for e in errors:
        w = nan_max(w, e)
    return w


def max_abs_diff(a, b):
    """The largest |a_i - b_i|: NaN if an entry of either is NaN, inf if the shapes differ."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return math.inf
    return worst(np.abs(a - b).ravel())


def assert_close(a, b, tol, what=""):
    """Fails unless every |a_i - b_i| <= tol and both are finite."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} and {b.shape}"
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b)), f"{what}: not finite: {a} {b}"
    d = max_abs_diff(a, b)
    assert d <= tol, f"{what}: differ by {d:e} (tolerance {tol:e})"
