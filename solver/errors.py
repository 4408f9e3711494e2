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


class InvalidRobotError(InvalidInputError):
    """The robot description is inconsistent (unknown preset, bad DH table, bad limits)."""

    code = "invalid-robot"


class UnreachableTargetError(FtplanError):
    """A task target has no inverse-kinematics solution within the joint limits.

    ``data`` holds ``target`` (the task vector) and, where known, ``index`` (which point of a
    list) and ``role`` ("start", "goal", "task point").
    """

    code = "unreachable-target"


class NotGuaranteedError(FtplanError):
    """A recovery was asked for a plan that is not guaranteed (``data['status']`` says why)."""

    code = "not-guaranteed"


class SolverFailedError(FtplanError):
    """A numerical solver (IPOPT, OSQP, Newton) did not converge; ``data['status']`` says how."""

    code = "solver-failed"


class TimeBudgetExceededError(FtplanError):
    """The computation ran past its time budget (``data['time_limit_s']``)."""

    code = "time-budget-exceeded"
