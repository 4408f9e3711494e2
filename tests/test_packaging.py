"""Packaging: the wheel installs one top-level package, ``ftplan`` (``ftplan.solver`` and
``ftplan.service``), holds every module of the source folders, and imports from the wheel alone."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (whl,) = out.glob("ftplan-*.whl")
    return whl


def test_only_ftplan_at_top_level(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"ftplan"}
    assert "ftplan/__init__.py" not in names  # a namespace package: no file of ours claims `ftplan`


def test_wheel_holds_every_module(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("solver", "service"):
        for p in (ROOT / folder).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts:
                assert f"ftplan/{folder}/{p.relative_to(ROOT / folder).as_posix()}" in names, p


def test_wheel_imports_without_the_source_tree(wheel: Path, tmp_path: Path) -> None:
    zipfile.ZipFile(wheel).extractall(tmp_path)
    code = (
        "import sys\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in type(f).__module__.lower()]\n"
        "sys.path_hooks[:] = [h for h in sys.path_hooks if 'editable' not in repr(h).lower()]\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "import ftplan.solver as s\n"
        f"assert s.__file__.startswith({str(tmp_path)!r}), s.__file__\n"
        "assert 'fastapi' not in sys.modules and 'pydantic' not in sys.modules\n"
        "import numpy as np\n"
        "p = s.plan(s.preset('planar3-100'), np.array([150.0, 0.0]), np.array([100.0, 120.0]), s.Obstacles.empty(2))\n"
        "print(p.status)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("guaranteed", "necessary_condition_failed", "no_failure_surface")
