"""How the tests compare the compiled (C) path with the pure (numpy / CasADi) path: the same
decisions, numbers within a stated tolerance (docs/native-code.md, "Flags and correctness").

Tolerances
----------
* Lengths (``LENGTH_TOL``): a clearance, distance or coordinate of order 1 (metres for the spatial
  arms, coordinates up to ~2) is a few dozen IEEE operations on each path, each exact to a relative
  ``2**-53`` (1.1e-16), summed in each path's own order: the paths differ by a few ulps (seen: at
  most 2.3e-16).  ``1e-12 (1 + |x|)`` is about 10^4 times that, yet a thousand times below the
  smallest margin the planner adds against rounding (1e-9).
* Decisions (``assert_same_decisions``): a value on the two sides of a threshold on the two paths
  is allowed only within that tolerance of the threshold, and only rarely.
"""

from __future__ import annotations

import numpy as np

#: relative and absolute tolerance for lengths of order 1 (module docstring)
LENGTH_TOL = 1e-12


def assert_close(fast, pure, tol: float = LENGTH_TOL, scale: float = 1.0) -> None:
    """``|fast - pure| <= tol (scale + |pure|)`` entrywise, the same shape and dtype, NaN where NaN,
    the same infinities."""
    fast, pure = np.asarray(fast), np.asarray(pure)
    assert fast.shape == pure.shape and fast.dtype == pure.dtype
    np.testing.assert_allclose(fast, pure, rtol=tol, atol=tol * scale)


def assert_same_decisions(fast, pure, threshold: float = 0.0, tol: float = LENGTH_TOL, scale: float = 1.0, rare: float = 1e-3) -> int:
    """``fast > threshold`` and ``pure > threshold`` differ only where ``pure`` is within
    ``tol (scale + |threshold|)`` of the threshold, and at most at a fraction ``rare`` of the
    entries; returns the number of such entries."""
    fast, pure = np.asarray(fast), np.asarray(pure)
    differ = (fast > threshold) != (pure > threshold)
    assert np.all(np.abs(pure[differ] - threshold) <= tol * (scale + abs(threshold))), pure[differ]
    assert differ.sum() <= rare * max(differ.size, 1)
    return int(differ.sum())


def assert_same_answer(a, b, rel: float = 1e-9, path: str = "") -> None:
    """Two JSON answers (dicts, lists, strings, numbers) alike: the same keys, lengths, strings and
    booleans (statuses, reasons, kinds), numbers within ``rel`` relative (``rel`` absolute below 1):
    answers derived from traced manifolds, whose samples agree between the paths within 1e-9 rad
    (tests/solver/native/test_compiled.py)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a) == sorted(b), path
        for k in a:
            assert_same_answer(a[k], b[k], rel, f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_answer(x, y, rel, f"{path}[{i}]")
    elif isinstance(a, bool) or not isinstance(a, int | float):
        assert a == b, path
    else:
        assert isinstance(b, int | float) and not isinstance(b, bool), path
        assert abs(a - b) <= rel * max(1.0, abs(a), abs(b)), (path, a, b)
