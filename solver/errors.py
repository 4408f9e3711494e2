"""The exception tree of the solver.

Every error the solver raises on purpose derives from :class:`FtplanError` and carries the
data of the failure (target, joint, solver status).  ``service/`` maps this tree to HTTP
problem+json responses in one place; nothing else in the solver should raise bare
``ValueError``/``RuntimeError`` for a condition a user can cause.
"""

from __future__ import annotations

from typing import Any


class FtplanError(Exception):
    """Base of every deliberate solver error."""

    #: short machine-readable code, used as the problem ``type`` suffix by the service
    code = "ftplan-error"

    def __init__(self, message: str, **data: Any) -> None:
        super().__init__(message)
        self.message = message
        self.data = data

    def __str__(self) -> str:  # pragma: no cover - trivial
        return self.message


class InvalidInputError(FtplanError):
    """The request is well-formed but its values make no sense (NaN, wrong lengths, ...)."""

    code = "invalid-input"


class InvalidShapeError(InvalidInputError):
    """An array argument has the wrong shape or length.

    Attributes (also in ``data``): ``argument`` (its name), ``expected`` (a description of the
    expected shape, e.g. ``"(P, d)"`` or ``3``) and ``got`` (the shape or length received).
    """

    def __init__(self, message: str, argument: str, expected: Any, got: Any, **data: Any) -> None:
        super().__init__(message, argument=argument, expected=expected, got=got, **data)
        self.argument = argument
        self.expected = expected
        self.got = got


class InvalidRobotError(InvalidInputError):
    """The robot description is inconsistent (unknown preset, bad DH table, bad limits)."""

    code = "invalid-robot"


class UnreachableTargetError(FtplanError):
    """A task target has no inverse-kinematics solution within the joint limits.

    Attributes (also in ``data``): ``target`` (the task vector, or None), ``index`` (which point of a
    list, or None) and ``role`` ("start", "goal", "task point", or None).
    """

    code = "unreachable-target"

    def __init__(
        self, message: str, target: Any = None, index: int | None = None, role: str | None = None, **data: Any
    ) -> None:
        if target is not None:
            data["target"] = target
        if index is not None:
            data["index"] = index
        if role is not None:
            data["role"] = role
        super().__init__(message, **data)
        self.target = target
        self.index = index
        self.role = role


class _StatusError(FtplanError):
    """An error with a ``status`` attribute (also ``data['status']``)."""

    def __init__(self, message: str, status: Any = None, **data: Any) -> None:
        if status is not None:
            data["status"] = status
        super().__init__(message, **data)
        self.status = status


class NotGuaranteedError(_StatusError):
    """A recovery was asked for a plan that is not guaranteed (``status`` says why)."""

    code = "not-guaranteed"


class SolverFailedError(_StatusError):
    """A numerical solver (IPOPT, OSQP, Newton) did not converge; ``status`` says how."""

    code = "solver-failed"


class TimeBudgetExceededError(FtplanError):
    """The computation ran past its time budget (attribute and ``data['time_limit_s']`` [s])."""

    code = "time-budget-exceeded"

    def __init__(self, message: str, time_limit_s: float | None = None, **data: Any) -> None:
        if time_limit_s is not None:
            data["time_limit_s"] = time_limit_s
        super().__init__(message, **data)
        self.time_limit_s = time_limit_s


class MissingDependencyError(FtplanError):
    """An optional package the computation needs is not installed (``package`` names it)."""

    code = "missing-dependency"

    def __init__(self, message: str, package: str | None = None, **data: Any) -> None:
        if package is not None:
            data["package"] = package
        super().__init__(message, **data)
        self.package = package
