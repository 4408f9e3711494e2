"""The on-disk kernel cache: where an artefact (a compiled kernel or library, ``*.so``) is looked
for, how it is made and kept whole, and the compiler's limits.

- Cache: ``$FTPLAN_CACHE_DIR`` or ``$XDG_CACHE_HOME/ftplan`` or ``~/.cache/ftplan``, under
  ``kernels/`` (:func:`cache_dir`); a kernel's file name is the SHA-256 of the CasADi version, the
  compiler flags (with the level's: :func:`ftplan.solver.native.isa.flags`), the architecture
  (:func:`ftplan.solver.native.isa.arch`), the C appended to the generated code (the batch loop, a
  step loop, the four-lane rules and their version: :func:`ftplan.solver.native.vectorize.rules_key`)
  and the function's serialization (which holds the robot's whole kinematics: a robot key that
  cannot go stale); a v3 artefact's name carries ``-v3-``
  (:data:`ftplan.solver.native.isa.LEVEL_TAG`).  The keys themselves are made by
  :mod:`ftplan.solver.native.compiled`.
- Prebuilt directories (:func:`prebuilt_dirs`) are searched before the cache, at the running
  level, then at the baseline (a directory without the v3 artefact serves the baseline one):
  :func:`locate`.
- Every artefact is stored with its SHA-256 record and checked before it is loaded
  (:func:`verified`); the cache is bounded in size, least recently used first (:func:`evict`), and
  the build directories of processes that died compiling are removed (:func:`remove_orphan_builds`).
- One compilation per cache directory at a time (a ``flock``), at a lower priority, with time and
  memory limits, killed with its parent (:func:`produce`, :func:`run_compiler`).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ftplan.solver.native.isa import BASELINE, LEVEL_TAG, IsaLevel, compiler, compiler_takes, flags, levels
from ftplan.solver.native.sources import NATIVE_DIR

__all__ = [
    "DEFAULT_CACHE_MB", "DEFAULT_COMPILE_MEMORY_MB", "DEFAULT_COMPILE_TIMEOUT_S", "artefact_paths", "cache_dir", "evict", "locate",
    "prebuilt_dirs", "produce", "remove_orphan_builds", "run_compiler", "verified",
]


def prebuilt_dirs() -> list[Path]:
    """Read-only directories of prebuilt kernels, searched before the cache: ``FTPLAN_KERNEL_DIRS``
    when set (separated by ``os.pathsep``; e.g. the container image's, made by ``ftplan kernels
    --out``; set empty: none), else the package's own ``native/prebuilt`` when a build put kernels
    there (``make wheel``).  Their artefacts are
    verified like the cache's (:func:`verified`) but never removed."""
    given = os.environ.get("FTPLAN_KERNEL_DIRS")
    if given is not None:  # set (even empty): exactly these
        dirs = [Path(d) for d in given.split(os.pathsep) if d]
    else:
        dirs = [NATIVE_DIR / "prebuilt"]
    return [d for d in dirs if d.is_dir()]


def _prebuilt(filename: str) -> Path | None:
    """The first verified prebuilt artefact named ``filename``, or None."""
    for d in prebuilt_dirs():
        path = d / filename
        if path.exists() and verified(path, remove=False):
            return path
    return None


def cache_dir() -> Path:
    """Where compiled kernels are kept (module docstring)."""
    root = os.environ.get("FTPLAN_CACHE_DIR") or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "ftplan")
    return Path(root) / "kernels"


def artefact_paths(name: str, key: Callable[[IsaLevel], str], kind: str) -> dict[IsaLevel, Path]:
    """The cache paths of an artefact at each level it may be loaded at here (:func:`levels`), the
    preferred first."""
    return {lv: cache_dir() / f"{name}-{LEVEL_TAG[lv]}{key(lv)}.so" for lv in levels(kind)}


def locate(paths: dict[IsaLevel, Path]) -> tuple[IsaLevel, Path | None, bool]:
    """Where the artefact of ``paths`` (:func:`artefact_paths`) comes from: ``(level, path, build)``.  A
    prebuilt artefact at the first level that has one (a v3 kernel, else the baseline one); else,
    with a compiler, the cache path at the first level the compiler takes (``build``: compile it
    unless verified there); without one, the first verified cache artefact, or ``(baseline, None,
    False)``: the pure path."""
    for lv, path in paths.items():
        shipped = _prebuilt(path.name)
        if shipped is not None:
            return lv, shipped, False
    if compiler() is None:
        for lv, path in paths.items():
            if verified(path):
                return lv, path, False
        return BASELINE, None, False
    for lv, path in paths.items():
        if compiler_takes(lv):
            return lv, path, True
    return BASELINE, None, False


#: default size bound of the kernel cache on disk [MB] (``FTPLAN_KERNEL_CACHE_MB``)
DEFAULT_CACHE_MB = 512
#: a compilation is stopped after this long [s] (``FTPLAN_COMPILE_TIMEOUT_S``) ...
DEFAULT_COMPILE_TIMEOUT_S = 300
#: ... or when its address space passes this [MB] (``FTPLAN_COMPILE_MEMORY_MB``)
DEFAULT_COMPILE_MEMORY_MB = 2048
#: a ``tmp*`` build directory older than this [s] was left by a process that died while compiling
_STALE_TMP_S = 3600


def _setting(name: str, default: float) -> float:
    try:
        v = float(os.environ.get(name, default))
    except ValueError:
        return float(default)
    return v if v > 0 else float(default)


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _cache_root(path: Path) -> Path:
    """``path``'s directory, created with mode 0700 (only this user may write what is loaded)."""
    d = path.parent
    d.mkdir(mode=0o700, parents=True, exist_ok=True)
    with contextlib.suppress(OSError):
        if d.stat().st_mode & 0o077:
            d.chmod(0o700)
    return d


