"""Read a MoveIt planning scene into a :class:`~.shapes.Scene` of primitive obstacles.

The input is a ``moveit_msgs/PlanningScene`` message as a dict (as from YAML or JSON, e.g.
``ros2 topic echo --once /monitored_planning_scene`` or a saved ``.scene`` converted to
YAML).  The fields read, with the message definitions they come from:

* ``PlanningScene.world`` (``moveit_msgs/PlanningSceneWorld``): ``collision_objects``;
  a non-empty ``octomap`` or ``attached_collision_objects`` is refused (not primitives).
* ``PlanningScene.robot_state.attached_collision_objects``: refused when non-empty
  (geometry carried by the robot is not a fixed obstacle).
* ``PlanningScene.is_diff``: a diff is relative to another scene, so it is refused.
* ``moveit_msgs/CollisionObject``: ``id``, ``header.frame_id``, ``pose`` (object pose,
  MoveIt >= 0.11 and ROS 2; the primitive poses are relative to it), ``primitives`` with
  ``primitive_poses``, ``operation`` (ADD = 0, REMOVE = 1, APPEND = 2, MOVE = 3, or the
  names); ``meshes`` and ``planes`` are refused.
* ``shape_msgs/SolidPrimitive``: ``type`` (BOX = 1, SPHERE = 2, CYLINDER = 3; CONE = 4 is
  refused; names accepted) and ``dimensions``: BOX [x, y, z] FULL side lengths (half
  extents are half of them), SPHERE [radius], CYLINDER [height, radius] (axis = local z).
* ``geometry_msgs/Pose``: ``position {x, y, z}``, ``orientation {x, y, z, w}``; as in MoveIt's
  PlanningScene::poseMsgToEigen, an all-zero quaternion (the ROS 1 default) means the
  identity and any other one is normalised.
* ``moveit_msgs/AllowedCollisionMatrix``: ``entry_names`` and ``entry_values[i].enabled[j]``
  (True = the pair may touch).  A pair is allowed only when both ``enabled[i][j]`` and
  ``enabled[j][i]`` are True; ``default_entry_names/values`` are ignored.  Both rules can
  only check more pairs than MoveIt would, never fewer.

Lengths are in the message's unit (metres), angles (quaternions) as given.
"""
from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
import yaml

from .errors import InvalidInputError
from .shapes import Box, Cylinder, Scene, Shape, Sphere

__all__ = ["scene_from_moveit", "load_scene_text", "AllowedPairs", "MAX_PRIMITIVES", "MAX_ACM_ENTRIES", "MAX_TEXT_CHARS"]

#: most primitives a scene may hold
MAX_PRIMITIVES = 10_000
#: most names an allowed collision matrix may have (its size is the square of this)
MAX_ACM_ENTRIES = 2_000
#: longest scene text accepted by :func:`load_scene_text`
MAX_TEXT_CHARS = 20_000_000

#: allowed collision pairs, each a sorted (name, name) tuple of two distinct names
AllowedPairs = frozenset[tuple[str, str]]

_TYPES = {1: "BOX", 2: "SPHERE", 3: "CYLINDER", 4: "CONE"}
_OPERATIONS = {0: "ADD", 1: "REMOVE", 2: "APPEND", 3: "MOVE"}
_BYTE_LITERAL = re.compile(r"^b'\\x0([0-3])'$")  # how rosidl prints a byte field
_Pose = tuple[np.ndarray, np.ndarray]  # position (3,), unit quaternion [x, y, z, w]


