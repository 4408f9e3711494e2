"""Resolution-complete failure-tolerant planning for arms with one degree of redundancy.

The [ft-path-planning] surface method (:mod:`ftplan.solver.planning.surface`) proves a plan by one monotonic failure surface; when
it finds none the question stays open.  This module answers it on a grid: it finds a failure-tolerant
path whenever one exists *inside the grid's proven-free cells* (at the chosen resolution), and
otherwise says that none exists at that resolution.  Supported: planar three-joint arms with a tip
position task (r = 1; ``planar3-100``: continuous joints, the torus; ``planar3``: limited joints, a box).

Method
------
1. **Grid.**  Joint i is cut into ``N_i`` cells of width ``h_i`` (``resolution_deg``; a continuous
   joint: ``N_i = round(360 / resolution)`` cells round the circle, indices taken modulo ``N_i``; a
   limited joint: its interval cut into ``ceil(width / resolution)`` equal cells).  A cell is the
   *closed* box ``prod_i [lo_i + k_i h_i, lo_i + (k_i + 1) h_i]``.
2. **Occupancy.**  A cell is *free* iff the clearance of each link at the cell's centre exceeds that
   link's displacement margin (:func:`ftplan.solver.planning.grid.link_margins`; each at most the
   uniform ``sum_i lever_i h_i / 2`` of :attr:`ftplan.solver.kinematics.model.Kinematics.lever_arms`).
   Every point of the closed box is reached from the centre by a straight motion of at most ``h_i / 2``
   per joint, which moves no point of link k further than link k's margin (the lemma of
   :func:`ftplan.solver.geometry.arm.motion_bound`, per link), so a free cell is collision-free *as a
   whole*.  Computed separably (link 1 per ``theta_0``, link 2 per ``(theta_0, theta_1)``, link 3
   per cell only against obstacles within its reach of the elbow).
3. **Failure slices.**  For every joint j and every cell layer m of joint j (the slab
   ``theta_j in [lo_j + m h_j, lo_j + (m+1) h_j]``), the free cells of the layer are labelled into
   8-connected components of the other two joints (one ``scipy.ndimage.label`` call per joint labels
   all its layers; the torus seams are merged with a union-find; with a C compiler, a union-find over
   the runs of free cells of the layers that hold a goal transversal, :mod:`.grid_kernel`, which
   gives the same components, kept transversals and F).  Two free cells of a layer that
   touch (by a face, an edge or a corner) are joined at any fixed ``theta_j = v`` of the slab by the
   straight segment between their centres, which lies in the union of the two closed boxes.
4. **Goal transversals.**  The goal manifold M_g is traced finely (``resolution / 4``).  A
   *transversal* of layer m is a run of samples strictly inside the slab whose neighbours on both
   sides lie on opposite faces (or beyond): the manifold arc between them takes *every* value of
   ``theta_j`` in the slab (intermediate value theorem).  Every cell of the layer that the arc may
   touch (the chords' boxes widened by twice the measured chord sag) must be free and in one
   component; that component then holds, for every v in the slab, a goal configuration with
   ``theta_j = v``.  Such components are *goal-reaching* for (j, m).
5. **F** = the free cells whose component is goal-reaching in the failure slices of all joints.
6. **Search.**  Start cells are the cells of F holding a (finely traced) sample of M_s, goal cells
   those of F holding a sample of M_g.  A 26-connectivity labelling of F (compiled: a union-find over
   the runs of F, :mod:`.grid_kernel`) rules out a path at once;
   otherwise a breadth-first search over 26 neighbours (wrap-aware) gives a cell path.  The nominal
   path ``theta_s -> centres -> theta_g`` is shortened greedily by straight shortcuts that stay in F
   (checked exactly: every piece of the segment between grid planes lies in a cell of F), densified
   to ``step_deg``, and re-checked with :meth:`ftplan.solver.planning.common.Environment.segments_free`.

Why every failure, anywhere on the path, can be recovered (soundness between grid values)
------------------------------------------------------------------------------------------
A 26-neighbour move between two centres crosses every changing coordinate's cell boundary at the same
parameter 1/2, so each half lies in one closed box; a shortcut is accepted only if each of its pieces
lies in a closed box of F.  Hence *every* point p of the nominal path, including points whose
``theta_j`` lies strictly between two grid values, lies in the closed box of some cell c of F.  Let
joint j lock at ``v = p_j``; v lies in the slab of c's layer ``m = c_j``.  Because cells are proven
free as whole boxes and components are taken per *layer* (not per grid value), the slice
``{theta_j = v}`` of every free cell of that layer is collision-free, for every v in the slab: the
failure value is covered by the layer's proof, however it falls between grid values, and no
bracketing by neighbouring slices is needed.  c's component is goal-reaching for (j, m), so it
holds a goal configuration g with ``g_j = v`` (step 4).  The recovery moves from p to c's centre
(inside c's box), along an 8-connected path of centres in the layer (each move inside the union of
two free boxes), to the centre of g's cell and on to g (inside that box), all at ``theta_j = v``.
:func:`ftplan.solver.planning.recovery.recover_complete` builds exactly this path, shortens it by shortcuts that stay in free cells
of the layer, finds g by Newton with the locked joint fixed and re-proves the result with
:func:`ftplan.solver.geometry.arm.segments_free`; the goal manifold's polyline enters only through the widened
cell sets of step 4, and any inaccuracy there could only make a recovery raise, never return an
unproven path.

Completeness and its limits.  If some path of cells of F joins a start cell to a goal cell, the
search finds one.  What the method cannot see: cells lost to the margin (clearance between 0 and the
margin at the centre: at 2 degrees link 3's margin of ``planar3-100`` is 7 to 10.5 length units, so an obstacle
closer than that to the start or goal point, or to the arm all along every way, hides the answer;
the adaptive triangles of the surface method see closer), layers where M_g turns in ``theta_j``
without crossing the slab (no transversal), and transversals touching a blocked cell of the
widened set.  So "no failure surface" from this method means: none exists at this resolution, with
these margins.  Finer cells shrink the margin; the grid is capped at :data:`MAX_CELLS` cells.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ftplan.solver.errors import InvalidInputError, SolverFailedError, TimeBudgetExceededError
from ftplan.solver.geometry.obstacles import Obstacles, Scene
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.motion.onboard import densify
from ftplan.solver.native import grid as grid_kernel
from ftplan.solver.planning.common import Environment, clearances
from ftplan.solver.planning.grid import Grid, Transversal, bfs, label, link_margins, make_grid, occupancy, shortcut, unwrap_cells
from ftplan.solver.planning.steps import manifold
from ftplan.solver.planning.types import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    STATUS_NO_SURFACE,
    CompleteData,
    CompleteStats,
    Plan,
    PlanOptions,
    PlanStats,
    Status,
)
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

METHOD = "complete"
#: largest grid the complete method builds (cells); 1.5-degree cells on the torus are 13.8 million
MAX_CELLS = 25_000_000
#: points of a guaranteed path (both ends and equal steps of its length) at which every joint's recovery is
#: built before the plan is answered guaranteed (a guard against a recovery the grid cannot build)
GUARD_POINTS = 17


# ------------------------------------------------------------------- goal transversals
def chord_cells(grid: Grid, P: np.ndarray, Q: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells (unwrapped indices) whose boxes meet the chords' boxes widened by ``tol`` [rad];
    returns (cells (k, n), chord id (k,))."""
    lo = np.floor(grid.coords(np.minimum(P, Q) - tol)).astype(np.int64)
    hi = np.floor(grid.coords(np.maximum(P, Q) + tol)).astype(np.int64)
    span = hi - lo + 1
    out, ids = [], []
    smax = int(span.max()) if len(span) else 1
    for off in np.ndindex(*([smax] * P.shape[1])):
        o = np.array(off)
        ok = np.all(o < span, axis=1)
        out.append(lo[ok] + o)
        ids.append(np.flatnonzero(ok))
    return np.concatenate(out), np.concatenate(ids)


