"""One degree of redundancy ([ft-path-planning], Sec. IV-A): the 1-D tracer of a self-motion curve.

Predictor along the unit null vector of J (sign kept continuous), Newton corrector
``theta += J^+ (x* - f(theta))``, at a fixed joint-space step (default 2 deg), until the curve
closes (on the torus for continuous joints) or meets a joint limit (then the other way from the
seed; the end on the limit projected onto the manifold with that joint held).  The step is one
compiled CasADi function accumulated with ``mapaccum`` over chunks of steps, or the compiled step
loop (:func:`ftplan.solver.native.trace.drive`), so a whole manifold costs a handful of calls.
Also the point-on-curve test (:func:`near_polyline`, :func:`distance_to_polyline`).
"""

from __future__ import annotations

import math

import numpy as np

from ftplan.solver.kinematics.model import TRACE_CHUNK, Kinematics
from ftplan.solver.manifolds.projection import polish_many, task_tolerance
from ftplan.solver.manifolds.types import Component
from ftplan.solver.native.trace import drive, near_polyline_native
from ftplan.solver.robots import Robot, joint_difference, normalize, within_limits, wrap_angle
from ftplan.solver.units import DEG, TWO_PI

__all__ = ["distance_to_polyline", "near_polyline", "trace_component"]

#: steps per ``mapaccum`` chunk, and the names of the chunk functions (:meth:`Kinematics.at`)
_CHUNK = TRACE_CHUNK
_TRACE = f"trace:{TRACE_CHUNK}"
#: blocks per call of the compiled step loop (its buffer: this many chunks of states)
_DRIVE_BLOCKS = 8
#: cosine of the largest turn between consecutive chords accepted without retracing finer
_MAX_TURN_COS = math.cos(math.radians(30.0))
#: smallest step the tracer refines to [rad]
_MIN_STEP = 1e-3
#: a closed loop traced with fewer samples than this is retraced with a quarter of the step
_MIN_LOOP_SAMPLES = 12


def _null_vector(J: np.ndarray) -> np.ndarray:
    """Unit vector spanning the null space of an (n-1, n) Jacobian (last right singular vector)."""
    return np.linalg.svd(J)[2][-1]


def distance_to_polyline(robot: Robot, points: np.ndarray, samples: np.ndarray, closed: bool) -> np.ndarray:
    """Joint-space distances (wrap-aware) from points (k, n) to a sampled curve's polyline, (k,)."""
    points = np.atleast_2d(points)
    if len(samples) == 1:
        return np.linalg.norm(joint_difference(robot, samples[0][None, :], points), axis=1)
    a = samples if closed else samples[:-1]
    b = np.roll(samples, -1, axis=0) if closed else samples[1:]
    ab = joint_difference(robot, a, b)  # (N, n)
    # ap = joint_difference(a, points) (k, N, n) and the norm below computed in place, one
    # temporary reused: the same operations as the plain expressions (``np.linalg.norm`` is
    # ``sqrt(add.reduce(x * x))``), without a fresh (k, N, n) array per step
    ap = np.subtract(points[:, None, :], a[None, :, :])
    tmp = np.empty_like(ap)
    cont = np.asarray(robot.continuous)
    if cont.all():  # wrap_angle in place
        np.multiply(np.add(ap, math.pi, out=tmp), 0.5 / math.pi, out=tmp)
        np.subtract(ap, np.multiply(np.floor(tmp, out=tmp), TWO_PI, out=tmp), out=ap)
    elif cont.any():
        ap = np.where(cont, wrap_angle(ap), ap)
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("kij,ij->ki", ap, ab) / denom, 0.0, 1.0)
    np.subtract(ap, np.multiply(t[:, :, None], ab[None], out=tmp), out=ap)
    d = np.sqrt(np.add.reduce(np.multiply(ap, ap, out=ap), axis=2))
    return d.min(axis=1)


def near_polyline(robot: Robot, points: np.ndarray, samples: np.ndarray, closed: bool, thr: float) -> np.ndarray:
    """``distance_to_polyline(robot, points, samples, closed) < thr``, (k,) bool: the compiled
    loop (:func:`ftplan.solver.native.trace.near_polyline_native`: the same formula, stopping at
    the first segment nearer than ``thr``) decides every point whose distance is not within 1e-9
    rad of ``thr``; the points it leaves open, and every point on the pure path, are decided by
    :func:`distance_to_polyline` itself, so the answer is the numpy one."""
    points = np.atleast_2d(points)
    verdict = near_polyline_native(points, samples, closed, robot.continuous, thr)
    if verdict is None:
        return distance_to_polyline(robot, points, samples, closed) < thr
    out = verdict == 1
    open_ = np.flatnonzero(verdict < 0)
    if len(open_):
        out[open_] = distance_to_polyline(robot, points[open_], samples, closed) < thr
    return out


