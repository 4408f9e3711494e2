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

from ftplan.service.cli.main import main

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
    """Run ``main(argv)`` with ``stdin_text`` (str, or bytes as they would come from a pipe) on stdin."""
    if stdin_text is not None:
        data = stdin_text.encode() if isinstance(stdin_text, str) else stdin_text
        monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))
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
    assert set(parsed[1]) == {"error"} and set(parsed[1]["error"]) == {"code", "detail", "line"}
    assert parsed[1]["error"]["line"] == 2 and parsed[1]["error"]["code"] == "invalid-request"
    assert "preset" in parsed[1]["error"]["detail"]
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
    assert set(robots) == {"planar3", "planar3-100", "puma560", "panda", "panda-dh", "xarm7"}
    assert robots["planar3-100"]["parameters"]["link_lengths"] == [100.0, 100.0, 100.0]
    assert robots["panda"]["parameters"]["n"] == 7 and robots["panda"]["parameters"]["m"] == 6
    assert robots["puma560"]["parameters"]["tool"] == [0.0, 0.0, 0.1]


# ------------------------------------------------------------------ encodings, nesting, streams
FT_REQ = {"robot": {"preset": "planar3-100"}, "configurations": [[0.5, -1.0, 2.2]]}
DEEP = b'{"robot": {"preset": "planar3"}, "target": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
BAD_UTF8 = b'{"robot": {"preset": "planar3"}, "target": [1, 0], "note": "\xff\xfe"}'


def _kfm(q):
    """k_fm of planar3-100 at q: the smallest singular value over the locked-joint Jacobians."""
    J = planar_jacobian(np.full(3, 100.0), np.asarray(q, float))
    return min(np.linalg.svd(np.delete(J, f, axis=1), compute_uv=False)[-1] for f in range(3))


def _bad_input_or_fail(code, out, err, keyword):
    assert code == 2 and out == "" and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert keyword.lower() in lines[0].lower(), lines[0]


@pytest.mark.parametrize("via", ["stdin", "file"])
@pytest.mark.parametrize(("data", "keyword"), [(DEEP, "nested too deeply"), (BAD_UTF8, "UTF-8")], ids=["deep", "utf8"])
def test_deep_nesting_and_invalid_utf8_are_bad_input(data, keyword, via, capsys, monkeypatch, tmp_path):
    if via == "stdin":
        code, out, err = run(capsys, monkeypatch, ["self-motion"], data)
    else:
        f = tmp_path / "req.json"
        f.write_bytes(data)
        code, out, err = run(capsys, monkeypatch, ["self-motion", str(f)])
    _bad_input_or_fail(code, out, err, keyword)


@pytest.mark.parametrize("via", ["stdin", "file", "jsonl"])
def test_leading_bom_is_stripped(via, capsys, monkeypatch, tmp_path):
    data = b"\xef\xbb\xbf" + json.dumps(FT_REQ).encode()
    if via == "file":
        f = tmp_path / "req.json"
        f.write_bytes(data)
        code, out, err = run(capsys, monkeypatch, ["failure-tolerance", str(f)])
    else:
        argv = ["failure-tolerance"] + (["--jsonl"] if via == "jsonl" else [])
        code, out, err = run(capsys, monkeypatch, argv, data + b"\n")
    assert code == 0, err
    assert json.loads(out)["k_fm"][0] == pytest.approx(_kfm(FT_REQ["configurations"][0]), rel=1e-9)


def test_jsonl_invalid_utf8_line_gets_its_own_error_record(capsys, monkeypatch, tmp_path):
    q1, q3 = [0.1, 0.2, 0.3], [0.5, -1.0, 2.2]
    f = tmp_path / "reqs.jsonl"
    f.write_bytes(b"\n".join([
        json.dumps({**FT_REQ, "configurations": [q1]}).encode(),
        b'{"robot": {"preset": "planar3\xff"}, "configurations": [[0, 0, 0]]}',
        b"",  # blank: not a request, no answer
        json.dumps({**FT_REQ, "configurations": [q3]}).encode(),
    ]) + b"\n")
    code, out, err = run(capsys, monkeypatch, ["failure-tolerance", "--jsonl", str(f)])
    assert code == 2
    parsed = [json.loads(line) for line in out.strip().splitlines()]
    assert len(parsed) == 3
    assert parsed[0]["k_fm"][0] == pytest.approx(_kfm(q1), rel=1e-9)
    assert parsed[1]["error"]["code"] == "invalid-encoding" and parsed[1]["error"]["line"] == 2
    assert "UTF-8" in parsed[1]["error"]["detail"]
    assert parsed[2]["k_fm"][0] == pytest.approx(_kfm(q3), rel=1e-9)
    assert len(err.strip().splitlines()) == 1 and "line 2" in err and "Traceback" not in err


