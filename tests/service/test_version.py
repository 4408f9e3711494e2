"""One version, from the package metadata: ``ftplan --version``, the OpenAPI ``info.version`` and
``GET /v1/version`` agree with pyproject.toml."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from ftplan.service.api import create_app, openapi_spec
from ftplan.service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


@pytest.mark.slow
def test_cli_version_is_the_pyproject_version() -> None:
    out = subprocess.run([str(Path(sys.executable).parent / "ftplan"), "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.startswith(f"ftplan {VERSION}")


@pytest.mark.slow
def test_openapi_and_version_route_agree() -> None:
    assert openapi_spec()["info"]["version"] == VERSION
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    class Pool:  # the route needs no worker
        alive, size, busy, replaced = True, 0, 0, 0

    with TestClient(create_app(Settings(warm_workers=False), pool=Pool())) as client:  # type: ignore[arg-type]
        body = client.get("/v1/version").json()
    assert body["version"] == VERSION and body["api"] == "v1"
    from ftplan.solver.version import SOURCE_ROOT

    if head and (SOURCE_ROOT / ".git").exists():  # run from a git checkout: its HEAD (possibly marked as changed)
        assert body["commit"].startswith(head)
    elif not os.environ.get("FTPLAN_GIT_COMMIT"):  # an installed wheel knows no commit
        assert body["commit"] is None
