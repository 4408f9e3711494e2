"""Plan and recover through the HTTP API with a client generated from ``openapi/openapi.json``.

Start the server in one terminal (``make run``), then in another::

    .venv/bin/python examples/http_client.py [http://127.0.0.1:8000]

The client package is generated on the fly with openapi-python-client (installed by the ``dev``
extra) into a temporary folder; in your own project, generate it once with
``openapi-python-client generate --path openapi/openapi.json --meta none``.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def generated_client(where: Path):
    tool = Path(sys.executable).parent / "openapi-python-client"
    subprocess.run([str(tool), "generate", "--path", str(ROOT / "openapi" / "openapi.json"), "--meta", "none"],
                   cwd=where, check=True, capture_output=True, timeout=300)
    sys.path.insert(0, str(where))
    return importlib.import_module("ftplan_client")


def main(base_url: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        pkg = generated_client(Path(tmp))
        import httpx
        from ftplan_client.api.plans import create_plan, create_recovery
        from ftplan_client.models import PlanRequest, RecoveryRequest

        client = pkg.Client(base_url=base_url, timeout=httpx.Timeout(60.0))
        body = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
                "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}
        plan = create_plan.sync(client=client, body=PlanRequest.from_dict(body))
        print(f"status: {plan.status}; {len(plan.path)} configurations on the nominal path")
        for joint in range(3):
            rec = create_recovery.sync(client=client, body=RecoveryRequest.from_dict({**body, "failure": {"joint": joint, "at": 0.5}}))
            print(f"  joint {rec.locked_joint} locked at {rec.locked_value:+.3f} rad: {len(rec.path)} configurations, "
                  f"goal error {rec.goal_error:.2e}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8000")
