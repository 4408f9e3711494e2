"""A Panda modelled by spheres, as motion-planning benchmarks ship arms: its guarantees, and the
channel-by-channel proofs that keep them (ftplan.solver.planning.common.Environment.channel_clearances).

The sphere model is made here: every cylinder of the Panda's collision URDF becomes a row of spheres
of its radius along its axis (every sphere of the URDF stays), no SRDF (the self-collision defaults
apply).  Checked: each clearance channel moves by at most its own motion bound on sampled segments;
the channels' minimum is the clearance; every recovery of every guaranteed plan, densely sampled,
keeps every checked sphere pair apart and every sphere off the cell's obstacles, by the test's own
forward kinematics (the Panda's DH table) and sphere distances."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from independent import box_point_distance, cylinder_point_distance, dense, panda_frames

from ftplan.solver import kinematics, plan, preset, recovery_path, urdf_robot
from ftplan.solver.geometry.shapes import Box, Cylinder
from ftplan.solver.geometry.work_cells import generate_cell
from ftplan.solver.planning import PlanOptions
from ftplan.solver.planning.common import Environment

URDF = Path(__file__).resolve().parents[3] / "solver" / "robots" / "data" / "panda" / "panda_collision.urdf"
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
LINKS = [f"panda_link{i}" for i in range(8)] + ["panda_hand"]


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], [-sp, cp * sr, cp * cr]])


def sphere_panda() -> tuple[str, dict[str, list[tuple[np.ndarray, float]]]]:
    """The sphere model's URDF and its spheres (centre in the link frame, radius) per link; the
    fingers' collision geometry is left out."""
    root = ET.fromstring(URDF.read_text())
    spheres: dict[str, list[tuple[np.ndarray, float]]] = {}
    for link in root.findall("link"):
        out = []
        for col in link.findall("collision"):
            o = col.find("origin")
            xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            g = col.find("geometry")[0]
            if g.tag == "sphere":
                out.append((xyz, float(g.get("radius"))))
            else:
                L, R = float(g.get("length")), float(g.get("radius"))
                axis = _rpy(*rpy)[:, 2]
                out += [(xyz + t * axis, R) for t in np.linspace(-L / 2, L / 2, max(2, math.ceil(L / (0.5 * R)) + 1))]
            link.remove(col)
        if link.get("name") in LINKS:
            spheres[link.get("name")] = out
            for c, r in out:
                col = ET.SubElement(link, "collision")
                ET.SubElement(col, "origin", xyz=" ".join(f"{v:.9f}" for v in c), rpy="0 0 0")
                ET.SubElement(ET.SubElement(col, "geometry"), "sphere", radius=f"{r:.9f}")
    return ET.tostring(root, encoding="unicode"), spheres


