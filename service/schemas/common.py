"""Types every resource shares: strict numbers, angles, the robot descriptions, task vectors and
configurations, obstacles and planning scenes, and the size caps."""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Strict, Tag

from ftplan.solver.units import MAX_JOINTS, PRESET_NAMES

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


class RequestModel(BaseModel):
    model_config = ConfigDict(extra="forbid")


#: deepest nesting of a planning scene mapping (a moveit_msgs/PlanningScene nests about 8 levels)
MAX_SCENE_DEPTH = 32


def _shallow(value: dict[str, Any]) -> dict[str, Any]:
    """Refuse a mapping nested deeper than :data:`MAX_SCENE_DEPTH` (walked without recursion, so a
    deep document is an error that says so, not a recursion failure later)."""
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_SCENE_DEPTH:
            raise ValueError(f"the planning scene is nested more than {MAX_SCENE_DEPTH} levels deep")
        if isinstance(node, dict):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, depth + 1) for v in node)
    return value


#: a moveit_msgs/PlanningScene as a JSON mapping (its fields are read by the solver's scene import),
#: or as the text of a scene file: JSON, MoveIt's .scene format (RViz "Export"), or YAML with one or
#: more documents (``ros2 topic echo`` output; the last document is taken)
SceneMapping = Annotated[dict[str, Any], AfterValidator(_shallow)] | Annotated[
    str, Field(max_length=20_000_000, description="scene text: JSON, a MoveIt .scene file, or YAML (the last of several documents)")
]


class BasePose(RequestModel):
    """The robot base's pose in a scene's ``world`` frame: objects given in ``world`` are moved into
    the base frame by its inverse (without it, the base stands at the world's origin)."""

    position: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    orientation: Annotated[list[Finite], Field(min_length=4, max_length=4, description="quaternion [x, y, z, w]")] = [0.0, 0.0, 0.0, 1.0]


# ------------------------------------------------------------------------------------ robots
JointLimit = Annotated[list[Angle], Field(min_length=2, max_length=2)]


class PresetRobot(RequestModel):
    """A robot by preset name (see ``GET /v1/robots`` or ``ftplan robots``), with its default task
    or another one it takes (the 7-joint arms: pose, position or axis)."""

    preset: PresetName
    task: Literal["position", "pose", "axis"] | None = Field(default=None, description="the task; default: the preset's own")


class PlanarRobot(RequestModel):
    """A planar chain of revolute joints, base at the origin."""

    type: Literal["planar"]
    link_lengths: Annotated[list[Positive], Field(min_length=2, max_length=MAX_JOINTS)]
    joint_limits: Annotated[list[JointLimit | None], Field(max_length=MAX_JOINTS)] | None = Field(
        default=None, description="[lo, hi] in radians, or null for a continuous joint; null: all continuous"
    )
    task: Literal["position", "pose"] = "position"
    link_radii: Annotated[list[Annotated[Num, Field(allow_inf_nan=False, ge=0, le=MAX_COORD)]], Field(max_length=MAX_JOINTS)] | None = None


class DHLinkModel(RequestModel):
    """One revolute DH link: lengths in the robot's unit, angles in radians."""

    a: Finite
    alpha: Angle
    d: Finite
    offset: Angle = 0.0


class DHRobot(RequestModel):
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


class URDFRobot(RequestModel):
    """A chain read from a URDF: revolute and continuous joints from ``base_link`` to ``tip_link``
    are the arm's joints (fixed joints folded in; links hanging off the chain move with their
    parent); each link's ``<collision>`` primitives are its collision model, covered conservatively
    by capsules.  Mesh collision geometry comes in ``meshes``: each file's bytes in base64, keyed by its
    filename exactly as the URDF writes it (``package://robot/meshes/link1.stl``); the request body cap
    (``FTPLAN_MAX_BODY_BYTES``) bounds their size."""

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
    meshes: Annotated[dict[Annotated[str, Field(max_length=1000)], str], Field(max_length=500)] | None = Field(
        default=None,
        description="collision mesh files (STL, OBJ, DAE, PLY, OFF) in base64, keyed by the filename exactly as written in the URDF",
    )
    mesh_fit: Literal["slabs", "split"] = Field(
        default="slabs",
        description="how each collision mesh is covered by capsules: 'slabs' (4 capsules on principal-axis slabs; fast, coarse) or "
        "'split' (up to 8 capsules from recursive plane splits; much tighter, about 1-4 s of fitting per mesh of a few thousand "
        "triangles, remembered by the worker)",
    )


#: a registered robot's id: the first 32 hex digits of the SHA-256 of its canonical description
RobotId = Annotated[str, Field(pattern=r"^[0-9a-f]{32}$", description="the id POST /v1/robots answered")]


