"""Recoveries: after one joint locks at a point of a guaranteed plan's path, a dense
collision-free path with that joint constant to a goal configuration (radians).

- surface plans (the path-planning paper's fan, :mod:`ftplan.solver.planning.surface`): the level set ``theta_j = v``
  of S, marched triangle by triangle (:func:`march`) to the far edge, then the locked-joint
  correction onto M_g (the argument in the surface module's docstring);
- trivial plans (start and goal closer than a step, :mod:`ftplan.solver.planning.near`): the
  locked-joint correction from the failure point onto M_g;
- complete plans (:mod:`ftplan.solver.planning.complete`): a path at ``theta_j = v`` through free
  cells of the failure cell's layer to a goal configuration with ``theta_j = v``.

For r >= 2 a failed joint leaves r - 1 degrees of redundancy, and the recovery need not follow
the surface: :func:`_shortcut` tries the straight motion (joint j constant) from the failure point
to the surface recovery's goal configuration and to the goal configuration nearest to it (the
locked-joint least-norm Newton projection onto M_g), and returns the shortest that is proven
collision-free and inside the limits, when it is shorter than the surface's path.  The surface's
recovery stays the fallback, so the plan's guarantee is unchanged.  For r = 1 the surface's
recovery is returned as it is.

Every recovery is re-checked with the sound motion check
:meth:`ftplan.solver.planning.common.Environment.segments_free` (the plan's clearance) before it
is returned, and a surface recovery also against the joint limits.
"""

from __future__ import annotations

import math

import numpy as np

from ftplan.solver.errors import InvalidInputError, SolverFailedError
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.manifolds.projection import polish
from ftplan.solver.motion import onboard
from ftplan.solver.motion.onboard import densify, nearest_on_path, point_on_path
from ftplan.solver.planning.grid import bfs, containing_cells, label, shortcut, unwrap_cells
from ftplan.solver.planning.types import STATUS_GUARANTEED, CompleteData, Plan, Recovery, Surface
from ftplan.solver.robots import within_limits
from ftplan.solver.units import DEG


def _check_joint(plan: Plan, joint: int) -> None:
    if not 0 <= joint < plan.robot.n:
        raise InvalidInputError(f"joint must be in 0..{plan.robot.n - 1} (0-based), got {joint}")


def _check_at(at: float | None) -> float:
    if at is None or not math.isfinite(at) or not (0.0 <= at <= 1.0):
        raise InvalidInputError(f"failure 'at' must be in [0, 1], got {at}")
    return at


def _on_path(path: np.ndarray, q: np.ndarray) -> tuple[int, float]:
    """(segment, parameter) of the configuration q on the polyline, which it must lie on (1e-6 rad)."""
    dist, i, u = nearest_on_path(path, q)
    if dist > 1e-6:
        raise InvalidInputError(f"the failure configuration is {dist:.3g} rad from the nominal path; give a point of the path")
    return i, u


def _proven(plan: Plan, dense: np.ndarray) -> None:
    """Raise unless the dense recovery path is proven collision-free (a defensive re-check: the
    plan's proof already covers it)."""
    chk = plan.environment.segments_free(dense[:-1], dense[1:])
    if len(dense) > 1 and not chk.free.all():
        raise SolverFailedError("internal error: the recovery path is not proven collision-free", status="recovery")


def _in_limits(plan: Plan, dense: np.ndarray) -> None:
    """Raise unless every configuration of the recovery lies within the joint limits (1e-9 rad)."""
    if not np.all(within_limits(plan.robot, dense)):
        raise SolverFailedError("internal error: the recovery path leaves the joint limits", status="recovery")