def _block_event(robot: Robot, S: np.ndarray, prev: np.ndarray, theta0: np.ndarray, travelled0: int, h: float) -> tuple[int, int]:
    """The tracer's test of one block of states ``S`` (2n, B) (``prev``: the theta before it;
    ``travelled0`` steps before it), first event first: ``(1, k)`` a non-finite state first at
    column k (a singular Jacobian makes the tangent or the corrector blow up); ``(2, k)`` a jump
    ``|theta_k - theta_{k-1}| > 3 h`` first at k (the corrector converged to a different branch:
    treated as singular); ``(3, k)`` a limited joint outside its limits first at k, before any
    return to the start; ``(4, keep)`` a return within ``h (1 + 1e-9)`` of ``theta0`` after at least 3 steps,
    ``keep`` the samples kept (the returning one too unless it is within ``1e-3 h`` of ``theta0``);
    ``(0, 0)`` none.
    :func:`ftplan.solver.native.trace.drive` makes the same test in C."""
    B = S.shape[1]
    th = S[: robot.n].T
    bad = ~np.all(np.isfinite(S), axis=0)
    if np.any(bad):
        return 1, int(np.argmax(bad))
    jumps = np.linalg.norm(np.diff(np.vstack([prev[None, :], th]), axis=0), axis=1)
    if np.any(jumps > 3 * h):
        return 2, int(np.argmax(jumps > 3 * h))
    d = np.linalg.norm(joint_difference(robot, theta0[None, :], th), axis=1)
    travelled = travelled0 + np.arange(1, B + 1)
    closing = (travelled >= 3) & (d <= h * (1 + 1e-9))
    inside = within_limits(robot, th, tol=0.0)
    first_close = int(np.argmax(closing)) if np.any(closing) else B
    first_out = int(np.argmax(~inside)) if np.any(~inside) else B
    if first_out < first_close:
        return 3, first_out
    if first_close < B:
        return 4, first_close + 1 if d[first_close] > 1e-3 * h else first_close
    return 0, 0


