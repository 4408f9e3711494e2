"""The wheel's tag: ``py3-none-any`` without prebuilt kernels; with the kernels that ``ftplan kernels
--out solver/native/prebuilt`` put there (``make wheel``), tagged for the build machine's platform
(``py3-none-linux_x86_64`` on x86-64 Linux), because those shared objects run only there.  Everything
else about the package is in ``pyproject.toml``."""

from pathlib import Path

from setuptools import Distribution, setup

try:  # setuptools >= 70.1 carries bdist_wheel; before that, the wheel package does
    from setuptools.command.bdist_wheel import bdist_wheel
except ImportError:  # pragma: no cover
    from wheel.bdist_wheel import bdist_wheel

PREBUILT = Path(__file__).resolve().parent / "solver" / "native" / "prebuilt"


class PrebuiltDistribution(Distribution):
    """Binary (installed to platlib, wheel not pure) when prebuilt shared objects are shipped."""

    def has_ext_modules(self) -> bool:
        return any(PREBUILT.glob("*.so"))


class platform_wheel(bdist_wheel):
    """The platform's tag for a binary wheel, with any Python 3 and no ABI: the shared objects are
    loaded by ctypes, not imported, so they do not depend on the interpreter."""

    def get_tag(self) -> tuple[str, str, str]:
        python, abi, plat = super().get_tag()
        return ("py3", "none", plat) if not self.root_is_pure else (python, abi, plat)


setup(distclass=PrebuiltDistribution, cmdclass={"bdist_wheel": platform_wheel})