def _sidecar(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def verified(path: Path, remove: bool = True) -> bool:
    """Whether the artefact ``path`` is whole: non-empty, with the SHA-256 recorded when it was
    written.  A truncated, swapped or empty artefact (or one without its record) is removed, with
    its record (unless ``remove`` is False: a prebuilt directory), and False returned: it is
    rebuilt, never loaded.  A verified cache artefact is marked used (its modification time), for
    the least-recently-used eviction."""
    side = _sidecar(path)
    try:
        data = path.read_bytes()
        want = side.read_text().strip()
    except OSError:
        data, want = b"", ""
    if data and want and _digest(data) == want:
        if remove:  # a cache artefact (prebuilt directories are read-only)
            with contextlib.suppress(OSError):
                os.utime(path)
        return True
    if not remove:
        return False
    for p in (path, side):
        with contextlib.suppress(OSError):
            p.unlink()
    return False


def _store(built: Path, path: Path) -> None:
    """Move the freshly built ``built`` to ``path``: its SHA-256 record first, then the artefact,
    each written under a temporary name and renamed (a reader sees a whole artefact with its
    record, or none); then evict the least recently used artefacts beyond the size setting."""
    data = built.read_bytes()
    side_tmp = built.with_name(built.name + ".sha256")
    side_tmp.write_text(_digest(data) + "\n")
    os.replace(side_tmp, _sidecar(path))
    os.replace(built, path)
    evict(path.parent)


def evict(directory: Path, keep_mb: float | None = None) -> list[Path]:
    """Remove the least recently used artefacts (``*.so`` and their records) of ``directory`` until
    the rest holds at most ``keep_mb`` (``FTPLAN_KERNEL_CACHE_MB``, default :data:`DEFAULT_CACHE_MB`);
    also the build directories left by processes that died compiling.  Returns the removed
    artefacts.  A process that has one loaded keeps its mapping (unlinking does not truncate)."""
    limit = (keep_mb if keep_mb is not None else _setting("FTPLAN_KERNEL_CACHE_MB", DEFAULT_CACHE_MB)) * 1e6
    remove_orphan_builds(directory)
    files = []
    for f in directory.glob("*.so"):
        with contextlib.suppress(OSError):
            st = f.stat()
            files.append((st.st_mtime, st.st_size, f))
    total = sum(size for _, size, _ in files)
    removed = []
    for _, size, f in sorted(files, key=lambda t: (t[0], str(t[2]))):
        if total <= limit:
            break
        for p in (f, _sidecar(f)):
            with contextlib.suppress(OSError):
                p.unlink()
        total -= size
        removed.append(f)
    return removed


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # alive, another user's
    return True


def remove_orphan_builds(directory: Path | None = None) -> int:
    """Remove the build directories (``tmp<pid>-*``) of processes that died while compiling (a worker
    killed at its budget cannot clean up), and any ``tmp*`` older than an hour; returns how many."""
    directory = cache_dir() if directory is None else directory
    now, count = time.time(), 0
    for tmp in directory.glob("tmp*"):
        with contextlib.suppress(OSError, ValueError):
            if not tmp.is_dir():
                continue
            head = tmp.name[3:].split("-", 1)[0]
            dead = head.isdigit() and int(head) != os.getpid() and not _pid_alive(int(head))
            if dead or now - tmp.stat().st_mtime > _STALE_TMP_S:
                shutil.rmtree(tmp, ignore_errors=True)
                count += 1
    return count


def _limit_child() -> None:  # pragma: no cover - runs in the compiler's process before exec
    """The compiler's limits: a lower priority than the requests (nice 10), its address space
    (``FTPLAN_COMPILE_MEMORY_MB``), and on Linux a kill when its parent dies (a worker stopped at its
    budget takes its compilation with it)."""
    import resource

    with contextlib.suppress(OSError, AttributeError):
        os.nice(10)  # below the requests it runs beside
    mb = _setting("FTPLAN_COMPILE_MEMORY_MB", DEFAULT_COMPILE_MEMORY_MB)
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_AS, (int(mb * 2**20), int(mb * 2**20)))
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, 9)  # PR_SET_PDEATHSIG, SIGKILL


@contextlib.contextmanager
def _host_lock(directory: Path):
    """At most one compilation per cache directory (per host) at a time: an exclusive ``flock``."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(directory / ".compile.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def run_compiler(cmd: list[str]) -> None:
    """Run the compiler with its time and memory limits (:func:`_limit_child`)."""
    subprocess.run(cmd, check=True, capture_output=True, timeout=_setting("FTPLAN_COMPILE_TIMEOUT_S", DEFAULT_COMPILE_TIMEOUT_S),
                   preexec_fn=_limit_child)


def produce(path: Path, write_sources: Callable[[Path], list[str]], level: IsaLevel = BASELINE) -> None:
    """Make the artefact ``path`` unless a verified one is there: under the host lock, in a
    temporary build directory removed on every exit, ``write_sources(tmp)`` writes the sources and
    returns the compiler's source arguments; the result is stored by :func:`_store`."""
    if verified(path):
        return
    directory = _cache_root(path)
    with _host_lock(directory):
        if verified(path):  # built by another process while this one waited
            return
        with tempfile.TemporaryDirectory(prefix=f"tmp{os.getpid()}-", dir=directory) as tmp:
            out = Path(tmp) / "built.so"
            sources = write_sources(Path(tmp))
            run_compiler([compiler() or "cc", *flags(level), *sources, "-o", str(out), "-lm"])
            _store(out, path)
