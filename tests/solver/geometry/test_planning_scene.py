"""Tests of solver.geometry.planning_scene: MoveIt planning scenes (moveit_msgs/PlanningScene as YAML / JSON).

Expected poses are computed here with rotation matrices (Rodrigues), independently of the
module's quaternion arithmetic.
"""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.planning_scene import MAX_PRIMITIVES, load_scene_text, scene_from_moveit
from ftplan.solver.geometry.shapes import Box, Cylinder, Sphere

CELL_YAML = """
name: packing_cell
is_diff: false
robot_state:
  attached_collision_objects: []
world:
  collision_objects:
    - id: table
      header: {frame_id: world}
      pose:
        position: {x: 0.6, y: 0.0, z: 0.375}
        orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      primitives:
        - type: 1            # BOX, full side lengths
          dimensions: [1.2, 0.8, 0.05]
        - {type: 3, dimensions: [0.7, 0.03]}   # leg: CYLINDER [height, radius]
      primitive_poses:
        - position: {x: 0.0, y: 0.0, z: 0.35}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
        - position: {x: 0.55, y: 0.35, z: 0.0}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      operation: 0
    - id: shelf
      header: {frame_id: world}
      # rotated 90 degrees about z: its local x axis points along world y
      pose:
        position: {x: 0.0, y: 0.9, z: 0.0}
        orientation: {x: 0.0, y: 0.0, z: 0.7071067811865476, w: 0.7071067811865476}
      primitives:
        - {type: BOX, dimensions: [0.8, 0.3, 0.02]}
        - {type: BOX, dimensions: [0.8, 0.3, 0.02]}
      primitive_poses:
        - position: {x: 0.0, y: 0.0, z: 0.5}
        - position: {x: 0.2, y: 0.0, z: 1.0}
    - id: bin
      header: {frame_id: world}
      primitives:
        - {type: 1, dimensions: [0.4, 0.3, 0.01]}
        - {type: SPHERE, dimensions: [0.05]}
      primitive_poses:
        - position: {x: 0.5, y: -0.5, z: 0.4}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}   # unset (ROS 1 default): identity
        - position: {x: 0.5, y: -0.5, z: 0.6}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      operation: ADD
allowed_collision_matrix:
  entry_names: [table, base_link, shelf]
  entry_values:
    - enabled: [false, true, false]
    - enabled: [true, false, true]
    - enabled: [false, false, false]
  default_entry_names: []
  default_entry_values: []
"""


