"""Tests of the ``ftplan`` command line (service.cli), in-process and as the console script.

The answers are checked with an independent planar FK / Jacobian written here and numpy's SVD.
"""
from __future__ import annotations

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ftplan.service.cli import main

PI = math.pi
FTPLAN = Path(sys.executable).parent / "ftplan"


# ----------------------------------------------------------------------------- references
def planar_fk(lengths, theta):
    phi = np.cumsum(theta)
    return np.array([np.sum(lengths * np.cos(phi)), np.sum(lengths * np.sin(phi))])


def planar_jacobian(lengths, theta):
    """Column i: d tip / d theta_i = sum_{k >= i} l_k (-sin phi_k, cos phi_k)."""
    phi = np.cumsum(theta)
    n = len(theta)
    J = np.zeros((2, n))
    for i in range(n):
        J[0, i] = -np.sum(lengths[i:] * np.sin(phi[i:]))
        J[1, i] = np.sum(lengths[i:] * np.cos(phi[i:]))
    return J


def run(capsys, monkeypatch, argv, stdin_text=None):
    if stdin_text is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin_text))
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ---------------------------------------------------------------------------- operations
def test_self_motion_planar3_100(capsys, monkeypatch):
    req = {"robot": {"preset": "planar3-100"}, "target": [150, 0], "step_deg": 2}
    code, out, err = run(capsys, monkeypatch, ["self-motion"], json.dumps(req))
    assert code == 0, err
    resp = json.loads(out)
    comps = resp["components"]
    assert len(comps) >= 1
    L = np.array([100.0, 100.0, 100.0])
    n_samples = 0
    for c in comps:
        S = np.asarray(c["samples"])
        assert S.ndim == 2 and S.shape[1] == 3 and len(S) > 10
        tips = np.array([planar_fk(L, th) for th in S])
        assert np.max(np.linalg.norm(tips - [150.0, 0.0], axis=1)) < 1e-6
        assert c["dimension"] == 1
        assert len(c["bounds"]) == 3
        for th in S:  # every sample inside its component's box (continuous joints: up to 2 pi)
            for v, (lo, hi) in zip(th, c["bounds"]):
                k = np.round((v - np.clip(v, lo, hi)) / (2 * PI))
                assert lo - 1e-6 <= v - 2 * PI * k <= hi + 1e-6
        n_samples += len(S)
    assert resp["total_length_deg"] == pytest.approx(sum(c["length_deg"] for c in comps), rel=1e-12)
    assert resp["total_length_deg"] > 0
    # samples ~ step_deg apart in joint space: the length is about (samples per closed loop) * step
    closed = [c for c in comps if c["closed"]]
    for c in closed:
        assert c["length_deg"] == pytest.approx(2.0 * len(c["samples"]), rel=0.1)


def test_failure_tolerance(capsys, monkeypatch, tmp_path):
    rng = np.random.default_rng(7)
    Q = rng.uniform(-PI, PI, (3, 3))
    f = tmp_path / "ft.json"
    f.write_text(json.dumps({"robot": {"preset": "planar3-100"}, "configurations": Q.tolist()}))
    code, out, err = run(capsys, monkeypatch, ["failure-tolerance", str(f)])
    assert code == 0, err
    resp = json.loads(out)
    L = np.array([100.0, 100.0, 100.0])
    per = np.asarray(resp["per_joint"])
    assert per.shape == (3, 3)
    for k, q in enumerate(Q):
        J = planar_jacobian(L, q)
        expected = [np.linalg.svd(np.delete(J, fj, axis=1), compute_uv=False)[-1] for fj in range(3)]
        np.testing.assert_allclose(per[k], expected, rtol=1e-9, atol=1e-9)
        assert resp["k_fm"][k] == pytest.approx(min(expected), rel=1e-9, abs=1e-9)
        assert resp["worst_joint"][k] == int(np.argmin(expected))


def test_failure_tolerance_hand_value(capsys, monkeypatch):
    # planar3 stretched out along x: J = [[0, 0, 0], [3, 2, 1]] has rank 1, every locked-joint
    # Jacobian is singular -> k_fm = 0; bent at a right angle at joint 2 it is not.
    req = {"robot": {"preset": "planar3"}, "configurations": [[0, 0, 0], [0, PI / 2, 0]]}
    code, out, err = run(capsys, monkeypatch, ["failure-tolerance"], json.dumps(req))
    assert code == 0, err
    resp = json.loads(out)
    assert resp["k_fm"][0] == pytest.approx(0.0, abs=1e-7)
    # at (0, pi/2, 0): J = [[-2, -2, -1], [1, 0, 0]]; lock joint 0 -> [[-2, -1], [0, 0]] singular
    assert resp["per_joint"][1][0] == pytest.approx(0.0, abs=1e-7)
    # lock joint 2 -> [[-2, -2], [1, 0]]: singular values of that 2x2, by hand: sqrt(4.5 -+ sqrt(16.25))
    assert resp["per_joint"][1][2] == pytest.approx(math.sqrt(4.5 - math.sqrt(16.25)), rel=1e-9)


