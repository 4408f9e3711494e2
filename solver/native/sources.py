"""The C sources of the native code: the robot-independent loops (``*.c``), their headers (``*.h``)
and the templates appended to the CasADi-generated kernels (``*.c.in``), shipped as package data
beside this module and read by :func:`native_source` (no C lives in a Python string:
docs/native-code.md)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["NATIVE_DIR", "native_source"]

#: the C sources of the native code (robot-independent loops, and the templates appended to the
#: CasADi-generated kernels), shipped as package data beside this module
NATIVE_DIR = Path(__file__).resolve().parent


def native_source(name: str) -> str:
    """The text of the C source ``name`` in :data:`NATIVE_DIR` (``*.c``, ``*.h``, and ``*.c.in``
    templates whose ``%(name)s`` is a generated function's C name)."""
    return (NATIVE_DIR / name).read_text()
