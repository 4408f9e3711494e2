"""The shape registry (``ftplan.solver.geometry.shapes.SHAPE_KINDS``): one record per shape class
that the scene, the compiled loop, the HTTP schema, the service's conversions and the figures read.

Checked here: every kind round-trips through its plain dict and through its HTTP schema class;
the schema's obstacle union and the registry name the same types; each kind's distance lower
bound against dense sampling of the solid (an independent membership test per kind, so a new kind
without one fails here); the drawing lies on the shape; the one obstacle model (no
``isinstance(..., Obstacles)`` left in the planning code) and the per-obstacle clearances of the
diagnosis."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from ftplan.service import schemas as S
from ftplan.service.figures.data import obstacles_out
from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.distances import point_distance
from ftplan.solver.geometry.obstacles import Obstacles, Scene
from ftplan.solver.geometry.shapes import SHAPE_KINDS, Capsule, Circle, Rectangle, shape_from_dict, shape_kind, shape_outline, shape_to_dict

ROOT = Path(__file__).resolve().parents[3]


def _quaternion(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _rot(q) -> np.ndarray:
    """Rotation matrix of [x, y, z, w] by the textbook formula (independent of scipy)."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _inside_factory(d: dict):
    """Membership test x (m, dim) -> bool of the solid described by the dict d, written from the
    definitions (not from the module's distance code)."""
    c = np.asarray(d["center"], float)
    t = d["type"]
    if t in ("circle", "sphere"):
        return lambda x: np.linalg.norm(x - c, axis=1) <= d["radius"]
    if t == "box" and len(c) == 2:
        a = d.get("angle") or 0.0
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        return lambda x: np.all(np.abs((x - c) @ R) <= np.asarray(d["half_extents"]), axis=1)
    R = _rot(d.get("orientation") or [0, 0, 0, 1])
    if t == "box":
        return lambda x: np.all(np.abs((x - c) @ R) <= np.asarray(d["half_extents"]), axis=1)
    r, half = d["radius"], d["length"] / 2
    if t == "cylinder":
        return lambda x: (np.hypot(((x - c) @ R)[:, 0], ((x - c) @ R)[:, 1]) <= r) & (np.abs(((x - c) @ R)[:, 2]) <= half)
    if t == "capsule":
        def inside(x):
            q = (x - c) @ R
            return np.hypot(np.hypot(q[:, 0], q[:, 1]), np.maximum(np.abs(q[:, 2]) - half, 0.0)) <= r
        return inside
    raise KeyError(t)


#: a random plain dict per registered (type, dim): a kind added without a sampler here fails
SAMPLERS = {
    ("circle", 2): lambda rng: {"type": "circle", "center": rng.uniform(-1, 1, 2).tolist(), "radius": rng.uniform(0.1, 0.8)},
    ("sphere", 3): lambda rng: {"type": "sphere", "center": rng.uniform(-1, 1, 3).tolist(), "radius": rng.uniform(0.1, 0.8)},
    ("box", 2): lambda rng: {"type": "box", "center": rng.uniform(-1, 1, 2).tolist(), "half_extents": rng.uniform(0.05, 0.8, 2).tolist(),
                             "angle": rng.uniform(-np.pi, np.pi)},
    ("box", 3): lambda rng: {"type": "box", "center": rng.uniform(-1, 1, 3).tolist(), "half_extents": rng.uniform(0.05, 0.8, 3).tolist(),
                             "orientation": _quaternion(rng).tolist()},
    ("cylinder", 3): lambda rng: {"type": "cylinder", "center": rng.uniform(-1, 1, 3).tolist(), "radius": rng.uniform(0.05, 0.6),
                                  "length": rng.uniform(0.0, 1.5), "orientation": _quaternion(rng).tolist()},
    ("capsule", 3): lambda rng: {"type": "capsule", "center": rng.uniform(-1, 1, 3).tolist(), "radius": rng.uniform(0.05, 0.6),
                                 "length": rng.uniform(0.0, 1.5), "orientation": _quaternion(rng).tolist()},
}
KINDS = [pytest.param(k, id=f"{k.name}-{k.dim}d") for k in SHAPE_KINDS]


def test_every_kind_has_a_sampler_and_a_schema_class():
    assert {(k.name, k.dim) for k in SHAPE_KINDS} == set(SAMPLERS)
    assert set(S.OBSTACLE_MODELS) == {k.name for k in SHAPE_KINDS}
    assert len({k.cls for k in SHAPE_KINDS}) == len(SHAPE_KINDS)


