"""Server memory under huge streamed uploads: peak RSS of the uvicorn process while ``--clients``
clients each stream ``--mib`` MiB as a chunked body (no Content-Length) to ``POST /v1/plans``,
without a token (answered 401 before the body is read) and with one (answered 413 at the 1 MiB cap).

Usage: .venv/bin/python benchmarks/body_cap.py [--clients 8] [--mib 100]
Bounded: each client stops when the server answers or closes, or after its body.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHUNK = 256 * 1024


def rss_mib(pid: int, field: str = "VmRSS") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no {field} for {pid}")


def upload(port: int, mib: int, auth: str, out: list) -> None:
    """Stream ``mib`` MiB chunked; record (status line, MiB sent before the answer)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=60)
    s.sendall(f"POST /v1/plans HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
              f"Transfer-Encoding: chunked\r\n{auth}\r\n".encode())
    framed = f"{CHUNK:x}\r\n".encode() + b" " * CHUNK + b"\r\n"
    sent, answer = 0, b""
    s.setblocking(False)
    try:
        while sent < mib << 20 and not answer:
            try:
                s.sendall(framed)
                sent += CHUNK
            except BlockingIOError:
                pass
            except OSError:
                break
            try:
                answer = s.recv(256)
            except BlockingIOError:
                pass
        if not answer:
            s.settimeout(60)
            s.setblocking(True)
            if sent >= mib << 20:
                s.sendall(b"0\r\n\r\n")
            answer = s.recv(256)
    except OSError:
        pass
    finally:
        s.close()
    out.append((answer.split(b"\r\n")[0].decode(errors="replace"), sent / (1 << 20)))


def run(port: int, pid: int, clients: int, mib: int, auth: str) -> dict:
    idle = rss_mib(pid)
    Path(f"/proc/{pid}/clear_refs").write_text("5")  # reset the peak (VmHWM) to the current RSS
    out: list = []
    threads = [threading.Thread(target=upload, args=(port, mib, auth, out)) for _ in range(clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    time.sleep(0.2)
    return {"idle": idle, "peak": rss_mib(pid, "VmHWM"), "wall": wall, "answers": sorted({a for a, _ in out}),
            "sent_max": max(s for _, s in out)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--mib", type=int, default=100)
    ap.add_argument("--port", type=int, default=18093)
    args = ap.parse_args()
    header("body cap: server RSS under streamed uploads")
    env = {**os.environ, "FTPLAN_WORKERS": "1", "FTPLAN_WARM_WORKERS": "false", "FTPLAN_API_KEYS": "bench-key",
           "FTPLAN_LOG_LEVEL": "WARNING"}
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "ftplan.service.app:create_app", "--factory", "--host", "127.0.0.1",
                             "--port", str(args.port), "--log-level", "warning"], cwd=ROOT, env=env)
    try:
        url = f"http://127.0.0.1:{args.port}"
        for _ in range(480):
            try:
                if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.25)
        print(f"{args.clients} clients x {args.mib} MiB chunked, uvicorn {proc.pid} (solver workers are separate processes)")
        for name, auth in (("no token", ""), ("valid token", "Authorization: Bearer bench-key\r\n")):
            r = run(args.port, proc.pid, args.clients, args.mib, auth)
            print(f"{name:<12} answers {r['answers']}  idle {r['idle']:.1f} MiB  peak {r['peak']:.1f} MiB  "
                  f"peak - idle {r['peak'] - r['idle']:.1f} MiB  most sent before the answer {r['sent_max']:.1f} MiB  wall {r['wall']:.2f} s")
    finally:
        proc.terminate()
        proc.wait(timeout=30)


if __name__ == "__main__":
    main()
