"""The planner's data: options, statuses, typed statistics and results (radians throughout).

Statistics are typed dataclasses; :meth:`PlanStats.to_dict` gives the JSON object the service
emits as ``stats`` (the keys and values the untyped dictionary had).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.grid import Grid, Transversal
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

Status = Literal["guaranteed", "necessary_condition_failed", "no_failure_surface"]
Method = Literal["surface", "complete"]
#: the pipeline step at which a plan that is not guaranteed stopped ([ft-path-planning], Sec. III-B)
DiagnosisStep = Literal["obstacle_free", "necessary", "sufficient", "complete"]
#: why a locked joint loses the goal: its failure hyperplane meets no part of the goal self-motion
#: manifold within the joint limits ("unreachable"), only parts in collision ("in_collision"), or
#: only other collision-free parts than the one the other hyperplanes meet ("other_segment"); for
#: r >= 2, no collision-free goal configuration on the hyperplane was found by the goal NLPs, and
#: none is proven absent ("not_found")
LockReason = Literal["unreachable", "in_collision", "other_segment", "not_found"]

#: a failure-tolerant path with its proof (a failure surface, or the complete method's cells)
STATUS_GUARANTEED: Status = "guaranteed"
#: the path-planning paper's necessary condition (eq. (6)) fails: no plan can be failure tolerant
STATUS_NC_FAILED: Status = "necessary_condition_failed"
#: the necessary condition holds but no proof was found (surface) or none exists at the resolution (complete)
STATUS_NO_SURFACE: Status = "no_failure_surface"
STATUSES: tuple[Status, ...] = (STATUS_GUARANTEED, STATUS_NC_FAILED, STATUS_NO_SURFACE)


@dataclass(frozen=True)
class PlanOptions:
    """Planner settings.  ``step_deg``: manifold step and path density [deg]; ``time_limit_s``:
    budget for the whole plan [s]; ``max_pairs``: (theta_s, window) pairs tried at most;
    ``quadratic_candidates``: control points sampled per blocked straight path;
    ``max_quadratic_share``: a fan whose straight paths are blocked for more than this share of
    its nodes (plus two) is not tried ([ft-path-planning] found 99.6 % of the paths on its surfaces straight);
    ``method``: ``"surface"`` ([ft-path-planning]), ``"complete"`` (:mod:`ftplan.solver.planning.complete`,
    resolution-complete on a grid of ``resolution_deg``) or ``"auto"`` (the surface first, the
    complete search when it finds no surface although the necessary condition holds);
    ``subdivision_depth``: triangle subdivisions allowed when proving S free;
    ``joint_constraints``: one ``(lo, hi)`` per joint [rad] (e.g. [joint-constraints]' box from
    :func:`ftplan.solver.constraints.joint_constraints`): a guaranteed plan's nominal path stays
    inside it (:mod:`ftplan.solver.planning.joint_box`); None: no box."""

    step_deg: float = 2.0
    time_limit_s: float = 10.0
    include_surface: bool = False
    max_pairs: int = 50
    quadratic_candidates: int = 16
    subdivision_depth: int = 4
    max_quadratic_share: float = 0.25
    method: str = "auto"
    resolution_deg: float = 2.0
    #: plan from a given start configuration through the suggested repositioning self-motion
    #: (:mod:`ftplan.solver.planning.reposition`) when the necessary condition fails there
    reposition: bool = False
    joint_constraints: tuple[tuple[float, float], ...] | None = None


@dataclass
class Arc:
    """A maximal collision-free arc of a goal-manifold component, as an ordered sample list in a
    chart unwrapped along the arc (closed free loops are listed twice round, windows stay within
    one lap)."""

    samples: np.ndarray  # (L, n)
    clearance: np.ndarray  # (L,)
    lap: int  # samples per lap for a fully free closed loop, else len(samples)
    closed_loop: bool

    def lap_length_deg(self, closing: bool = True) -> float:
        """Joint-space length of one lap [deg]; a closed loop including its closing segment when
        ``closing``."""
        s = self.samples[: self.lap + (1 if closing and self.closed_loop else 0)]
        return float(np.linalg.norm(np.diff(s, axis=0), axis=1).sum() / DEG)


@dataclass
class Surface:
    """The proven failure surface: fan vertices ``V[k, l]`` (node k, parameter ``t_l = l / N``),
    whether each path is straight, and the window's nodes and their crossing labels
    (``crossing[k] = j`` when node k lies exactly on ``H_j``, else -1)."""

    vertices: np.ndarray  # (K, N+1, n)
    straight: np.ndarray  # (K,)
    nodes: np.ndarray  # (K, n)
    crossing: np.ndarray  # (K,) int
    nominal: int  # index of the nominal path
    #: the trivial plan of a start and goal closer than one step (:mod:`ftplan.solver.planning.near`):
    #: one straight path from theta_s to its projection onto M_g
    trivial: bool = False


# ------------------------------------------------------------------------------ statistics
@dataclass
class SurfaceStats:
    """Figures of the [ft-path-planning] pipeline.  Lengths in degrees of joint space (sum of per-sample joint
    distances), fractions by sample count.  ``Ms_nc_fraction``: start samples meeting the necessary
    condition (of all M_s samples); ``nc_arcs``: goal arcs meeting it with some start sample;
    ``gamma_g_nc_length_deg``: one lap of the goal arc of the first pair meeting it in scan order
    (start samples along M_s, then arcs; 0 when none); ``gamma_g_length_deg`` /
    ``window_length_deg`` / ``straight_path_share``: of the surface found (0, 0, None without one);
    ``paths_tried``, ``pairs_tried``; ``rejected_by_sound_check``: surfaces a plain vertex check
    would have accepted; ``rejections``: reason -> count of rejected (theta_s, window) pairs.

    For r >= 2 (:mod:`ftplan.solver.planning.redundant`) M_s and M_g are sampled, not traced:
    ``Ms_samples`` counts the start samples drawn (1 for a start configuration), the lengths of
    M_s and M_g and ``Mg_obstacle_free_fraction`` stay 0, ``Ms_nc_fraction`` is the share of the
    start configurations tried that have a goal configuration on every failure hyperplane, and
    ``gamma_g_*`` describe the goal curve of :mod:`ftplan.solver.planning.goal_curve`."""

    Ms_length_deg: float = 0.0
    Mg_length_deg: float = 0.0
    Ms_samples: int = 0
    Ms_obstacle_free_fraction: float = 0.0
    Mg_obstacle_free_fraction: float = 0.0
    Ms_nc_fraction: float = 0.0
    gamma_g_length_deg: float = 0.0
    window_length_deg: float = 0.0
    straight_path_share: float | None = None
    paths_tried: int = 0
    pairs_tried: int = 0
    rejected_by_sound_check: int = 0
    nc_arcs: int = 0
    gamma_g_nc_length_deg: float = 0.0
    rejections: dict[str, int] = field(default_factory=dict)
    #: with joint constraints: the first way a candidate nominal path left them (a sentence of
    #: :func:`ftplan.solver.planning.joint_box.describe`; not in :meth:`to_dict`, the plan's reason says it)
    box_violation: str | None = None

    @property
    def nc_holds(self) -> bool:
        """Some collision-free start configuration meets the necessary condition ([ft-path-planning], eq. (6))."""
        return self.Ms_nc_fraction > 0

    def reject(self, why: str, count: int = 1) -> None:
        """Count ``count`` rejected (theta_s, window) pairs under reason ``why``."""
        self.rejections[why] = self.rejections.get(why, 0) + count

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "Ms_length_deg": self.Ms_length_deg,
            "Mg_length_deg": self.Mg_length_deg,
            "Ms_samples": self.Ms_samples,
            "Ms_obstacle_free_fraction": self.Ms_obstacle_free_fraction,
            "Mg_obstacle_free_fraction": self.Mg_obstacle_free_fraction,
            "Ms_nc_fraction": self.Ms_nc_fraction,
            "gamma_g_length_deg": self.gamma_g_length_deg,
            "window_length_deg": self.window_length_deg,
            "straight_path_share": self.straight_path_share,
            "paths_tried": self.paths_tried,
            "pairs_tried": self.pairs_tried,
            "rejected_by_sound_check": self.rejected_by_sound_check,
            "method": "surface",
            "nc_arcs": self.nc_arcs,
            "gamma_g_nc_length_deg": self.gamma_g_nc_length_deg,
        }
        if self.rejections:
            out["rejections"] = dict(self.rejections)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SurfaceStats:
        """The inverse of :meth:`to_dict` (e.g. for the partial stats a time-budget error carries);
        missing keys keep their defaults."""
        names = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in names}
        if "rejections" in kw:
            kw["rejections"] = dict(kw["rejections"])
        return cls(**kw)


@dataclass
class CompleteStats:
    """Figures of the complete method: cell size [deg], grid shape, the largest displacement margin
    of a link over the cells [length] (link 3's, :func:`ftplan.solver.planning.grid.link_margins`),
    shares of free cells and of F, goal transversals kept, start/goal/path cell counts, and the
    largest chord sag of the traced goal manifold [rad] (None before it is measured)."""

    resolution_deg: float
    grid: tuple[int, ...]
    margin: float
    free_fraction: float = 0.0
    F_fraction: float = 0.0
    transversals: int = 0
    start_cells: int = 0
    goal_cells: int = 0
    path_cells: int = 0
    goal_chord_sag_rad: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": "complete",
            "resolution_deg": self.resolution_deg,
            "grid": list(self.grid),
            "margin": self.margin,
            "free_fraction": self.free_fraction,
            "F_fraction": self.F_fraction,
            "transversals": self.transversals,
            "start_cells": self.start_cells,
            "goal_cells": self.goal_cells,
            "path_cells": self.path_cells,
        }
        if self.goal_chord_sag_rad is not None:
            out["goal_chord_sag_rad"] = self.goal_chord_sag_rad
        return out


@dataclass(frozen=True)
class Infeasibility:
    """A proof that no failure-tolerant path exists (:mod:`ftplan.solver.planning.infeasible`): the
    grid it used (``resolution_deg`` [deg], the largest link displacement margin ``margin``
    [length]), its ``kind`` (``"start_slice"``: every start cell fails the slice test of some
    joint; ``"disconnected"``: the possibly failure tolerant cells do not join start and goal), for
    the slice kind the share of the possibly-free start cells each refuting joint refutes
    (``joint_shares``, 0-based joint -> share in [0, 1]; a cell may be refuted by several joints),
    and a sentence saying so (``reason``)."""

    resolution_deg: float
    margin: float
    kind: str
    joint_shares: dict[int, float]
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "resolution_deg": self.resolution_deg,
            "margin": self.margin,
            "kind": self.kind,
            "joint_shares": {str(j): s for j, s in sorted(self.joint_shares.items())},
        }


@dataclass
class PlanStats:
    """Statistics of a plan: the method that produced it, the surface pipeline's figures (for a
    complete plan after ``method="auto"``: those of the surface attempt; None for
    ``method="complete"``) and the complete method's figures (None for a surface plan);
    ``infeasibility``: the proof that no failure-tolerant path exists, when ``method="auto"`` found
    one (the status stays ``no_failure_surface``)."""

    method: Method
    surface: SurfaceStats | None = None
    complete: CompleteStats | None = None
    infeasibility: Infeasibility | None = None

    def to_dict(self) -> dict[str, Any]:
        """The service's ``stats`` object: the surface figures for a surface plan; the complete
        figures, plus ``surface_stats`` after a surface attempt and ``proven_infeasible`` after an
        infeasibility proof, for a complete plan."""
        if self.method == "surface":
            return self.surface.to_dict() if self.surface is not None else {"method": "surface"}
        out: dict[str, Any] = self.complete.to_dict() if self.complete is not None else {"method": "complete"}
        if self.surface is not None:
            out["surface_stats"] = self.surface.to_dict()
        if self.infeasibility is not None:
            out["proven_infeasible"] = self.infeasibility.to_dict()
        return out


# -------------------------------------------------------------------------------- diagnosis
@dataclass(frozen=True)
class FailedJoint:
    """A single locked-joint failure that loses the goal: joint ``joint`` (0-based) locked at
    ``locked_value_rad`` [rad] (its value in the diagnosed start configuration), and why
    (:data:`LockReason`)."""

    joint: int
    locked_value_rad: float
    reason: LockReason


@dataclass(frozen=True)
class Diagnosis:
    """Why a plan is not guaranteed, in fields (the plan's ``reason`` says the same in a sentence).

    ``step``: where the pipeline stopped; ``start_configuration`` [rad]: the start configuration
    that came closest to the path-planning paper's necessary condition (eq. (6): every failure hyperplane
    ``H_j(theta_s) = {theta_j = theta_s,j}`` meets one collision-free part of the goal self-motion
    manifold), i.e. the one whose hyperplanes meet the most joints on one part (None when no start
    configuration is collision-free); ``failed_joints``: the joints whose hyperplane misses that
    part; ``blocking_obstacles``: indices of the obstacles that block (the collision-free parts,
    the crossings of an ``in_collision`` joint, or the last candidate surface: the obstacle nearest
    to the arm at the least clear configuration of that surface's straight fan); ``self_collision``:
    the arm's own links block there; ``rejection``: for ``step="sufficient"``, why the last
    candidate surface was rejected (a key of ``SurfaceStats.rejections``)."""

    step: DiagnosisStep
    start_configuration: np.ndarray | None = None
    failed_joints: tuple[FailedJoint, ...] = ()
    blocking_obstacles: tuple[int, ...] = ()
    self_collision: bool = False
    rejection: str | None = None


# ---------------------------------------------------------------------------------- results
@dataclass
class CompleteData:
    """What the complete method's recovery needs: the grid, the free cells, F, the goal
    transversals, the goal's task parameter, the margin and the nominal cell path."""

    grid: Grid
    free: np.ndarray
    F: np.ndarray
    transversals: list[Transversal]
    xp: np.ndarray
    margin: float
    path_cells: np.ndarray
    #: per (joint, layer): the layer's free cells and their component labels, computed by the first
    #: recovery that needs them (a cache: recoveries of the same layer share one labelling)
    layers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False, compare=False)