@pytest.mark.parametrize("kind", KINDS)
def test_dict_round_trip(kind):
    rng = np.random.default_rng(1)
    for _ in range(20):
        d = SAMPLERS[(kind.name, kind.dim)](rng)
        shape = shape_from_dict(d, kind.dim)
        assert type(shape) is kind.cls and shape_kind(shape) is kind
        out = shape_to_dict(shape)
        assert out["type"] == d["type"] and set(out) == set(d)
        for f, v in d.items():
            if f != "type":  # quaternions come back normalised (the samplers' are unit already)
                np.testing.assert_allclose(out[f], v, rtol=0, atol=1e-15)
        again = shape_from_dict(out, kind.dim)
        assert shape_to_dict(again) == out  # a fixed point: the same floats
        # through the HTTP schema class and back
        model = S.OBSTACLE_MODELS[kind.name].model_validate(out)
        assert shape_to_dict(shape_from_dict(model.model_dump(), kind.dim)) == out


def test_obstacles_out_is_the_registry_dicts():
    rng = np.random.default_rng(2)
    for dim in (2, 3):
        ds = [SAMPLERS[k](rng) for k in SAMPLERS if k[1] == dim]
        scene = Scene([shape_from_dict(d, dim) for d in ds])
        got = [o.model_dump(exclude_none=True) for o in obstacles_out(scene)]
        assert got == [shape_to_dict(s) for s in scene.shapes]


def test_defaults_refusals_and_dimensions():
    box3 = shape_from_dict({"type": "box", "center": [0, 0, 0], "half_extents": [1, 1, 1]}, 3)
    np.testing.assert_array_equal(box3.orientation, [0, 0, 0, 1])
    rect = shape_from_dict({"type": "box", "center": [0, 0], "half_extents": [1, 2], "orientation": None}, 2)
    assert isinstance(rect, Rectangle) and rect.angle == 0.0
    with pytest.raises(InvalidInputError, match="turned by 'angle'"):
        shape_from_dict({"type": "box", "center": [0, 0], "half_extents": [1, 2], "orientation": [0, 0, 0, 1]}, 2)
    with pytest.raises(InvalidInputError, match="not by an angle"):
        shape_from_dict({"type": "box", "center": [0, 0, 0], "half_extents": [1, 2, 3], "angle": 0.5}, 3)
    with pytest.raises(InvalidInputError, match="cylinders are 3-D obstacles; the robot's workspace is 2-D"):
        shape_from_dict({"type": "cylinder", "center": [0, 0, 0], "radius": 1, "length": 1}, 2)
    with pytest.raises(InvalidInputError, match="unknown obstacle type"):
        shape_from_dict({"type": "torus", "center": [0, 0, 0]}, 3)
    with pytest.raises(InvalidInputError, match="needs 'radius'"):
        shape_from_dict({"type": "circle", "center": [0, 0]}, 2)
    with pytest.raises(InvalidInputError, match="no field 'length'"):
        shape_from_dict({"type": "sphere", "center": [0, 0, 0], "radius": 1, "length": 2}, 3)
    with pytest.raises(InvalidInputError):
        shape_from_dict({"type": "box", "center": [0, 0], "half_extents": [1, 2, 3]}, 2)


@pytest.mark.parametrize("kind", KINDS)
def test_distance_lower_bound_against_dense_sampling(kind):
    """For random segments, the scene's bound l satisfies l <= dist(segment, solid) <= u, u the
    smallest distance between dense samples of the segment and of the solid (rejection samples of
    the independent membership test): l <= u, and l is not far below u (at most the sampling's
    coarseness plus the method's ``|b - a| / (16 * 4**rounds)``)."""
    rng = np.random.default_rng(3)
    dim = kind.dim
    for _ in range(6):
        d = SAMPLERS[(kind.name, dim)](rng)
        shape = shape_from_dict(d, dim)
        inside = _inside_factory(d)
        box = rng.uniform(-2.5, 2.5, (400_000 if dim == 3 else 100_000, dim))
        solid = box[inside(box)]
        if len(solid) < 50:
            continue
        for _ in range(5):
            a, b = rng.uniform(-2.5, 2.5, (2, dim))
            lb = Scene([shape]).distance_lower_bound(a[None, None], b[None, None])[0]
            seg = a + np.linspace(0, 1, 400)[:, None] * (b - a)
            from scipy.spatial import cKDTree

            u = float(cKDTree(solid).query(seg)[0].min())
            assert lb <= u + 1e-9
            assert lb >= u - (0.12 if dim == 3 else 0.04) - np.linalg.norm(b - a) / (16 * 4**4)