def _goal_transversals(robot: Robot, grid: Grid, comps: list[np.ndarray], closed: list[bool], sag: float) -> list[Transversal]:
    """Every transversal of every layer of every joint (module docstring, step 4).  A closed
    component is walked twice round (one chart) so that arcs through its closing sample are seen;
    each arc is kept once (its first sample in the first lap)."""
    out: list[Transversal] = []
    tol = np.full(robot.n, 2 * sag + 1e-9)
    for U, is_closed in zip(comps, closed):
        if len(U) < 2:
            continue
        N = len(U)
        if is_closed:
            last = U[-1] + wrap_diff(robot, U[-1], U[0])
            ext = np.concatenate([U, U + (last - U[0])])
        else:
            ext = U
        L = len(ext)
        # the cells every chord may touch, grouped by chord
        cells, cid = chord_cells(grid, ext[:-1], ext[1:], tol)
        order = np.argsort(cid, kind="stable")
        cells, cid = cells[order], cid[order]
        ptr = np.searchsorted(cid, np.arange(L))
        for j in range(robot.n):
            w = (ext[:, j] - grid.lo[j]) / grid.h[j]
            on_face = w == np.floor(w)
            layer = np.floor(w).astype(np.int64)
            # runs of consecutive samples strictly inside one layer: [i, k]
            inner = ~on_face
            brk = np.ones(L, dtype=bool)
            brk[1:] = on_face[:-1] | (layer[1:] != layer[:-1])
            i_s = np.flatnonzero(inner & brk)
            endm = np.ones(L, dtype=bool)
            endm[:-1] = on_face[1:] | (layer[1:] != layer[:-1])
            k_s = np.flatnonzero(inner & endm)
            m = layer[i_s]
            a, b = i_s - 1, k_s + 1
            ok = (a >= 0) & (b < L) & (b - a <= N)
            if is_closed:
                ok &= a < N
            a, b, m = a[ok], b[ok], m[ok]
            wa, wb = w[a], w[b]
            cross = ((wa <= m) & (wb >= m + 1)) | ((wa >= m + 1) & (wb <= m))
            # per crossing arc (a, b, m): the cells of its chords a .. b - 1 in layer m, wrapped and inside the grid
            A, B, M = a[cross], b[cross], m[cross]
            lens = ptr[B] - ptr[A]
            tid = np.repeat(np.arange(len(A)), lens)
            at = np.arange(int(lens.sum())) + np.repeat(ptr[A] - (np.cumsum(lens) - lens), lens)
            cs = cells[at]
            on = cs[:, j] == M[tid]
            wc, okc = grid.wrapped(cs[on])
            wc, tid = wc[okc], tid[on][okc]
            ends = np.cumsum(np.bincount(tid, minlength=len(A)))
            for t, (aa, bb, mm) in enumerate(zip(A.tolist(), B.tolist(), M.tolist())):
                mw = mm % grid.N[j] if grid.wrap[j] else mm
                lo_t = int(ends[t - 1]) if t else 0
                if 0 <= mw < grid.N[j] and ends[t] > lo_t:
                    out.append(Transversal(j, mw, mm, ext[aa : bb + 1].copy(), wc[lo_t : int(ends[t])]))
    return out