@dataclass
class Plan:
    """Result of :func:`ftplan.solver.planning.plan` (radians; paths in one continuous chart:
    continuous joints may leave ``[-pi, pi)`` so that consecutive configurations stay close).
    ``surface`` is the proof of a guaranteed surface plan, ``complete`` that of a guaranteed
    complete plan; ``timings_ms`` per step [ms] (``reposition``: the suggestion after a start
    configuration failed the necessary condition; ``total``: the whole request); ``environment``: the obstacles and the robot's
    collision model the proofs used.  Plans may be shared (cached): do not mutate."""

    status: Status
    reason: str
    start_configuration: np.ndarray | None
    goal_configuration: np.ndarray | None
    path: np.ndarray
    goal_segment: np.ndarray
    failure_box: np.ndarray | None
    surface: Surface | None
    stats: PlanStats
    timings_ms: dict[str, float]
    robot: Robot = field(repr=False)
    goal: np.ndarray = field(repr=False)
    environment: Environment = field(repr=False)
    options: PlanOptions = field(repr=False, default_factory=PlanOptions)
    complete: CompleteData | None = field(repr=False, default=None)
    #: why a plan that is not guaranteed is not (None for a guaranteed plan)
    diagnosis: Diagnosis | None = None
    #: the repositioning self-motion: suggested (a plan from a start configuration whose necessary
    #: condition fails), or ``applied`` (the path's first segment, :mod:`ftplan.solver.planning.reposition`)
    reposition: Reposition | None = None