@pytest.mark.parametrize("kind", KINDS)
def test_outline_lies_on_the_shape(kind):
    rng = np.random.default_rng(4)
    shape = shape_from_dict(SAMPLERS[(kind.name, kind.dim)](rng), kind.dim)
    lines = shape_outline(shape)
    assert lines and all(ln.ndim == 2 and ln.shape[1] == kind.dim for ln in lines)
    pts = np.concatenate(lines)
    assert np.all(point_distance(shape, pts) < 1e-9)
    if kind.dim == 2:  # a closed boundary: just outside it is outside the shape
        assert all(np.allclose(ln[0], ln[-1]) for ln in lines)
        c = shape.center
        assert np.all(point_distance(shape, c + 1.01 * (pts - c)) > 0)


def test_obstacles_is_a_scene_of_discs_with_its_arrays():
    c, r = np.array([[1.0, 2.0], [3.0, -1.0]]), np.array([0.5, 0.25])
    obs = Obstacles(c, r)
    assert isinstance(obs, Scene) and obs.dim == 2 and len(obs) == 2 and obs.names == ("obstacle0", "obstacle1")
    assert obs.centers is obs.round_view()[0] and obs.as_discs() is obs
    assert [shape_to_dict(s) for s in obs.shapes] == [{"type": "circle", "center": [1.0, 2.0], "radius": 0.5},
                                                      {"type": "circle", "center": [3.0, -1.0], "radius": 0.25}]
    same = Scene([Circle([1.0, 2.0], 0.5), Circle([3.0, -1.0], 0.25)])
    np.testing.assert_array_equal(same.round_view()[0], c)
    np.testing.assert_array_equal(same.as_discs().radii, r)
    assert Scene([Circle([0, 0], 1), Rectangle([0, 0], [1, 1])]).round_view() is None
    assert Scene([Capsule([0, 0, 0], 1, 0.0)]).round_view() is None  # a capsule is not a ball of the view
    assert Obstacles.empty(3).round_view()[0].shape == (0, 3)


def _isinstance_names(path: Path) -> list[str]:
    """The names in the second argument of every isinstance call of a module."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance" and len(node.args) == 2:
            out += [n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)]
    return out


def test_no_type_branches_on_the_obstacle_model():
    """Planning, motion, geometry and figure code ask a scene for its round view, not its type:
    no ``isinstance(..., Obstacles)``, and ``isinstance(..., Scene)`` only where a list of shapes
    is taken as a scene (``obstacles.as_scene``)."""
    files = [*sorted((ROOT / "solver" / "planning").glob("*.py")), *sorted((ROOT / "solver" / "motion").glob("*.py")),
             *sorted((ROOT / "solver" / "geometry").glob("*.py")), *sorted((ROOT / "service").rglob("*.py")),
             *sorted((ROOT / "study").glob("*.py"))]
    hits = {str(f.relative_to(ROOT)): names for f in files if (names := [n for n in _isinstance_names(f) if n in ("Obstacles", "Scene")])}
    assert hits == {"solver/geometry/obstacles.py": ["Scene"]}


def test_per_obstacle_clearances_of_a_scene_are_each_obstacles_own():
    """The diagnosis's clearance to each obstacle alone (``obstacle_clearances``, one obstacle at a
    time) equals that of an environment holding that obstacle only, also after the environment has
    remembered its own (all-obstacle) clearances of the same configurations."""
    from ftplan.solver import preset
    from ftplan.solver.planning.common import Environment
    from ftplan.solver.planning.diagnosis import obstacle_clearances

    robot = preset("planar3-100")
    rects = [Rectangle([150.0, 60.0], [25.0, 10.0], 0.5), Rectangle([-80.0, -160.0], [15.0, 40.0], -1.0)]
    env = Environment(robot, Scene(rects))
    th = np.random.default_rng(5).uniform(-np.pi, np.pi, (40, 3))
    env.clearance(th)  # remembered
    got = obstacle_clearances(env, th)
    for k, r in enumerate(rects):
        np.testing.assert_array_equal(got[:, k], Environment(robot, Scene([r])).clearance(th))
    np.testing.assert_array_equal(got.min(axis=1), env.clearance(th))
