"""The ``ftplan`` command line.

``ftplan OPERATION [FILE|-] [--jsonl]`` reads one JSON request (or, with ``--jsonl``, one request
per line, answering one JSON line each) and prints the JSON response.  Requests and responses are
the models of :mod:`ftplan.service.schemas`, the same ones the HTTP API serves, and the answers come
from the same :mod:`ftplan.service.operations` functions.

Input is read as bytes and decoded as UTF-8 (per line with ``--jsonl``); a leading UTF-8 byte order
mark is stripped.  Bad input (unreadable file, invalid UTF-8, invalid or too deeply nested JSON, a
request the schema or the solver rejects) gets one line on stderr and exit status 2, never a
traceback; an internal failure gets one line and status 70.

With ``--jsonl`` every non-blank line gets exactly one answer line, in order: the response, or an
error record ``{"error": {"code": ..., "detail": ..., "line": N}}`` (``N`` counts from 1, blank
lines included; blank lines are not requests and get no answer).  The stream goes on after a failed
line; the exit status at the end is 70 if any line failed internally, else 2 if any line was bad
input, else 0.

Other commands: ``ftplan robots`` (the presets), ``ftplan demo`` (a printed self-motion analysis),
``ftplan simulate FILE [--out DIR]`` (the ``plan-simulate`` operation: the plan executed in MuJoCo; with
``--out`` also its JSON and the figures ``joints``, ``task_error`` and ``distance`` written to DIR),
``ftplan scene FILE`` (the ftplan obstacles of a MoveIt planning scene file, YAML or JSON: the
``obstacles`` a plan request takes, the object names, the allowed collision pairs; exit status 2 for
an unreadable file or a scene the reader refuses).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, BinaryIO, cast

import numpy as np
from pydantic import BaseModel, ValidationError

from ftplan.service import operations
from ftplan.solver.errors import FtplanError
from ftplan.solver.version import version_text

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 70
BOM = b"\xef\xbb\xbf"

EXIT_STATUS_HELP = (
    "exit status: 0 answered; 2 bad input (with --jsonl: some line was bad input); "
    "70 internal failure (with --jsonl: some line failed internally, which takes precedence over 2)"
)


@dataclass(frozen=True)
class Failure:
    """Why a request got no response: ``code`` (``invalid-encoding``, ``invalid-json``,
    ``invalid-request``, a solver error code such as ``unreachable-target``, or ``internal``)
    and a one-line ``detail``."""

    code: str
    detail: str

    @property
    def internal(self) -> bool:
        return self.code == "internal"

    def line(self) -> str:
        return f"{self.code}: {self.detail}"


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
    """Strict JSON: NaN and Infinity are rejected (they are not JSON); nesting deeper than the
    interpreter's recursion limit is a ValueError, not a RecursionError."""
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise ValueError("the JSON is nested too deeply") from None


def decode(data: bytes) -> str:
    """UTF-8 text of ``data`` without a leading byte order mark (UnicodeDecodeError if invalid)."""
    return data.removeprefix(BOM).decode("utf-8")


def _one_line(text: str) -> str:
    return " ".join(text.split())


def run_request(operation: str, data: bytes) -> tuple[str, None] | tuple[None, Failure]:
    """Run one request given as bytes; returns ``(response_json, None)`` or ``(None, failure)``."""
    model, handler = operations.OPERATIONS[operation]
    try:
        text = decode(data)
    except UnicodeDecodeError as exc:
        return None, Failure("invalid-encoding", f"invalid UTF-8 at byte {exc.start}: {exc.reason}")
    try:
        payload = parse_json(text)
    except ValueError as exc:
        return None, Failure("invalid-json", _one_line(f"invalid JSON: {exc}"))
    try:
        req = cast("type[BaseModel]", model).model_validate(payload)
        return handler(req).model_dump_json(), None
    except ValidationError as exc:
        return None, Failure("invalid-request", _one_line(_validation_message(exc)))
    except FtplanError as exc:
        return None, Failure(exc.code, _one_line(exc.message))
    except Exception as exc:  # a bug: this request's failure, never a traceback
        return None, Failure("internal", _one_line(f"{type(exc).__name__}: {exc}"))


def _binary_stdin() -> BinaryIO:
    buffer = getattr(sys.stdin, "buffer", None)
    if buffer is not None:
        return buffer
    # a text stream without bytes underneath (tests): its text, encoded again
    return io.BytesIO(sys.stdin.read().encode("utf-8", "surrogatepass"))


def _open(path: str) -> BinaryIO:
    return _binary_stdin() if path == "-" else open(path, "rb")


