"""The ``ftplan`` command line.

``ftplan OPERATION [FILE|-] [--jsonl]`` reads one JSON request (or, with ``--jsonl``, one request
per line, answering one JSON line each) and prints the JSON response.  Requests and responses are
the models of :mod:`ftplan.service.schemas`, the same ones the HTTP API serves.

Other commands: ``ftplan robots`` (the presets), ``ftplan demo`` (a printed self-motion analysis).

Bad input gets a one-line error on stderr and exit status 2 (with ``--jsonl`` an
``{"error": ...}`` line for that request, and status 2 at the end), never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, TextIO

import numpy as np
from ftplan.solver.errors import FtplanError
from pydantic import ValidationError

from . import operations

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 70


def _validation_message(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        loc = ".".join(str(p) for p in err.get("loc", ())) or "(body)"
        parts.append(f"{loc}: {err.get('msg')}")
    more = f" (+{exc.error_count() - 3} more)" if exc.error_count() > 3 else ""
    return "invalid request: " + "; ".join(parts) + more


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a valid JSON number")


def parse_json(text: str) -> Any:
    """Strict JSON: NaN and Infinity are rejected (they are not JSON)."""
    return json.loads(text, parse_constant=_reject_constant)


def run_one(operation: str, text: str) -> tuple[str | None, str | None]:
    """Run one request; returns ``(response_json, None)`` or ``(None, error_message)``."""
    model, handler = operations.OPERATIONS[operation]
    try:
        payload = parse_json(text)
    except ValueError as exc:
        return None, f"invalid JSON: {exc}"
    try:
        req = model.model_validate(payload)
        resp = handler(req)
    except ValidationError as exc:
        return None, _validation_message(exc)
    except FtplanError as exc:
        return None, f"{exc.code}: {exc.message}"
    return resp.model_dump_json(), None


def _read(path: str) -> TextIO:
    if path == "-":
        return sys.stdin
    return open(path, encoding="utf-8")


def _serve_operation(args: argparse.Namespace) -> int:
    try:
        stream = _read(args.file)
    except OSError as exc:
        print(f"ftplan: cannot read {args.file}: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    with stream:
        if not args.jsonl:
            out, err = run_one(args.operation, stream.read())
            if err:
                print(f"ftplan {args.operation}: {err}", file=sys.stderr)
                return EXIT_BAD_INPUT
            print(out)
            return 0
        status = 0
        for lineno, line in enumerate(stream, 1):
            if not line.strip():
                continue
            out, err = run_one(args.operation, line)
            if err:
                print(json.dumps({"error": err, "line": lineno}))
                print(f"ftplan {args.operation}: line {lineno}: {err}", file=sys.stderr)
                status = EXIT_BAD_INPUT
            else:
                print(out)
            sys.stdout.flush()
        return status


def demo() -> int:
    """Print a self-motion analysis of the 002 arm and the critical-task constraints of 000."""
    from ftplan import solver
    robot = solver.preset("planar3-100")
    print("ftplan demo: self-motion analysis of planar3-100 (links 100, 100, 100; continuous joints)")
    print(f"{'target':>16} {'comps':>5} {'length [deg]':>13} {'trace [ms]':>10}  bounds per joint [deg]")
    for target in ([50.0, 0.0], [100.0, 1.0], [150.0, 0.0], [250.0, 0.0], [290.0, 30.0]):
        sm = solver.self_motion(robot, np.array(target))
        boxes = solver.manifold_boxes(robot, sm)
        hull = "  ".join(
            "[" + ", ".join(f"{np.degrees(lo):7.2f}..{np.degrees(hi):7.2f}" for lo, hi in b.bounds) + "]" for b in boxes
        )
        print(f"{str(target):>16} {len(sm.components):5d} {sm.total_length_deg:13.2f} {sm.timing_ms:10.2f}  {hull}")
    arm = solver.preset("planar3")
    pts = np.array([[1.2, 0.3], [1.0, 0.8], [0.9, -0.6]])
    jc = solver.joint_constraints(arm, pts)
    print("\nplanar3 (links 1, 1, 1), critical points", pts.tolist())
    print("  joint constraints [deg]:", [[round(float(np.degrees(v)), 2) for v in iv] for iv in jc.constraints])
    print("  feasible:", jc.feasible, "-", jc.reason)
    for k, w in enumerate(jc.witnesses):
        print(f"  point {k}: witness [deg] {np.round(np.degrees(w), 2).tolist()}  margin {jc.margins[k]:.3f} rad")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ftplan", description="failure-tolerant motion planning for redundant arms")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in operations.OPERATIONS:
        p = sub.add_parser(name, help=f"run the {name} operation on a JSON request")
        p.add_argument("file", nargs="?", default="-", help="request file, or - for stdin (default)")
        p.add_argument("--jsonl", action="store_true", help="one request per line, one response line each")
        p.set_defaults(operation=name)
    sub.add_parser("robots", help="list the robot presets with their parameters")
    sub.add_parser("demo", help="print a self-motion and joint-constraint analysis")
    sub.add_parser("openapi", help="print the OpenAPI document of the HTTP API")
    serve = sub.add_parser("serve", help="serve the HTTP API with uvicorn")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=1, help="uvicorn server processes (each with its solver pool)")
    try:
        from . import study_cli

        study_cli.register(sub)
    except ImportError:  # pragma: no cover - the study needs optional packages
        study_cli = None  # type: ignore[assignment]
    args = parser.parse_args(argv)
    try:
        if args.command == "openapi":
            from .app import openapi_spec

            print(json.dumps(openapi_spec(), indent=2, sort_keys=True))
            return 0
        if args.command == "serve":
            import uvicorn

            print(f"ftplan: serving http://{args.host}:{args.port} (docs at /docs)", file=sys.stderr)
            uvicorn.run("ftplan.service.app:create_app", factory=True, host=args.host, port=args.port, workers=args.workers,
                        log_level="warning")
            return 0
        if args.command == "study" and study_cli is not None:
            return study_cli.run(args)
        if args.command == "robots":
            print(operations.robots().model_dump_json(indent=2))
            return 0
        if args.command == "demo":
            return demo()
        return _serve_operation(args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # never a traceback on the terminal
        print(f"ftplan: internal error ({type(exc).__name__}): {exc}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