class RegisteredRobot(RequestModel):
    """A robot registered with ``POST /v1/robots``, by its id (its collision model and kernels were
    built at registration)."""

    robot_id: RobotId


def _robot_kind(v) -> str | None:
    if isinstance(v, dict):
        return "preset" if "preset" in v else "registered" if "robot_id" in v else v.get("type")
    if isinstance(v, RegisteredRobot):
        return "registered"
    return "preset" if isinstance(v, PresetRobot) else getattr(v, "type", None)


#: the tags of :data:`RobotSpec` (what :func:`_robot_kind` answers)
ROBOT_TAGS = Literal["preset", "registered", "planar", "dh", "urdf"]
RobotSpec = Annotated[
    Annotated[PresetRobot, Tag("preset")]
    | Annotated[RegisteredRobot, Tag("registered")]
    | Annotated[PlanarRobot, Tag("planar")]
    | Annotated[DHRobot, Tag("dh")]
    | Annotated[URDFRobot, Tag("urdf")],
    Discriminator(_robot_kind, custom_error_type="robot",
                  custom_error_message='robot needs "preset", "robot_id", or "type": "planar" | "dh" | "urdf"'),
]
#: what can be registered: a robot given in full
RobotDescription = Annotated[
    Annotated[PlanarRobot, Tag("planar")] | Annotated[DHRobot, Tag("dh")] | Annotated[URDFRobot, Tag("urdf")],
    Discriminator(_robot_kind, custom_error_type="robot",
                  custom_error_message='a registration needs a robot in full: "type": "planar" | "dh" | "urdf"'),
]

TaskVector = Annotated[list[Finite], Field(min_length=2, max_length=6)]
Configuration = Annotated[list[Angle], Field(min_length=2, max_length=MAX_JOINTS)]
Interval = Annotated[list[Num], Field(min_length=2, max_length=2, description="[lo, hi] radians, lo <= hi")]

# ------------------------------------------------------------------------------- planning
MAX_OBSTACLES = 500


class CircleObstacle(RequestModel):
    """A disk in the plane of a planar arm."""

    type: Literal["circle"]
    center: Annotated[list[Finite], Field(min_length=2, max_length=2)]
    radius: Positive


class SphereObstacle(RequestModel):
    """A ball around a spatial arm."""

    type: Literal["sphere"]
    center: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    radius: Positive


NonNegative = Annotated[Num, Field(allow_inf_nan=False, ge=0.0, le=MAX_COORD)]
#: a quaternion [x, y, z, w] (normalised by the solver; the zero quaternion is refused)
Quaternion = Annotated[list[Finite], Field(min_length=4, max_length=4, description="[x, y, z, w], normalised; default identity")]


class BoxObstacle(RequestModel):
    """A solid box: 3-D (``center`` [x, y, z], ``half_extents`` [hx, hy, hz], ``orientation``) or a
    rectangle of a planar scene (``center`` [x, y], ``half_extents`` [hx, hy], ``angle`` in radians)."""

    type: Literal["box"]
    center: Annotated[list[Finite], Field(min_length=2, max_length=3)]
    half_extents: Annotated[list[NonNegative], Field(min_length=2, max_length=3)]
    orientation: Quaternion | None = Field(default=None, description="3-D boxes only")
    angle: Angle | None = Field(default=None, description="2-D boxes only: radians, counter-clockwise from the x axis")


class CylinderObstacle(RequestModel):
    """A solid cylinder: ``length`` is the full height along its local z axis."""

    type: Literal["cylinder"]
    center: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    radius: NonNegative
    length: NonNegative
    orientation: Quaternion | None = None


class CapsuleObstacle(RequestModel):
    """A solid capsule: the points within ``radius`` of a core segment of ``length`` along the local z axis."""

    type: Literal["capsule"]
    center: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    radius: NonNegative
    length: NonNegative
    orientation: Quaternion | None = None


#: an obstacle of a request or an answer: one schema class per obstacle ``type`` of the solver's shape
#: registry (:data:`ftplan.solver.geometry.shapes.SHAPE_KINDS`; tests/solver/geometry/test_shape_registry.py checks the two
#: agree), converted by :func:`ftplan.solver.geometry.shapes.shape_from_dict` / ``shape_to_dict``
Obstacle = Annotated[
    CircleObstacle | SphereObstacle | BoxObstacle | CylinderObstacle | CapsuleObstacle, Field(discriminator="type")
]
#: obstacle ``type`` -> its schema class (the members of :data:`Obstacle`)
OBSTACLE_MODELS: dict[str, type[RequestModel]] = {get_args(m.model_fields["type"].annotation)[0]: m for m in get_args(get_args(Obstacle)[0])}
#: most primitives a MoveIt scene of a plan request may hold
MAX_SCENE_OBSTACLES = 2_000
#: most failures of one recovery request
MAX_FAILURES = 100