def wrap_diff(robot: Robot, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    return np.where(robot.continuous, d - 2 * math.pi * np.round(d / (2 * math.pi)), d)


def unwrapped(robot: Robot, S: np.ndarray) -> np.ndarray:
    if len(S) < 2:
        return S.copy()
    d = wrap_diff(robot, S[:-1], S[1:])
    return S[0] + np.concatenate([np.zeros((1, robot.n)), np.cumsum(d, axis=0)])


def _project(kin, Q: np.ndarray, xp: np.ndarray, iters: int = 5) -> np.ndarray:
    """Batched minimum-norm Newton steps onto the manifold."""
    Q = np.array(Q, float)
    for _ in range(iters):
        e = kin.residuals(Q, xp)
        J = kin.jacobians(Q)
        y = np.linalg.solve(np.einsum("kmi,kli->kml", J, J), e[..., None])[..., 0]
        Q += np.einsum("kmi,km->ki", J, y)
    return Q


def chord_sag(robot: Robot, comps: list[np.ndarray], closed: list[bool], xp: np.ndarray) -> float:
    """Largest distance from a chord midpoint of the traced polyline to the manifold (the chord's
    sag, measured by projecting the midpoints)."""
    kin = kinematics(robot)
    mids = []
    for U, c in zip(comps, closed):
        if len(U) < 2:
            continue
        V = np.vstack([U, U[-1] + wrap_diff(robot, U[-1], U[0])]) if c else U
        mids.append(0.5 * (V[:-1] + V[1:]))
    if not mids:
        return 0.0
    M = np.concatenate(mids)
    P = _project(kin, M, xp)
    d = np.linalg.norm(P - M, axis=1)
    d = d[np.isfinite(d)]
    return float(d.max()) if len(d) else 0.0


def supports(robot: Robot, env: Environment | None = None) -> bool:
    """Whether :func:`plan_complete` handles this robot (planar 3R, tip position task) among these
    obstacles (discs only, no self-collision pairs: :meth:`Environment.discs`)."""
    return robot.dim == 2 and robot.n == 3 and robot.task == "position" and (env is None or env.discs() is not None)


def _check_robot(robot: Robot, env: Environment) -> Obstacles:
    """The discs of ``env`` after checking that the complete method handles the robot and them."""
    if robot.r != 1:
        raise InvalidInputError(f"failure-tolerant planning needs one degree of redundancy; this robot has r = {robot.r}")
    if not supports(robot):
        raise InvalidInputError("the complete method supports planar three-joint arms with a position task")
    discs = env.discs()
    if discs is None:
        raise InvalidInputError(
            "the complete method handles circular obstacles only: its occupancy grid uses the closed-form distance of a "
            "link to a disc; plan among rectangles with the surface method"
        )
    return discs


def _result(
    robot: Robot,
    goal: np.ndarray,
    env: Environment,
    options: PlanOptions,
    status: Status,
    reason: str,
    stats: PlanStats,
    timings: dict[str, float],
    path: np.ndarray | None,
    data: CompleteData | None,
) -> Plan:
    """The plan of the complete method; no failure box (recoveries may use any free cell of their
    slice, not a box around the path)."""
    if path is None:
        empty = np.zeros((0, robot.n))
        return Plan(status, reason, None, None, empty, empty.copy(), None, None, stats, timings, robot, goal, env, options)
    return Plan(
        status, reason, path[0].copy(), path[-1].copy(), path, path[-1:].copy(), None, None, stats, timings, robot, goal, env, options,
        complete=data,
    )


def _check_resolution(robot: Robot, resolution_deg: float) -> Grid:
    """Step 1 (grid): the grid of ``resolution_deg``, after checking the resolution and the number of cells."""
    if not (math.isfinite(resolution_deg) and 0.25 <= resolution_deg <= 30):
        raise InvalidInputError(f"resolution_deg must be in [0.25, 30], got {resolution_deg}")
    grid = make_grid(robot, resolution_deg)
    if math.prod(grid.N) > MAX_CELLS:
        raise InvalidInputError(
            f"resolution_deg = {resolution_deg:g} gives {math.prod(grid.N)} cells, more than the {MAX_CELLS} the complete method builds"
        )
    return grid


def _check_time(deadline: float, time_limit_s: float, what: str) -> None:
    """The complete method's time-budget check after one of its steps (``what``)."""
    if time.perf_counter() > deadline:
        raise TimeBudgetExceededError(
            f"complete planning ran past its time budget of {time_limit_s:g} s ({what})", time_limit_s=time_limit_s
        )


def _traced_samples(
    robot: Robot, start: np.ndarray, goal: np.ndarray, resolution_deg: float
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[bool]]:
    """Steps 4 and 6 (the fine traces): M_s and M_g traced at ``min(0.5, resolution / 4)`` degrees;
    returns (the samples of M_s, those of M_g, M_g's components unwrapped into one chart each,
    whether each is closed)."""
    trace = min(0.5, resolution_deg / 4)
    ms = manifold(robot, start, "start", trace)
    mg = manifold(robot, goal, "goal", trace)
    S_s = np.concatenate([c.samples for c in ms.components])
    S_g = np.concatenate([c.samples for c in mg.components])
    g_comps = [unwrapped(robot, c.samples) for c in mg.components]
    g_closed = [c.closed for c in mg.components]
    return S_s, S_g, g_comps, g_closed


def _failure_slices(
    robot: Robot, grid: Grid, free: np.ndarray, trans: list[Transversal], deadline: float, time_limit_s: float
) -> tuple[np.ndarray, list[Transversal]]:
    """Steps 3 and 5 (failure slices, F): per joint, the free cells of its layers labelled into
    components, the transversals whose cells lie in one component kept, and F narrowed to the cells
    of goal-reaching components; returns (F, the kept transversals).  The time budget is checked
    after each joint."""
    n = robot.n
    F = free.copy()
    valid: list[Transversal] = []
    work = grid_kernel.SliceReach(free, grid.wrap) if grid_kernel.available() else None
    for j in range(n):
        trs = [t for t in trans if t.joint == j]
        kept = grid_kernel.slice_reach(work, F, j, [t.cells for t in trs], [t.layer for t in trs])
        if kept is not None:  # compiled (union-find over runs): the same components, kept transversals and F
            valid += [t for t, k in zip(trs, kept) if k]
            _check_time(deadline, time_limit_s, "failure slices")
            continue
        comp = label(free, grid.wrap, tuple(a for a in range(n) if a != j))
        ids = []
        for tr in trs:
            c = comp[tuple(tr.cells.T)]
            if np.all(c > 0) and np.all(c == c[0]):
                ids.append(int(c[0]))
                valid.append(tr)
        lut = np.zeros(int(comp.max()) + 1, dtype=bool)
        lut[ids] = True
        lut[0] = False
        F &= lut[comp]
        del comp
        _check_time(deadline, time_limit_s, "failure slices")
    del work
    return F, valid


def _cells_in_F(grid: Grid, F: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 6 (start or goal cells): the cells of the samples ``S`` (wrapped indices) and which
    samples lie inside the grid, in a cell of F."""
    c, ok = grid.wrapped(np.floor(grid.coords(S)).astype(np.int64))
    inside = np.zeros(len(S), bool)
    inside[ok] = F[tuple(c[ok].T)]
    return c, inside


def _connected(grid: Grid, F: np.ndarray, start_cells: np.ndarray, goal_cells: np.ndarray, n: int) -> np.ndarray:
    """Step 6 (the labelling of F): which start cells share a 26-connected component of F with a goal cell."""
    reach = grid_kernel.reach_3d(F, grid.wrap, goal_cells, start_cells)
    if reach is None:
        lab = label(F, grid.wrap, tuple(range(n)))
        gl = np.unique(lab[tuple(goal_cells.T)])
        sl = lab[tuple(start_cells.T)]
        reach = np.isin(sl, gl)
        del lab
    return reach


def _end_configurations(
    robot: Robot,
    grid: Grid,
    cells: np.ndarray,
    starts: tuple[np.ndarray, np.ndarray, np.ndarray],
    goals: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> np.ndarray:
    """Step 6 (the nominal path's vertices): a start configuration in the first cell of the cell
    path and a goal configuration in its last, the path in one chart (``starts``, ``goals``: the
    samples, their cells and which lie in F); returns ``theta_s``, the cell centres, ``theta_g``."""
    S_s, cs, in_s = starts
    S_g, cg, in_g = goals
    s_idx = np.flatnonzero(in_s & np.all(cs == cells[0], axis=1))
    g_idx = np.flatnonzero(in_g & np.all(cg == cells[-1], axis=1))
    c0 = grid.centers(cells[0])
    theta_s = S_s[s_idx[np.argmin(np.linalg.norm(S_s[s_idx] - c0, axis=1))]]
    first = np.floor(grid.coords(theta_s)).astype(np.int64)
    U = unwrap_cells(grid, cells, first, list(range(robot.n)))
    cK = grid.centers(U[-1])
    gi = g_idx[np.argmin(np.linalg.norm(wrap_diff(robot, cK, S_g[g_idx]), axis=1))]
    theta_g = cK + wrap_diff(robot, cK, S_g[gi])
    # lift exactly: a lift by whole turns keeps the configuration
    theta_g = np.where(robot.continuous, S_g[gi] + 2 * math.pi * np.round((theta_g - S_g[gi]) / (2 * math.pi)), S_g[gi])
    return np.vstack([theta_s, grid.centers(U), theta_g])


def _nominal_path(
    robot: Robot,
    grid: Grid,
    F: np.ndarray,
    env: Environment,
    step_deg: float,
    starts: tuple[np.ndarray, np.ndarray, np.ndarray],
    goals: tuple[np.ndarray, np.ndarray, np.ndarray],
    reach: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Step 6 (the path): the breadth-first cell path from the start cells connected to a goal cell,
    the nominal path through it shortened by shortcuts in F, densified to ``step_deg`` and
    re-checked; returns (path, cells)."""
    _, cs, in_s = starts
    _, cg, in_g = goals
    targets = np.zeros(grid.N, dtype=bool)
    targets[tuple(cg[in_g].T)] = True
    src = cs[in_s][reach]
    cells = bfs(F, grid.wrap, src, targets)
    if cells is None:  # pragma: no cover - the labelling said they are connected
        raise SolverFailedError("internal error: the search found no path between connected cells", status="search")
    V = _end_configurations(robot, grid, cells, starts, goals)
    V = shortcut(grid, F, V)
    path = densify(V, step_deg * DEG)
    chk = env.segments_free(path[:-1], path[1:])
    if len(path) > 1 and not chk.free.all():  # pragma: no cover - F cells are free boxes
        raise SolverFailedError("internal error: the complete path is not proven collision-free", status="complete")
    return path, cells


def _search(
    robot: Robot,
    grid: Grid,
    F: np.ndarray,
    env: Environment,
    step_deg: float,
    S_s: np.ndarray,
    S_g: np.ndarray,
    stats: CompleteStats,
    deadline: float,
    time_limit_s: float,
) -> tuple[np.ndarray, np.ndarray] | str:
    """Step 6 (search): the start and goal cells in F (counted in ``stats``), one labelling of F
    that rules out the search when no start cell shares a component with a goal cell, and the
    nominal path; returns (path, cells), or why there is no path.  The time budget is checked
    before the breadth-first search."""
    cs, in_s = _cells_in_F(grid, F, S_s)
    cg, in_g = _cells_in_F(grid, F, S_g)
    stats.start_cells = int(len(np.unique(cs[in_s], axis=0))) if in_s.any() else 0
    stats.goal_cells = int(len(np.unique(cg[in_g], axis=0))) if in_g.any() else 0
    if not in_s.any():
        return "no start configuration lies in a cell from which every single-joint failure still reaches the goal"
    if not in_g.any():
        return "no goal configuration lies in a cell from which every single-joint failure still reaches the goal"
    reach = _connected(grid, F, cs[in_s], cg[in_g], robot.n)
    if not reach.any():
        return "the cells of F holding start configurations are not connected to those holding goal configurations"
    _check_time(deadline, time_limit_s, "search")
    return _nominal_path(robot, grid, F, env, step_deg, (S_s, cs, in_s), (S_g, cg, in_g), reach)


def _guard_failure(robot: Robot, found: Plan) -> str | None:
    """The guard after step 6 (not the proof): the reason why some joint's recovery at one of the
    :data:`GUARD_POINTS` points of the path (its ends and equal steps of its length) cannot be
    constructed, or None when every one can."""
    # a near pair with the elbow folded at its limit -pi once found no goal configuration in the failure cell's
    # component (the goal search's Newton step left the limits; fixed by polish's rcond and max_step); should
    # another gap between the argument and its construction appear, the answer is not guaranteed rather than a
    # guarantee that cannot recover
    from ftplan.solver.planning.recovery import recover_complete

    for j in range(robot.n):
        for at in np.linspace(0.0, 1.0, GUARD_POINTS):
            try:
                recover_complete(found, j, at=float(at))
            except SolverFailedError as exc:
                return (f"not guaranteed: the recovery of joint {j} failing at {float(at):.3g} of the path "
                        f"could not be constructed on the grid ({exc.message})")
    return None


def plan_complete(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: Scene | Environment,
    resolution_deg: float = 2.0,
    time_limit_s: float = 10.0,
    step_deg: float = 2.0,
) -> Plan:
    """Resolution-complete failure-tolerant plan (module docstring).  Status ``guaranteed``
    (path, recovery data), ``necessary_condition_failed`` (no collision-free configuration on M_s
    or on M_g) or ``no_failure_surface`` (no failure-tolerant path exists at this resolution).
    ``obstacles``: discs, or an :class:`Environment` of discs without self-collision pairs."""
    env = obstacles if isinstance(obstacles, Environment) else Environment(robot, obstacles)
    discs = _check_robot(robot, env)
    grid = _check_resolution(robot, resolution_deg)
    t0 = time.perf_counter()
    deadline = t0 + time_limit_s
    timings = {"manifolds": 0.0, "occupancy": 0.0, "slices": 0.0, "search": 0.0, "total": 0.0}
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    kin = kinematics(robot)
    options = PlanOptions(step_deg=step_deg, time_limit_s=time_limit_s)

    S_s, S_g, g_comps, g_closed = _traced_samples(robot, start, goal, resolution_deg)
    t1 = time.perf_counter()
    timings["manifolds"] = (t1 - t0) * 1e3
    margins = link_margins(robot, grid)
    margin = float(np.max(margins[2]))  # the largest (link 3's): what the stats report
    stats = CompleteStats(float(resolution_deg), tuple(grid.N), margin)

    def done(status: Status, reason: str, path: np.ndarray | None = None, data: CompleteData | None = None) -> Plan:
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return _result(robot, goal, env, options, status, reason, PlanStats("complete", complete=stats), timings, path, data)

    # collision-free samples of the manifolds (point check, as the surface method's step 2)
    if not np.any(clearances(robot, S_s, env) > 0):
        return done(STATUS_NC_FAILED, "no collision-free configuration on the start self-motion manifold")
    if not np.any(clearances(robot, S_g, env) > 0):
        return done(STATUS_NC_FAILED, "no collision-free configuration on the goal self-motion manifold")
    _check_time(deadline, time_limit_s, "manifolds")

    free = occupancy(robot, grid, discs, margins)
    t2 = time.perf_counter()
    timings["occupancy"] = (t2 - t1) * 1e3
    stats.free_fraction = float(np.count_nonzero(free) / free.size)  # = free.mean(): an exact count over the size
    _check_time(deadline, time_limit_s, "occupancy")

    sag = chord_sag(robot, g_comps, g_closed, kin.target_param(goal))
    trans = _goal_transversals(robot, grid, g_comps, g_closed, sag)
    F, valid = _failure_slices(robot, grid, free, trans, deadline, time_limit_s)
    t3 = time.perf_counter()
    timings["slices"] = (t3 - t2) * 1e3
    stats.transversals = len(valid)
    stats.F_fraction = float(np.count_nonzero(F) / F.size)
    stats.goal_chord_sag_rad = sag

    searched = _search(robot, grid, F, env, step_deg, S_s, S_g, stats, deadline, time_limit_s)
    if isinstance(searched, str):
        timings["search"] = (time.perf_counter() - t3) * 1e3
        return done(STATUS_NO_SURFACE, f"no failure-tolerant path exists at {resolution_deg:g} degree resolution: {searched}")
    path, cells = searched
    stats.path_cells = int(len(cells))
    timings["search"] = (time.perf_counter() - t3) * 1e3
    data = CompleteData(grid, free, F, valid, kin.target_param(goal), margin, cells)
    found = done(
        STATUS_GUARANTEED,
        f"failure-tolerant path through {len(cells)} grid cells ({resolution_deg:g} degree cells) from each of which every "
        "single-joint failure has a proven collision-free way to the goal",
        path,
        data,
    )
    # a guard, not the proof: every joint's recovery at GUARD_POINTS points of the path must be constructible
    failed = _guard_failure(robot, found)
    return found if failed is None else done(STATUS_NO_SURFACE, failed)