def _correction(plan: Plan, end: np.ndarray, joint: int, v: float) -> tuple[np.ndarray, float]:
    """The locked-joint correction of ``end`` onto M_g with ``theta_joint = v``: (configuration,
    task error [length]); raises when Newton does not converge or moves further than 0.5 rad."""
    robot = plan.robot
    kin = kinematics(robot)
    xp = kin.target_param(plan.goal)
    end = end.copy()
    end[joint] = v
    q = polish(kin, end, xp, fixed=joint, iters=20)
    q[joint] = v
    err = float(np.linalg.norm(kin.at("residual", q, xp)[0].ravel()))
    if not np.isfinite(err) or err > 1e-6 * robot.reach or np.max(np.abs(q - end)) > 0.5:
        raise SolverFailedError(f"the locked-joint correction onto the goal manifold did not converge (error {err:.3g})", status="newton")
    return q, err


# ------------------------------------------------------------------------------ surface
def recover_on_surface(
    plan: Plan, joint: int, at: float | None = None, configuration: np.ndarray | None = None, shortcut: bool = True
) -> Recovery:
    """The recovery on a surface plan (module docstring); the failure point is given by ``at``
    (arc-length fraction of the nominal path) or by a ``configuration`` on it.  ``shortcut=False``
    returns the surface's recovery even for r >= 2."""
    if plan.status != STATUS_GUARANTEED or plan.surface is None:
        raise InvalidInputError(f"there is no failure surface to recover on (plan status: {plan.status})")
    _check_joint(plan, joint)
    surf = plan.surface
    V = surf.vertices
    K, T, n = V.shape
    k0 = surf.nominal
    if configuration is not None:
        i, u = _on_path(V[k0], np.asarray(configuration, float))
        pos = i + u
        i = min(int(pos), T - 2)
        p = V[k0, i] + (pos - i) * (V[k0, i + 1] - V[k0, i])
    else:
        p, i, _ = point_on_path(V[k0], _check_at(at))
    v = float(p[joint])
    if surf.trivial:
        return _recover_trivial(plan, joint, p, v)
    rest = V[k0, i + 1 :]
    if np.max(np.abs(p - V[k0, 0])) == 0.0:
        # failure at the start configuration: follow the path to a node on H_j (theta_j constant)
        pts = V[_nearest_on_hyperplane(surf, joint)]
    elif np.all(rest[:, joint] == v):
        pts = np.vstack([p, rest])
    elif np.all(V[k0, : i + 1, joint] == v):
        # joint j still at its start value on the whole nominal path up to p (the level set lies along it,
        # it crosses no segment): back along the nominal path to the start, then the path of a node on H_j
        pts = np.vstack([p, V[k0, i::-1], V[_nearest_on_hyperplane(surf, joint)]])
    else:
        pts = march(V, joint, v, p, k0, i, surf)
    q, err = _correction(plan, pts[-1], joint, v)
    pts = np.vstack([pts, q])
    keep = np.concatenate([[True], np.max(np.abs(np.diff(pts, axis=0)), axis=1) > 1e-12])
    dense = densify(pts[keep], plan.options.step_deg * DEG)
    dense[:, joint] = v
    _proven(plan, dense)
    _in_limits(plan, dense)
    if shortcut and plan.robot.r >= 2:
        short = _shortcut(plan, p, joint, v, dense)
        if short is not None:
            return short
    return Recovery(joint, v, dense, err)


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def _shortcut(plan: Plan, p: np.ndarray, joint: int, v: float, dense: np.ndarray) -> Recovery | None:
    """The shortest straight locked-joint motion from the failure point p to a goal configuration
    (the surface recovery's end, or the locked-joint projection of p onto M_g), when it is shorter
    than ``dense`` (the surface's recovery), inside the joint limits and proven collision-free by
    :meth:`Environment.segments_free`; else None.  Both ends have ``theta_joint = v``, so every
    point of the chord does: the motion keeps the failed joint locked."""
    ends = [dense[-1]]
    try:
        ends.append(_correction(plan, p, joint, v)[0])
    except SolverFailedError:
        pass
    kin = kinematics(plan.robot)
    xp = kin.target_param(plan.goal)
    best = _length(dense) - 1e-9
    found: Recovery | None = None
    for q in ends:
        if float(np.linalg.norm(q - p)) >= best:
            continue
        chord = densify(np.vstack([p, q]), plan.options.step_deg * DEG)
        chord[:, joint] = v
        if not np.all(within_limits(plan.robot, chord)):
            continue
        if len(chord) > 1 and not plan.environment.segments_free(chord[:-1], chord[1:]).free.all():
            continue
        err = float(np.linalg.norm(kin.at("residual", chord[-1], xp)[0].ravel()))
        found, best = Recovery(joint, v, chord, err, route="shortcut"), _length(chord)
    return found


