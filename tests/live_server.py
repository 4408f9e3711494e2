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


#: a heavy request: a 200 x 200 workspace map at a 0.25 degree step with refined boxes (seconds of work)
HEAVY_MAP = {"robot": {"preset": "planar3"}, "x_range": [-2.9, 2.9], "y_range": [-2.9, 2.9],
             "nx": 200, "ny": 200, "step_deg": 0.25, "refine_bounds": True}


def abandon(base: str, count: int, body: dict = HEAVY_MAP, path: str = "/v1/workspace-map?time_limit_s=10", after_s: float = 0.3) -> None:
    """Send ``count`` requests of ``body`` to ``path`` on raw sockets and close them after ``after_s``
    seconds without reading an answer (clients that went away)."""
    import json
    import socket
    import time

    host, port = base.removeprefix("http://").split(":")
    data = json.dumps(body).encode()
    head = f"POST {path} HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\ncontent-length: {len(data)}\r\n\r\n".encode()
    socks = []
    for _ in range(count):
        s = socket.create_connection((host, int(port)))
        s.sendall(head + data)
        socks.append(s)
    time.sleep(after_s)
    for s in socks:
        s.close()
