"""The comparison helpers fail on NaN and infinity, wherever they stand."""

import math

import pytest

from checks import assert_close, max_abs_diff, nan_max, worst


def test_nan_is_the_worst_wherever_it_stands():
    for at in range(3):
        values = [1.0, 2.0, 3.0]
        values[at] = math.nan
        assert math.isnan(worst(values)), at
    # What this replaces: Python's max drops a NaN that is not first.
    assert max(0.0, math.nan) == 0.0
    assert math.isnan(nan_max(0.0, math.nan)) and math.isnan(nan_max(math.nan, 0.0))
    assert worst([1.0, 3.0, 2.0]) == 3.0 and worst([]) == 0.0
    assert worst([1.0, math.inf]) == math.inf


def test_close_fails_on_nan_infinity_and_shape():
    assert_close([1.0, 2.0], [1.0, 2.0 + 1e-12], 1e-9)
    for a, b in [([math.nan], [math.nan]), ([math.nan], [0.0]), ([math.inf], [math.inf]), ([1.0], [1.0, 2.0]), ([1.0], [1.1])]:
        with pytest.raises(AssertionError):
            assert_close(a, b, 1e-3)
    assert math.isnan(max_abs_diff([1.0, math.nan], [1.0, 0.0]))
    assert max_abs_diff([1.0], [1.0, 2.0]) == math.inf