def _explode_on_first_joint(value):
    """Make failure-tolerance fail inside the solver (a bug) for configurations starting at ``value``."""
    from ftplan.service import operations

    model, handler = operations.OPERATIONS["failure-tolerance"]

    def broken(req):
        if req.configurations[0][0] == value:
            raise ZeroDivisionError("simulated solver bug")
        return handler(req)

    return {**operations.OPERATIONS, "failure-tolerance": (model, broken)}


def test_jsonl_internal_failure_is_that_lines_record_and_the_stream_goes_on(capsys, monkeypatch):
    from ftplan.service import operations

    monkeypatch.setattr(operations, "OPERATIONS", _explode_on_first_joint(0.25))
    lines = [json.dumps({**FT_REQ, "configurations": [q]}) for q in ([0.1, 0.2, 0.3], [0.25, 0, 0], [0.5, -1.0, 2.2])]
    bad = json.dumps({"robot": {"preset": "nope"}, "configurations": [[0, 0, 0]]})
    code, out, err = run(capsys, monkeypatch, ["failure-tolerance", "--jsonl"], "\n".join([*lines, bad]) + "\n")
    assert code == 70  # an internal failure outranks bad input
    parsed = [json.loads(line) for line in out.strip().splitlines()]
    assert len(parsed) == 4
    assert parsed[0]["k_fm"][0] == pytest.approx(_kfm([0.1, 0.2, 0.3]), rel=1e-9)
    assert parsed[1] == {"error": {"code": "internal", "detail": "ZeroDivisionError: simulated solver bug", "line": 2}}
    assert parsed[2]["k_fm"][0] == pytest.approx(_kfm([0.5, -1.0, 2.2]), rel=1e-9)
    assert parsed[3]["error"]["code"] == "invalid-request" and parsed[3]["error"]["line"] == 4
    assert "Traceback" not in err and len(err.strip().splitlines()) == 2


def test_single_request_internal_failure_exits_70(capsys, monkeypatch):
    from ftplan.service import operations

    monkeypatch.setattr(operations, "OPERATIONS", _explode_on_first_joint(0.25))
    code, out, err = run(capsys, monkeypatch, ["failure-tolerance"], json.dumps({**FT_REQ, "configurations": [[0.25, 0, 0]]}))
    assert code == 70 and out == ""
    assert len(err.strip().splitlines()) == 1 and "internal" in err and "Traceback" not in err


def test_help_names_the_exit_statuses(capsys):
    with pytest.raises(SystemExit) as info:
        main(["failure-tolerance", "--help"])
    assert info.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "exit status: 0" in out and "2 bad input" in out and "70 internal failure" in out
    assert '{"error": {"code", "detail", "line"}}' in out


# ------------------------------------------------------------------------- console script
@pytest.mark.slow
def test_console_script_robots_and_error():
    assert FTPLAN.exists(), FTPLAN
    p = subprocess.run([str(FTPLAN), "robots"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    names = sorted(r["name"] for r in json.loads(p.stdout)["robots"])
    assert names == ["panda", "panda-dh", "planar3", "planar3-100", "puma560", "xarm7"]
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


@pytest.mark.slow
def test_console_script_reads_bytes():
    """Real pipes: invalid UTF-8 and deep nesting are bad input (2); a BOM is accepted."""
    for data, code in ((BAD_UTF8, 2), (DEEP, 2), (b"\xef\xbb\xbf" + json.dumps(FT_REQ).encode(), 0)):
        p = subprocess.run([str(FTPLAN), "failure-tolerance"], input=data, capture_output=True, timeout=60)
        assert p.returncode == code, p.stderr
        assert b"Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == (1 if code else 0)


@pytest.mark.slow
def test_the_core_install_command_line_says_which_extra_to_install():
    """Without the service extra (pydantic missing here) ``ftplan`` printed a pydantic traceback."""
    import subprocess
    import sys

    code = "import sys; sys.modules['pydantic'] = None; from ftplan.service.cli.entry import main; sys.exit(main(['robots']))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "pip install 'ftplan[service]'" in out.stderr and "Traceback" not in out.stderr
