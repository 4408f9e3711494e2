"""Run-time instruction-set dispatch of the compiled kernels (ftplan.solver.native.isa): the level
is read from the CPU's flags (here from synthetic /proc/cpuinfo texts), ``FTPLAN_ISA`` overrides it
(never up to a level the CPU is known to lack), the level is part of the cache key, a v3 kernel
performs the baseline kernel's IEEE operations (the same bits; no fused multiply-add in its code),
and a prebuilt directory without the v3 artefact serves the baseline one."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from two_paths import assert_close

from ftplan.solver import preset
from ftplan.solver.kinematics.model import Kinematics
from ftplan.solver.native import compiled, isa, kernel_cache
from ftplan.solver.native.isa import BASELINE, X86_64_V3

needs_cc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler: only the pure path exists here"
)
HOST_V3 = isa.arch() in isa.X86_64_NAMES and isa._v3_support()[0] is True
needs_v3 = pytest.mark.skipif(not HOST_V3, reason="this CPU has no x86-64-v3")

# the flags lines of real CPUs (Linux /proc/cpuinfo), written out here rather than taken from the code
HASWELL = (
    "fpu vme de pse tsc msr pae mce cx8 apic sep mtrr pge mca cmov pat pse36 clflush dts acpi mmx fxsr sse sse2 ss ht tm pbe "
    "syscall nx pdpe1gb rdtscp lm constant_tsc arch_perfmon pebs bts rep_good nopl xtopology nonstop_tsc cpuid aperfmperf pni "
    "pclmulqdq dtes64 monitor ds_cpl vmx est tm2 ssse3 sdbg fma cx16 xtpr pdcm pcid sse4_1 sse4_2 x2apic movbe popcnt "
    "tsc_deadline_timer aes xsave avx f16c rdrand lahf_lm abm cpuid_fault epb invpcid_single pti tpr_shadow flexpriority ept "
    "vpid fsgsbase tsc_adjust bmi1 avx2 smep bmi2 erms invpcid xsaveopt dtherm ida arat pln pts"
)
# Sandy Bridge: AVX without AVX2, FMA, BMI, F16C, MOVBE
SANDY_BRIDGE = (
    "fpu vme de pse tsc msr pae mce cx8 apic sep mtrr pge mca cmov pat pse36 clflush mmx fxsr sse sse2 ht syscall nx rdtscp lm "
    "constant_tsc rep_good nopl xtopology nonstop_tsc cpuid pni pclmulqdq ssse3 cx16 sse4_1 sse4_2 x2apic popcnt aes xsave avx "
    "lahf_lm pti xsaveopt"
)
# a Haswell whose hypervisor hides the AVX state (no xsave, so Linux clears avx, avx2, fma, f16c)
HIDDEN_AVX = "fpu sse sse2 ssse3 cx16 sse4_1 sse4_2 movbe popcnt lahf_lm abm bmi1 bmi2"


def _cpuinfo(*flag_lines: str) -> str:
    return "".join(f"processor\t: {i}\nvendor_id\t: GenuineIntel\nflags\t\t: {f}\nbogomips\t: 4800.00\n\n" for i, f in enumerate(flag_lines))


def test_the_level_is_read_from_the_cpus_flags():
    assert isa.v3_from_cpuinfo(_cpuinfo(HASWELL))[0] is True
    assert isa.v3_from_cpuinfo(_cpuinfo(HASWELL, HASWELL))[0] is True
    has, why = isa.v3_from_cpuinfo(_cpuinfo(SANDY_BRIDGE))
    assert has is False and all(f in why.split() for f in ("avx2", "fma", "bmi1", "bmi2", "f16c", "movbe", "abm"))
    assert "avx" not in why.split() and "sse4_2" not in why.split()  # Sandy Bridge has those
    has, why = isa.v3_from_cpuinfo(_cpuinfo(HIDDEN_AVX))
    assert has is False and {"avx", "avx2", "fma", "f16c", "xsave"} <= set(why.split())
    # every processor must have the level: one without LZCNT (abm) among them decides
    has, why = isa.v3_from_cpuinfo(_cpuinfo(HASWELL, HASWELL.replace(" abm", "")))
    assert has is False and why.split()[-1] == "abm"
    assert isa.v3_from_cpuinfo("processor : 0\nmodel name : unknown\n")[0] is None  # no flags: unknown
    assert isa.v3_from_cpuinfo("")[0] is None
    # each single feature of the level is required (the x86-64 psABI's list, beyond the baseline)
    for f in ("avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave", "sse4_2", "popcnt", "ssse3", "cx16"):
        flags = " ".join(x for x in HASWELL.split() if x != f)
        assert isa.v3_from_cpuinfo(_cpuinfo(flags)) == (False, f"the CPU lacks {f}"), f


def test_the_override_and_the_architecture(monkeypatch):
    yes, no, unknown = (True, "has"), (False, "the CPU lacks avx2"), (None, "unknown")
    monkeypatch.delenv("FTPLAN_ISA", raising=False)
    assert isa.isa("x86_64", yes)[0] == X86_64_V3
    assert isa.isa("x86_64", no) == (BASELINE, "the CPU lacks avx2")
    assert isa.isa("x86_64", unknown)[0] == BASELINE
    assert isa.isa("aarch64", yes)[0] == BASELINE  # no other level exists there
    monkeypatch.setenv("FTPLAN_ISA", "baseline")
    assert isa.isa("x86_64", yes) == (BASELINE, "FTPLAN_ISA=baseline")
    monkeypatch.setenv("FTPLAN_ISA", "x86-64-v3")
    assert isa.isa("x86_64", unknown)[0] == X86_64_V3  # asked for where the CPU's features are unknown
    level, why = isa.isa("x86_64", no)  # never on a CPU known to lack it: an illegal instruction
    assert level == BASELINE and "refused" in why and "avx2" in why
    assert isa.isa("riscv64", yes)[0] == BASELINE
    monkeypatch.setenv("FTPLAN_ISA", "avx512")
    level, why = isa.isa("x86_64", yes)
    assert level == X86_64_V3 and "not understood" in why  # an unknown value: the detection decides
    monkeypatch.setenv("FTPLAN_ISA", "auto")
    assert isa.isa("x86_64", no)[0] == BASELINE


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("FTPLAN_KERNEL_DIRS", "")
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    monkeypatch.delenv("FTPLAN_ISA", raising=False)
    return tmp_path / "cache" / "kernels"


def test_the_level_is_part_of_the_key(cache, monkeypatch):
    fn = Kinematics(preset("planar3-100")).res_jac
    base, v3 = compiled._key(fn, vector=True, level=BASELINE), compiled._key(fn, vector=True, level=X86_64_V3)
    assert base != v3
    monkeypatch.setattr(isa, "_v3_support", lambda: (True, "has"))
    paths = kernel_cache.artefact_paths(fn.name(), lambda lv: compiled._key(fn, "", True, lv), "vector")
    assert list(paths) == [X86_64_V3, BASELINE] and paths[X86_64_V3].name != paths[BASELINE].name
    assert paths[X86_64_V3].name == f"res_jac-v3-{v3}.so" and paths[BASELINE].name == f"res_jac-{base}.so"
    # the kernels without a four-lane copy stay at the baseline (measured: no gain), so do libraries
    assert list(kernel_cache.artefact_paths(fn.name(), lambda lv: compiled._key(fn, "", False, lv), "kernel")) == [BASELINE]
    assert list(kernel_cache.artefact_paths("lib", lambda lv: lv, "library")) == [BASELINE]
    monkeypatch.setattr(isa, "_v3_support", lambda: (False, "the CPU lacks avx2"))
    assert list(kernel_cache.artefact_paths(fn.name(), lambda lv: compiled._key(fn, "", True, lv), "vector")) == [BASELINE]
    monkeypatch.setattr(isa, "_v3_support", lambda: (True, "has"))
    monkeypatch.setenv("FTPLAN_ISA", "baseline")
    assert list(kernel_cache.artefact_paths(fn.name(), lambda lv: compiled._key(fn, "", True, lv), "vector")) == [BASELINE]


def _disassembly(path) -> str | None:
    if shutil.which("objdump") is None:
        return None
    return subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(path)], capture_output=True, text=True, timeout=120).stdout


def _loaded_path(k) -> str:
    return next(slot for slot, v in compiled._KERNELS.items() if v is k)


@pytest.mark.slow
@needs_cc
@needs_v3
@pytest.mark.parametrize("name,task", [("panda", "pose"), ("panda", "position"), ("planar3-100", None)])
def test_a_v3_kernel_gives_the_baseline_kernels_values(name, task, monkeypatch):
    """The four-lane kernels at x86-64-v3 and at the baseline, on random configurations (K = 4 m + 3:
    the lanes and the scalar tail): the same bits (no contraction, no reassociation: the same IEEE
    operations, and the same libm), hence within the tolerance of the compiled-vs-CasADi tests;
    both against CasADi's own evaluation within that tolerance.  The artefacts come from the
    ordinary kernel cache (the level is part of each file's name and key, checked below), so the
    suite's other Panda tests and this one compile each kernel once per machine, not once per run."""
    monkeypatch.setenv("FTPLAN_KERNEL_DIRS", "")
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    monkeypatch.delenv("FTPLAN_ISA", raising=False)
    robot = preset(name, task) if task else preset(name)
    kin = Kinematics(robot)
    rng = np.random.default_rng(2)
    Q = rng.uniform(-np.pi, np.pi, (4 * 25 + 3, robot.n))
    xp = kin.target_param(kin.task_vector(Q[:1])[0])
    scale = max(robot.reach, 1.0)
    for f, args in (("res_jac", (Q, xp)), ("jac", (Q,)), ("residual", (Q, xp)), ("newton_ik", (Q, xp))):
        fn = getattr(kin, f)
        monkeypatch.setenv("FTPLAN_ISA", "baseline")
        kb = compiled.kernel(fn, wait=True, vector=True)
        monkeypatch.delenv("FTPLAN_ISA")
        kv = compiled.kernel(fn, wait=True, vector=True)
        assert kb is not None and kv is not None and kb is not kv, compiled._FAILED[-3:]
        assert (kb.level, kv.level, kb.lanes, kv.lanes) == (BASELINE, X86_64_V3, 4, 4)
        assert "-v3-" in os.path.basename(_loaded_path(kv)) and "-v3-" not in os.path.basename(_loaded_path(kb))
        with np.errstate(all="ignore"):
            ob, ov = kb.batch(*args), kv.batch(*args)
        for a, b in zip(ob, ov):
            assert_close(b, a, scale=scale)
            assert a.tobytes() == b.tobytes(), f
        if f != "newton_ik":  # CasADi's evaluation of a few points (a Newton step from far away amplifies rounding)
            for i in (0, 50, len(Q) - 1):
                ref = fn(*[a[i] if a.ndim == 2 else a for a in args])
                ref = [np.asarray(ref)] if not isinstance(ref, tuple) else [np.asarray(r) for r in ref]
                for r, b in zip(ref, ov):
                    assert_close(b[i], r, scale=scale)
    # the v3 code uses 256-bit registers, and no fused multiply-add (-ffp-contract=off kept)
    text = _disassembly(_loaded_path(kv))
    if text is not None:
        assert "%ymm" in text
        assert not any(op in text for op in ("vfmadd", "vfmsub", "vfnmadd", "vfnmsub"))
        assert "%ymm" not in (_disassembly(_loaded_path(kb)) or "")


@needs_cc
def test_baseline_forced_loads_no_v3_kernel(cache, monkeypatch):
    monkeypatch.setenv("FTPLAN_ISA", "baseline")
    fn = Kinematics(preset("planar3-100")).res_jac
    k = compiled.kernel(fn, wait=True, vector=True)
    assert k is not None and k.level == BASELINE and k.lanes == 4
    assert not list(cache.glob("*-v3-*.so"))
    assert "ISA baseline (FTPLAN_ISA=baseline)" in compiled.status()
    assert compiled.running_isa() == BASELINE


def _ship(cache, shipped) -> list[str]:
    shipped.mkdir(exist_ok=True)
    names = []
    for f in cache.glob("*.so"):
        for p in (f, f.with_name(f.name + ".sha256")):
            if not (shipped / p.name).exists():  # never over a file this process has loaded (mapped)
                shutil.copy2(p, shipped / p.name)
        names.append(f.name)
    return names


@pytest.mark.slow
@needs_cc
def test_prebuilt_lookup_falls_back_to_the_baseline(tmp_path, monkeypatch):
    """A prebuilt directory made by an older ``ftplan kernels`` (baseline only): a host with v3 and
    no compiler loads the baseline kernel (the compiled path, not the pure one); once the v3
    artefact is there (``build_at``, as ``ftplan kernels`` does) it loads that; a CPU without v3
    never loads it."""
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    monkeypatch.setenv("FTPLAN_KERNEL_DIRS", "")
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path / "build"))
    monkeypatch.setenv("FTPLAN_ISA", "baseline")
    # only this test's kernel is "asked for in this process": build_at compiles every asked kernel at
    # v3, and the worker running this file may have asked for a hundred before it
    monkeypatch.setattr(compiled, "_ASKED", {})
    build = tmp_path / "build" / "kernels"
    fn = Kinematics(preset("planar3-100")).res_jac
    assert compiled.kernel(fn, wait=True, vector=True) is not None
    shipped = tmp_path / "shipped"
    assert [n for n in _ship(build, shipped) if n.startswith("res_jac-")]
    Q = np.random.default_rng(3).uniform(-3, 3, (11, 3))
    xp = Kinematics(preset("planar3-100")).target_param(np.array([120.0, 40.0]))

    def there(cpu_has: bool | None, cache_name: str):
        monkeypatch.setattr(isa, "_v3_support", lambda: (cpu_has, "test"))
        monkeypatch.delenv("FTPLAN_ISA", raising=False)
        monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
        monkeypatch.setenv("FTPLAN_KERNEL_DIRS", str(shipped))
        monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path / cache_name))
        k = compiled.kernel(Kinematics(preset("planar3-100")).res_jac, vector=True)
        monkeypatch.delenv("CC")
        return k

    k = there(True, "empty1")
    assert k is not None and k.level == BASELINE and _loaded_path(k) != ""  # the baseline stands in
    assert "ISA x86-64-v3 for the four-lane kernels" in compiled.status() and compiled.running_isa() == X86_64_V3
    ref = k.batch(Q, xp)
    # ftplan kernels' second level: the same functions at v3, compiled without being loaded
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path / "build"))
    monkeypatch.setenv("FTPLAN_KERNEL_DIRS", "")
    if isa.arch() in isa.X86_64_NAMES and isa.compiler_takes(X86_64_V3):
        assert compiled.build_at(X86_64_V3) >= 1
        want = f"res_jac-v3-{compiled._key(fn, '', True, X86_64_V3)}.so"  # the function asked for above, at v3
        v3 = [n for n in _ship(build, shipped) if n == want]
        assert v3 and not (tmp_path / "build" / "kernels" / f"res_jac-{compiled._key(fn, '', True, X86_64_V3)}.so").exists()
        if HOST_V3:  # loading runs a little of its code: only where the CPU has the level
            k3 = there(True, "empty2")
            assert k3 is not None and k3.level == X86_64_V3 and os.path.basename(k3.lib._name) == v3[0]
            assert all(a.tobytes() == b.tobytes() for a, b in zip(k3.batch(Q, xp), ref))
    kb = there(False, "empty3")  # a CPU without the level: the baseline artefact, whatever is shipped
    assert kb is not None and kb.level == BASELINE
    assert "ISA baseline" in compiled.status()


def test_the_version_route_names_the_level(monkeypatch):
    from fastapi.testclient import TestClient

    from ftplan.service.app import create_app
    from ftplan.service.settings import Settings

    class Pool:  # the route needs no worker
        alive, size, busy, replaced = True, 0, 0, 0

    for env in ("baseline", None):
        if env is None:
            monkeypatch.delenv("FTPLAN_ISA", raising=False)
        else:
            monkeypatch.setenv("FTPLAN_ISA", env)
        with TestClient(create_app(Settings(warm_workers=False), pool=Pool())) as client:  # type: ignore[arg-type]
            body = client.get("/v1/version").json()
        want = compiled.running_isa()
        assert body["kernels_isa"] == want and (want is None) == (body["kernels"] == "pure")
        if want is not None:
            assert f"ISA {want}" in body["kernels_detail"]
        if env == "baseline" and want is not None:
            assert want == BASELINE
