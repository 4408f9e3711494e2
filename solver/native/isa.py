"""Run-time instruction-set dispatch of the compiled kernels: which level (:data:`ISA_LEVELS`) the
kernels are compiled for and loaded at in this process (:func:`isa`), the compiler flags of each
level (:func:`flags`) and whether the C compiler (:func:`compiler`) takes them.

On x86-64 the four-lane kernels are compiled for x86-64-v3 (AVX2: a four-lane vector is one
register) when the running CPU has it, read from ``/proc/cpuinfo`` by Python (no compiler needed to
choose), else for the baseline; every other artefact is baseline (measured: no gain).
``FTPLAN_ISA=baseline`` forces the baseline.  The level adds flags (``-march=x86-64-v3
-mtune=generic``), never fused multiply-adds: a v3 kernel gives the baseline kernel's bits.  The
level and the architecture (:func:`arch`) are part of every artefact's cache key
(:mod:`ftplan.solver.native.kernel_cache`)."""

from __future__ import annotations

import contextlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Literal

__all__ = [
    "BASELINE", "FLAGS", "ISA_LEVELS", "LEVEL_TAG", "SCOPE_TEXT", "X86_64_NAMES", "X86_64_V3", "IsaLevel", "arch", "compiler",
    "compiler_takes", "flags", "in_scope", "isa", "levels", "v3_from_cpuinfo",
]


def _cpu_id() -> str:
    """The instruction-set architecture the kernels are compiled for (``platform.machine()``): the
    flags name no CPU model (:data:`FLAGS`), so a kernel runs on any CPU of the architecture (of
    the level it was compiled for: :func:`isa`)."""
    return platform.machine() or "unknown"


#: portable flags: the architecture's baseline instruction set (no ``-march=native``), no fused
#: multiply-adds, no reassociation
FLAGS = ["-O3", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared"]
#: the architecture (:func:`_cpu_id`), once per process; other modules read it through :func:`arch`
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
#: the flags each level adds to :data:`FLAGS` (``-mtune=generic``: the level's instructions, the
#: generic schedule, no CPU model)
_LEVEL_FLAGS = {BASELINE: [], X86_64_V3: ["-march=x86-64-v3", "-mtune=generic"]}
#: a level's tag in the artefacts' file names (``name-v3-<key>.so``; baseline: none)
LEVEL_TAG = {BASELINE: "", X86_64_V3: "v3-"}
#: the ``flags`` of ``/proc/cpuinfo`` that x86-64-v3 requires (Linux spells LZCNT ``abm``, and
#: clears ``avx`` and the rest when the kernel does not save the AVX state)
_V3_CPUINFO = ("cx16", "lahf_lm", "popcnt", "sse4_1", "sse4_2", "ssse3",
               "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave")
#: what ``platform.machine()`` calls x86-64 (the one architecture with a level beyond the baseline)
X86_64_NAMES = frozenset({"x86_64", "amd64", "AMD64", "x64"})
#: what :func:`_v3_support` found, once per process
_DETECTED: list[tuple[bool | None, str]] = []


def arch() -> str:
    """The architecture the kernels of this process are compiled for (:func:`_cpu_id`, read once;
    part of every cache key)."""
    return _CPU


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
    if machine not in X86_64_NAMES:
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


def levels(kind: str) -> tuple[IsaLevel, ...]:
    """The levels an artefact of ``kind`` (``vector``: a kernel with a four-lane copy, ``kernel``:
    one without, ``library``) may be loaded at here, the preferred first: the running level
    (:func:`isa`) for the four-lane kernels (:func:`in_scope`), then the baseline (a prebuilt
    baseline artefact stands in for a missing v3 one)."""
    level = isa()[0]
    if level == BASELINE or not in_scope(kind):
        return (BASELINE,)
    return (level, BASELINE)


def in_scope(kind: str) -> bool:
    """Whether artefacts of ``kind`` are built at a wider level than the baseline: only the
    four-lane kernels, where a vector of four doubles is one AVX2 register instead of two SSE2
    halves (1.2-1.5x faster, measured; the scalar kernels and the hand-written loops gain nothing
    measurable: docs/native-code.md)."""
    return kind == "vector"


#: what :func:`ftplan.solver.native.compiled.status` says the wider level is used for
SCOPE_TEXT = "the four-lane kernels"


def flags(level: IsaLevel) -> list[str]:
    return FLAGS + _LEVEL_FLAGS[level]


_TAKES: dict[tuple[str, IsaLevel], bool] = {}


def compiler_takes(level: IsaLevel) -> bool:
    """Whether the C compiler accepts ``level``'s flags (GCC < 11 and Clang < 12 do not know
    x86-64-v3: then the baseline is built), asked once per compiler and level."""
    if not _LEVEL_FLAGS[level]:
        return True
    cc = compiler()
    if cc is None:
        return False
    if (cc, level) not in _TAKES:
        ok = False
        with contextlib.suppress(OSError, subprocess.SubprocessError), tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / "probe.c"
            src.write_text("int ftplan_probe(void) { return 0; }\n")
            ok = subprocess.run([cc, *flags(level), "-fsyntax-only", str(src)], capture_output=True, timeout=60).returncode == 0
        _TAKES[(cc, level)] = ok
    return _TAKES[(cc, level)]


#: where each compiler name was found on the PATH (None: not found), once per process
_WHICH: dict[str, str | None] = {}


def compiler() -> str | None:
    """The C compiler ``$CC`` (or ``cc``) found on the PATH, or None: the pure path, unless kernels
    are prebuilt."""
    cc = os.environ.get("CC", "cc")
    if cc not in _WHICH:
        _WHICH[cc] = shutil.which(cc)
    return _WHICH[cc]
