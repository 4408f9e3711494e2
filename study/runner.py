"""``ftplan study``: the 11,000-scenario study of [ft-path-planning] (Sec. IV), in parallel, resumable.

    ftplan study --per-count 1000 --counts 0:20:2 --seed 0 --out DIR
                 [--joints continuous|pm180|0to360] [--workers N] [--scheduler tcp://HOST:PORT]

writes ``DIR/scenarios.csv`` (one row per scenario, columns :data:`ftplan.study.COLUMNS`),
``DIR/study.json`` (the study's settings and its run sessions), ``DIR/report.md`` and the PNG
figures (:mod:`ftplan.study.report`).  Scenarios run in chunks on a local process pool (all
cores by default) or on a dask cluster (``--scheduler``); rows are written in the study's order as
chunks come back, so the CSV is always a valid prefix-by-chunks of the run.  Interrupting (Ctrl-C) keeps every row written;
running the same command again skips the scenario ids already in the file.  A chunk lost with its
worker (dask: ``KilledWorker``, cancelled or lost futures; pool: a crashed worker process) is
submitted again, up to ``--max-retries`` times.

:mod:`ftplan.service.cli.main` adds the sub-command with :func:`register`; its handler is :func:`run`
(``args.handler``).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
import uuid
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

from ftplan import study
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.native.compiled import status as compiled_status
from ftplan.study.report import git_commit, machine, options_text, render_report

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
CSV_NAME = "scenarios.csv"
META_NAME = "study.json"
REPORT_NAME = "report.md"


class StudyConfigError(ValueError):
    """The output directory holds a different study (seed, joints or planner options differ)."""


# ----------------------------------------------------------------------------- progress
class Progress:
    """A one-line progress bar on ``stream`` with rate (this session) and ETA; on a non-terminal,
    a line every 10 s instead."""

    def __init__(self, total: int, done: int, stream: TextIO | None = sys.stderr, label: str = "study"):
        self.total, self.done, self.start_done = total, done, done
        self.stream, self.label = stream, label
        self.t0 = time.perf_counter()
        self._last = 0.0
        self.tty = bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())

    def update(self, n: int, force: bool = False) -> None:
        self.done += n
        if self.stream is None:
            return
        now = time.perf_counter()
        if not force and now - self._last < (0.2 if self.tty else 10.0):
            return
        self._last = now
        el = now - self.t0
        rate = (self.done - self.start_done) / el if el > 0 else 0.0
        left = self.total - self.done
        eta = _hms(left / rate) if rate > 0 else "?"
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        line = f"{self.label} [{bar}] {self.done}/{self.total} {100 * frac:5.1f}%  {rate:6.1f} scen/s  elapsed {_hms(el)}  ETA {eta}"
        if self.tty:
            self.stream.write("\r" + line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        self.update(0, force=True)
        if self.stream is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


# ----------------------------------------------------------------------------- backends
def _worker_init() -> None:
    # Ctrl-C goes to the whole process group: the parent handles it and cancels the pool
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _serial_results(chunks: Sequence, run_args: tuple) -> Iterator[tuple[int, list[dict]]]:
    for idx, keys in enumerate(chunks):
        yield idx, study.run_chunk(keys, *run_args)


def _pool_results(chunks: Sequence, run_args: tuple, workers: int, max_retries: int) -> Iterator[tuple[int, list[dict]]]:
    """Chunks on a local process pool (spawned workers, at most 2 x workers + 2 chunks in flight);
    completion order.  A crashed worker breaks the pool: a new pool takes the outstanding chunks."""
    ctx = mp.get_context("spawn")
    window = 2 * workers + 2
    todo = iter(enumerate(chunks))
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
    inflight: dict = {}

    def submit(idx, keys, attempt):
        inflight[ex.submit(study.run_chunk, keys, *run_args)] = (idx, keys, attempt)

    def fill():
        while len(inflight) < window:
            nxt = next(todo, None)
            if nxt is None:
                return
            submit(nxt[0], nxt[1], 0)

    try:
        fill()
        while inflight:
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            broken = False
            for f in done:
                idx, keys, attempt = inflight.pop(f)
                try:
                    rows = f.result()
                except BrokenProcessPool:
                    broken = True
                    inflight[f] = (idx, keys, attempt)
                    continue
                yield idx, rows
            if broken:
                lost = sorted(inflight.values(), key=lambda v: v[0])
                if any(a >= max_retries for _, _, a in lost):
                    raise RuntimeError(f"a worker process died {max_retries + 1} times running the same chunk; giving up")
                ex.shutdown(wait=False, cancel_futures=True)
                ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
                inflight.clear()
                for idx, keys, attempt in lost:
                    submit(idx, keys, attempt + 1)
            fill()
    finally:
        ex.shutdown(wait=False, cancel_futures=True)


def _dask_results(chunks: Sequence, run_args: tuple, client, max_retries: int, chunk_fn=None) -> Iterator[tuple[int, list[dict]]]:
    """Chunks on a dask.distributed cluster: at most 2 x (worker threads) + 2 chunks submitted at a
    time, results taken as they complete (``as_completed``).  The scheduler itself reruns the tasks
    of a worker that dies; a chunk whose future still fails (``KilledWorker`` after repeated worker
    deaths, cancelled, lost connection) is submitted again under a new key."""
    from distributed import as_completed

    fn = chunk_fn or study.run_chunk
    token = uuid.uuid4().hex[:10]
    threads = sum(client.nthreads().values()) or 1
    window = 2 * threads + 2
    todo = iter(enumerate(chunks))
    meta: dict = {}
    live: dict = {}
    ac = as_completed()

    def submit(idx, keys, attempt):
        f = client.submit(fn, keys, *run_args, key=f"ftplan-study-{token}-{idx}-{attempt}", pure=False)
        meta[f.key] = (idx, keys, attempt)
        live[f.key] = f
        ac.add(f)

    def fill():
        while len(meta) < window:
            nxt = next(todo, None)
            if nxt is None:
                return
            submit(nxt[0], nxt[1], 0)

    fill()
    try:
        for f in ac:
            idx, keys, attempt = meta.pop(f.key)
            live.pop(f.key, None)
            try:
                rows = f.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, CancelledError, CommClosedError, ...
                f.release()
                if attempt >= max_retries:
                    raise RuntimeError(f"chunk {idx} failed {attempt + 1} times on the cluster: {type(exc).__name__}: {exc}") from exc
                submit(idx, keys, attempt + 1)
                continue
            f.release()
            yield idx, rows
            fill()
    finally:
        if live:
            try:
                client.cancel(list(live.values()))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass


# ------------------------------------------------------------------------------ runner
@dataclass
class StudyResult:
    out: Path
    rows_total: int
    rows_written: int
    complete: bool
    interrupted: bool
    wall_s: float
    report: Path | None
    executor: str
    sessions: list = field(default_factory=list)


def _loadavg() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _meta_key(seed: int, joints: str, options: study.StudyOptions) -> dict:
    return {"seed": int(seed), "joints": joints, "options": asdict(options)}


def _load_meta(out: Path) -> dict | None:
    p = out / META_NAME
    if not p.exists():
        return None
    return json.loads(p.read_text(encoding="utf-8"))


def _save_meta(out: Path, meta: dict) -> None:
    tmp = out / (META_NAME + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, out / META_NAME)


def run_study(
    out: str | Path,
    *,
    seed: int = 0,
    counts: Sequence[int] = study.DEFAULT_COUNTS,
    per_count: int = 1000,
    joints: str = "continuous",
    options: study.StudyOptions | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
    chunk_size: int | None = None,
    limit: int | None = None,
    max_retries: int = 3,
    progress: TextIO | None = sys.stderr,
    command: str | None = None,
    compare: Sequence[str | Path] = (),
    report: bool = True,
    chunk_fn=None,
    notes: str = "",
) -> StudyResult:
    """Run (or resume) a study into ``out``; see the module doc.  ``workers=0`` runs in this
    process; ``client`` (a ``distributed.Client``) or ``scheduler`` (its address) selects dask;
    ``limit`` stops after that many new rows (an interruption on purpose)."""
    options = options or study.StudyOptions()
    if joints not in study.JOINT_CONVENTIONS:
        raise StudyConfigError(f"unknown joint convention {joints!r}; valid: {', '.join(study.JOINT_CONVENTIONS)}")
    if per_count < 0:
        raise StudyConfigError("--per-count must be >= 0")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / CSV_NAME
    meta = _study_meta(out, seed, joints, options)
    keys, done_ids = _keys_and_done(csv_path, seed, joints, counts, per_count)
    todo = [k for k in keys if study.scenario_id(*k) not in done_ids]
    if limit is not None:
        todo = todo[: max(int(limit), 0)]
    own_client = None
    if client is None and scheduler:
        from distributed import Client

        own_client = client = Client(scheduler)
    pool_workers = workers or os.cpu_count() or 1  # the local pool's size when neither dask nor serial
    executor, cs = _executor(client, workers, pool_workers, chunk_size, joints)
    chunks = [todo[i : i + cs] for i in range(0, len(todo), cs)]
    run_args = (int(seed), joints, asdict(options))
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # single-threaded BLAS in spawned workers: one scenario per core
    writer = study.RowWriter(csv_path)
    bar = Progress(len(keys), len(keys) - len([k for k in keys if study.scenario_id(*k) not in done_ids]), progress)
    session: dict[str, Any] = {
        "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "executor": executor,
        "command": command,
        "rows": 0,
        "loadavg_start": _loadavg(),
        "commit": git_commit(),
    }
    t0 = time.perf_counter()
    gen = _results(chunks, run_args, client, workers, pool_workers, max_retries, chunk_fn)
    written, interrupted = _write_in_order(gen, writer, bar, own_client, progress is not None)
    wall = time.perf_counter() - t0
    _record_session(out, meta, session, written, wall, interrupted)
    rows_all = study.read_rows(csv_path)
    wanted = {study.scenario_id(*k) for k in keys}
    rows_req = [r for r in rows_all if r["id"] in wanted]
    complete = len({r["id"] for r in rows_req}) == len(wanted)
    rep = None
    if report and complete and not interrupted:
        rep = write_report(out, rows_req, meta, command=command, compare=compare, notes=notes)
    return StudyResult(out, len(rows_req), written, complete, interrupted, wall, rep, executor, meta["sessions"])


def _study_meta(out: Path, seed: int, joints: str, options: study.StudyOptions) -> dict:
    """The study's settings and sessions: ``out``'s study file, checked to hold this study (seed,
    joints and options, the options compared with their defaults filled in), or a new one."""
    key = _meta_key(seed, joints, options)
    meta = _load_meta(out)
    if meta is not None:
        try:  # options compared with their defaults filled in (older study files lack later options)
            old_opts = study.StudyOptions(**(meta.get("options") or {}))
        except TypeError:
            old_opts = None
        old = {"seed": meta.get("seed"), "joints": meta.get("joints"), "options": asdict(old_opts) if old_opts else meta.get("options")}
        if old != json.loads(json.dumps(key)):
            raise StudyConfigError(f"{out} holds a different study ({old}); this one is {key}: use another --out")
        meta["options"] = key["options"]
    else:
        meta = {**key, "sessions": []}
    return meta


def _keys_and_done(csv_path: Path, seed: int, joints: str, counts: Sequence[int], per_count: int) -> tuple[list, set]:
    """The study's scenario keys and the ids of those already in ``csv_path`` (its rows checked to be
    of this seed and joint convention; a torn last line repaired)."""
    existing = study.read_rows(csv_path, repair=True)
    for r in existing:
        if r["seed"] != seed or r["joints"] != joints:
            raise StudyConfigError(f"{csv_path} holds rows of another study (seed {r['seed']}, joints {r['joints']})")
    done_ids = {r["id"] for r in existing}
    return study.study_keys(list(counts), per_count), done_ids


def _executor(client, workers: int | None, pool_workers: int, chunk_size: int | None, joints: str) -> tuple[str, int]:
    """The executor's description and the chunk size; warms the study robot's compiled kinematics."""
    if client is not None:
        nth = client.nthreads()
        executor = f"dask.distributed at {client.scheduler.address}, {len(nth)} workers, {sum(nth.values())} threads"
        cs = chunk_size or 10
    elif workers == 0:
        executor = "in-process (serial)"
        cs = chunk_size or 10
    else:
        executor = f"process pool, {pool_workers} workers (spawn)"
        cs = chunk_size or 10
    executor += f", chunks of {cs}"
    # the compiled kinematics kernels (ftplan.solver.native.compiled) on disk before the workers start, so
    # every worker loads them at once; the pure path when code generation is off or no compiler is found
    kinematics(study.study_robot(joints)).warm()
    executor += f"; kinematics {compiled_status()}"
    return executor, cs


def _results(
    chunks: list, run_args: tuple, client, workers: int | None, pool_workers: int, max_retries: int, chunk_fn
) -> Iterator[tuple[int, list[dict]]]:
    """The chunks' results, (chunk index, rows), from the executor: dask with a ``client``, this
    process with ``workers=0``, else a local process pool (nothing to run: nothing started)."""
    if client is not None:
        return _dask_results(chunks, run_args, client, max_retries, chunk_fn)
    if workers == 0:
        return _serial_results(chunks, run_args)
    return _pool_results(chunks, run_args, pool_workers, max_retries) if chunks else iter(())


def _record_session(out: Path, meta: dict, session: dict, written: int, wall: float, interrupted: bool) -> None:
    """Close this run's session (finish time, rows, wall time, interruption, load) and save the
    study file with it."""
    session.update(
        finished=time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        rows=written,
        wall_s=round(wall, 3),
        interrupted=interrupted,
        loadavg_end=_loadavg(),
    )
    meta["sessions"].append(session)
    _save_meta(out, meta)


def _write_in_order(gen: Iterator[tuple[int, list[dict]]], writer, bar: Progress, own_client, close_bar: bool) -> tuple[int, bool]:
    """Write the chunks' rows as ``gen`` yields them, in the study's order (chunks that come back early
    wait for those before them); Ctrl-C stops it.  Closes ``gen``, ``writer``, ``own_client`` and
    (``close_bar``) the progress bar.  Returns the rows written and whether it was interrupted."""
    written = 0
    interrupted = False
    buffer: dict[int, list[dict]] = {}
    nxt = 0
    try:
        for idx, rows in gen:
            buffer[idx] = rows
            while nxt in buffer:
                rows_ = buffer.pop(nxt)
                writer.write(rows_)
                written += len(rows_)
                bar.update(len(rows_))
                nxt += 1
    except KeyboardInterrupt:
        interrupted = True
    finally:
        close = getattr(gen, "close", None)
        if close is not None:
            close()
        writer.close()
        if own_client is not None:
            own_client.close()
        if close_bar:
            bar.close()
    return written, interrupted


def write_report(
    out: Path, rows: Sequence[dict], meta: dict, command: str | None = None, compare: Sequence[str | Path] = (), notes: str = ""
) -> Path:
    """``out/report.md`` (and the figures) from ``rows``; ``compare``: other study directories for
    the joint-range section."""
    out = Path(out)
    sessions = meta.get("sessions", [])
    last = sessions[-1] if sessions else {}
    total_wall = sum(s.get("wall_s", 0.0) for s in sessions)
    rows_sessions = sum(s.get("rows", 0) for s in sessions)
    if len(sessions) > 1:
        wall = (
            f"{total_wall:.1f} s over {len(sessions)} sessions ({rows_sessions} rows; "
            f"last session {last.get('wall_s', 0):.1f} s for {last.get('rows', 0)} rows)"
        )
    else:
        wall = f"{total_wall:.1f} s for {rows_sessions} rows ({rows_sessions / total_wall if total_wall else 0:.1f} scenarios/s)"
    info = {
        "command": command or last.get("command") or "ftplan study",
        "commit": _commit_text(last.get("commit")),
        "machine": machine(),
        "date": last.get("finished", time.strftime("%Y-%m-%d %H:%M:%S %Z")),
        "executor": last.get("executor", "?"),
        "wall_time": wall,
        "load": _load_text(last.get("loadavg_start"), last.get("loadavg_end")),
        "cores": os.cpu_count(),
        "seed": meta.get("seed"),
        "options": options_text(study.StudyOptions(**meta.get("options", {}))),
        "joints": meta.get("joints", "continuous"),
    }
    others = [(meta.get("joints", "continuous"), rows)]
    for d in compare:
        m = _load_meta(Path(d)) or {}
        others.append((m.get("joints", str(d)), study.read_rows(Path(d) / CSV_NAME)))
    text = render_report(rows, info, out, compare=others if len(others) > 1 else (), notes=notes)
    path = out / REPORT_NAME
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------- CLI
def _commit_text(run_commit: str | None) -> str:
    now = git_commit()
    if not run_commit:
        return f"{now} (at report time; the run's commit was not recorded)"
    if run_commit.split()[0] == now.split()[0]:
        return run_commit
    return f"{run_commit} (the run); report regenerated at {now}"


def _load_text(start, end) -> str:
    fmt = lambda v: "not recorded" if v is None else "/".join(f"{x:g}" for x in v)  # noqa: E731
    return f"1/5/15-min load average {fmt(start)} at the start, {fmt(end)} at the end of the last session"


def parse_counts(text: str) -> list[int]:
    """``A:B:S`` (A to B inclusive, step S), ``A:B`` (step 1) or a comma list."""
    text = text.strip()
    try:
        if ":" in text:
            parts = [int(p) for p in text.split(":")]
            if len(parts) == 2:
                parts.append(1)
            a, b, s = parts
            if s <= 0 or b < a:
                raise ValueError
            vals = list(range(a, b + 1, s))
        else:
            vals = [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"counts must be A:B:STEP or a comma list of integers, got {text!r}") from None
    if not vals or min(vals) < 0 or len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"counts must be distinct non-negative integers, got {text!r}")
    return vals


def register(subparsers) -> None:
    """Add the ``study`` sub-command to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "study",
        help="run the 11,000-scenario study of [ft-path-planning] (Sec. IV) and write its rows and report",
        description="Run the scenario study of [ft-path-planning], Sec. IV: rows to OUT/scenarios.csv, the report to OUT/report.md. "
        "Rerunning the same command resumes (scenario ids already in the file are skipped).",
    )
    p.add_argument("--per-count", type=int, default=1000, help="scenarios per obstacle count (default 1000)")
    p.add_argument(
        "--counts",
        type=parse_counts,
        default=list(study.DEFAULT_COUNTS),
        help="obstacle counts, A:B:STEP or a list (default 0:20:2)",
    )
    p.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    p.add_argument("--out", required=True, help="output directory (created; resumed if it holds this study)")
    p.add_argument(
        "--joints",
        choices=list(study.JOINT_CONVENTIONS),
        default="continuous",
        help="joint-range convention (default continuous)",
    )
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores; 0: in this process)")
    p.add_argument("--scheduler", default=None, help="dask.distributed scheduler address, e.g. tcp://HOST:8786")
    p.add_argument("--chunk-size", type=int, default=None, help="scenarios per task (default 10)")
    p.add_argument("--limit", type=int, default=None, help="stop after this many new rows (resume later)")
    p.add_argument("--max-retries", type=int, default=3, help="resubmissions of a chunk lost with its worker (default 3)")
    p.add_argument("--step-deg", type=float, default=2.0, help="manifold step and path density [deg] (default 2, as [ft-path-planning])")
    p.add_argument("--time-limit", type=float, default=10.0, help="planner time budget per scenario [s] (default 10)")
    p.add_argument("--max-pairs", type=int, default=50, help="(theta_s, window) pairs tried at most per scenario (default 50)")
    p.add_argument(
        "--method",
        choices=["surface", "auto", "complete"],
        default="surface",
        help="planner method (default surface: the path-planning paper's algorithm; auto/complete need a planner that offers them)",
    )
    p.add_argument(
        "--compare",
        nargs="*",
        default=[],
        metavar="DIR",
        help="other study directories (other --joints) for the report's joint-range section",
    )
    p.add_argument("--report-only", action="store_true", help="only regenerate the report from OUT/scenarios.csv")
    p.add_argument("--notes", default=None, metavar="FILE", help="Markdown file whose text goes into the report (after the run facts)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``ftplan study``: exit 0 (done), 2 (bad input), 130 (interrupted; resumable)."""
    err = sys.stderr
    if args.per_count < 0 or (args.workers is not None and args.workers < 0) or (args.chunk_size is not None and args.chunk_size <= 0):
        print("ftplan study: --per-count and --workers must be >= 0, --chunk-size > 0", file=err)
        return EXIT_BAD_INPUT
    if not (args.step_deg > 0 and args.time_limit > 0 and args.max_pairs > 0):
        print("ftplan study: --step-deg, --time-limit and --max-pairs must be positive", file=err)
        return EXIT_BAD_INPUT
    command = "ftplan " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[1:2] == ["study"] else None
    if command is None:
        command = _reconstruct(args)
    options = study.StudyOptions(step_deg=args.step_deg, time_limit_s=args.time_limit, max_pairs=args.max_pairs, method=args.method)
    try:
        options.plan_options()
    except ValueError as exc:
        print(f"ftplan study: {exc}", file=err)
        return EXIT_BAD_INPUT
    out = Path(args.out)
    try:
        notes = Path(args.notes).read_text(encoding="utf-8") if args.notes else ""
        if args.report_only:
            meta = _load_meta(out)
            if meta is None:
                print(f"ftplan study: {out} holds no study ({META_NAME} missing)", file=err)
                return EXIT_BAD_INPUT
            wanted = {study.scenario_id(*k) for k in study.study_keys(args.counts, args.per_count)}
            rows = [r for r in study.read_rows(out / CSV_NAME) if r["id"] in wanted]
            if not rows:
                print(f"ftplan study: no rows of the requested scenarios in {out / CSV_NAME}", file=err)
                return EXIT_BAD_INPUT
            path = write_report(out, rows, meta, command=None, compare=args.compare, notes=notes)
            print(f"report: {path} ({len(rows)} scenarios)", file=err)
            return EXIT_OK
        res = run_study(
            out,
            seed=args.seed,
            counts=args.counts,
            per_count=args.per_count,
            joints=args.joints,
            options=options,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
            limit=args.limit,
            max_retries=args.max_retries,
            progress=None if args.no_progress else err,
            command=command,
            compare=args.compare,
            notes=notes,
        )
    except (StudyConfigError, ValueError, OSError) as exc:
        print(f"ftplan study: {exc}", file=err)
        return EXIT_BAD_INPUT
    if res.interrupted:
        print(f"ftplan study: interrupted with {res.rows_total} rows in {out / CSV_NAME}; run the same command to resume", file=err)
        return EXIT_INTERRUPTED
    if res.report is None:
        print(
            f"ftplan study: {res.rows_written} rows written ({res.rows_total} of the study in the file); "
            "the report is written when every scenario is done",
            file=err,
        )
    else:
        print(f"ftplan study: {res.rows_written} rows in {res.wall_s:.1f} s ({res.executor}); report: {res.report}", file=err)
    return EXIT_OK


def _reconstruct(args: argparse.Namespace) -> str:
    c = args.counts
    counts = f"{c[0]}:{c[-1]}:{c[1] - c[0]}" if len(c) > 2 and all(b - a == c[1] - c[0] for a, b in zip(c, c[1:])) else ",".join(map(str, c))
    parts = [
        "ftplan study",
        f"--per-count {args.per_count}",
        f"--counts {counts}",
        f"--seed {args.seed}",
        f"--out {args.out}",
        f"--joints {args.joints}",
    ]
    if args.workers is not None:
        parts.append(f"--workers {args.workers}")
    if args.scheduler:
        parts.append(f"--scheduler {args.scheduler}")
    return " ".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry: ``python -m ftplan.study.runner study ...`` (the same as ``ftplan study``)."""
    parser = argparse.ArgumentParser(prog="ftplan")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
