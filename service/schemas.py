"""Request and response models (pydantic v2), one pair per operation.

The command line and the HTTP API serve these models unchanged.  Validation happens here, at the
boundary: sizes are capped, numbers must be finite, angles are radians; the solver then receives
clean arrays.  Numbers are strict: a JSON number (an integer is accepted where a float is asked
for), never a string such as ``"150"`` or a boolean.
"""

from __future__ import annotations

from typing import Annotated, Literal

from ftplan.solver.units import MAX_JOINTS, PRESET_NAMES
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Strict, Tag

#: a strict number: ints and floats, no strings or booleans (pydantic's strict float accepts ints)
Num = Annotated[float, Strict()]
#: a strict integer: no strings, booleans or floats
Int = Annotated[int, Strict()]

#: the preset names, defined once in the solver (mypy cannot read a Literal built from a tuple)
PresetName = Literal[PRESET_NAMES]  # type: ignore[valid-type]

#: every length and coordinate is bounded so that no computation can overflow
MAX_COORD = 1e6
Finite = Annotated[Num, Field(allow_inf_nan=False, ge=-MAX_COORD, le=MAX_COORD)]
Angle = Annotated[Num, Field(allow_inf_nan=False, ge=-100.0, le=100.0, description="radians")]
Positive = Annotated[Num, Field(allow_inf_nan=False, ge=1e-6, le=MAX_COORD)]

MAX_TASK_POINTS = 100
MAX_CONFIGURATIONS = 10_000
MAX_GRID = 200

StepDeg = Annotated[
    Num,
    Field(
        allow_inf_nan=False,
        ge=0.25,
        le=10.0,
        description="joint-space step along the manifold, in degrees (a figure setting, not an angle input)",
    ),
]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


# ------------------------------------------------------------------------------------ robots
JointLimit = Annotated[list[Angle], Field(min_length=2, max_length=2)]


class PresetRobot(_Model):
    """A robot by preset name (see ``GET /v1/robots`` or ``ftplan robots``)."""

    preset: PresetName


class PlanarRobot(_Model):
    """A planar chain of revolute joints, base at the origin."""

    type: Literal["planar"]
    link_lengths: Annotated[list[Positive], Field(min_length=2, max_length=MAX_JOINTS)]
    joint_limits: Annotated[list[JointLimit | None], Field(max_length=MAX_JOINTS)] | None = Field(
        default=None, description="[lo, hi] in radians, or null for a continuous joint; null: all continuous"
    )
    task: Literal["position", "pose"] = "position"
    link_radii: Annotated[list[Annotated[Num, Field(allow_inf_nan=False, ge=0, le=MAX_COORD)]], Field(max_length=MAX_JOINTS)] | None = None


class DHLinkModel(_Model):
    """One revolute DH link: lengths in the robot's unit, angles in radians."""

    a: Finite
    alpha: Angle
    d: Finite
    offset: Angle = 0.0