def rodrigues(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def quat(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    return dict(zip("xyzw", [*(np.sin(angle / 2) * k), np.cos(angle / 2)]))


def pose(pos, q=None):
    return {"position": dict(zip("xyz", pos)), "orientation": q or {"x": 0, "y": 0, "z": 0, "w": 1}}


def one_object(primitives, poses=None, **extra):
    obj = {"id": "thing", "header": {"frame_id": "world"}, "primitives": primitives,
           "primitive_poses": poses if poses is not None else [pose([0, 0, 0]) for _ in primitives]}
    obj.update(extra)
    return {"world": {"collision_objects": [obj]}}


# ----------------------------------------------------------------------------- the cell
def test_cell_yaml_parses_into_expected_shapes():
    scene, allowed = load_scene_text(CELL_YAML)
    assert scene.dim == 3 and scene.frame == "world" and len(scene) == 6
    assert scene.names == ("table", "table", "shelf", "shelf", "bin", "bin")
    top, leg, board0, board1, bottom, ball = scene.shapes
    assert isinstance(top, Box) and isinstance(leg, Cylinder) and isinstance(ball, Sphere)
    np.testing.assert_allclose(top.half_extents, [0.6, 0.4, 0.025])
    np.testing.assert_allclose(top.center, [0.6, 0.0, 0.725])
    assert leg.length == pytest.approx(0.7) and leg.radius == pytest.approx(0.03)
    np.testing.assert_allclose(leg.center, [1.15, 0.35, 0.375])
    Rz = rodrigues([0, 0, 1], np.pi / 2)
    for board, local in ((board0, [0.0, 0.0, 0.5]), (board1, [0.2, 0.0, 1.0])):
        np.testing.assert_allclose(board.half_extents, [0.4, 0.15, 0.01])
        np.testing.assert_allclose(board.center, np.array([0.0, 0.9, 0.0]) + Rz @ local, atol=1e-12)
        np.testing.assert_allclose(board.rotation, Rz, atol=1e-12)
    np.testing.assert_allclose(bottom.rotation, np.eye(3), atol=0)  # all-zero quaternion = identity
    np.testing.assert_allclose(bottom.center, [0.5, -0.5, 0.4])
    assert ball.radius == pytest.approx(0.05)
    assert allowed == frozenset({("base_link", "table")})  # base_link/shelf is one-sided: not allowed


def test_json_text_reads_the_same():
    import yaml

    doc = yaml.safe_load(CELL_YAML)
    a, pa = load_scene_text(CELL_YAML)
    b, pb = load_scene_text(json.dumps(doc))
    assert pa == pb and a.names == b.names
    for s, t in zip(a.shapes, b.shapes):
        assert type(s) is type(t)
        np.testing.assert_array_equal(s.center, t.center)


def test_scene_distances_from_cell():
    """A vertical link above the table top: its distance is the gap to the top face."""
    scene, _ = load_scene_text(CELL_YAML)
    a = np.array([[[0.6, 0.0, 0.85]]])
    b = np.array([[[0.6, 0.0, 1.2]]])
    assert scene.distance_lower_bound(a, b)[0] == pytest.approx(0.85 - 0.75, abs=1e-12)


# ----------------------------------------------------------------------------- semantics
def test_box_dimensions_are_full_lengths():
    (box,) = scene_from_moveit(one_object([{"type": 1, "dimensions": [1, 2, 3]}]))[0].shapes
    np.testing.assert_allclose(box.half_extents, [0.5, 1.0, 1.5])


def test_cylinder_dimensions_are_height_then_radius():
    (cyl,) = scene_from_moveit(one_object([{"type": "CYLINDER", "dimensions": [0.9, 0.2]}]))[0].shapes
    assert cyl.length == 0.9 and cyl.radius == 0.2
    # the axis is local z: a point 0.45 above the center is on the top cap
    assert cyl.center[2] == 0.0
    from ftplan.solver.geometry.distances import point_distance

    assert point_distance(cyl, np.array([0.0, 0.0, 0.45 + 0.1])) == pytest.approx(0.1)
    assert point_distance(cyl, np.array([0.2 + 0.3, 0.0, 0.0])) == pytest.approx(0.3)


def test_object_pose_then_primitive_pose():
    qo, qp = quat([1, 2, 3], 0.7), quat([-1, 0, 2], -1.2)
    po, pp = np.array([0.3, -0.2, 1.0]), np.array([0.1, 0.4, -0.3])
    doc = one_object([{"type": 1, "dimensions": [0.2, 0.4, 0.6]}], [pose(pp, qp)], pose=pose(po, qo))
    (box,) = scene_from_moveit(doc)[0].shapes
    Ro, Rp = rodrigues([1, 2, 3], 0.7), rodrigues([-1, 0, 2], -1.2)
    np.testing.assert_allclose(box.center, po + Ro @ pp, atol=1e-12)
    np.testing.assert_allclose(box.rotation, Ro @ Rp, atol=1e-12)


def test_operations_in_order():
    box = {"type": 1, "dimensions": [1, 1, 1]}
    ball = {"type": 2, "dimensions": [0.5]}
    objs = [
        {"id": "a", "primitives": [box], "primitive_poses": [pose([0, 0, 0])]},
        {"id": "b", "primitives": [box], "primitive_poses": [pose([5, 0, 0])]},
        {"id": "b", "operation": "b'\\x01'"},  # REMOVE as rosidl prints a byte
        {"id": "a", "operation": 2, "primitives": [ball], "primitive_poses": [pose([0, 0, 2])]},  # APPEND
        {"id": "a", "operation": "MOVE", "pose": pose([1, 0, 0], quat([0, 0, 1], np.pi / 2))},
    ]
    scene, _ = scene_from_moveit({"world": {"collision_objects": objs}})
    assert scene.names == ("a", "a")
    cube, sphere = scene.shapes
    np.testing.assert_allclose(cube.center, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cube.rotation, rodrigues([0, 0, 1], np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(sphere.center, [1, 0, 2], atol=1e-12)  # rotated about z through the old origin
    scene, _ = scene_from_moveit({"world": {"collision_objects": [objs[0], {"id": "", "operation": 1}]}})
    assert len(scene) == 0  # REMOVE with an empty id removes everything


def test_move_keeps_primitives_relative_to_the_object():
    """After MOVE, each primitive sits at new_pose * (its pose relative to the object)."""
    q_old, q_new, q_rel = quat([0, 1, 1], 0.4), quat([1, -1, 0], 2.1), quat([3, 1, -2], -0.8)
    p_old, p_new, p_rel = np.array([1.0, 2.0, 0.5]), np.array([-0.4, 0.3, 1.1]), np.array([0.2, -0.1, 0.3])
    objs = [
        {"id": "a", "pose": pose(p_old, q_old), "primitives": [{"type": 1, "dimensions": [0.1, 0.2, 0.3]}],
         "primitive_poses": [pose(p_rel, q_rel)]},
        {"id": "a", "operation": 3, "pose": pose(p_new, q_new)},
    ]
    (box,) = scene_from_moveit({"world": {"collision_objects": objs}})[0].shapes
    R_new, R_rel = rodrigues([1, -1, 0], 2.1), rodrigues([3, 1, -2], -0.8)
    np.testing.assert_allclose(box.center, p_new + R_new @ p_rel, atol=1e-12)
    np.testing.assert_allclose(box.rotation, R_new @ R_rel, atol=1e-12)


def test_empty_scene():
    scene, allowed = scene_from_moveit({})
    assert len(scene) == 0 and scene.dim == 3 and allowed == frozenset()


# ----------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (one_object([], meshes=[{"triangles": [], "vertices": []}]), "object 'thing' has meshes: give primitives instead"),
        (one_object([], planes=[{"coef": [0, 0, 1, 0]}]), "object 'thing' has planes"),
        (one_object([{"type": 4, "dimensions": [1, 0.5]}]), "CONE"),
        (one_object([{"type": "CONE", "dimensions": [1, 0.5]}]), "CONE"),
        (one_object([{"type": 7, "dimensions": [1]}]), "type 7"),
        (one_object([{"type": 1, "dimensions": [1, 1]}]), "needs 3 dimensions"),
        (one_object([{"type": 2, "dimensions": [1, 1, 1, 1]}]), "needs 1 dimensions"),
        (one_object([{"type": 1, "dimensions": [1, -1, 1]}]), "negative"),
        (one_object([{"type": 2, "dimensions": ["big"]}]), "must be a number"),
        (one_object([{"type": 2, "dimensions": [float("nan")]}]), "finite"),
        (one_object([{"type": 2, "dimensions": [1]}], poses=[]), "1 primitives but 0 primitive_poses"),
        (one_object([{"type": 2, "dimensions": [1]}], operation=9), "operation 9"),
        (one_object([], operation="MOVE"), "MOVE of an object that is not in the scene"),
        ({"world": {"octomap": {"octomap": {"data": [1, 2, 3]}}}}, "octomap"),
        ({"world": {"attached_collision_objects": [{"link_name": "tool0"}]}}, "attached"),
        ({"robot_state": {"attached_collision_objects": [{"link_name": "tool0"}]}}, "attached"),
        ({"is_diff": True}, "diff"),
        ({"world": []}, "world must be a mapping"),
        ({"allowed_collision_matrix": {"entry_names": ["a", "b"], "entry_values": [{"enabled": [False, True]}]}}, "entry_values"),
        ({"allowed_collision_matrix": {"entry_names": ["a"], "entry_values": [{"enabled": ["yes"]}]}}, "booleans"),
    ],
)
def test_unsupported_or_bad_parts_are_clear_errors(doc, message):
    with pytest.raises(InvalidInputError, match=message):
        scene_from_moveit(doc)


def test_objects_in_different_frames_are_refused():
    doc = one_object([{"type": 2, "dimensions": [1]}])
    other = copy.deepcopy(doc["world"]["collision_objects"][0]) | {"id": "other", "header": {"frame_id": "base_link"}}
    doc["world"]["collision_objects"].append(other)
    with pytest.raises(InvalidInputError, match="different frames"):
        scene_from_moveit(doc)


def test_primitive_cap():
    n = MAX_PRIMITIVES + 1
    doc = one_object([{"type": 2, "dimensions": [0.1]}] * n, [pose([0, 0, 0])] * n)
    with pytest.raises(InvalidInputError, match=str(MAX_PRIMITIVES)):
        scene_from_moveit(doc)


@pytest.mark.parametrize("text", ["world: [unclosed", "{]", 42])
def test_bad_text(text):
    with pytest.raises(InvalidInputError):
        load_scene_text(text)  # type: ignore[arg-type]
