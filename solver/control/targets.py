"""Configurations for the controller: witnesses inside joint constraints, locked-joint configurations, charts.

Witness: a configuration reaching a critical point inside the joint constraints, as far from their
faces as possible (IPOPT ``max t s.t. e = 0, lo + t <= theta <= hi - t``, multi-start IK seeds).

Failure simulation: joint ``f`` is locked at time ``t_f`` (its value frozen).  For each remaining critical point the
configuration with ``theta_f`` at its locked value is found on the point's self-motion manifold
(within the robot's limits, which are the constraints in force after the failure): along a traced
1-D manifold the samples where ``theta_f`` crosses the locked value are refined by Newton with
``theta_f`` held; on a 2-D surface the samples nearest in ``theta_f`` seed the same Newton, with an
IPOPT fallback ``min |theta - theta_seed|^2 s.t. e(theta) = 0, theta_f = v, limits``.  The nearest
such configuration is then approached in joint space by the same QP controller with ``qd_f = 0``.
With the joint constraints of :func:`ftplan.solver.constraints.joint_constraints` the locked value lies in
every point's coverage of joint f, so such a configuration exists ([joint-constraints], Sec. III).

Angles [rad]; task vectors in the robot's task units.
"""

from __future__ import annotations

import math

import numpy as np

from ftplan.solver.constraints import margin_nlp
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.manifolds.projection import task_tolerance
from ftplan.solver.manifolds.seeding import ik_solutions
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.robots import Robot, joint_difference, normalize, within_limits, wrap_angle
from ftplan.solver.units import TWO_PI

_BIG = 1e6
#: a continuous joint's interval at least this wide is the whole circle (unconstrained)
_FULL = TWO_PI - 1e-12


def _nlp(robot: Robot, xp: np.ndarray, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, ref: np.ndarray,
         wm: float, wd: float, fixed: int | None = None, margin: bool = True) -> np.ndarray:
    n, m = robot.n, robot.m
    lbx = np.concatenate([np.where(robot.continuous, -np.inf, robot.lower), [-10.0 if margin else 0.0]])
    ubx = np.concatenate([np.where(robot.continuous, np.inf, robot.upper), [math.pi if margin else 0.0]])
    if fixed is not None:
        lbx[fixed] = ubx[fixed] = x0[fixed]
    t0 = 0.0 if not margin else float(np.clip(np.min(np.minimum(x0[:n] - lo, hi - x0[:n])), -10, math.pi))
    sol = margin_nlp(robot)(
        x0=np.concatenate([x0[:n], [t0]]),
        p=np.concatenate([xp, lo, hi, ref, [wm, wd]]),
        lbx=lbx,
        ubx=ubx,
        lbg=np.zeros(m + 2 * n),
        ubg=np.concatenate([np.zeros(m), np.full(2 * n, np.inf)]),
    )
    return np.asarray(sol["x"]).ravel()[:n]