class DHRobot(_Model):
    """A spatial chain from Denavit-Hartenberg parameters."""

    type: Literal["dh"]
    convention: Literal["standard", "modified"] = "standard"
    links: Annotated[list[DHLinkModel], Field(min_length=4, max_length=MAX_JOINTS)]
    tool: Annotated[list[Finite], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    joint_limits: Annotated[list[JointLimit | None], Field(max_length=MAX_JOINTS)] | None = None
    task: Literal["position", "pose", "axis"] = Field(
        default="position", description='"axis": tool point and unit direction of the tool z-axis, [x, y, z, ux, uy, uz] (m = 5)'
    )
    link_radii: Annotated[list[Annotated[Num, Field(allow_inf_nan=False, ge=0, le=MAX_COORD)]], Field(max_length=MAX_JOINTS + 1)] | None = (
        None
    )


LinkName = Annotated[str, Field(min_length=1, max_length=200)]


class URDFRobot(_Model):
    """A chain read from a URDF: revolute and continuous joints from ``base_link`` to ``tip_link``
    are the arm's joints (fixed joints folded in; links hanging off the chain move with their
    parent); each link's ``<collision>`` primitives are its collision model, covered conservatively
    by capsules.  Meshes cannot be read over HTTP: give primitives (or a spherized URDF) instead."""

    type: Literal["urdf"]
    urdf: Annotated[str, Field(min_length=1, max_length=2_000_000, description="the URDF text (XML)")]
    base_link: LinkName
    tip_link: LinkName
    task: Literal["position", "pose", "axis"] = "position"
    tool: Annotated[list[Finite], Field(min_length=3, max_length=3, description="tool point in the tip link's frame")] = [0.0, 0.0, 0.0]
    joint_limits: Annotated[list[JointLimit | None], Field(max_length=MAX_JOINTS)] | None = Field(
        default=None, description="override of the URDF's limits, one per chain joint ([lo, hi] radians or null: continuous)"
    )
    allowed_collisions: Annotated[list[Annotated[list[LinkName], Field(min_length=2, max_length=2)]], Field(max_length=5000)] = Field(
        default=[], description="link pairs that may touch (not checked for self-collision)"
    )
    srdf: Annotated[str, Field(max_length=1_000_000, description="SRDF text; its disable_collisions pairs are allowed pairs")] | None = None


def _robot_kind(v) -> str | None:
    if isinstance(v, dict):
        return "preset" if "preset" in v else v.get("type")
    return "preset" if isinstance(v, PresetRobot) else getattr(v, "type", None)


RobotSpec = Annotated[
    Annotated[PresetRobot, Tag("preset")]
    | Annotated[PlanarRobot, Tag("planar")]
    | Annotated[DHRobot, Tag("dh")]
    | Annotated[URDFRobot, Tag("urdf")],
    Discriminator(_robot_kind, custom_error_type="robot", custom_error_message='robot needs "preset", or "type": "planar" | "dh" | "urdf"'),
]

TaskVector = Annotated[list[Finite], Field(min_length=2, max_length=6)]
Configuration = Annotated[list[Angle], Field(min_length=2, max_length=MAX_JOINTS)]
Interval = Annotated[list[Num], Field(min_length=2, max_length=2, description="[lo, hi] radians, lo <= hi")]


# ------------------------------------------------------------------------------ self-motion
class SelfMotionRequest(_Model):
    robot: RobotSpec
    target: TaskVector
    step_deg: StepDeg = 2.0
    refine_bounds: bool = Field(default=True, description="refine the bounding boxes with the NLP")


class ComponentOut(BaseModel):
    closed: bool
    dimension: int
    length_deg: float
    samples: list[list[float]]
    bounds: list[Interval]
    bounds_refined: bool = Field(description="every extremum refined by IPOPT (else: the sampled extreme)")
    max_error: float


class SelfMotionResponse(BaseModel):
    components: list[ComponentOut]
    total_length_deg: float
    timing_ms: float


# ------------------------------------------------------------------------ failure tolerance
class FailureToleranceRequest(_Model):
    robot: RobotSpec
    configurations: Annotated[list[Configuration], Field(min_length=1, max_length=MAX_CONFIGURATIONS)]


class FailureToleranceResponse(BaseModel):
    k_fm: list[float]
    per_joint: list[list[float]]
    worst_joint: list[int] = Field(description="0-based index of the joint whose failure is worst")
    timing_ms: float


# ------------------------------------------------------------------------ joint constraints
class JointConstraintsRequest(_Model):
    robot: RobotSpec
    task_points: Annotated[list[TaskVector], Field(min_length=1, max_length=MAX_TASK_POINTS)]
    step_deg: StepDeg = 2.0


class PointOut(BaseModel):
    bounds: list[Interval]
    coverage: list[list[Interval]] = Field(description="per joint, the union of the components' ranges")
    components: list[list[Interval]]
    k_fm_max: float
    k_fm_min: float


class JointConstraintsResponse(BaseModel):
    per_point: list[PointOut]
    constraints: list[Interval] | None
    feasible: bool
    witnesses: list[list[float] | None]
    margins: list[float | None] = Field(description="distance of each witness from the nearest constraint face, rad")
    unreachable: list[int]
    ranking: list[int] = Field(description="task point indices, most failure tolerant (best k_fm) first")
    reason: str
    timing_ms: float


# --------------------------------------------------------------------------- workspace map
class WorkspaceMapRequest(_Model):
    robot: RobotSpec
    x_range: Annotated[list[Finite], Field(min_length=2, max_length=2)]
    y_range: Annotated[list[Finite], Field(min_length=2, max_length=2)]
    nx: Annotated[Int, Field(ge=1, le=MAX_GRID)] = 21
    ny: Annotated[Int, Field(ge=1, le=MAX_GRID)] = 21
    step_deg: StepDeg = 2.0
    refine_bounds: bool = False


class WorkspaceMapResponse(BaseModel):
    x: list[float]
    y: list[float]
    best_k_fm: list[list[float | None]] = Field(description="[iy][ix]; null where unreachable")
    box_size: list[list[float | None]] = Field(description="sum of joint ranges of the bounding box, rad")
    timing_ms: float


# ----------------------------------------------------------------------------------- robots
class RobotInfo(BaseModel):
    name: str
    description: str
    parameters: dict


class RobotsResponse(BaseModel):
    robots: list[RobotInfo]


# ------------------------------------------------------------------------------- planning
MAX_OBSTACLES = 500


class CircleObstacle(_Model):
    """A disk in the plane of a planar arm."""

    type: Literal["circle"]
    center: Annotated[list[Finite], Field(min_length=2, max_length=2)]
    radius: Positive


class SphereObstacle(_Model):
    """A ball around a spatial arm."""

    type: Literal["sphere"]
    center: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    radius: Positive


NonNegative = Annotated[Num, Field(allow_inf_nan=False, ge=0.0, le=MAX_COORD)]
#: a quaternion [x, y, z, w] (normalised by the solver; the zero quaternion is refused)
Quaternion = Annotated[list[Finite], Field(min_length=4, max_length=4, description="[x, y, z, w], normalised; default identity")]


class BoxObstacle(_Model):
    """A solid box: 3-D (``center`` [x, y, z], ``half_extents`` [hx, hy, hz], ``orientation``) or a
    rectangle of a planar scene (``center`` [x, y], ``half_extents`` [hx, hy], ``angle`` in radians)."""

    type: Literal["box"]
    center: Annotated[list[Finite], Field(min_length=2, max_length=3)]
    half_extents: Annotated[list[NonNegative], Field(min_length=2, max_length=3)]
    orientation: Quaternion | None = Field(default=None, description="3-D boxes only")
    angle: Angle | None = Field(default=None, description="2-D boxes only: radians, counter-clockwise from the x axis")


class CylinderObstacle(_Model):
    """A solid cylinder: ``length`` is the full height along its local z axis."""

    type: Literal["cylinder"]
    center: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    radius: NonNegative
    length: NonNegative
    orientation: Quaternion | None = None


class CapsuleObstacle(_Model):
    """A solid capsule: the points within ``radius`` of a core segment of ``length`` along the local z axis."""

    type: Literal["capsule"]
    center: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    radius: NonNegative
    length: NonNegative
    orientation: Quaternion | None = None


Obstacle = Annotated[
    CircleObstacle | SphereObstacle | BoxObstacle | CylinderObstacle | CapsuleObstacle, Field(discriminator="type")
]
#: most primitives a MoveIt scene of a plan request may hold
MAX_SCENE_OBSTACLES = 2_000
#: most failures of one recovery request
MAX_FAILURES = 100


class PlanOptionsModel(_Model):
    step_deg: StepDeg = 2.0
    time_limit_s: Annotated[Num, Field(allow_inf_nan=False, gt=0, le=600, description="seconds")] = 10.0
    include_surface: bool = Field(default=False, description="return the fan of paths that forms the failure surface")
    max_pairs: Annotated[Int, Field(ge=1, le=10_000, description="(start, goal segment) pairs tried at most")] = 50
    method: Literal["surface", "complete", "auto"] = Field(
        default="auto",
        description="surface: 002's failure surface; complete: resolution-complete grid search; "
        "auto: the surface first, the complete search when no surface is found although the necessary condition holds",
    )
    resolution_deg: Annotated[Num, Field(allow_inf_nan=False, ge=1.5, le=10.0, description="grid of the complete search, degrees")] = 2.0


class PlanRequest(_Model):
    robot: RobotSpec
    start: TaskVector | None = Field(default=None, description="start task point; exactly one of start and start_configuration")
    start_configuration: Configuration | None = Field(
        default=None, description="plan from this joint state (radians) instead of from start"
    )
    goal: TaskVector
    obstacles: Annotated[list[Obstacle], Field(max_length=MAX_OBSTACLES)] = []
    moveit_scene: dict | None = Field(
        default=None,
        description="a moveit_msgs/PlanningScene as a mapping (boxes, spheres, cylinders; its allowed collision matrix), "
        f"instead of obstacles; at most {MAX_SCENE_OBSTACLES} primitives",
    )
    options: PlanOptionsModel = PlanOptionsModel()


class SurfaceOut(BaseModel):
    paths: list[list[list[float]]] = Field(description="the fan: one path per goal-segment node, matching parameters")
    straight: list[bool]
    nodes: list[list[float]]
    crossing: list[int] = Field(description="per node: the joint whose failure hyperplane it lies on, or -1")
    nominal: int


class PlanResponse(BaseModel):
    status: Literal["guaranteed", "necessary_condition_failed", "no_failure_surface"]
    method: Literal["surface", "complete"] = Field(description="the method that produced this answer")
    reason: str
    start_configuration: list[float] | None
    goal_configuration: list[float] | None
    path: list[list[float]]
    goal_segment: list[list[float]]
    failure_box: list[Interval] | None
    surface: SurfaceOut | None
    stats: dict
    timings_ms: dict[str, float]




class Failure(_Model):
    joint: Annotated[Int, Field(ge=0, le=MAX_JOINTS - 1, description="0-based index of the locked joint")]
    at: Annotated[Num, Field(allow_inf_nan=False, ge=0.0, le=1.0, description="fraction of the nominal path (arc length)")] | None = None
    configuration: Configuration | None = None


class RecoveryRequest(PlanRequest):
    failure: Failure | None = Field(default=None, description="one failure; exactly one of failure and failures")
    failures: Annotated[list[Failure], Field(min_length=1, max_length=MAX_FAILURES)] | None = Field(
        default=None, description="several failures, answered {\"recoveries\": [...]} in order"
    )


class RecoveryResponse(BaseModel):
    locked_joint: int
    locked_value: float
    path: list[list[float]]
    goal_error: float = Field(description="task error of the last configuration, in the robot's length unit")


class RecoveriesResponse(BaseModel):
    recoveries: list[RecoveryResponse] = Field(description="one recovery per failure of the request, in order")


class PlanWorkspaceFigure(BaseModel):
    """What the workspace figure of a planar plan needs, computed in the worker (not part of the
    HTTP API: the API answers the figure itself)."""

    plan: PlanResponse
    reach: float = Field(description="sum of the link lengths")
    poses: list[list[list[float]]] = Field(description="joint points (base ... tool) of up to 12 poses along the path")
    tip_path: list[list[float]] = Field(description="the tool point at every configuration of the path")


class ArmSweep(BaseModel):
    """The arm along a path, for a 3-D figure (worker to server, not part of the HTTP API)."""

    poses: list[list[list[list[float]]]] = Field(description="(P, E, 2, 3) capsule core ends of the collision model at P poses")
    tool_path: list[list[float]] = Field(description="the tool point at every configuration of the path")


class SpatialScene(BaseModel):
    """What the 3-D figure of a spatial plan and its recoveries needs (not part of the HTTP API)."""

    links: list[str] = Field(description="the link of each collision element")
    radii: list[float] = Field(description="the radius of each collision element")
    joint_names: list[str]
    reach: float
    obstacles: list[CircleObstacle | SphereObstacle | BoxObstacle | CylinderObstacle | CapsuleObstacle]
    nominal: ArmSweep
    recoveries: list[ArmSweep] = Field(default_factory=list)


class PlanFigure(BaseModel):
    """A plan, its recoveries (if asked) and, for a spatial arm, its 3-D scene: the data of the
    figures of /v1/plans (spatial arms) and /v1/plans/recovery (not part of the HTTP API)."""

    plan: PlanResponse
    recoveries: list[RecoveryResponse] = Field(default_factory=list)
    spatial: SpatialScene | None = None


class SceneObstaclesResponse(BaseModel):
    """The ftplan obstacles of a MoveIt planning scene (``ftplan scene``)."""

    obstacles: list[Obstacle]
    names: list[str] = Field(description="the collision object id of each obstacle")
    allowed_collisions: list[list[str]] = Field(description="name pairs the allowed collision matrix lets touch")
    frame: str


# ------------------------------------------------------------------------------ generated cells
class CellRequest(_Model):
    """A generated work cell for a spatial arm (:func:`ftplan.solver.cells.generate_cell`)."""

    robot: RobotSpec
    kind: Literal["table", "shelf", "bin", "wall"] = Field(description="what stands in front of the arm")
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="the random seed: the same request gives the same cell")
    goals: int = Field(default=4, ge=1, le=32, description="goal configurations wanted (fewer when hard to reach)")


