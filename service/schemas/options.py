"""Request options mapped onto the solver's option types, the defaults written once (in the solver).

An option model (:class:`SolverOptions`) names its solver counterpart, ``solver_options``: an option
dataclass (:class:`~ftplan.solver.planning.PlanOptions`, :class:`~ftplan.solver.motion.simulate.SimOptions`)
or a solver function whose keyword parameters are its options (the failure-tolerant workspace, the
timing of a plan).  Its fields take their defaults from there (:func:`solver_default`), and
:meth:`SolverOptions.to_solver` / :meth:`SolverOptions.solver_kwargs` build the solver's options from
the fields themselves, not from a hand list: adding an option is one field here, with the solver's
name (or a ``renamed`` entry).  What does not map is declared: ``service_only`` (request fields the
solver does not take: answer format, nested requests), ``converted`` (request fields the operation
converts before the solver takes them, under the same or a ``renamed`` name) and ``excluded`` (solver
options the API does not offer: the solver's default holds, or the operation supplies them).
``tests/service/test_option_defaults.py`` checks every option model against its solver counterpart: equal
defaults, every solver option mapped or excluded.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import Any, ClassVar

from ftplan.service.schemas.common import RequestModel


def solver_defaults(target: Any) -> dict[str, Any]:
    """Name -> default of the options of ``target``: the fields of an option dataclass with a default, or the
    keyword parameters with a default of a solver function."""
    if dataclasses.is_dataclass(target):
        out: dict[str, Any] = {}
        for f in dataclasses.fields(target):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
        return out
    return {p.name: p.default for p in inspect.signature(target).parameters.values() if p.default is not inspect.Parameter.empty}


def solver_default(target: Any, name: str) -> Any:
    """The solver's default of option ``name`` of ``target`` (:func:`solver_defaults`); KeyError when it has none."""
    return solver_defaults(target)[name]


class SolverOptions(RequestModel):
    """A request's options that map onto the solver's ``solver_options`` (module docstring).  The class
    variables are not fields: the JSON schema is that of the fields alone."""

    #: the solver's option dataclass, or the solver function whose keyword parameters are the options
    solver_options: ClassVar[Any] = None
    #: request field -> the solver's name of it
    renamed: ClassVar[dict[str, str]] = {}
    #: request fields without a solver counterpart
    service_only: ClassVar[frozenset[str]] = frozenset()
    #: request fields the operation converts before the solver takes them (same or renamed name)
    converted: ClassVar[frozenset[str]] = frozenset()
    #: solver options not offered by the request (the solver's default holds, or the operation gives them)
    excluded: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def solver_names(cls) -> dict[str, str]:
        """Request field -> solver option, for every field passed as it is."""
        skip = cls.service_only | cls.converted
        return {k: cls.renamed.get(k, k) for k in cls.model_fields if k not in skip}

    def solver_kwargs(self, target: Callable[..., Any] | None = None) -> dict[str, Any]:
        """The fields as the solver's keyword options (``target``: only those this function takes, for an
        option model shared by two solver functions)."""
        kwargs = {solver: getattr(self, field) for field, solver in self.solver_names().items()}
        if target is not None:
            taken = inspect.signature(target).parameters
            kwargs = {k: v for k, v in kwargs.items() if k in taken}
        return kwargs

    def to_solver(self, **given: Any) -> Any:
        """An instance of the solver's option dataclass: the fields, then ``given`` (options the
        operation supplies or derives, which win)."""
        target: Any = type(self).solver_options
        if not (isinstance(target, type) and dataclasses.is_dataclass(target)):
            raise TypeError(f"{type(self).__name__} maps onto a solver function: use solver_kwargs()")
        return target(**{**self.solver_kwargs(), **given})