def _records(stream: BinaryIO) -> Iterator[tuple[int, bytes]]:
    """``(line number, bytes)`` of the non-blank lines, the byte order mark stripped from the first."""
    for lineno, raw in enumerate(stream, 1):
        if lineno == 1:
            raw = raw.removeprefix(BOM)
        if raw.strip():
            yield lineno, raw


def _serve_operation(args: argparse.Namespace) -> int:
    op = args.operation
    try:
        stream = _open(args.file)
    except OSError as exc:
        print(f"ftplan: cannot read {args.file}: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if not args.jsonl:
            try:
                data = stream.read()
            except OSError as exc:
                print(f"ftplan: cannot read {args.file}: {exc.strerror}", file=sys.stderr)
                return EXIT_BAD_INPUT
            out, failure = run_request(op, data)
            if failure is not None:
                print(f"ftplan {op}: {failure.line()}", file=sys.stderr)
                return EXIT_INTERNAL if failure.internal else EXIT_BAD_INPUT
            print(out)
            return EXIT_OK
        status = EXIT_OK
        for lineno, raw in _records(stream):
            out, failure = run_request(op, raw)
            if failure is not None:
                record = {"error": {"code": failure.code, "detail": failure.detail, "line": lineno}}
                print(json.dumps(record))
                print(f"ftplan {op}: line {lineno}: {failure.line()}", file=sys.stderr)
                status = EXIT_INTERNAL if failure.internal else max(status, EXIT_BAD_INPUT)
            else:
                print(out)
            sys.stdout.flush()
        return status
    finally:
        if stream is not getattr(sys.stdin, "buffer", None):
            stream.close()


def demo() -> int:
    """Print a self-motion analysis of the [ft-path-planning] arm and the critical-task constraints of [joint-constraints]."""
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
    box = "none" if jc.constraints is None else [[round(float(np.degrees(v)), 2) for v in iv] for iv in jc.constraints]
    print("  joint constraints [deg]:", box)
    print("  feasible:", jc.feasible, "-", jc.reason)
    for k, w in enumerate(jc.witnesses):
        seen = "none found" if w is None else str(np.round(np.degrees(w), 2).tolist())
        print(f"  point {k}: witness [deg] {seen}  margin {jc.margins[k]:.3f} rad")
    return 0


class _VersionAction(argparse.Action):
    """``--version``: computed only when asked (it may run ``git``)."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        print(version_text())
        parser.exit(0)


def _scene(path: str) -> int:
    """``ftplan scene FILE``: print the scene's obstacles (module docstring)."""
    try:
        with _open(path) as f:
            text = decode(f.read())
    except OSError as exc:
        print(f"ftplan: cannot read {path}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except UnicodeDecodeError as exc:
        print(f"ftplan: {path} is not UTF-8 text ({exc.reason})", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        out = operations.scene_obstacles_op(text)
    except FtplanError as exc:
        print(f"ftplan: {_one_line(exc.message)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(out.model_dump_json(indent=2))
    return 0


def _simulate(args: argparse.Namespace) -> int:
    """``ftplan simulate FILE [--out DIR] [--format svg|png]`` (module docstring)."""
    try:
        with _open(args.file) as f:
            data = f.read()
    except OSError as exc:
        print(f"ftplan: cannot read {args.file}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out, failure = run_request("plan-simulate", data)
    if failure is not None:
        print(f"ftplan simulate: {failure.line()}", file=sys.stderr)
        return EXIT_INTERNAL if failure.internal else EXIT_BAD_INPUT
    assert out is not None
    if args.out:
        from pathlib import Path

        import ftplan.service.figures.draw as figures

        folder = Path(args.out)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "simulation.json").write_text(out)
        resp = json.loads(out)
        for panel in figures.SIMULATION_PANELS:
            (folder / f"{panel}.{args.format}").write_bytes(figures.simulation(resp, args.format, (panel,)))
        print(f"ftplan simulate: wrote simulation.json and {', '.join(figures.SIMULATION_PANELS)} ({args.format}) to {folder}",
              file=sys.stderr)
    print(out)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser, study_cli = _parser()
    args = parser.parse_args(argv)
    try:
        return _run_command(args, study_cli)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # never a traceback on the terminal
        print(f"ftplan: internal error ({type(exc).__name__}): {exc}", file=sys.stderr)
        return EXIT_INTERNAL


def _parser() -> tuple[argparse.ArgumentParser, Any]:
    """The ``ftplan`` argument parser with every sub-command, and :mod:`ftplan.study.runner` (None
    when the study's optional packages are missing: then no ``study`` sub-command)."""
    parser = argparse.ArgumentParser(prog="ftplan", description="failure-tolerant motion planning for redundant arms",
                                     epilog=EXIT_STATUS_HELP)
    parser.add_argument("--version", action=_VersionAction, help="print the version (and the git commit when known) and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in operations.OPERATIONS:
        p = sub.add_parser(name, help=f"run the {name} operation on a JSON request", epilog=EXIT_STATUS_HELP,
                           description=f"Run the {name} operation on a JSON request (UTF-8, a leading BOM is "
                           'stripped). With --jsonl: one request per line, one answer line each, in order; a failed '
                           'line answers {"error": {"code", "detail", "line"}} and the stream goes on.')
        p.add_argument("file", nargs="?", default="-", help="request file, or - for stdin (default)")
        p.add_argument("--jsonl", action="store_true", help="one request per line, one response (or error record) line each")
        p.set_defaults(operation=name)
    _add_tool_commands(sub)
    try:
        from ftplan.study import runner as study_cli

        study_cli.register(sub)
    except ImportError:  # pragma: no cover - the study needs optional packages
        study_cli = None  # type: ignore[assignment]
    return parser, study_cli


def _add_tool_commands(sub: Any) -> None:
    """Add the sub-commands that are not operations: robots, demo, openapi, scene, simulate, kernels, serve."""
    sub.add_parser("robots", help="list the robot presets with their parameters")
    sub.add_parser("demo", help="print a self-motion and joint-constraint analysis")
    sub.add_parser("openapi", help="print the OpenAPI document of the HTTP API")
    scene = sub.add_parser("scene", help="print the ftplan obstacles of a MoveIt planning scene file (YAML or JSON)",
                           epilog=EXIT_STATUS_HELP)
    scene.add_argument("file", help="a moveit_msgs/PlanningScene as YAML or JSON, or - for stdin")
    simulate = sub.add_parser("simulate", help="execute a guaranteed plan and a joint failure in MuJoCo (the plan-simulate operation)",
                              epilog=EXIT_STATUS_HELP)
    simulate.add_argument("file", nargs="?", default="-", help="a plan-simulate request file, or - for stdin (default)")
    simulate.add_argument("--out", help="also write simulation.json and the figures joints, task_error, distance to this directory")
    simulate.add_argument("--format", choices=("svg", "png"), default="svg", help="format of the figures (default svg)")
    kernels = sub.add_parser("kernels", help="compile the presets' kernels into a directory (for hosts without a C compiler)")
    kernels.add_argument("--out", required=True, help="the directory (then set FTPLAN_KERNEL_DIRS to it where ftplan runs)")
    serve = sub.add_parser("serve", help="serve the HTTP API with uvicorn")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=1, help="uvicorn server processes (each with its solver pool)")


def _run_command(args: argparse.Namespace, study_cli: Any) -> int:
    """Run the parsed sub-command; its exit status."""
    if args.command == "openapi":
        from ftplan.service.app import openapi_spec

        print(json.dumps(openapi_spec(), indent=2, sort_keys=True))
        return 0
    if args.command == "serve":
        return _serve(args)
    if args.command == "kernels":
        from pathlib import Path

        from ftplan.service.cli.kernels import build

        return 0 if build(Path(args.out)) else EXIT_INTERNAL
    if args.command == "study" and study_cli is not None:
        return study_cli.run(args)
    if args.command == "robots":
        return _robots()
    if args.command == "demo":
        return demo()
    if args.command == "scene":
        return _scene(args.file)
    if args.command == "simulate":
        return _simulate(args)
    return _serve_operation(args)


def _serve(args: argparse.Namespace) -> int:
    """``ftplan serve [--host] [--port] [--workers]``: the HTTP API under uvicorn."""
    import os

    import uvicorn

    from ftplan.service.plan_token import KEY_ENV, process_key_text

    if args.workers > 1 and not os.environ.get(KEY_ENV, "").strip():
        # one random plan-token key for every server process of this command (they share the port)
        os.environ[KEY_ENV] = process_key_text()
    print(f"ftplan: serving http://{args.host}:{args.port} (docs at /docs)", file=sys.stderr)
    # idle keep-alive connections close after 5 s; a request head may hold at most 16 KiB
    # (h11's buffer: a longer one is refused); a body pausing past FTPLAN_READ_TIMEOUT_S is a 408
    uvicorn.run("ftplan.service.app:create_app", factory=True, host=args.host, port=args.port, workers=args.workers,
                log_level="warning", timeout_keep_alive=5, h11_max_incomplete_event_size=16 * 1024)
    return 0


def _robots() -> int:
    """``ftplan robots``: the presets and the robots registered in this machine's data directory."""
    from ftplan.service.robot_store import store

    try:
        registered = [store().summary(rid) for rid in store().ids()]
    except FtplanError as exc:
        print(f"ftplan: {_one_line(exc.message)}", file=sys.stderr)
        registered = []
    print(operations.robots_op(registered).model_dump_json(indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
