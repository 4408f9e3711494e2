"""Compiled kinematics kernels: CasADi functions as C code, compiled once with the system C
compiler and called through ``ctypes`` on numpy buffers.

Why: the planner evaluates small CasADi functions (3 x 3 Newton steps, task errors and Jacobians)
tens of thousands of times per plan; CasADi's virtual machine and its numpy <-> ``DM`` conversions
cost far more than the arithmetic.  The C code CasADi generates performs the IEEE operations of its
virtual machine in the same order, compiled with portable flags (``-O3 -ffp-contract=off
-fno-fast-math``: the architecture's baseline instruction set, no fused multiply-adds, no
reassociation), so the compiled and pure paths agree to rounding: the tests compare them within a
stated tolerance (a few ulps; libm and numpy's vectorised transcendental functions may differ by
an ulp on some CPUs), and every proof is sound on either path on its own (its margins do not rely
on the other path's bits).

- :func:`kernel` returns the :class:`Kernel` of a ``casadi.Function`` (all inputs dense): compiled
  and loaded from the disk cache when it is there, else compiled in a background thread while the
  caller goes on with the pure function (``None`` until the kernel is ready; ``wait=True`` compiles
  in the caller's thread).
- Instruction-set level (:func:`isa`): on x86-64 the four-lane kernels are compiled for
  x86-64-v3 (AVX2: a four-lane vector is one register) when the running CPU has it, read from
  ``/proc/cpuinfo`` by Python (no compiler needed to choose), else for the baseline; every other
  artefact is baseline (measured: no gain).  ``FTPLAN_ISA=baseline`` forces the baseline.  The
  level adds flags (``-march=x86-64-v3 -mtune=generic``), never fused multiply-adds: a v3 kernel
  gives the baseline kernel's bits.
- Cache: ``$FTPLAN_CACHE_DIR`` or ``$XDG_CACHE_HOME/ftplan`` or ``~/.cache/ftplan``, under
  ``kernels/``; a kernel's file name is the SHA-256 of the CasADi version, the compiler flags (with
  the level's), the architecture (:func:`_cpu_id`), the C appended to the generated code (the batch
  loop, a step loop, the four-lane rules and :data:`_V4_VERSION`) and the function's serialization
  (which holds the robot's whole kinematics: a robot key that cannot go stale); a v3 artefact's
  name carries ``-v3-``.  A prebuilt directory is searched at the running level, then at the
  baseline (a directory without the v3 artefact serves the baseline one).
- :func:`library` compiles a small hand-written C source (the same flags and cache, the baseline
  level; the file name is the SHA-256 of the compiler flags, the architecture and the source) and loads it with
  ``ctypes``; its callers keep a numpy path that computes the same quantities.
- The pure path runs when ``FTPLAN_NO_CODEGEN=1``, when no C compiler is found (``$CC`` or ``cc``)
  or when a compilation fails; :func:`status` says which path runs and why.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from pathlib import Path
from typing import Literal

import casadi as ca
import numpy as np

__all__ = [
    "Kernel", "c_functions", "cache_dir", "enabled", "evict", "kernel", "library", "mode", "native_source", "pending", "prebuilt_dirs",
    "remove_orphan_builds", "status", "verified",
]

#: the C sources of the native code (robot-independent loops, and the templates appended to the
#: CasADi-generated kernels), shipped as package data beside this module
NATIVE_DIR = Path(__file__).resolve().parent


def native_source(name: str) -> str:
    """The text of the C source ``name`` in :data:`NATIVE_DIR` (``*.c``, ``*.h``, and ``*.c.in``
    templates whose ``%(name)s`` is a generated function's C name)."""
    return (NATIVE_DIR / name).read_text()


def _cpu_id() -> str:
    """The instruction-set architecture the kernels are compiled for (``platform.machine()``): the
    flags name no CPU model (:data:`_FLAGS`), so a kernel runs on any CPU of the architecture (of
    the level it was compiled for: :func:`isa`)."""
    return platform.machine() or "unknown"


#: portable flags: the architecture's baseline instruction set (no ``-march=native``), no fused
#: multiply-adds, no reassociation
_FLAGS = ["-O3", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared"]
_CPU = _cpu_id()

#: the instruction-set levels a kernel is compiled for (:func:`isa`): the architecture's baseline
#: (x86-64: SSE2), and on x86-64 the psABI's level x86-64-v3 (AVX, AVX2, BMI1, BMI2, F16C, FMA,
#: LZCNT, MOVBE, XSAVE, with the v2 level's SSE3 to SSE4.2, POPCNT, CMPXCHG16B, LAHF), which GCC 11+
#: and Clang 12+ name ``-march=x86-64-v3``.  ``-ffp-contract=off`` stays: no fused multiply-adds,
#: so a v3 kernel performs the baseline kernel's IEEE operations (the same bits); what changes is
#: that a four-lane vector is one 256-bit register instead of two 128-bit halves.
IsaLevel = Literal["baseline", "x86-64-v3"]
BASELINE: IsaLevel = "baseline"
X86_64_V3: IsaLevel = "x86-64-v3"
ISA_LEVELS: tuple[IsaLevel, ...] = (BASELINE, X86_64_V3)
#: the flags each level adds to :data:`_FLAGS` (``-mtune=generic``: the level's instructions, the
#: generic schedule, no CPU model)
_LEVEL_FLAGS = {BASELINE: [], X86_64_V3: ["-march=x86-64-v3", "-mtune=generic"]}
#: a level's tag in the artefacts' file names (``name-v3-<key>.so``; baseline: none)
_LEVEL_TAG = {BASELINE: "", X86_64_V3: "v3-"}
#: the ``flags`` of ``/proc/cpuinfo`` that x86-64-v3 requires (Linux spells LZCNT ``abm``, and
#: clears ``avx`` and the rest when the kernel does not save the AVX state)
_V3_CPUINFO = ("cx16", "lahf_lm", "popcnt", "sse4_1", "sse4_2", "ssse3",
               "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave")
_X86_64 = frozenset({"x86_64", "amd64", "AMD64", "x64"})
#: what :func:`_v3_support` found, once per process
_DETECTED: list[tuple[bool | None, str]] = []
_BATCH_C = native_source("batch.c.in")

#: the lane type of :func:`vectorize` (GCC and Clang vector extensions): four doubles, and the
#: integer vector of the same size that a lane-wise comparison returns (-1 true, 0 false)
_V4_HEAD = native_source("v4_head.h")
#: part of the cache key of the four-lane kernels: raise it whenever :func:`vectorize` changes in a
#: way its rules and header do not show (the key hashes those two)
_V4_VERSION = 1
_ID = r"a\d+"
_NUM = r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?"
#: functions of one argument (libm's, and CasADi's ``casadi_fabs`` of the generated file), called
#: lane by lane: the same calls as the scalar code
_LANE_FNS = frozenset(
    {"sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log", "sqrt", "fabs", "floor", "ceil", "casadi_fabs"}
)
#: (statement of CasADi's generated SX code, its four-lane form); the lane form performs, in each
#: lane, the IEEE operation the statement performs: + - * / and negation are lane-wise and
#: correctly rounded; a comparison gives 1.0 or 0.0 (C's int result, converted); ``!x`` is
#: ``x == 0``; ``c ? x : 0`` keeps x's bits where ``c != 0`` (NaN counts as true, as in C), else
#: +0.0; ``casadi_sq(x)`` is ``x * x`` (its definition)
_CALL = re.compile(rf"({_ID})=([a-z_]+)\(({_ID})\);")
_V4_RULES: list[tuple[re.Pattern, str]] = [
    (re.compile(rf"({_ID})=\(({_ID})([-+*/])({_ID})\);"), r"\1=(\2\3\4);"),
    (re.compile(rf"({_ID})=casadi_sq\(({_ID})\);"), r"\1=(\2*\2);"),
    (_CALL, r"\1=FTV_MAP(\2,\3);"),
    (re.compile(rf"({_ID})=\(({_ID})(<|<=|==|!=)({_ID})\);"), r"\1=FTV_B(\2\3\4);"),
    (re.compile(rf"({_ID})=\(!({_ID})\);"), r"\1=FTV_B(\2==0);"),
    (re.compile(rf"({_ID})=\(-({_ID})\);"), r"\1=(-\2);"),
    (re.compile(rf"({_ID})=\(({_ID})\?({_ID}):0\);"), r"\1=(ftv4)((ftv4i)\3&(\2!=0));"),
    (re.compile(rf"({_ID})=({_NUM});"), r"\1=FTV_C(\2);"),
    (re.compile(rf"({_ID})=({_ID});"), r"\1=\2;"),
    (re.compile(rf"({_ID})=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;"), r"\1=FTV_IN(\2,\3);"),
    (re.compile(rf"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=({_ID});"), r"FTV_OUT(\1,\2,\3);"),
    (re.compile(r"return 0;"), r"return 0;"),
]


def vectorize(source: str) -> str | None:
    """The generated function of ``source`` (CasADi's C code of one SX function) rewritten to
    evaluate four points at once, one per lane of a vector of four doubles, or None when the code
    holds anything but the straight-line statements of :data:`_V4_RULES` (the batch then calls the
    scalar function for every point).

    The result defines ``static int ftplan_v4(base_arg, base_res, astride, rstride, k)``, which
    writes the outputs of points k..k+3 exactly as four scalar calls would (input i of point k at
    ``base_arg[i] + k astride[i]``).  Every lane performs the scalar code's IEEE operations in the
    same order, and the kernels are compiled without contraction or reassociation, so each lane's
    bits are the scalar call's (tests/solver/native/test_compiled.py compares them on random, huge and non-finite
    inputs).  What it saves is instruction count: the four points share each instruction."""
    if source.count("static int casadi_f") != 1 or "static int casadi_f0(" not in source:
        return None
    i = source.index("static int casadi_f0(")
    j = source.find("\n}\n", i)
    if j < 0:
        return None
    out = []
    for line in source[i:j].splitlines()[1:]:
        s = line.strip()
        if not s:
            continue
        if s.startswith("casadi_real a") and s.endswith(";") and re.fullmatch(rf"casadi_real {_ID}(, {_ID})*;", s):
            out.append("  ftv4 " + s[len("casadi_real ") :])
            continue
        for rx, form in _V4_RULES:
            m = rx.fullmatch(s)
            if m:
                if rx is _CALL and m[2] not in _LANE_FNS:
                    return None
                out.append("  " + m.expand(form))
                break
        else:
            return None
    head = (
        "static int ftplan_v4(const casadi_real** base_arg, casadi_real** base_res, const casadi_int* astride,"
        " const casadi_int* rstride, casadi_int k) {"
    )
    return _V4_HEAD + head + "\n" + "\n".join(out) + "\n}\n"


def v3_from_cpuinfo(text: str) -> tuple[bool | None, str]:
    """Whether the CPU described by ``text`` (the contents of ``/proc/cpuinfo`` on Linux x86-64)
    has every feature of x86-64-v3 (:data:`_V3_CPUINFO`), and how that was found: ``None`` when the
    text has no ``flags`` line.  Every processor's line must have them (the intersection)."""
    lines = [ln.split(":", 1)[1].split() for ln in text.splitlines() if ln.split(":", 1)[0].strip() == "flags" and ":" in ln]
    if not lines:
        return None, "no flags in /proc/cpuinfo"
    have = set(lines[0]).intersection(*lines[1:])
    missing = [f for f in _V3_CPUINFO if f not in have]
    if missing:
        return False, "the CPU lacks " + " ".join(missing)
    return True, "the CPU has AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE"


def _v3_support() -> tuple[bool | None, str]:
    """Whether the running x86-64 CPU has x86-64-v3 (:func:`v3_from_cpuinfo` on ``/proc/cpuinfo``;
    where there is none, numpy's run-time CPU dispatch table, which reads CPUID and XGETBV),
    ``None`` when neither tells; with the reason.  Python only: no compiler is needed to choose."""
    if _DETECTED:
        return _DETECTED[0]
    got: tuple[bool | None, str] = (None, "no /proc/cpuinfo, and numpy's CPU table names no X86_V3")
    try:
        got = v3_from_cpuinfo(Path("/proc/cpuinfo").read_text(errors="replace"))
    except OSError:
        features: dict = {}
        with contextlib.suppress(Exception):
            try:
                from numpy._core._multiarray_umath import __cpu_features__ as features  # type: ignore[no-redef]
            except ImportError:  # numpy < 2
                from numpy.core._multiarray_umath import __cpu_features__ as features  # type: ignore[no-redef]
        if "X86_V3" in features:
            got = (bool(features["X86_V3"]), f"numpy's CPU table: X86_V3 {bool(features['X86_V3'])}")
    _DETECTED.append(got)
    return got


def isa(machine: str | None = None, support: tuple[bool | None, str] | None = None) -> tuple[IsaLevel, str]:
    """The instruction-set level the kernels are compiled for and loaded at in this process
    (:data:`ISA_LEVELS`), and why.  On x86-64: x86-64-v3 when the running CPU has it
    (:func:`_v3_support`), else the baseline; elsewhere the baseline.  ``FTPLAN_ISA``: ``baseline``
    forces the baseline; ``x86-64-v3`` asks for v3 also where the CPU's features are unknown (not
    where the CPU is known to lack them: a v3 kernel would stop the process with an illegal
    instruction); ``auto`` or unset: the detection.  ``machine`` and ``support`` stand in for the
    host's (tests)."""
    machine = _CPU if machine is None else machine
    asked = os.environ.get("FTPLAN_ISA", "").strip()
    if asked == BASELINE:
        return BASELINE, "FTPLAN_ISA=baseline"
    if machine not in _X86_64:
        return BASELINE, f"{machine}: the architecture's baseline (no other level is built)"
    has, why = _v3_support() if support is None else support
    note = "" if asked in ("", "auto", X86_64_V3) else f"FTPLAN_ISA={asked!r} not understood (baseline, x86-64-v3 or auto); "
    if asked == X86_64_V3:
        if has is False:
            return BASELINE, f"FTPLAN_ISA=x86-64-v3 refused: {why}"
        return X86_64_V3, "FTPLAN_ISA=x86-64-v3" + (f" ({why})" if has else f" ({why}: not checked)")
    if has:
        return X86_64_V3, note + why
    return BASELINE, note + why


def _levels(kind: str) -> tuple[IsaLevel, ...]:
    """The levels an artefact of ``kind`` (``vector``: a kernel with a four-lane copy, ``kernel``:
    one without, ``library``) may be loaded at here, the preferred first: the running level
    (:func:`isa`) for the four-lane kernels (:func:`_in_scope`), then the baseline (a prebuilt
    baseline artefact stands in for a missing v3 one)."""
    level = isa()[0]
    if level == BASELINE or not _in_scope(kind):
        return (BASELINE,)
    return (level, BASELINE)


def _in_scope(kind: str) -> bool:
    """Whether artefacts of ``kind`` are built at a wider level than the baseline: only the
    four-lane kernels, where a vector of four doubles is one AVX2 register instead of two SSE2
    halves (1.2-1.5x faster, measured; the scalar kernels and the hand-written loops gain nothing
    measurable: docs/native-code.md)."""
    return kind == "vector"


#: what :func:`status` says the wider level is used for
_SCOPE_TEXT = "the four-lane kernels"


def _flags(level: IsaLevel) -> list[str]:
    return _FLAGS + _LEVEL_FLAGS[level]


_TAKES: dict[tuple[str, IsaLevel], bool] = {}


def _compiler_takes(level: IsaLevel) -> bool:
    """Whether the C compiler accepts ``level``'s flags (GCC < 11 and Clang < 12 do not know
    x86-64-v3: then the baseline is built), asked once per compiler and level."""
    if not _LEVEL_FLAGS[level]:
        return True
    cc = _compiler()
    if cc is None:
        return False
    if (cc, level) not in _TAKES:
        ok = False
        with contextlib.suppress(OSError, subprocess.SubprocessError), tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / "probe.c"
            src.write_text("int ftplan_probe(void) { return 0; }\n")
            ok = subprocess.run([cc, *_flags(level), "-fsyntax-only", str(src)], capture_output=True, timeout=60).returncode == 0
        _TAKES[(cc, level)] = ok
    return _TAKES[(cc, level)]


_LOCK = threading.Lock()
_KERNELS: dict[str, Future | Kernel | None] = {}
_POOL: ThreadPoolExecutor | None = None
_FAILED: list[str] = []
_WHICH: dict[str, str | None] = {}
_KEYS: dict[tuple[int, str, bool, str], tuple[ca.Function, str]] = {}
_LIBS: dict[str, ctypes.CDLL | None] = {}
_LIB_MEMO: dict[tuple[str, str, str | None, str | None, str | None, str | None], ctypes.CDLL | None] = {}
#: every kernel asked for in this process (``ftplan kernels`` builds them at each level)
_ASKED: dict[tuple[int, str, bool], tuple[ca.Function, str, bool]] = {}
_TYPED: dict[tuple[int, str], tuple[ctypes.CDLL, dict]] = {}


def enabled() -> bool:
    """Whether compiled kernels may be used: ``FTPLAN_NO_CODEGEN`` unset (or 0), and a C compiler
    found or a directory of prebuilt kernels given (:func:`prebuilt_dirs`: then kernels built there
    are loaded, and any other function runs on the pure path)."""
    return os.environ.get("FTPLAN_NO_CODEGEN", "0") in ("", "0") and (_compiler() is not None or bool(prebuilt_dirs()))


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


def _failed(name: str, exc: BaseException) -> None:
    """Record why ``name`` takes the pure path (:func:`status` names the first)."""
    with _LOCK:
        _FAILED.append(f"{name}: {type(exc).__name__}: {str(exc)[:200]}")


def _compiler() -> str | None:
    cc = os.environ.get("CC", "cc")
    if cc not in _WHICH:
        _WHICH[cc] = shutil.which(cc)
    return _WHICH[cc]


def cache_dir() -> Path:
    """Where compiled kernels are kept (module docstring)."""
    root = os.environ.get("FTPLAN_CACHE_DIR") or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "ftplan")
    return Path(root) / "kernels"


def status() -> str:
    """Which code path the kinematics kernels take, and why (for the benchmarks' output)."""
    if os.environ.get("FTPLAN_NO_CODEGEN", "0") not in ("", "0"):
        return "pure (FTPLAN_NO_CODEGEN set)"
    cc = _compiler()
    shipped = prebuilt_dirs()
    if cc is None and not shipped:
        return "pure (no C compiler found and no prebuilt kernels)"
    with _LOCK:
        levels = [v.level for v in _KERNELS.values() if isinstance(v, Kernel)]
        levels += [BASELINE for v in _LIBS.values() if v is not None]  # the libraries: baseline
    failed = f"; {len(_FAILED)} failed: {_FAILED[0]}" if _FAILED else ""
    built = f"built by {cc} into {cache_dir()}"
    where = built if not shipped else f"prebuilt in {', '.join(map(str, shipped))}" + ("" if cc is None else f", else {built}")
    level, why = isa()
    wide = [lv for lv in levels if lv != BASELINE]
    if level == BASELINE:
        at = f"ISA baseline ({why})"
    else:
        at = f"ISA {level} for {_SCOPE_TEXT} ({why}), baseline elsewhere"
    loaded = f"{len(levels)} kernels loaded" + (f", {len(wide)} of them {level}" if level != BASELINE else "")
    return f"compiled ({' '.join(_FLAGS[:-2])}; {at}; {loaded}; {where}{failed})"


def running_isa() -> IsaLevel | None:
    """The instruction-set level chosen for the kernels here (:func:`isa`), or None on the pure
    path: what ``GET /v1/version`` reports as ``kernels_isa``."""
    return isa()[0] if enabled() else None


def build_at(level: IsaLevel) -> int:
    """Compile every kernel asked for in this process (:func:`kernel`) at ``level`` into the
    cache, where the level applies (:func:`_in_scope`: the four-lane kernels), without loading them:
    the CPU compiling need not run ``level``.  ``ftplan kernels`` ships them beside the baseline
    artefacts.  Returns how many are in the cache at ``level``."""
    if level == BASELINE or _CPU not in _X86_64 or not _compiler_takes(level):
        return 0
    count = 0
    with _LOCK:
        kernels = list(_ASKED.values())
    for fn, extra, vector in kernels:
        if _in_scope("vector" if vector else "kernel"):
            path = cache_dir() / f"{fn.name()}-{_LEVEL_TAG[level]}{_key(fn, extra, vector, level)}.so"
            _build(fn, path, extra, vector, level, load=False)
            count += verified(path, remove=False)
    return count


def pending() -> bool:
    """Whether a kernel compilation of this process is in flight (started by :func:`kernel`)."""
    with _LOCK:
        return any(isinstance(v, Future) and not v.done() for v in _KERNELS.values())


def mode() -> Literal["compiled", "pure"]:
    """``compiled`` (kernels are loaded or built), or ``pure`` (switched off, or no compiler and no
    prebuilt kernels): what ``GET /v1/version`` reports."""
    return "compiled" if enabled() else "pure"


class Kernel:
    """A compiled ``casadi.Function`` called on numpy arrays (same values as the function).

    :meth:`batch` evaluates it for K configurations at once: ``inputs[i]`` is (K, nnz_i) (one row
    per call) or (nnz_i,) (the same for every call); returns one (K, rows_j, cols_j) dense array per
    output."""

    def __init__(self, fn: ca.Function, path: Path, level: IsaLevel = BASELINE) -> None:
        self.name = fn.name()
        #: the instruction-set level it was compiled for (:func:`isa`)
        self.level = level
        self.lib = ctypes.CDLL(str(path))
        self._batch = self.lib.ftplan_batch
        vp, ll = ctypes.c_void_p, ctypes.c_longlong
        self._batch.argtypes = [vp, vp, vp, vp, vp, vp, ll, ll, ll, vp, vp]
        self._batch.restype = ctypes.c_int
        #: points per call of the batch loop: 4 with a :func:`vectorize`d copy, else 1
        self.lanes = int(self.lib.ftplan_lanes())
        sz = [ctypes.c_longlong() for _ in range(4)]
        getattr(self.lib, f"{self.name}_work")(*[ctypes.byref(s) for s in sz])
        self.sz_arg, self.sz_res, self.sz_iw, self.sz_w = (max(1, int(s.value)) for s in sz)
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self.in_nnz = [fn.sparsity_in(i).nnz() for i in range(self.n_in)]
        self.out_shape = [(fn.sparsity_out(j).size1(), fn.sparsity_out(j).size2()) for j in range(self.n_out)]
        self.out_nnz = [fn.sparsity_out(j).nnz() for j in range(self.n_out)]
        self.out_dense = [fn.sparsity_out(j).is_dense() for j in range(self.n_out)]
        self.out_rc = []
        for j in range(self.n_out):
            r, c = fn.sparsity_out(j).get_triplet()
            self.out_rc.append((np.asarray(r, dtype=np.intp), np.asarray(c, dtype=np.intp)))
        self._rstride = np.array(self.out_nnz, dtype=np.int64)
        self._out_offset = np.concatenate([[0], np.cumsum(self.out_nnz)]).astype(int).tolist()
        self._out_total = int(sum(self.out_nnz))
        self._local = threading.local()

    def _work(self) -> tuple:
        """Per-thread buffers reused by every call: the pointer arrays (and their addresses), the
        input strides and CasADi's integer and real work vectors."""
        wk = getattr(self._local, "work", None)
        if wk is None:
            base_arg = (ctypes.c_void_p * self.n_in)()
            base_res = (ctypes.c_void_p * self.n_out)()
            arg = (ctypes.c_void_p * self.sz_arg)()
            res = (ctypes.c_void_p * self.sz_res)()
            astride = np.zeros(self.n_in, dtype=np.int64)
            iw = np.zeros(self.sz_iw, dtype=np.int64)
            w = np.zeros(self.sz_w, dtype=np.float64)
            addr = [ctypes.addressof(x) for x in (base_arg, base_res, arg, res)]
            addr += [astride.ctypes.data, self._rstride.ctypes.data, iw.ctypes.data, w.ctypes.data]
            wk = (base_arg, base_res, astride, addr, (arg, res, iw, w))
            self._local.work = wk
        return wk

    def point(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """The outputs at one point, dense and C-contiguous (``o[0]`` of :meth:`batch`'s outputs,
        the same values), ``inputs[i]`` holding exactly ``nnz_i`` values: one call with none of
        :meth:`batch`'s shape handling (the planner's Newton loops evaluate one point at a time)."""
        base_arg, base_res, astride, addr, _ = self._work()
        keep = []  # the converted inputs stay alive until the call returns (their addresses are passed)
        for i, x in enumerate(inputs):
            a = np.ascontiguousarray(x, dtype=np.float64)
            if a.size != self.in_nnz[i]:
                return [np.ascontiguousarray(o[0]) for o in self.batch(*[np.asarray(v, dtype=np.float64).reshape(-1) for v in inputs])]
            keep.append(a)
            astride[i] = 0
            base_arg[i] = a.ctypes.data
        buf = np.empty(self._out_total)
        addr0 = buf.ctypes.data
        for j, off in enumerate(self._out_offset[:-1]):
            base_res[j] = addr0 + 8 * off
        if self._batch(*addr[:6], self.n_in, self.n_out, 1, *addr[6:]):
            raise RuntimeError(f"compiled kernel {self.name} failed")
        out = []
        for j, (r, c) in enumerate(self.out_shape):
            o = buf[self._out_offset[j] : self._out_offset[j + 1]]
            if not self.out_dense[j]:
                d = np.zeros((r, c))
                rows, cols = self.out_rc[j]
                d[rows, cols] = o
                out.append(d)
            elif c == 1:
                out.append(o.reshape(r, 1))
            else:
                out.append(np.ascontiguousarray(o.reshape(c, r).T))  # column-major nonzeros
        return out

    def batch(self, *inputs: np.ndarray | float) -> list[np.ndarray]:
        arrs: list[np.ndarray] = []
        K = None
        for x in inputs:
            a = x if isinstance(x, np.ndarray) and x.dtype == np.float64 and x.flags.c_contiguous else np.ascontiguousarray(x, dtype=np.float64)
            arrs.append(a)
            if a.ndim == 2:
                K = a.shape[0] if K is None else max(K, a.shape[0])
        K = 1 if K is None else K
        base_arg, base_res, astride, addr, _ = self._work()
        for i, a in enumerate(arrs):
            if a.ndim == 2:
                if a.shape != (K, self.in_nnz[i]):
                    raise ValueError(f"{self.name}: input {i} has shape {a.shape}, expected ({K}, {self.in_nnz[i]})")
                astride[i] = self.in_nnz[i]
            else:
                astride[i] = 0
                if a.size != self.in_nnz[i]:
                    if a.size == 0 or self.in_nnz[i] % a.size:
                        raise ValueError(f"{self.name}: input {i} has {a.size} values, expected {self.in_nnz[i]}")
                    # CasADi repeats an (r, c) argument of an (r, c N) input horizontally (mapaccum's parameters)
                    a = arrs[i] = np.tile(a.reshape(-1), self.in_nnz[i] // a.size)
            base_arg[i] = a.ctypes.data
        buf = np.zeros(K * self._out_total)  # the outputs one after another, each (K, nnz_j)
        outs = []
        for j, nz in enumerate(self.out_nnz):
            o = buf[K * self._out_offset[j] : K * (self._out_offset[j] + nz)].reshape(K, nz)
            outs.append(o)
            base_res[j] = o.ctypes.data
        if self._batch(*addr[:6], self.n_in, self.n_out, K, *addr[6:]):
            raise RuntimeError(f"compiled kernel {self.name} failed")
        dense = []
        for j, o in enumerate(outs):
            r, c = self.out_shape[j]
            if self.out_dense[j]:
                dense.append(o.reshape(K, c, r).transpose(0, 2, 1))  # column-major nonzeros
            else:
                d = np.zeros((K, r, c))
                rows, cols = self.out_rc[j]
                d[:, rows, cols] = o
                dense.append(d)
        return dense


def _key(fn: ca.Function, extra: str = "", vector: bool = False, level: IsaLevel = BASELINE) -> str:
    """The kernel's cache key (module docstring) at the instruction-set ``level`` (its flags are
    hashed: a v3 kernel never has a baseline kernel's name), remembered per function object."""
    got = _KEYS.get((id(fn), extra, vector, level))
    if got is not None and got[0] is fn:
        return got[1]
    h = hashlib.sha256()
    version = str(getattr(ca, "__version__", ""))
    lanes = f"{_V4_VERSION}" + _V4_HEAD + repr([(rx.pattern, form) for rx, form in _V4_RULES]) + repr(sorted(_LANE_FNS)) if vector else ""
    for part in (version, " ".join(_flags(level)), _CPU, _BATCH_C, extra, lanes, fn.serialize()):
        h.update(part.encode())
        h.update(b"\0")
    key = h.hexdigest()[:32]
    with _LOCK:
        _KEYS[(id(fn), extra, vector, level)] = (fn, key)  # holding fn keeps its id from being reused
    return key


def _paths(name: str, key: Callable[[IsaLevel], str], kind: str) -> dict[IsaLevel, Path]:
    """The cache paths of an artefact at each level it may be loaded at here (:func:`_levels`), the
    preferred first."""
    return {lv: cache_dir() / f"{name}-{_LEVEL_TAG[lv]}{key(lv)}.so" for lv in _levels(kind)}


def _locate(paths: dict[IsaLevel, Path]) -> tuple[IsaLevel, Path | None, bool]:
    """Where the artefact of ``paths`` (:func:`_paths`) comes from: ``(level, path, build)``.  A
    prebuilt artefact at the first level that has one (a v3 kernel, else the baseline one); else,
    with a compiler, the cache path at the first level the compiler takes (``build``: compile it
    unless verified there); without one, the first verified cache artefact, or ``(baseline, None,
    False)``: the pure path."""
    for lv, path in paths.items():
        shipped = _prebuilt(path.name)
        if shipped is not None:
            return lv, shipped, False
    if _compiler() is None:
        for lv, path in paths.items():
            if verified(path):
                return lv, path, False
        return BASELINE, None, False
    for lv, path in paths.items():
        if _compiler_takes(lv):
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


def _compile(cmd: list[str]) -> None:
    """Run the compiler with its time and memory limits (:func:`_limit_child`)."""
    subprocess.run(cmd, check=True, capture_output=True, timeout=_setting("FTPLAN_COMPILE_TIMEOUT_S", DEFAULT_COMPILE_TIMEOUT_S),
                   preexec_fn=_limit_child)


def _produce(path: Path, write_sources: Callable[[Path], list[str]], level: IsaLevel = BASELINE) -> None:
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
            _compile([_compiler() or "cc", *_flags(level), *sources, "-o", str(out), "-lm"])
            _store(out, path)


def _build(fn: ca.Function, path: Path, extra: str = "", vector: bool = False, level: IsaLevel = BASELINE, load: bool = True) -> Kernel | None:
    def sources(tmp: Path) -> list[str]:
        src = tmp / f"{fn.name()}.c"
        gen = ca.CodeGenerator(src.name, {"with_header": False})
        gen.add(fn)
        gen.generate(str(tmp) + os.sep)
        code = src.read_text()
        lanes = vectorize(code) if vector else None
        tail = (_BATCH_C + extra) % {"name": fn.name()}
        src.write_text(code + (lanes or "") + tail)
        if lanes is not None:
            try:  # a compiler without vector extensions: the scalar batch
                _compile([_compiler() or "cc", *_flags(level), "-fsyntax-only", str(src)])
            except subprocess.CalledProcessError:
                src.write_text(code + tail)
        return [str(src)]

    try:
        _produce(path, sources, level)
        return Kernel(fn, path, level) if load else None
    except (OSError, subprocess.SubprocessError, AttributeError, RuntimeError) as exc:
        _failed(fn.name(), exc)
        return None


def _load(fn: ca.Function, path: Path, level: IsaLevel) -> Kernel | None:
    try:
        return Kernel(fn, path, level)
    except (OSError, AttributeError) as exc:
        _failed(fn.name(), exc)
        return None


def _done(slot: str, fut: Future) -> None:
    with _LOCK:
        _KERNELS[slot] = fut.result()


def kernel(fn: ca.Function, wait: bool = False, extra: str = "", vector: bool = False) -> Kernel | None:
    """The compiled kernel of ``fn``, or None (pure path: disabled, not ready yet, or failed).

    ``extra``: more C source compiled into the same library after the generated code (``%(name)s``
    is the function's C name), e.g. a loop that calls the function many times
    (:mod:`ftplan.solver.native.trace`); its symbols are reached through :attr:`Kernel.lib`.
    ``vector``: :meth:`Kernel.batch` also evaluates four points per call of a :func:`vectorize`d
    copy (for functions evaluated at many points; the same values, and about twice the compile
    time).  The
    first request starts the compilation (in a background thread unless ``wait``; a kernel in the
    disk cache is loaded at once)."""
    global _POOL
    if not enabled():
        return None
    paths = _paths(fn.name(), partial(_key, fn, extra, vector), "vector" if vector else "kernel")
    slot = str(next(iter(paths.values())))
    with _LOCK:
        got = _KERNELS.get(slot, False)
        _ASKED.setdefault((id(fn), extra, vector), (fn, extra, vector))
    if isinstance(got, Kernel) or got is None:
        return got
    if isinstance(got, Future):
        return got.result() if wait else None
    level, path, build = _locate(paths)
    if not build:
        k = None if path is None else _load(fn, path, level)
        with _LOCK:
            _KERNELS[slot] = k
        return k
    assert path is not None
    if wait or verified(path):
        k = _build(fn, path, extra, vector, level)
        with _LOCK:
            _KERNELS[slot] = k
        return k
    with _LOCK:
        if slot not in _KERNELS:
            if _POOL is None:
                _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ftplan-cc")
            fut = _POOL.submit(_build, fn, path, extra, vector, level)
            _KERNELS[slot] = fut
            fut.add_done_callback(partial(_done, slot))
    return None


def library(name: str, source: str) -> ctypes.CDLL | None:
    """The C ``source`` compiled with the kernels' flags and loaded, or None (pure path: disabled,
    or the compilation failed; then :func:`status` says why).  Compiled in the caller's thread on
    first use (a small file: well under a second), then loaded from the disk cache; later calls
    with the same ``FTPLAN_NO_CODEGEN``, ``$CC`` and ``FTPLAN_KERNEL_DIRS`` return the loaded library at once (a library
    loaded from another cache directory is the same code: the hot loops call this every time)."""
    get = os.environ.get
    memo = (name, source, get("FTPLAN_NO_CODEGEN"), get("CC"), get("FTPLAN_KERNEL_DIRS"), get("FTPLAN_ISA"))
    if memo in _LIB_MEMO:
        return _LIB_MEMO[memo]
    lib = _load_library(name, source) if enabled() else None
    _LIB_MEMO[memo] = lib
    return lib


def _library_key(source: str, level: IsaLevel) -> str:
    h = hashlib.sha256()
    for part in (" ".join(_flags(level)), _CPU, source):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def _load_library(name: str, source: str) -> ctypes.CDLL | None:
    paths = _paths(name, partial(_library_key, source), "library")
    slot = str(next(iter(paths.values())))
    with _LOCK:
        if slot in _LIBS:
            return _LIBS[slot]
    lib: ctypes.CDLL | None = None

    def sources(tmp: Path) -> list[str]:
        src = tmp / f"{name}.c"
        src.write_text(source)
        return [str(src)]

    try:
        level, path, build = _locate(paths)
        if build and path is not None:
            _produce(path, sources, level)
        lib = None if path is None else ctypes.CDLL(str(path))
    except (OSError, subprocess.SubprocessError) as exc:
        _failed(name, exc)
    with _LOCK:
        _LIBS[slot] = lib
    return lib


def c_functions(name: str, source: str, signatures: dict) -> dict | None:
    """The C functions of :func:`library` ``(name, source)``, typed: ``signatures`` maps each
    symbol to ``(argtypes, restype)``; returns ``{symbol: function}`` (typed once per loaded
    library), or None on the pure path (the caller then runs its numpy code)."""
    lib = library(name, source)
    if lib is None:
        return None
    key = (id(lib), name)
    got = _TYPED.get(key)
    if got is None or got[0] is not lib:
        fns = {}
        for symbol, (argtypes, restype) in signatures.items():
            fn = getattr(lib, symbol)
            fn.argtypes = argtypes
            fn.restype = restype
            fns[symbol] = fn
        got = _TYPED[key] = (lib, fns)
    return got[1]