class CellResponse(BaseModel):
    """The cell's obstacles (with names), a collision-free start joint state [rad], goal joint
    states [rad] and their task vectors for the robot's task: ready to paste into a plan request."""

    kind: str
    seed: int
    description: str
    obstacles: list[Obstacle]
    names: list[str] = Field(description="the name of each obstacle")
    start_configuration: list[float]
    goal_configurations: list[list[float]]
    goals: list[list[float]] = Field(description="the task vector of each goal configuration (the robot's task)")


# ------------------------------------------------------------------------------ trajectories
#: the shortest control period, seconds
MIN_DT = 1e-4
#: the most control steps a trajectory request may need in the worst case (checked by the operation)
MAX_TRAJECTORY_STEPS = 250_000

class TrajectoryFailure(_Model):
    joint: Annotated[Int, Field(ge=0, le=MAX_JOINTS - 1, description="0-based index of the joint that locks")]
    time: Annotated[Num, Field(allow_inf_nan=False, ge=0.0, le=1e4, description="seconds after the start")]


class TrajectoryRequest(_Model):
    """A simulated motion through critical task points inside joint constraints (000).  It carries
    no obstacles: the trajectory is not checked against a scene (see ``self_clearance`` in the
    response for the arm's own links)."""

    robot: RobotSpec
    task_points: Annotated[list[TaskVector], Field(min_length=1, max_length=MAX_TASK_POINTS)]
    constraints: Annotated[list[JointLimit], Field(max_length=MAX_JOINTS)] | None = Field(
        default=None, description="joint constraints [lo, hi] (rad); computed with joint-constraints when absent"
    )
    start_configuration: Configuration
    dt: Annotated[
        Num,
        Field(allow_inf_nan=False, ge=MIN_DT, le=0.5, description=f"control period, seconds (at least {MIN_DT:g} s; see MAX_TRAJECTORY_STEPS)"),
    ] = 0.01
    max_joint_speed: Annotated[Num, Field(allow_inf_nan=False, gt=0.0, le=100.0, description="rad/s")] = 1.0
    failure: TrajectoryFailure | None = None


