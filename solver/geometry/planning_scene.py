"""Read a MoveIt planning scene into a :class:`~.obstacles.Scene` of primitive obstacles.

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
from scipy.spatial.transform import Rotation

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box, Cylinder, Shape, Sphere

__all__ = [
    "scene_from_moveit", "load_scene_text", "scene_document", "dot_scene_document", "frames_for", "AllowedPairs", "MAX_PRIMITIVES",
    "MAX_ACM_ENTRIES", "MAX_TEXT_CHARS",
]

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
    """Rotate v by the unit quaternion q = [x, y, z, w] (scipy's ``Rotation``)."""
    return Rotation.from_quat(q).apply(v)


def _compose(outer: _Pose, inner: _Pose) -> _Pose:
    """Pose ``outer * inner`` (inner given in outer's frame): position ``p_o + R_o p_i``, rotation
    ``R_o R_i`` (as a unit quaternion [x, y, z, w])."""
    (po, qo), (pi, qi) = outer, inner
    return po + _rotate(qo, pi), (Rotation.from_quat(qo) * Rotation.from_quat(qi)).as_quat()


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


def _collision_objects(world: dict, frame_poses: dict[str, _Pose] | None = None) -> tuple[list[Shape], list[str], str]:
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
        if frame_poses is not None:
            key = frame.lstrip("/")
            if key not in frame_poses:
                listed = ", ".join(repr(f) for f in sorted(frame_poses) if f) or "none"
                raise InvalidInputError(
                    f"{name} is given in frame '{frame}', which is not the robot's base frame nor the world frame "
                    f"(known frames: {listed}); give the scene in one of them (and base_pose for 'world')", frame=frame
                )
            obj_pose = _compose(frame_poses[key], obj_pose)  # now in the robot's base frame
            frame = ""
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


def frames_for(base_link: str, base_pose: tuple[Any, Any] | None = None, world: str = "world") -> dict[str, _Pose]:
    """The frames a scene's objects may be given in, as poses in the robot's base frame: the base
    link (and ``""``, the planning frame of a ``.scene`` file) as the identity; ``world`` as the inverse
    of ``base_pose`` (the base's position [x, y, z] and quaternion [x, y, z, w] in the world; the
    identity when not given: the base at the world's origin)."""
    identity = (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    frames = {"": identity, "base_link": identity}
    if base_link:
        frames[base_link] = identity
    if base_pose is None:
        frames[world] = identity
    else:
        pos = np.asarray(base_pose[0], dtype=float).reshape(3)
        quat = np.asarray(base_pose[1], dtype=float).reshape(4)
        norm = float(np.linalg.norm(quat))
        if not (np.all(np.isfinite(pos)) and np.isfinite(norm) and norm > 1e-9):
            raise InvalidInputError(f"base_pose must be a finite position and a non-zero quaternion, got {pos.tolist()}, {quat.tolist()}")
        frames[world] = _inverse((pos, quat / norm))
    return frames


def scene_from_moveit(doc: Any, frames: dict[str, _Pose] | None = None) -> tuple[Scene, AllowedPairs]:
    """Obstacles and allowed collision pairs of a ``moveit_msgs/PlanningScene`` dict.

    Returns ``(scene, allowed_pairs)``: a 3-D :class:`Scene` with one shape per primitive
    (named by its object's id, in the objects' frame, ``scene.frame``), after applying the
    collision objects' operations in order (ADD replaces an object of the same id, APPEND
    adds primitives to it, MOVE sets its pose, REMOVE deletes it); and the pairs of the
    allowed collision matrix (see the module docstring).  ``frames`` (:func:`frames_for`): the
    frames the objects may be given in, each object posed into the robot's base frame by its
    ``header.frame_id`` (an unknown frame is an error naming it); None: every object in one frame,
    taken as it is.  Anything that cannot be read as primitives, or would be read unsafely, raises
    :class:`InvalidInputError`.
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
    shapes, names, frame = _collision_objects(world, frames)
    scene = Scene(shapes, names=names, dim=3, frame=frame)
    return scene, _allowed_pairs(_mapping(doc.get("allowed_collision_matrix"), "allowed_collision_matrix"))


def scene_document(text: str) -> dict:
    """A ``moveit_msgs/PlanningScene`` mapping from scene text: JSON; MoveIt's ``.scene`` format (what
    RViz's "Export" and ``PlanningScene::saveGeometryToStream`` write: :func:`dot_scene_document`);
    or YAML, one document or several separated by ``---`` (``ros2 topic echo`` prints one message
    per document: the last one, the latest scene, is taken)."""
    if not isinstance(text, str):
        raise InvalidInputError(f"scene text must be a string, got {type(text).__name__}")
    if len(text) > MAX_TEXT_CHARS:
        raise InvalidInputError(f"scene text is longer than {MAX_TEXT_CHARS} characters", limit=MAX_TEXT_CHARS)
    text = text.lstrip("\ufeff")
    try:
        return _mapping(json.loads(text), "planning scene")
    except ValueError:
        pass
    if _looks_like_dot_scene(text):
        return dot_scene_document(text)
    try:
        docs = [d for d in yaml.safe_load_all(text) if d is not None]
    except yaml.YAMLError as exc:
        raise InvalidInputError(f"scene text is neither JSON, a .scene file nor YAML: {exc}") from exc
    if not docs:
        raise InvalidInputError("the scene text holds no document")
    if not isinstance(docs[-1], dict):
        raise InvalidInputError(
            f"the scene text is not JSON, a MoveIt .scene file (a name line, then '* object id' lines) or a YAML mapping "
            f"(it reads as a YAML {type(docs[-1]).__name__})"
        )
    return docs[-1]


def load_scene_text(text: str, frames: dict[str, _Pose] | None = None) -> tuple[Scene, AllowedPairs]:
    """:func:`scene_from_moveit` of a planning scene written as text (:func:`scene_document`)."""
    return scene_from_moveit(scene_document(text), frames)


def _looks_like_dot_scene(text: str) -> bool:
    """A ``.scene`` file: an object line (``* id``) after the name line, or a name line and the closing
    ``.`` (an empty scene); YAML has neither (an alias ``*a`` takes no space)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return bool(lines) and (any(ln.startswith("* ") or ln == "*" for ln in lines[1:]) or (len(lines) == 2 and lines[-1] == "."))


#: the words of MoveIt's .scene shapes and the numbers of their dimensions (geometric_shapes'
#: saveAsText: box x y z (full sides), sphere r, cylinder r l, cone r l)
_DOT_SHAPES = {"box": 3, "sphere": 1, "cylinder": 2, "cone": 2}


def dot_scene_document(text: str) -> dict:
    """MoveIt's ``.scene`` text as a ``moveit_msgs/PlanningScene`` mapping, objects in the planning
    frame (``frame_id`` ``""``).  The format (``PlanningScene::saveGeometryToStream``): the scene name;
    per object ``* id``, in the newer format its pose (``x y z`` and ``qx qy qz qw``), the number of
    shapes, per shape its word and dimensions, its pose and a colour ``r g b a``, in the newer format
    the subframes (count, then name and pose each, ignored); a ``.`` ends it.  The newer format is
    told from the older as MoveIt does: the line after the first ``*`` holds spaces.  Meshes and
    planes are refused (primitives only)."""
    lines = text.splitlines()
    name = lines[0].strip() if lines else ""
    tokens = _dot_scene_tokens(lines)
    stars = [k for k, t in enumerate(tokens) if isinstance(t, tuple)]
    newer = bool(stars) and stars[0] + 1 < len(tokens) and _line_after_star_has_spaces(lines)
    reader = _DotSceneReader(tokens)
    objects = []
    while True:
        if reader.pos >= len(tokens):
            raise InvalidInputError(".scene file: it ends without the closing '.'")
        marker = tokens[reader.pos]
        reader.pos += 1
        if marker == ".":
            break
        if not isinstance(marker, tuple):
            raise InvalidInputError(f".scene file: expected '* object id' or '.', got {marker!r}")
        objects.append(reader.collision_object(marker[1], newer))
    return {"name": name, "world": {"collision_objects": objects}}


def _dot_scene_tokens(lines: list[str]) -> list[str | tuple[str, str]]:
    """The tokens of a ``.scene`` file after its name line, as MoveIt's reader takes them:
    whitespace-separated, but an object's id is the rest of its ``*`` line (a ``("*", id)`` token)."""
    tokens: list[str | tuple[str, str]] = []
    for ln in lines[1:]:
        st = ln.strip()
        if st.startswith("*"):
            tokens.append(("*", st[1:].strip()))
        else:
            tokens.extend(st.split())
    return tokens


class _DotSceneReader:
    """Reads the objects of a ``.scene`` file from its tokens (:func:`_dot_scene_tokens`), from
    :attr:`pos` on, counting the primitives read (at most :data:`MAX_PRIMITIVES`)."""

    def __init__(self, tokens: list[str | tuple[str, str]]) -> None:
        self.tokens = tokens
        self.pos = 0
        self.count = 0

    def take(self, k: int, what: str) -> list[str]:
        """The next ``k`` tokens, none of them an object marker."""
        tokens = self.tokens
        if self.pos + k > len(tokens):
            raise InvalidInputError(f".scene file: it ends inside {what}")
        out = tokens[self.pos : self.pos + k]
        self.pos += k
        if any(isinstance(t, tuple) for t in out):
            raise InvalidInputError(f".scene file: a new object starts inside {what}")
        return [str(t) for t in out]

    def numbers(self, k: int, what: str) -> list[float]:
        """The next ``k`` tokens as finite numbers."""
        vals = self.take(k, what)
        try:
            got = [float(v) for v in vals]
        except ValueError:
            raise InvalidInputError(f".scene file: {what} must be {k} numbers, got {' '.join(vals)!r}") from None
        if not all(math.isfinite(v) for v in got):
            raise InvalidInputError(f".scene file: {what} must be finite, got {' '.join(vals)!r}")
        return got

    def pose(self, what: str) -> dict:
        """The next pose, ``x y z qx qy qz qw``, as a ``geometry_msgs/Pose`` mapping."""
        x, y, z = self.numbers(3, f"the position of {what}")
        qx, qy, qz, qw = self.numbers(4, f"the orientation of {what}")
        return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}

    def collision_object(self, oid: str, newer: bool) -> dict:
        """The object ``oid`` whose ``*`` line was just read, as a ``moveit_msgs/CollisionObject``
        mapping: (in the newer format) its pose, its shapes, (newer format) its subframes, skipped."""
        what = f"object '{oid}'"
        obj_pose = self.pose(what) if newer else {}
        n_shapes = self.numbers(1, f"the shape count of {what}")[0]
        if n_shapes != int(n_shapes) or n_shapes < 0:
            raise InvalidInputError(f".scene file: the shape count of {what} must be a whole number, got {n_shapes}")
        prims, poses = [], []
        for j in range(int(n_shapes)):
            prim, prim_pose = self.shape(j, oid, what)
            prims.append(prim)
            poses.append(prim_pose)
        if newer:
            n_sub = self.numbers(1, f"the subframe count of {what}")[0]
            for k in range(int(n_sub)):
                self.take(1, f"subframe {k} of {what}")
                self.pose(f"subframe {k} of {what}")
        entry: dict[str, Any] = {"id": oid, "header": {"frame_id": ""}, "primitives": prims, "primitive_poses": poses}
        if obj_pose:
            entry["pose"] = obj_pose
        return entry

    def shape(self, j: int, oid: str, what: str) -> tuple[dict, dict]:
        """Shape ``j`` of the object: its word and dimensions as a ``shape_msgs/SolidPrimitive`` mapping,
        and its pose (its colour is read and dropped)."""
        word = self.take(1, f"shape {j} of {what}")[0].lower()
        if word not in _DOT_SHAPES:
            raise InvalidInputError(f".scene file: shape {j} of {what} is a {word}; only box, sphere, cylinder are read (give primitives)",
                                    object=oid)
        dims = self.numbers(_DOT_SHAPES[word], f"the dimensions of shape {j} of {what}")
        if word == "cylinder" or word == "cone":
            dims = [dims[1], dims[0]]  # .scene: radius length; SolidPrimitive: height radius
        prim = {"type": word.upper(), "dimensions": dims}
        prim_pose = self.pose(f"shape {j} of {what}")
        self.numbers(4, f"the colour of shape {j} of {what}")
        self.count += 1
        if self.count > MAX_PRIMITIVES:
            raise InvalidInputError(f"the scene has more than {MAX_PRIMITIVES} primitives", limit=MAX_PRIMITIVES)
        return prim, prim_pose


def _line_after_star_has_spaces(lines: list[str]) -> bool:
    """MoveIt's test for the newer format: the line after the first object marker holds a space (a
    position ``x y z``) rather than a lone shape count."""
    for k, ln in enumerate(lines[1:], start=1):
        if ln.strip().startswith("*"):
            return k + 1 < len(lines) and " " in lines[k + 1].strip()
    return False