def _trace_direction(
    kin: Kinematics, theta0: np.ndarray, t0: np.ndarray, xp: np.ndarray, h: float, max_steps: int
) -> tuple[np.ndarray, str, tuple[np.ndarray, np.ndarray] | None]:
    """Trace from ``theta0`` with initial direction ``t0``; returns samples (first = theta0), why
    it stopped: ``"closed"``, ``"limit"``, ``"singular"`` or ``"max_steps"`` (the events of
    :func:`_block_event`, tested block by block of :data:`_CHUNK` steps), and at a limit the last
    sample inside and the first outside (the caller adds their :func:`_limit_points`)."""
    robot = kin.robot
    n = robot.n
    state = np.concatenate([theta0, t0])
    out = [theta0[None, :]]
    steps = 0
    loop = kin.kernel("null_step")  # the compiled step loop (trace_kernel), None on the chunk path
    while steps < max_steps:
        run = None
        if loop is not None:
            # the steps up to the first event in one call: every block before the last holds none
            # (trace_kernel tests each flagged block as _block_event does); the last one's event
            # comes back decided, or (code -1) is decided here
            kmax = min(-(-(max_steps - steps) // _CHUNK), _DRIVE_BLOCKS) * _CHUNK
            run = drive(loop, state, xp, h, kmax, _CHUNK, steps, theta0, robot.lower, robot.upper, robot.continuous)
            loop = loop if run is not None else None
        if run is not None:  # (2n, k), laid out as the chunk's output
            states, code, at = run
            if code == 0:
                out.append(states[:n].T)
                steps += states.shape[1]
                state = states[:, -1]
                continue
            quiet = states.shape[1] - _CHUNK
            if quiet:
                out.append(states[:n, :quiet].T)
                steps += quiet
            S = states[:, quiet:]
        else:
            S = kin.at(_TRACE, state, xp, h)[0]
            code = -1
        if code < 0:
            code, at = _block_event(robot, S, out[-1][-1], theta0, steps, h)
        th = S[:n].T
        steps += _CHUNK
        if code in (1, 2):
            if at:
                out.append(th[:at])
            return np.concatenate(out), "singular", None
        if code == 3:
            prev = out[-1][-1] if at == 0 else th[at - 1]
            if at:
                out.append(th[:at])
            return np.concatenate(out), "limit", (prev, th[at].copy())
        if code == 4:
            out.append(th[:at])
            return np.concatenate(out), "closed", None
        out.append(th)
        state = S[:, -1]
    return np.concatenate(out), "max_steps", None


def _limit_guess(robot: Robot, inside: np.ndarray, outside: np.ndarray) -> tuple[np.ndarray, int] | None:
    """Where the chord from ``inside`` to ``outside`` first meets a limit of a joint that
    ``outside`` violates, with that joint set to the limit, and the joint; None if it meets none."""
    delta = outside - inside
    alphas = np.full(robot.n, np.inf)
    for i in np.flatnonzero(robot.limited):
        for bound in (robot.lower[i], robot.upper[i]):
            if delta[i] != 0:
                a = (bound - inside[i]) / delta[i]
                if 0 <= a <= 1 and (outside[i] > robot.upper[i] or outside[i] < robot.lower[i]):
                    alphas[i] = min(alphas[i], a)
    j = int(np.argmin(alphas))
    if not np.isfinite(alphas[j]):
        return None
    guess = inside + alphas[j] * delta
    guess[j] = robot.upper[j] if outside[j] > robot.upper[j] else robot.lower[j]
    return guess, j


def _limit_points(kin: Kinematics, chords: list[tuple[np.ndarray, np.ndarray] | None], xp: np.ndarray) -> list[np.ndarray | None]:
    """For each chord ``(inside, outside)`` the manifold point where it first meets a joint limit,
    projected back onto the manifold with that joint held at its limit
    (:func:`~ftplan.solver.manifolds.projection.polish` with the joint fixed; all chords' projections in one
    :func:`~ftplan.solver.manifolds.projection.polish_many`, the same steps), or None (no chord, no limit
    crossed, no convergence, or too far from the chord).  A projection whose least-squares step failed
    raises that error, the first chord's first."""
    robot = kin.robot
    guesses = [None if c is None else _limit_guess(robot, *c) for c in chords]
    todo = [g for g in guesses if g is not None]
    polished: list[np.ndarray] = []
    if todo:
        P, errors = polish_many(kin, np.array([g[0] for g in todo]), xp, [g[1] for g in todo])
        for exc in errors:
            if exc is not None:
                raise exc
        polished = list(P)
    out: list[np.ndarray | None] = []
    for chord, guess in zip(chords, guesses):
        if chord is None or guess is None:
            out.append(None)
            continue
        inside, outside = chord
        p = polished.pop(0)
        err = np.linalg.norm(kin.at("residual", p, xp)[0].ravel())
        if not np.isfinite(err) or err > 1e3 * task_tolerance(robot) or not within_limits(robot, p, tol=1e-9):
            out.append(None)
        elif np.linalg.norm(p - inside) > 2 * np.linalg.norm(outside - inside) + 1e-12:
            out.append(None)
        else:
            out.append(p)
    return out


def trace_component(
    kin: Kinematics, seed: np.ndarray, xp: np.ndarray, h: float, max_steps: int, J: np.ndarray | None = None, t0: np.ndarray | None = None
) -> Component:
    """The component through ``seed`` traced with step ``h`` (``J``: the Jacobian at ``seed`` and
    ``t0`` its :func:`_null_vector`, when the caller has them)."""
    robot = kin.robot
    J = kin.at("jac", seed)[0] if J is None else J
    t0 = _null_vector(J) if t0 is None else t0
    fwd, why, cut = _trace_direction(kin, seed, t0, xp, h, max_steps)
    if why == "closed" and len(fwd) < _MIN_LOOP_SAMPLES and h > _MIN_STEP:
        return trace_component(kin, seed, xp, h / 4, max_steps * 4, J, t0)
    closed = why == "closed"
    ends = (False, why == "limit")
    if closed:
        samples = fwd
    else:
        bwd, why_b, cut_b = _trace_direction(kin, seed, -t0, xp, h, max_steps)
        end_f, end_b = _limit_points(kin, [cut, cut_b], xp)
        if end_f is not None:
            fwd = np.concatenate([fwd, end_f[None, :]])
        if end_b is not None:
            bwd = np.concatenate([bwd, end_b[None, :]])
        samples = np.concatenate([bwd[::-1], fwd[1:]])
        ends = (why_b == "limit", why == "limit")
    samples = normalize(robot, samples)
    d = joint_difference(robot, samples[:-1], samples[1:])
    if len(d) > 2 and h > _MIN_STEP:
        # A smooth curve sampled at step h turns little between chords; a sharp turn means the
        # corrector jumped to a nearby branch (near a singular target): retrace finer.
        nrm = np.linalg.norm(d, axis=1)
        ok = nrm > 1e-12
        u = d[ok] / nrm[ok, None]
        if len(u) > 1 and float(np.min(np.einsum("ij,ij->i", u[:-1], u[1:]))) < _MAX_TURN_COS:
            return trace_component(kin, seed, xp, h / 4, max_steps * 4, J, t0)
    else:
        nrm = np.linalg.norm(d, axis=1)
    length = float(nrm.sum())
    if closed and len(samples) > 1:
        length += float(np.linalg.norm(joint_difference(robot, samples[-1], samples[0])))
    err = np.linalg.norm(kin.residuals(samples, xp), axis=1)
    return Component(
        samples=samples,
        closed=closed,
        length_deg=length / DEG,
        max_error=float(err.max()),
        dimension=1,
        step=h,
        ends_at_limit=ends,
    )