def to_chart(robot: Robot, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Continuous joints with a partial arc ``[lo, hi]`` expressed as ``lo + ((theta - lo) mod 2 pi)``
    (the constraints' chart); other joints unchanged.  Works on (..., n)."""
    theta = np.array(theta, dtype=float, copy=True)
    part = robot.continuous & ((hi - lo) < _FULL)
    if np.any(part):
        theta[..., part] = lo[part] + np.mod(theta[..., part] - lo[part], TWO_PI)
    return theta


def box_bounds(robot: Robot, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) with +-inf for the full-circle intervals of continuous joints (a limited joint's
    interval is a real bound whatever its width)."""
    full = robot.continuous & ((box[:, 1] - box[:, 0]) >= _FULL)
    return np.where(full, -np.inf, box[:, 0]), np.where(full, np.inf, box[:, 1])



def outside_bounds(robot: Robot, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float) -> list[int]:
    """The joints ``i`` of ``theta`` (n,) [rad] with ``theta_i < lo_i - tol`` or ``theta_i > hi_i + tol``
    (bounds [rad], +-inf when unconstrained; ``tol`` [rad])."""
    return np.flatnonzero((theta < lo - tol) | (theta > hi + tol)).tolist()

def witness_inside(
    robot: Robot, target: np.ndarray, box: np.ndarray, seeds: int = 64, seed: int = 0
) -> tuple[np.ndarray | None, float]:
    """A configuration reaching ``target`` inside ``box`` (n, 2), as far from its faces as possible.

    Multi-start IK (within the robot's limits) seeds IPOPT ``max t s.t. e = 0,
    lo + t <= theta <= hi - t``.  Returns ``(theta in the box's chart, margin [rad])``, or
    ``(None, best margin)`` when no configuration inside was found (margin < 0).
    """
    kin = kinematics(robot)
    xp = kin.target_param(target)
    sols = ik_solutions(robot, target, seeds, seed, kin)
    if len(sols) == 0:
        sols = ik_solutions(robot, target, 4 * seeds, seed + 1, kin)
    if len(sols) == 0:
        return None, -np.inf
    lo, hi = box_bounds(robot, box)
    lo_n, hi_n = np.where(np.isfinite(lo), lo, -_BIG), np.where(np.isfinite(hi), hi, _BIG)
    chart = to_chart(robot, sols, box[:, 0], box[:, 1])
    margin = np.min(np.minimum(chart - lo_n, hi_n - chart), axis=1)
    best: tuple[np.ndarray | None, float] = (None, -np.inf)
    tol = 1e-8 * max(robot.reach, 1.0)
    for k in np.argsort(-margin, kind="stable")[:4]:
        if margin[k] > best[1] and margin[k] >= 0:
            best = (chart[k].copy(), float(margin[k]))
        th = _nlp(robot, xp, chart[k], lo_n, hi_n, chart[k], 1.0, 0.0)
        err = float(np.linalg.norm(np.asarray(kin.residual(th, xp)).ravel()))
        mg = float(np.min(np.minimum(th - lo_n, hi_n - th)))
        if np.all(np.isfinite(th)) and err < tol and mg > best[1] and within_limits(robot, th, 1e-9):
            best = (th, mg)
    if best[0] is None or best[1] < -1e-9:
        return None, best[1]
    return best


def _newton_locked(kin: Kinematics, theta: np.ndarray, xp: np.ndarray, f: int, iters: int = 25) -> tuple[np.ndarray, float]:
    """Newton projection onto the manifold with joint ``f`` held: ``theta_free += J_free^+ e``
    (steps clamped to 0.3 rad).  Returns the configuration and its task error norm."""
    th = np.array(theta, dtype=float)
    free = np.array([j for j in range(len(th)) if j != f])
    tol = 1e-3 * task_tolerance(kin.robot)
    err = np.inf
    for _ in range(iters):
        e, J = kin.res_jac(th, xp)
        e = np.asarray(e).ravel()
        err = float(np.linalg.norm(e))
        if not np.isfinite(err) or err < tol:
            break
        dq = np.linalg.lstsq(np.asarray(J)[:, free], e, rcond=None)[0]
        nrm = float(np.linalg.norm(dq))
        if nrm > 0.3:
            dq *= 0.3 / nrm
        th[free] += dq
    if np.isfinite(err) and err >= tol:
        e = np.asarray(kin.residual(th, xp)).ravel()
        err = float(np.linalg.norm(e))
    return th, err


def locked_configurations(robot: Robot, manifold: SelfMotion, joint: int, value: float, max_seeds: int = 12) -> np.ndarray:
    """Configurations on ``manifold`` with ``theta_joint = value`` inside the robot's limits, (k, n).

    1-D components: the samples between which ``theta_joint`` crosses ``value`` (on the circle for
    a continuous joint), linearly interpolated and refined by Newton with the joint held.  2-D
    components: the in-limit samples nearest in ``theta_joint`` (spread apart) seed the same Newton,
    with an IPOPT fallback.  An empty result means no such configuration was found.
    """
    kin = kinematics(robot)
    xp = manifold.xp
    cont = bool(robot.continuous[joint])
    tol = 1e3 * task_tolerance(robot)

    def gap(vals: np.ndarray) -> np.ndarray:
        d = vals - value
        return wrap_angle(d) if cont else d

    seeds: list[np.ndarray] = []
    for comp in manifold.components:
        if comp.dimension == 1:
            s = comp.samples
            nxt = np.roll(s, -1, axis=0) if comp.closed else s[1:]
            cur = s if comp.closed else s[:-1]
            if len(cur) == 0:
                seeds.append(s[0].copy())
                continue
            d0, d1 = gap(cur[:, joint]), gap(nxt[:, joint])
            cross = (d0 * d1 <= 0) & (np.abs(d0 - d1) < math.pi)
            for k in np.flatnonzero(cross):
                a = d0[k] / (d0[k] - d1[k]) if d0[k] != d1[k] else 0.0
                seeds.append(cur[k] + a * joint_difference(robot, cur[k], nxt[k]))
            if not np.any(cross):  # the value may sit at an extremum between samples: try the closest
                seeds.append(s[int(np.argmin(np.abs(gap(s[:, joint]))))].copy())
        else:
            s = comp.samples if comp.in_limits is None else comp.samples[comp.in_limits]
            if len(s) == 0:
                continue
            order = np.argsort(np.abs(gap(s[:, joint])), kind="stable")
            picked: list[np.ndarray] = []
            for k in order[: 20 * max_seeds]:
                if all(np.linalg.norm(joint_difference(robot, p, s[k])) > 0.3 for p in picked):
                    picked.append(s[k])
                if len(picked) >= max_seeds:
                    break
            seeds += [p.copy() for p in picked]
    out = []
    for g in seeds:
        g = np.array(g, dtype=float)
        g[joint] = value
        th, err = _newton_locked(kin, g, xp, joint)
        th = normalize(robot, th)
        th[joint] = value if not cont else float(wrap_angle(value))
        if not (np.isfinite(err) and err < tol and within_limits(robot, th, 1e-9)):
            th = _nlp(robot, xp, g, np.full(robot.n, -_BIG), np.full(robot.n, _BIG), g, 0.0, 1.0, fixed=joint, margin=False)
            err = float(np.linalg.norm(np.asarray(kin.residual(th, xp)).ravel()))
            th = normalize(robot, th)
            if cont:
                th[joint] = float(wrap_angle(value))
            if not (np.isfinite(err) and err < tol and within_limits(robot, th, 1e-9)):
                continue
        th, err = _newton_locked(kin, th, xp, joint, iters=3)
        if err < tol and within_limits(robot, th, 1e-9):
            out.append(th)
    return np.array(out) if out else np.zeros((0, robot.n))