def test_joint_constraints_planar3(capsys, monkeypatch):
    pts = [[1.2, 0.3], [1.0, 0.8], [0.9, -0.6]]
    req = {"robot": {"preset": "planar3"}, "task_points": pts}
    code, out, err = run(capsys, monkeypatch, ["joint-constraints", "-"], json.dumps(req))
    assert code == 0, err
    resp = json.loads(out)
    assert resp["feasible"] is True
    assert resp["unreachable"] == []
    C = np.asarray(resp["constraints"])
    assert C.shape == (3, 2) and np.all(C[:, 0] <= C[:, 1])
    L = np.ones(3)
    assert len(resp["witnesses"]) == 3
    for p, w, mg in zip(pts, resp["witnesses"], resp["margins"]):
        w = np.asarray(w)
        np.testing.assert_allclose(planar_fk(L, w), p, atol=1e-6)
        assert np.all(w >= C[:, 0] - 1e-9) and np.all(w <= C[:, 1] + 1e-9)
        assert np.all(w >= -PI - 1e-9) and np.all(w <= PI + 1e-9)  # the robot's own limits
        # the reported margin is the distance to the nearest face
        assert mg == pytest.approx(np.min(np.minimum(w - C[:, 0], C[:, 1] - w)), abs=1e-6)
    assert sorted(resp["ranking"]) == [0, 1, 2]


def test_jsonl_two_good_one_bad(capsys, monkeypatch):
    good1 = json.dumps({"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]})
    bad = json.dumps({"robot": {"preset": "nope"}, "configurations": [[0.1, 0.2, 0.3]]})
    good2 = json.dumps({"robot": {"preset": "planar3-100"}, "configurations": [[0.5, -1.0, 2.2]]})
    code, out, err = run(capsys, monkeypatch, ["failure-tolerance", "--jsonl"], "\n".join([good1, bad, good2]) + "\n")
    assert code == 2
    lines = out.strip().splitlines()
    assert len(lines) == 3
    parsed = [json.loads(line) for line in lines]
    assert "k_fm" in parsed[0] and "k_fm" in parsed[2]
    assert set(parsed[1]) >= {"error"} and parsed[1].get("line") == 2
    assert "preset" in parsed[1]["error"]
    # the good answers are right (independent Jacobian)
    J = planar_jacobian(np.full(3, 100.0), np.array([0.5, -1.0, 2.2]))
    kfm = min(np.linalg.svd(np.delete(J, f, axis=1), compute_uv=False)[-1] for f in range(3))
    assert parsed[2]["k_fm"][0] == pytest.approx(kfm, rel=1e-9)
    assert "Traceback" not in err


# ----------------------------------------------------------------------------- bad input
BAD = {
    "unknown preset": ('{"robot": {"preset": "ur5"}, "target": [1, 0]}', "preset"),
    "NaN": ('{"robot": {"preset": "planar3"}, "target": [NaN, 0]}', "NaN"),
    "wrong target length": ('{"robot": {"preset": "planar3"}, "target": [1, 0, 0]}', "target"),
    "beyond reach": ('{"robot": {"preset": "planar3-100"}, "target": [400, 0]}', "reach"),
    "missing field": ('{"robot": {"preset": "planar3"}}', "target"),
    "extra field": ('{"robot": {"preset": "planar3"}, "target": [1, 0], "bogus": 1}', "bogus"),
    "not JSON": ("this is not json", "JSON"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
@pytest.mark.parametrize("via", ["stdin", "file"])
def test_bad_input_one_line_exit_2(case, via, capsys, monkeypatch, tmp_path):
    text, keyword = BAD[case]
    if via == "stdin":
        code, out, err = run(capsys, monkeypatch, ["self-motion"], text)
    else:
        f = tmp_path / "req.json"
        f.write_text(text)
        code, out, err = run(capsys, monkeypatch, ["self-motion", str(f)])
    assert code == 2
    assert out == ""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert keyword.lower() in lines[0].lower(), lines[0]


def test_nonexistent_file(capsys, monkeypatch, tmp_path):
    missing = tmp_path / "does-not-exist.json"
    code, out, err = run(capsys, monkeypatch, ["self-motion", str(missing)])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0] and "Traceback" not in err


def test_robots_in_process(capsys, monkeypatch):
    code, out, err = run(capsys, monkeypatch, ["robots"])
    assert code == 0
    robots = {r["name"]: r for r in json.loads(out)["robots"]}
    assert set(robots) == {"planar3", "planar3-100", "puma560", "panda"}
    assert robots["planar3-100"]["parameters"]["link_lengths"] == [100.0, 100.0, 100.0]
    assert robots["panda"]["parameters"]["n"] == 7 and robots["panda"]["parameters"]["m"] == 6
    assert robots["puma560"]["parameters"]["tool"] == [0.0, 0.0, 0.1]


# ------------------------------------------------------------------------- console script
def test_console_script_robots_and_error():
    assert FTPLAN.exists(), FTPLAN
    p = subprocess.run([str(FTPLAN), "robots"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    names = sorted(r["name"] for r in json.loads(p.stdout)["robots"])
    assert names == ["panda", "planar3", "planar3-100", "puma560"]
    p = subprocess.run(
        [str(FTPLAN), "self-motion"],
        input='{"robot": {"preset": "planar3-100"}, "target": [400, 0]}',
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert "reach" in p.stderr