def _recover_trivial(plan: Plan, joint: int, p: np.ndarray, v: float) -> Recovery:
    """The recovery on a trivial plan: the straight locked-joint correction from p onto M_g (the
    plan's proof covers every such correction; :mod:`ftplan.solver.planning.near`)."""
    q, err = _correction(plan, p, joint, v)
    pts = np.vstack([p, q])
    if np.max(np.abs(q - p)) <= 1e-12:
        pts = p[None].copy()
    dense = densify(pts, plan.options.step_deg * DEG)
    dense[:, joint] = v
    _proven(plan, dense)
    _in_limits(plan, dense)
    return Recovery(joint, v, dense, err)


def march(V: np.ndarray, j: int, v: float, p: np.ndarray, k0: int, i0: int, surf: Surface) -> np.ndarray:
    """The level set ``theta_j = v`` over the fan mesh from p to the far edge
    (:func:`ftplan.solver.motion.onboard.march`, the robot's own copy of this step)."""
    try:
        return onboard.march(V, j, v, p, k0, i0, surf.crossing)
    except onboard.RecoveryError as exc:
        raise SolverFailedError(f"internal error: {exc}", status="recovery") from None


def _nearest_on_hyperplane(surf: Surface, j: int) -> int:
    try:
        return onboard.nearest_on_hyperplane(surf.crossing, surf.nominal, j)
    except onboard.RecoveryError as exc:
        raise SolverFailedError(f"internal error: {exc}", status="recovery") from None