def link_frames(q: np.ndarray) -> dict[str, np.ndarray]:
    """World frames (4, 4) of the sphere model's links by the Panda's DH table (link frames are
    Craig's DH frames; the hand turns -pi/4 about the flange's z)."""
    T = panda_frames(q)
    hand = T[7].copy()
    c, s = math.cos(-math.pi / 4), math.sin(-math.pi / 4)
    hand[:3, :3] = hand[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return {"panda_link0": np.eye(4), **{f"panda_link{i + 1}": T[i] for i in range(7)}, "panda_hand": hand}


@pytest.fixture(scope="module")
def arm():
    text, spheres = sphere_panda()
    return urdf_robot(text, "panda_link0", "panda_link8", task="position", name="panda-spheres"), spheres


def test_each_channel_is_the_smallest_gap_of_the_sphere_pairs_of_its_span(arm):
    """Channel 1 + s is, for every configuration, the smallest gap of the checked sphere pairs whose
    bodies span s (computed here pair by pair from the sphere centres, |c_a - c_b| - r_a - r_b), and
    +inf never stays: every span has its pairs."""
    robot, _ = arm
    env = Environment(robot, None)
    body = np.asarray(robot.element_body)
    spans = sorted({(min(body[i], body[j]), max(body[i], body[j])) for i, j in env.pairs})
    Q = np.random.default_rng(12).uniform(robot.lower, robot.upper, (300, robot.n))
    ch = env.channel_clearances(Q)
    assert ch.shape == (300, 1 + len(spans)) and np.isfinite(ch[:, 1:]).all()
    seg = robot.collision_segments(Q)  # (K, E, 2, 3): the spheres are points, both ends the centre
    assert np.array_equal(seg[:, :, 0], seg[:, :, 1])
    for s, span in enumerate(spans):
        mine = [(i, j) for i, j in env.pairs if (min(body[i], body[j]), max(body[i], body[j])) == span]
        gaps = np.array([np.linalg.norm(seg[:, i, 0] - seg[:, j, 0], axis=1) - env.radius[i] - env.radius[j] for i, j in mine])
        np.testing.assert_allclose(ch[:, 1 + s], gaps.min(axis=0), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_each_channel_moves_by_at_most_its_own_bound(arm):
    robot, _ = arm
    for r in (robot, preset("panda", "position"), preset("xarm7", "position")):
        env = Environment(r, None)
        levers = env.channel_levers()
        assert levers is not None and levers.shape[1] == r.n
        rng = np.random.default_rng(11)
        worst = 0.0
        for _ in range(60):
            q0 = rng.uniform(r.lower, r.upper)
            u = rng.normal(size=r.n) * (rng.random(r.n) < 0.5)
            q1 = np.clip(q0 + rng.uniform(0.01, 0.3) * u / max(np.linalg.norm(u), 1e-12), r.lower, r.upper)
            Q = q0 + np.linspace(0, 1, 7)[:, None] * (q1 - q0)
            ch = env.channel_clearances(Q)
            np.testing.assert_allclose(ch.min(axis=1), env.clearance(Q), atol=1e-12, rtol=0)
            bound = np.abs(Q - q0) @ levers.T  # (7, channels)
            finite = np.isfinite(ch[0])
            change = np.abs(ch[:, finite] - ch[0, finite])
            assert np.all(change <= bound[:, finite] * (1 + 1e-9) + 1e-12)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(bound[1:, finite] > 0, change[1:] / bound[1:, finite], 0.0)
            worst = max(worst, float(ratio.max()))
        assert worst > 0.3, worst  # the bounds are not loose everywhere: the test can fail


def _link_pairs(robot) -> set[tuple[str, str]]:
    """The link pairs whose spheres the model checks against each other."""
    return {tuple(sorted((robot.element_link[i], robot.element_link[j]))) for i, j in robot.element_pairs}


def _sphere_clearance(pairs: set[tuple[str, str]], spheres, q: np.ndarray, scene) -> float:
    """The smallest gap between the spheres of the checked link pairs and from every sphere to the
    scene's boxes and cylinders, at q (the test's own kinematics and distances)."""
    F = link_frames(q)
    world = {lk: (np.array([c for c, _ in s]) @ F[lk][:3, :3].T + F[lk][:3, 3], np.array([r for _, r in s]))
             for lk, s in spheres.items() if s}
    best = np.inf
    for a, b in pairs:
        (ca, ra), (cb, rb) = world[a], world[b]
        gaps = np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=2) - ra[:, None] - rb[None, :]
        best = min(best, float(gaps.min()))
    if scene is not None:
        C = np.concatenate([c for c, _ in world.values()])
        R = np.concatenate([r for _, r in world.values()])
        for shape in scene.shapes:
            if isinstance(shape, Box):
                d = box_point_distance(C, shape.center, shape.half_extents, shape.rotation)
            else:
                assert isinstance(shape, Cylinder)
                d = cylinder_point_distance(C, shape.center, shape.radius, shape.length, shape.rotation)
            best = min(best, float(np.min(d - R)))
    return best


@pytest.mark.slow
def test_guaranteed_plans_of_the_sphere_arm_recover_clear_of_everything(arm):
    robot, spheres = arm
    kin = kinematics(robot)
    rng = np.random.default_rng(1)
    pairs = _link_pairs(robot)
    guaranteed = 0
    for kind in ("table",):
        scene = generate_cell(preset("panda", "position"), kind, 0).scene
        for _ in range(3):
            d = rng.normal(size=3)
            goal = kin.task_vector(READY[None])[0] + rng.uniform(0.05, 0.2) * d / np.linalg.norm(d)
            p = plan(robot, None, goal, scene, PlanOptions(time_limit_s=60), start_configuration=READY)
            if p.status != "guaranteed":
                continue
            guaranteed += 1
            paths = [p.path] + [recovery_path(p, j, at=float(at)).path for j in range(7) for at in (0.0, 0.6)]
            for path in paths:
                for q in dense(path, 0.02):
                    assert _sphere_clearance(pairs, spheres, q, scene) > 0, (kind, q)
    assert guaranteed >= 2


@pytest.mark.slow
def test_the_tests_kinematics_place_the_models_spheres(arm):
    """The test's own forward kinematics and sphere list give the centres and radii of the
    model's elements (sphere elements are point segments), so the distances above are the model's."""
    robot, spheres = arm
    rng = np.random.default_rng(4)
    for q in rng.uniform(robot.lower, robot.upper, (5, 7)):
        F = link_frames(q)
        mine = np.array([np.append(F[lk][:3, :3] @ c + F[lk][:3, 3], r) for lk, s in spheres.items() for c, r in s])
        seg = robot.collision_segments(q[None])[0]
        assert np.allclose(seg[:, 0], seg[:, 1], atol=1e-12)  # every element is a sphere
        theirs = np.column_stack([seg[:, 0], robot.element_radius])
        assert len(mine) == len(theirs)
        gap = np.linalg.norm(mine[:, None, :] - theirs[None, :, :], axis=2).min(axis=1)
        assert gap.max() < 1e-9, gap.max()
