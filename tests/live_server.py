"""A live uvicorn serving the app on a free loopback port, for tests that talk HTTP."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def live_server(**env_overrides: str):
    """Yield the base URL of a fresh server once ``/readyz`` answers; stop it afterwards."""
    port = free_port()
    env = {**os.environ, "FTPLAN_WORKERS": "1", "FTPLAN_WARM_WORKERS": "false", "FTPLAN_DEFAULT_TIME_LIMIT_S": "30", **env_overrides}
    proc = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "ftplan.service.app:create_app", "--factory", "--host", "127.0.0.1", "--port", str(port)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(480):
            try:
                if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if proc.poll() is not None:
                raise RuntimeError(proc.communicate()[1].decode())
            time.sleep(0.25)
        else:
            raise RuntimeError("the server did not become ready")
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
