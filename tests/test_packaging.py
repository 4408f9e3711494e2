"""Packaging: the wheel installs one top-level package, ``ftplan`` (``ftplan.solver`` and
``ftplan.service``, ``ftplan.study``), holds every module of the source folders, and imports from the wheel alone."""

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


@pytest.mark.slow
def test_only_ftplan_at_top_level(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"ftplan"}
    assert "ftplan/__init__.py" not in names  # a namespace package: no file of ours claims `ftplan`


@pytest.mark.slow
def test_wheel_holds_every_module(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("solver", "service", "study"):
        for p in (ROOT / folder).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts:
                assert f"ftplan/{folder}/{p.relative_to(ROOT / folder).as_posix()}" in names, p


@pytest.mark.slow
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


def _tag(whl: Path) -> str:
    meta = zipfile.ZipFile(whl).read(next(n for n in zipfile.ZipFile(whl).namelist() if n.endswith(".dist-info/WHEEL")))
    return next(ln.split(":", 1)[1].strip() for ln in meta.decode().splitlines() if ln.startswith("Tag:"))


@pytest.mark.slow
def test_a_wheel_with_prebuilt_kernels_is_tagged_for_its_platform(wheel: Path, tmp_path: Path) -> None:
    """Prebuilt shared objects run only on the platform they were built for: such a wheel is
    ``py3-none-<platform>``, one without them ``py3-none-any``."""
    import sysconfig

    plat = sysconfig.get_platform().replace("-", "_").replace(".", "_")
    prebuilt = any((ROOT / "solver" / "native" / "prebuilt").glob("*.so"))
    assert _tag(wheel) == (f"py3-none-{plat}" if prebuilt else "py3-none-any")
    tree = tmp_path / "tree"
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (tree / f).parent.mkdir(parents=True, exist_ok=True)
            (tree / f).write_bytes((ROOT / f).read_bytes())
    (tree / "solver" / "native" / "prebuilt").mkdir(parents=True, exist_ok=True)
    (tree / "solver" / "native" / "prebuilt" / "k-0.so").write_bytes(b"\x7fELF")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(tree)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    (whl,) = out.glob("ftplan-*.whl")
    assert _tag(whl) == f"py3-none-{plat}" and whl.name.endswith(f"-py3-none-{plat}.whl")
    assert "ftplan/solver/native/prebuilt/k-0.so" in zipfile.ZipFile(whl).namelist()