def _mapping(value: Any, what: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise InvalidInputError(f"{what} must be a mapping, got {type(value).__name__}")
    return value


def _sequence(value: Any, what: str) -> list:
    if value is None:
        return []
    if not isinstance(value, list | tuple):
        raise InvalidInputError(f"{what} must be a list, got {type(value).__name__}")
    return list(value)


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidInputError(f"{what} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise InvalidInputError(f"{what} must be finite, got {value!r}")
    return out


def _pose(value: Any, what: str) -> _Pose:
    """``geometry_msgs/Pose`` -> (position, unit quaternion); missing parts are the identity."""
    pose = _mapping(value, what)
    pos = _mapping(pose.get("position"), f"{what}.position")
    rot = _mapping(pose.get("orientation"), f"{what}.orientation")
    p = np.array([_number(pos.get(k, 0.0), f"{what}.position.{k}") for k in "xyz"])
    q = np.array([_number(rot.get(k, 1.0 if k == "w" else 0.0), f"{what}.orientation.{k}") for k in "xyzw"])
    norm = float(np.linalg.norm(q))
    if norm == 0.0:  # MoveIt's rule for an unset (all-zero) quaternion
        return p, np.array([0.0, 0.0, 0.0, 1.0])
    return p, q / norm


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v by the unit quaternion q = [x, y, z, w]: ``v + 2 u x (u x v + w v)``, u = (x, y, z)."""
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _compose(outer: _Pose, inner: _Pose) -> _Pose:
    """Pose ``outer * inner`` (inner given in outer's frame): position ``p_o + R_o p_i``,
    rotation the Hamilton product ``q_o q_i``."""
    (po, qo), (pi, qi) = outer, inner
    vo, wo, vi, wi = qo[:3], qo[3], qi[:3], qi[3]
    q = np.concatenate((wo * vi + wi * vo + np.cross(vo, vi), [wo * wi - vo @ vi]))
    return po + _rotate(qo, pi), q / np.linalg.norm(q)


def _primitive(prim: Any, pose: _Pose, what: str) -> Shape:
    prim = _mapping(prim, what)
    kind = prim.get("type")
    if isinstance(kind, str):
        kind = {v: k for k, v in _TYPES.items()}.get(kind.strip().upper(), kind)
    if kind == 4:
        raise InvalidInputError(f"{what} is a CONE: cones are not supported, give a box, sphere or cylinder")
    if isinstance(kind, bool) or kind not in _TYPES:
        raise InvalidInputError(f"{what} has type {prim.get('type')!r}: expected BOX (1), SPHERE (2) or CYLINDER (3)")
    raw = _sequence(prim.get("dimensions"), f"{what}.dimensions")
    need = {1: 3, 2: 1, 3: 2}[kind]
    if not need <= len(raw) <= 3:  # shape_msgs/SolidPrimitive: float64[<=3] dimensions
        raise InvalidInputError(f"{what} ({_TYPES[kind]}) needs {need} dimensions, got {len(raw)}")
    dims = [_number(v, f"{what}.dimensions[{i}]") for i, v in enumerate(raw)]
    if any(v < 0.0 for v in dims[:need]):
        raise InvalidInputError(f"{what} ({_TYPES[kind]}) has negative dimensions {dims[:need]}")
    center, q = pose
    if kind == 1:
        return Box(center, 0.5 * np.array(dims[:3]), q)
    if kind == 2:
        return Sphere(center, dims[0])
    return Cylinder(center, radius=dims[1], length=dims[0], orientation=q)


def _operation(value: Any, what: str) -> str:
    if value is None:
        return "ADD"
    if isinstance(value, str):
        m = _BYTE_LITERAL.match(value.strip())
        if m:
            value = int(m.group(1))
        elif len(value) == 1:
            value = ord(value)
        elif value.strip().upper() in _OPERATIONS.values():
            return value.strip().upper()
    if isinstance(value, bytes) and len(value) == 1:
        value = value[0]
    if isinstance(value, bool) or value not in _OPERATIONS:
        raise InvalidInputError(f"{what} has operation {value!r}: expected ADD (0), REMOVE (1), APPEND (2) or MOVE (3)")
    return _OPERATIONS[value]


def _inverse(pose: _Pose) -> _Pose:
    """Inverse pose: rotation the conjugate quaternion, position ``-R^T p``."""
    p, q = pose
    qc = np.concatenate((-q[:3], q[3:]))
    return -_rotate(qc, p), qc


def _collision_objects(world: dict) -> tuple[list[Shape], list[str], str]:
    """Apply the collision objects' operations in order; shapes posed in the objects' frame.

    Each object keeps its pose and its primitives' poses in the frame (so APPEND places new
    primitives by the pose of its own message, and MOVE carries the primitives along by
    ``new_pose * old_pose^-1``, as MoveIt does)."""
    objects: dict[str, tuple[_Pose, list[tuple[Any, _Pose, str]]]] = {}
    frames: dict[str, str] = {}
    count = 0
    for i, raw in enumerate(_sequence(world.get("collision_objects"), "world.collision_objects")):
        obj = _mapping(raw, f"world.collision_objects[{i}]")
        oid = str(obj.get("id", ""))
        name = f"object '{oid}'" if oid else f"world.collision_objects[{i}]"
        for part in ("meshes", "planes"):
            if _sequence(obj.get(part), f"{name} {part}"):
                raise InvalidInputError(f"{name} has {part}: give primitives instead", object=oid, part=part)
        op = _operation(obj.get("operation"), name)
        if op == "REMOVE":
            if oid:
                objects.pop(oid, None)
            else:  # CollisionObject: REMOVE with an empty id removes every object
                objects.clear()
            continue
        prims = _sequence(obj.get("primitives"), f"{name} primitives")
        poses = _sequence(obj.get("primitive_poses"), f"{name} primitive_poses")
        if len(prims) != len(poses):
            raise InvalidInputError(f"{name} has {len(prims)} primitives but {len(poses)} primitive_poses")
        obj_pose = _pose(obj.get("pose"), f"{name} pose")
        frame = str(_mapping(obj.get("header"), f"{name} header").get("frame_id", ""))
        known = oid in objects
        if known and op in ("APPEND", "MOVE") and frames[oid] != frame:
            raise InvalidInputError(f"{name}: {op} in frame '{frame}' of an object given in frame '{frames[oid]}'")
        if op == "MOVE":
            if prims:
                raise InvalidInputError(f"{name}: MOVE takes no geometry, only the new object pose")
            if not known:
                raise InvalidInputError(f"{name}: MOVE of an object that is not in the scene")
            old_pose, parts = objects[oid]
            delta = _compose(obj_pose, _inverse(old_pose))
            objects[oid] = (obj_pose, [(p, _compose(delta, q), w) for p, q, w in parts])
            continue
        count += len(prims)
        if count > MAX_PRIMITIVES:
            raise InvalidInputError(f"the scene has more than {MAX_PRIMITIVES} primitives", limit=MAX_PRIMITIVES)
        new = [
            (p, _compose(obj_pose, _pose(q, f"{name} primitive_poses[{j}]")), f"{name} primitive {j}")
            for j, (p, q) in enumerate(zip(prims, poses))
        ]
        if op == "APPEND" and known:
            objects[oid][1].extend(new)
        else:
            objects[oid] = (obj_pose, new)
            frames[oid] = frame
    used = {frames[oid] for oid in objects}
    if len(used) > 1:
        listing = ", ".join(f"'{frames[oid]}' for '{oid}'" for oid in objects)
        raise InvalidInputError(f"collision objects are given in different frames ({listing}): give every object in one frame")
    shapes: list[Shape] = []
    names: list[str] = []
    for oid, (_, parts) in objects.items():
        for prim, pose, what in parts:
            shapes.append(_primitive(prim, pose, what))
            names.append(oid)
    return shapes, names, used.pop() if used else ""


def _allowed_pairs(acm: dict) -> AllowedPairs:
    names = [str(n) for n in _sequence(acm.get("entry_names"), "allowed_collision_matrix.entry_names")]
    if len(names) > MAX_ACM_ENTRIES:
        raise InvalidInputError(f"allowed_collision_matrix has more than {MAX_ACM_ENTRIES} entries", limit=MAX_ACM_ENTRIES)
    rows = _sequence(acm.get("entry_values"), "allowed_collision_matrix.entry_values")
    if len(rows) != len(names):
        raise InvalidInputError(f"allowed_collision_matrix has {len(names)} entry_names but {len(rows)} entry_values")
    enabled = []
    for i, row in enumerate(rows):
        vals = _sequence(_mapping(row, f"allowed_collision_matrix.entry_values[{i}]").get("enabled"), "enabled")
        if len(vals) != len(names) or not all(isinstance(v, bool) for v in vals):
            raise InvalidInputError(f"allowed_collision_matrix.entry_values[{i}].enabled must be {len(names)} booleans")
        enabled.append(vals)
    return frozenset(
        (min(names[i], names[j]), max(names[i], names[j]))
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if enabled[i][j] and enabled[j][i] and names[i] != names[j]
    )


def scene_from_moveit(doc: Any) -> tuple[Scene, AllowedPairs]:
    """Obstacles and allowed collision pairs of a ``moveit_msgs/PlanningScene`` dict.

    Returns ``(scene, allowed_pairs)``: a 3-D :class:`Scene` with one shape per primitive
    (named by its object's id, in the objects' frame, ``scene.frame``), after applying the
    collision objects' operations in order (ADD replaces an object of the same id, APPEND
    adds primitives to it, MOVE sets its pose, REMOVE deletes it); and the pairs of the
    allowed collision matrix (see the module docstring).  Anything that cannot be read
    as primitives, or would be read unsafely, raises :class:`InvalidInputError`.
    """
    doc = _mapping(doc, "planning scene")
    if doc.get("is_diff") is True:
        raise InvalidInputError("the planning scene is a diff (is_diff: true) of another scene: give the full scene")
    world = _mapping(doc.get("world"), "world")
    robot_state = _mapping(doc.get("robot_state"), "robot_state")
    for where, part in ((world, "world"), (robot_state, "robot_state")):
        if _sequence(where.get("attached_collision_objects"), f"{part}.attached_collision_objects"):
            raise InvalidInputError(f"{part} has attached_collision_objects: objects carried by the robot are not supported")
    octomap = _mapping(_mapping(world.get("octomap"), "world.octomap").get("octomap"), "world.octomap.octomap")
    if _sequence(octomap.get("data"), "world.octomap.octomap.data"):
        raise InvalidInputError("world has an octomap: give primitives instead", part="octomap")
    shapes, names, frame = _collision_objects(world)
    scene = Scene(shapes, names=names, dim=3, frame=frame)
    return scene, _allowed_pairs(_mapping(doc.get("allowed_collision_matrix"), "allowed_collision_matrix"))


def load_scene_text(text: str) -> tuple[Scene, AllowedPairs]:
    """:func:`scene_from_moveit` of a planning scene written as JSON or YAML text."""
    if not isinstance(text, str):
        raise InvalidInputError(f"scene text must be a string, got {type(text).__name__}")
    if len(text) > MAX_TEXT_CHARS:
        raise InvalidInputError(f"scene text is longer than {MAX_TEXT_CHARS} characters", limit=MAX_TEXT_CHARS)
    try:
        doc = json.loads(text)
    except ValueError:
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InvalidInputError(f"scene text is neither JSON nor YAML: {exc}") from exc
    return scene_from_moveit(doc)
