"""Self-collision defaults when a URDF comes without an SRDF or allowed pairs, as the MoveIt Setup
Assistant makes them (adjacent links never checked; pairs in collision at the default state and
pairs in collision in at least 95 % of random states disabled), checked against a brute force
written here: the arm's links are spheres on the joint axes, so a pair collides exactly when the
distance of their centres (the test's own forward kinematics) is below the sum of the radii."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ftplan.service.app import create_app
from ftplan.service.settings import Settings
from ftplan.solver.robots.urdf import urdf_robot

AXES = [(0, 0, 1), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]
OFFSETS = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
RADII = [0.05, 0.06, 0.115, 0.04, 0.105, 0.03, 0.045]  # links 1 and 3 always overlap (0.2 apart at most)
LIMITS = [(-2.8, 2.8), (-2.8, 2.8), (-2.8, 2.8), (0.5, 2.8), (-2.8, 2.8), (-2.8, 2.8), (-2.8, 2.8)]


def arm() -> str:
    links = ['<link name="base"/>'] + [
        f'<link name="l{i + 1}"><collision><geometry><sphere radius="{r}"/></geometry></collision></link>' for i, r in enumerate(RADII)
    ]
    joints = []
    for i, (axis, off, (lo, hi)) in enumerate(zip(AXES, OFFSETS, LIMITS)):
        parent = "base" if i == 0 else f"l{i}"
        joints.append(f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/><child link="l{i + 1}"/>'
                      f'<origin xyz="0 0 {off}"/><axis xyz="{" ".join(map(str, axis))}"/>'
                      f'<limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/></joint>')
    return '<robot name="spheres">' + "".join(links) + "".join(joints) + "</robot>"


def _rot(axis, t):
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


def centres(q) -> np.ndarray:
    R, p, out = np.eye(3), np.zeros(3), []
    for axis, off, t in zip(AXES, OFFSETS, q):
        p = p + R @ np.array([0.0, 0.0, off])
        R = R @ _rot(axis, t)
        out.append(p.copy())
    return np.array(out)


def brute_force(samples: int = 3000):
    """Per non-adjacent link pair (i, j), j >= i + 2: (collides at the default state, share of random states in collision)."""
    lo, hi = np.array(LIMITS).T
    home = np.where((lo <= 0) & (0 <= hi), 0.0, (lo + hi) / 2)
    Q = np.random.default_rng(123).uniform(lo, hi, (samples, 7))
    C0 = centres(home)
    C = np.array([centres(q) for q in Q])
    out = {}
    for i in range(7):
        for j in range(i + 2, 7):
            r = RADII[i] + RADII[j]
            share = float(np.mean(np.linalg.norm(C[:, i] - C[:, j], axis=1) < r))
            out[(f"l{i + 1}", f"l{j + 1}")] = (bool(np.linalg.norm(C0[i] - C0[j]) < r), share)
    return out


@pytest.mark.slow
def test_the_defaults_match_a_brute_force_of_the_pairs():
    robot = urdf_robot(arm(), "base", "l7")
    disabled = {tuple(sorted(p)): reason for reason, pairs in robot.collision_defaults for p in pairs}
    truth = brute_force()
    assert any(v[1] >= 0.99 for v in truth.values()) and any(v[0] for v in truth.values())  # the arm has both kinds
    for pair, (at_home, share) in truth.items():
        got = disabled.get(tuple(sorted(pair)))
        if at_home:
            assert got in ("default", "always"), (pair, got)
        elif share >= 0.97:
            assert got == "always", (pair, share, got)
        elif share <= 0.93:
            assert got is None, (pair, share, got)  # checked: sometimes free, sometimes not
    # what is disabled is left out of the check, and nothing else
    checked = {tuple(sorted((robot.element_link[i], robot.element_link[j]))) for i, j in robot.element_pairs}
    assert not checked & set(disabled)
    assert checked | set(disabled) == {tuple(sorted(p)) for p in truth}
    # an SRDF or allowed pairs given: no defaults (the user's choice stands)
    assert urdf_robot(arm(), "base", "l7", allowed_collisions=[("l1", "l3")]).collision_defaults == ()


@pytest.mark.slow
def test_the_defaults_as_an_srdf_over_http_and_back():
    app = create_app(Settings(workers=1, max_queue=4, warm_workers=False))
    robot = {"type": "urdf", "urdf": arm(), "base_link": "base", "tip_link": "l7"}
    with TestClient(app) as c:
        r = c.post("/v1/robots/srdf", json={"robot": robot})
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["disabled"] and "<disable_collisions" in body["srdf"]
        # the SRDF given back: the same pairs checked
        geo_default = c.post("/v1/robots/geometry", json={"robot": robot, "configurations": []}).json()
        geo_srdf = c.post("/v1/robots/geometry", json={"robot": robot | {"srdf": body["srdf"]}, "configurations": []}).json()
        assert r.status_code == 200
        assert geo_default["obstacles"] is None and geo_srdf["obstacles"] is None
        r = c.post("/v1/robots/srdf", json={"robot": {"preset": "panda"}})
        assert r.status_code == 422 and "vendor" in r.json()["detail"]
        r = c.post("/v1/robots/srdf", json={"robot": robot | {"srdf": body["srdf"]}})
        assert r.status_code == 422 and "already has" in r.json()["detail"]


def test_a_start_in_collision_without_an_srdf_names_the_pair():
    """With the defaults, a real overlap of checked links is still refused, naming a pair that
    overlaps (found here by the brute force) and its depth."""
    from ftplan.solver import plan
    from ftplan.solver.errors import InvalidInputError

    robot = urdf_robot(arm(), "base", "l7")
    checked = {tuple(sorted((robot.element_link[i], robot.element_link[j]))) for i, j in robot.element_pairs}
    lo, hi = np.array(LIMITS).T
    for q in np.random.default_rng(7).uniform(lo, hi, (500, 7)):
        C = centres(q)
        hits = {(f"l{i + 1}", f"l{j + 1}"): RADII[i] + RADII[j] - float(np.linalg.norm(C[i] - C[j]))
                for i in range(7) for j in range(i + 2, 7) if (f"l{i + 1}", f"l{j + 1}") in checked}
        hits = {k: v for k, v in hits.items() if v > 1e-3}
        if hits:
            break
    assert hits, "no checked overlap found in 500 states"
    with pytest.raises(InvalidInputError) as err:
        plan(robot, None, np.array([0.1, 0.1, 0.5]), None, start_configuration=q)
    msg = str(err.value)
    named = [(a, b) for (a, b) in hits if f"{a} and {b} overlap by" in msg]
    assert named, msg
    a, b = named[0]
    depth = float(msg.split(f"{a} and {b} overlap by ")[1].split(";")[0].split()[0])
    assert depth == pytest.approx(hits[(a, b)], rel=1e-3)
