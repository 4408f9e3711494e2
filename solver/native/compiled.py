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
  in the caller's thread).  ``vector=True`` adds a four-lane copy of the generated code
  (:mod:`ftplan.solver.native.vectorize`).
- Instruction-set level (:func:`ftplan.solver.native.isa.isa`): the four-lane kernels at x86-64-v3
  where the running CPU has it, every other artefact at the baseline (:mod:`ftplan.solver.native.isa`).
- Cache (:mod:`ftplan.solver.native.kernel_cache`): a kernel's file name is its key (:func:`_key`):
  the SHA-256 of the CasADi version, the compiler flags (with the level's), the architecture, the C
  appended to the generated code (the batch loop, a step loop, the four-lane rules and their
  version) and the function's serialization (which holds the robot's whole kinematics: a robot key
  that cannot go stale); a v3 artefact's name carries ``-v3-``.  A prebuilt directory is searched
  at the running level, then at the baseline (a directory without the v3 artefact serves the
  baseline one).
- :func:`library` compiles a small hand-written C source (the same flags and cache, the baseline
  level; the file name is the SHA-256 of the compiler flags, the architecture and the source) and loads it with
  ``ctypes``; its callers keep a numpy path that computes the same quantities.
- The pure path runs when ``FTPLAN_NO_CODEGEN=1``, when no C compiler is found (``$CC`` or ``cc``)
  or when a compilation fails; :func:`status` says which path runs and why.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from pathlib import Path
from typing import Literal

import casadi as ca
import numpy as np

from ftplan.solver.native.isa import (
    BASELINE,
    FLAGS,
    LEVEL_TAG,
    SCOPE_TEXT,
    X86_64_NAMES,
    IsaLevel,
    arch,
    compiler,
    compiler_takes,
    flags,
    in_scope,
    isa,
)
from ftplan.solver.native.kernel_cache import (
    artefact_paths,
    cache_dir,
    locate,
    prebuilt_dirs,
    produce,
    run_compiler,
    verified,
)
from ftplan.solver.native.sources import native_source
from ftplan.solver.native.vectorize import rules_key, vectorize

__all__ = ["Kernel", "build_at", "c_functions", "enabled", "kernel", "library", "mode", "pending", "running_isa", "status"]

_BATCH_C = native_source("batch.c.in")


_LOCK = threading.Lock()
_KERNELS: dict[str, Future | Kernel | None] = {}
_POOL: ThreadPoolExecutor | None = None
_FAILED: list[str] = []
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
    return os.environ.get("FTPLAN_NO_CODEGEN", "0") in ("", "0") and (compiler() is not None or bool(prebuilt_dirs()))


def _failed(name: str, exc: BaseException) -> None:
    """Record why ``name`` takes the pure path (:func:`status` names the first)."""
    with _LOCK:
        _FAILED.append(f"{name}: {type(exc).__name__}: {str(exc)[:200]}")


def status() -> str:
    """Which code path the kinematics kernels take, and why (for the benchmarks' output)."""
    if os.environ.get("FTPLAN_NO_CODEGEN", "0") not in ("", "0"):
        return "pure (FTPLAN_NO_CODEGEN set)"
    cc = compiler()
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
        at = f"ISA {level} for {SCOPE_TEXT} ({why}), baseline elsewhere"
    loaded = f"{len(levels)} kernels loaded" + (f", {len(wide)} of them {level}" if level != BASELINE else "")
    return f"compiled ({' '.join(FLAGS[:-2])}; {at}; {loaded}; {where}{failed})"


def running_isa() -> IsaLevel | None:
    """The instruction-set level chosen for the kernels here (:func:`isa`), or None on the pure
    path: what ``GET /v1/version`` reports as ``kernels_isa``."""
    return isa()[0] if enabled() else None


def build_at(level: IsaLevel) -> int:
    """Compile every kernel asked for in this process (:func:`kernel`) at ``level`` into the
    cache, where the level applies (:func:`in_scope`: the four-lane kernels), without loading them:
    the CPU compiling need not run ``level``.  ``ftplan kernels`` ships them beside the baseline
    artefacts.  Returns how many are in the cache at ``level``."""
    if level == BASELINE or arch() not in X86_64_NAMES or not compiler_takes(level):
        return 0
    count = 0
    with _LOCK:
        kernels = list(_ASKED.values())
    for fn, extra, vector in kernels:
        if in_scope("vector" if vector else "kernel"):
            path = cache_dir() / f"{fn.name()}-{LEVEL_TAG[level]}{_key(fn, extra, vector, level)}.so"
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
    lanes = rules_key() if vector else ""
    for part in (version, " ".join(flags(level)), arch(), _BATCH_C, extra, lanes, fn.serialize()):
        h.update(part.encode())
        h.update(b"\0")
    key = h.hexdigest()[:32]
    with _LOCK:
        _KEYS[(id(fn), extra, vector, level)] = (fn, key)  # holding fn keeps its id from being reused
    return key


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
                run_compiler([compiler() or "cc", *flags(level), "-fsyntax-only", str(src)])
            except subprocess.CalledProcessError:
                src.write_text(code + tail)
        return [str(src)]

    try:
        produce(path, sources, level)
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
    paths = artefact_paths(fn.name(), partial(_key, fn, extra, vector), "vector" if vector else "kernel")
    slot = str(next(iter(paths.values())))
    with _LOCK:
        got = _KERNELS.get(slot, False)
        _ASKED.setdefault((id(fn), extra, vector), (fn, extra, vector))
    if isinstance(got, Kernel) or got is None:
        return got
    if isinstance(got, Future):
        return got.result() if wait else None
    level, path, build = locate(paths)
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
    for part in (" ".join(flags(level)), arch(), source):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def _load_library(name: str, source: str) -> ctypes.CDLL | None:
    paths = artefact_paths(name, partial(_library_key, source), "library")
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
        level, path, build = locate(paths)
        if build and path is not None:
            produce(path, sources, level)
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