@dataclass
class Reposition:
    """A suggested self-motion from the given start configuration: ``path`` (R, n) along ``M_s``
    from ``theta_0`` to ``configuration`` (in ``theta_0``'s chart), ``guaranteed_from_there``: a
    plan from ``configuration`` is guaranteed (``plan``, None when not tried), ``covered``: a
    failure during the self-motion is proven recoverable (``runs[j]``: the goal run G of joint j,
    ordered by increasing ``theta_j``), ``applied``: the plan includes the self-motion."""

    path: np.ndarray
    configuration: np.ndarray
    guaranteed_from_there: bool
    covered: bool
    plan: Plan | None
    runs: list[np.ndarray]
    applied: bool = False

    @property
    def length_rad(self) -> float:
        """Joint-space length of the self-motion [rad]."""
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())


@dataclass
class Recovery:
    """A recovery after joint ``locked_joint`` locks at ``locked_value`` [rad]: a dense,
    collision-free path with that joint constant, ending at a goal configuration whose task error
    is ``goal_error`` [length].  ``route`` says how it was found: ``"surface"`` (the plan's proof:
    the surface's level set, the trivial correction, the complete method's free cells or the
    self-motion of a repositioning) or ``"shortcut"`` (r >= 2: a straight locked-joint motion to a
    goal configuration, shorter than the surface's and proven by the same sound motion check)."""

    locked_joint: int
    locked_value: float
    path: np.ndarray
    goal_error: float
    route: Literal["surface", "shortcut"] = "surface"
