"""The 1-D tracer's step loop as compiled C: many predictor-corrector steps in one call.

The tracer (:func:`ftplan.solver.manifolds.tracing._trace_direction`) walks a self-motion curve in blocks of
``B`` = :data:`~ftplan.solver.kinematics.model.TRACE_CHUNK` steps of :attr:`Kinematics.null_step
<ftplan.solver.kinematics.model.Kinematics.null_step>` and, after each block, checks the block for the
events that end the walk: a non-finite state (singular Jacobian), a jump ``|theta_k - theta_{k-1}|
> 3h`` (the corrector changed branch), a return to the start (``|theta_k - theta_0| <= h (1 +
1e-9)`` after at least 3 steps, continuous joints wrapped) or a limited joint outside its limits.
Those checks are a few dozen numpy calls per block, which cost more than the block's arithmetic.

:func:`drive` runs the steps here, in C, from the compiled step of the same CasADi function: each
step is the same generated code as a step of the chunk (``mapaccum`` calls the step's code once per
step), so the states have the same bits.  After every block it tests the block's states against the
same four events with *looser* thresholds (``3h (1 - 1e-6)``, ``h (1 + 1e-9)(1 + 1e-6)``, the
limits themselves, any non-finite component): a block with no such flag has none of the tracer's
events (each loose test holds wherever the tracer's holds, whatever the last-bit rounding of the
norms), so the tracer may append it unchecked.  A flagged block gets the tracer's own test
(:func:`ftplan.solver.manifolds.tracing._block_event`: the same priorities, the same elementwise
arithmetic, the norms summed in C's order) wherever each distance is further than a relative
1e-12 from its threshold, far more than the few ulps the two summation orders can differ by; a
false alarm lets the loop go on, an event ends it, and a distance within that band hands the
block back to the tracer, which tests it with numpy.  The decisions thus rely on the C and numpy
norms agreeing within that relative 1e-12, not on their bits.  The tracer's answer is therefore the
one it gives on the chunk path (compiled too: the same generated step), bit for bit
(tests/solver/native/test_compiled.py compares both, and the C test with ``_block_event`` block by block); on
the pure path (CasADi's virtual machine) the states agree with these to rounding.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import numpy as np

from ftplan.solver.native.sources import native_source

__all__ = ["TRACE_DRIVER_C", "drive", "near_polyline_native"]

#: the wrap of continuous joints' differences in both C sources below
_WRAP_C = native_source("wrap.h")

#: appended to the compiled :attr:`null_step` (``%(name)s`` is its C name; see
#: :func:`ftplan.solver.native.compiled.kernel`)
TRACE_DRIVER_C = _WRAP_C + native_source("trace_driver.c.in")

_FNS: dict[int, tuple[ctypes.CDLL, Callable[..., int]]] = {}


def _function(lib: ctypes.CDLL) -> Callable[..., int]:
    """``ftplan_trace_drive`` of a :attr:`null_step` kernel's library, typed (once per library)."""
    got = _FNS.get(id(lib))
    if got is None or got[0] is not lib:
        fn = lib.ftplan_trace_drive
        vp, ll, d = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double
        fn.argtypes = [vp, vp, d, ll, ll, ll, ll, vp, vp, vp, vp, d, d, vp, vp, vp, d, d, d, vp]
        fn.restype = ll
        got = _FNS[id(lib)] = (lib, fn)
    return got[1]


def drive(
    kernel,
    s0: np.ndarray,
    xp: np.ndarray,
    h: float,
    kmax: int,
    block: int,
    travelled0: int,
    theta0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    continuous: np.ndarray,
) -> tuple[np.ndarray, int, int] | None:
    """The steps from ``s0`` = [theta; t_prev] at step ``h`` [rad] up to the tracer's first event:
    ``(states, code, index)``, states (2n, k) one column per step, ``k <= kmax`` a multiple of
    ``block``; ``travelled0`` steps were taken before ``s0``.  ``code`` (module docstring): 0 no
    event in any of the k steps (k = kmax); 1 a non-finite state, 2 a jump, 3 a joint limit, each
    first at column ``index`` of the last block; 4 a return to the start, ``index`` the last
    block's samples kept; -1 the last block is for the caller to test.  ``kernel`` is the compiled
    :attr:`null_step` with :data:`TRACE_DRIVER_C`; None if its step failed (the caller then takes
    the chunk path)."""
    n = len(theta0)
    fn = _function(kernel.lib)
    out = np.empty((2 * n, kmax))
    info = np.zeros(2, dtype=np.int64)
    _, _, _, _, (_, _, iw, w) = kernel._work()
    args = [np.ascontiguousarray(a, dtype=np.float64) for a in (s0, xp, theta0, lower, upper)]
    cont = np.ascontiguousarray(continuous, dtype=np.int64)
    k = fn(
        args[0].ctypes.data, args[1].ctypes.data, float(h), n, kmax, block, travelled0,
        args[2].ctypes.data, args[3].ctypes.data, args[4].ctypes.data, cont.ctypes.data,
        3 * h * (1 - 1e-6), h * (1 + 1e-9) * (1 + 1e-6), out.ctypes.data, iw.ctypes.data, w.ctypes.data,
        3 * h, h * (1 + 1e-9), 1e-3 * h, info.ctypes.data,
    )  # fmt: skip
    if k < 0:
        return None
    return out[:, :k], int(info[0]), int(info[1])


# --------------------------------------------------------------------------------------------
# which points lie on a traced curve
# --------------------------------------------------------------------------------------------

_NEAR_SOURCE = _WRAP_C + native_source("near_polyline.c")

#: the band around the threshold where the compiled verdict defers to numpy [rad]: far wider than
#: the rounding differences of the two evaluations (a few 1e-16 of |ap| <= 2 pi sqrt(n))
_GUARD = 1e-9


def near_polyline_native(points: np.ndarray, samples: np.ndarray, closed: bool, continuous: np.ndarray, thr: float) -> np.ndarray | None:
    """(k,) int8 verdicts (1: within ``thr`` of the polyline, 0: not, -1: within :data:`_GUARD`
    of ``thr``, undecided) of points (k, n) against the sampled curve (N, n), or None without
    compiled code (see :func:`ftplan.solver.manifolds.tracing.near_polyline`)."""
    from ftplan.solver.native.compiled import c_functions

    n = points.shape[1]
    fns = c_functions("near_polyline", _NEAR_SOURCE, _NEAR_SIG) if n <= 16 and len(samples) else None
    if fns is None:
        return None
    P = np.ascontiguousarray(points, dtype=np.float64)
    S = np.ascontiguousarray(samples, dtype=np.float64)
    cont = np.ascontiguousarray(continuous, dtype=np.int64)
    out = np.empty(len(P), dtype=np.int8)
    near = fns["ftplan_near_polyline"]
    ok = near(P.ctypes.data, len(P), S.ctypes.data, len(S), n, int(closed), cont.ctypes.data, float(thr), _GUARD, out.ctypes.data)
    return out if ok else None


_NEAR_SIG = {
    "ftplan_near_polyline": (
        [ctypes.c_void_p, ctypes.c_longlong, ctypes.c_void_p, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_int,
         ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p],
        ctypes.c_int,
    )
}