class QPTimings(BaseModel):
    """Wall-clock times of the QP solves, microseconds: timings, which differ between identical requests."""

    median: float | None
    max: float | None


class TrajectoryResponse(BaseModel):
    """The simulated motion.  The controller keeps the joints inside the constraints and knows no
    obstacles: the trajectory is NOT checked against any scene (a request carries none), and the
    arm's self-collision is reported in ``self_clearance``, not avoided."""

    times: list[float]
    configurations: list[list[float]]
    positions: list[list[float]]
    task_errors: list[float]
    face_distance: list[float | None] = Field(description="rad; null when no face is in force")
    within_constraints: bool
    reached: list[bool]
    constraints: list[Interval] | None
    locked_joint: int | None
    locked_value: float | None
    lock_time: float | None
    notes: list[str]
    self_clearance: float | None = Field(
        default=None,
        description="smallest self-collision clearance of the collision model over the trajectory (dist - r_a - r_b over its "
                    "checked link pairs, robot length unit; <= 0: the links touch, and a note says when); null for arms "
                    "without self-collision pairs. Obstacles are not checked.",
    )
    timing_qp_us: QPTimings = Field(description="QP solve times (a timing: differs between identical requests, as timing_ms)")
    timing_ms: float


class VersionResponse(BaseModel):
    """``GET /v1/version``: the running service."""

    version: str = Field(description="the ftplan package version (pyproject.toml, installed metadata)")
    commit: str | None = Field(description="git commit of the running code (FTPLAN_GIT_COMMIT or the checkout HEAD); null when unknown")
    api: str = Field(description="the API version prefix served, e.g. v1")