# ----------------------------------------------------------------------------- complete
def _layer(data: CompleteData, j: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Layer ``m`` of joint ``j``: its free cells and their components (labelled once per plan)."""
    key = (j, m)
    if key not in data.layers:
        layer = data.free.take(m, axis=j)
        others = [i for i in range(data.free.ndim) if i != j]
        data.layers[key] = (layer, label(layer, data.grid.wrap[others], tuple(range(data.free.ndim - 1))))
    return data.layers[key]


def recover_complete(plan: Plan, joint: int, at: float | None = None, configuration: np.ndarray | None = None) -> Recovery:
    """The recovery on a complete plan (``at`` in [0, 1] by arc length, or a ``configuration`` on
    the path): a path at ``theta_j = v`` through free cells of the failure cell's layer to a goal
    configuration with ``theta_j = v`` (the argument of :mod:`ftplan.solver.planning.complete`),
    proven with :func:`ftplan.solver.geometry.arm.segments_free`."""
    data = plan.complete
    if plan.status != STATUS_GUARANTEED or data is None:
        raise InvalidInputError(f"there is no complete plan to recover on (plan status: {plan.status})")
    robot = plan.robot
    n = robot.n
    _check_joint(plan, joint)
    path = plan.path
    if configuration is not None:
        i, u = _on_path(path, np.asarray(configuration, float))
        p = path[i] + u * (path[i + 1] - path[i]) if len(path) > 1 else path[0].copy()
    else:
        p, _, _ = point_on_path(path, _check_at(at))
    j = joint
    v = float(p[j])
    kin = kinematics(robot)
    grid = data.grid
    err0 = float(np.linalg.norm(kin.at("residual", p, data.xp)[0].ravel()))
    if err0 <= 1e-9 * robot.reach:  # failed at the goal
        return Recovery(j, v, p[None].copy(), err0)
    c_un, c = _failure_cell(data, p)
    m = int(c[j])
    others = [i for i in range(n) if i != j]
    layer, lab = _layer(data, j, m)
    comp = lab[tuple(c[others])]
    frac = float(np.clip(grid.coords(p)[j] - c_un[j], 0.0, 1.0))
    goal_cell, g = _goal_in_component(data, kin, j, v, m, frac, comp, 1e-6 * robot.reach)
    tgt = np.zeros(layer.shape, bool)
    gw, _ = grid.wrapped(goal_cell)
    tgt[tuple(gw[others])] = True
    cells2 = bfs(layer, grid.wrap[others], c[others][None], tgt)
    if cells2 is None:  # pragma: no cover - same component
        raise SolverFailedError("internal error: no grid path in the failure slice", status="recovery")
    U2 = unwrap_cells(grid, cells2, c_un[others], others)
    C = np.zeros((len(U2), n))
    C[:, others] = grid.centers(np.insert(U2, j, 0, axis=1))[:, others]
    C[:, j] = v
    # lift g into the last cell of the chart
    shift = U2[-1] - goal_cell[others]
    g = g.copy()
    g[others] += np.where(grid.wrap[others], 2 * math.pi * np.round(shift / np.asarray(grid.N)[others]), 0.0)
    V = np.vstack([p, C, g])
    V[:, j] = v
    V = shortcut(grid, data.free, V, fixed=(j, m))
    dense = densify(V, plan.options.step_deg * DEG)
    dense[:, j] = v
    dense[-1] = g
    err = float(np.linalg.norm(kin.at("residual", dense[-1], data.xp)[0].ravel()))
    _proven(plan, dense)
    return Recovery(j, v, dense, err)


def _failure_cell(data: CompleteData, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cell of F holding the failure point p: its unwrapped and wrapped indices."""
    cand = containing_cells(data.grid, p)
    wc, ok = data.grid.wrapped(cand)
    inF = np.zeros(len(cand), bool)
    inF[ok] = data.F[tuple(wc[ok].T)]
    if not inF.any():
        raise SolverFailedError("internal error: the failure point lies in no cell of F", status="recovery")
    k = int(np.argmax(inF))
    return cand[k], wc[k]


def _goal_in_component(
    data: CompleteData, kin: Kinematics, j: int, v: float, m: int, frac: float, comp: int, tol_goal: float
) -> tuple[np.ndarray, np.ndarray]:
    """A goal configuration g with ``g_j = v`` in component ``comp`` of layer m (step 4 of
    :mod:`ftplan.solver.planning.complete`): where a transversal of the layer in that component
    crosses ``theta_j = v``, projected onto the goal manifold with joint j held (within the task
    tolerance) and kept if a cell holding it is a free cell of the component.  Returns g's cell
    (unwrapped) and g."""
    grid, xp = data.grid, data.xp
    layer, lab = _layer(data, j, m)
    others = [i for i in range(data.free.ndim) if i != j]
    for tr in data.transversals:
        if tr.joint != j or tr.layer != m or lab[tuple(tr.cells[0][others])] != comp:
            continue
        target = grid.lo[j] + (tr.layer_unwrapped + frac) * grid.h[j]
        vals = tr.samples[:, j] - target
        for c_i in np.flatnonzero(vals[:-1] * vals[1:] <= 0):
            a, b = tr.samples[c_i], tr.samples[c_i + 1]
            u = 0.5 if vals[c_i] == vals[c_i + 1] else vals[c_i] / (vals[c_i] - vals[c_i + 1])
            q0 = a + u * (b - a)
            q0[j] = v
            for qg in (polish(kin, q0, xp, fixed=j, iters=30, rcond=1e-8, max_step=0.25 * float(grid.h.min())), q0):
                err = float(np.linalg.norm(kin.at("residual", qg, xp)[0].ravel()))
                if not np.isfinite(err) or err > tol_goal:
                    continue
                cc = containing_cells(grid, qg)
                cw, okc = grid.wrapped(cc)
                for k in np.flatnonzero(okc):
                    if layer[tuple(cw[k][others])] and lab[tuple(cw[k][others])] == comp:
                        return cc[k], qg
    raise SolverFailedError(
        f"internal error: no goal configuration with joint {j} at {v:.6g} found in the failure cell's component",
        status="recovery",
    )
