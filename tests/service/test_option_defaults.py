"""The request option models against the solver's option types (service/schemas/options.py): every
default equal to the solver's, every solver option mapped or explicitly excluded, every request field
mapped or declared service-only, and the mapping carrying each value to the solver unchanged.

The solver's options are read here directly (``dataclasses.fields``, ``inspect.signature``), not through
the schemas' own helper."""

from __future__ import annotations

import dataclasses
import inspect

import pytest
from pydantic import BaseModel

from ftplan.service import schemas as S
from ftplan.service.operations import OPERATIONS
from ftplan.solver import control
from ftplan.solver.constraints import joint_constraints
from ftplan.solver.geometry.work_cells import generate_cell
from ftplan.solver.kinematics.measures import workspace_map
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.motion.simulate import SimOptions
from ftplan.solver.planning import PlanOptions
from ftplan.solver.planning.locations import rank_locations

OPTION_MODELS = [S.PlanOptionsModel, S.FTWorkspaceOptions, S.TimingOptions, S.SimulationTiming, S.SimulationOptions]


def _solver_options(target) -> dict[str, object]:
    """Name -> default of a dataclass's fields or a function's keyword parameters (those with a default)."""
    if dataclasses.is_dataclass(target):
        return {f.name: (f.default if f.default is not dataclasses.MISSING else f.default_factory())  # type: ignore[misc]
                for f in dataclasses.fields(target)
                if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING}
    return {p.name: p.default for p in inspect.signature(target).parameters.values() if p.default is not inspect.Parameter.empty}


def _models(root: type[BaseModel]) -> set[type[BaseModel]]:
    """``root`` and every model reachable through its fields."""
    seen: set[type[BaseModel]] = set()
    todo = [root]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        for f in m.model_fields.values():
            stack = [f.annotation]
            while stack:
                t = stack.pop()
                if isinstance(t, type) and issubclass(t, BaseModel):
                    todo.append(t)
                stack.extend(getattr(t, "__args__", ()) or ())
    return seen


def test_every_options_model_of_a_request_maps_onto_the_solver() -> None:
    """A model named ``*Options`` (or ``*Timing``) reachable from an operation's request is a
    SolverOptions: a new option model cannot skip the mapping."""
    reachable = set().union(*(_models(model) for model, _ in OPERATIONS.values()))
    named = {m for m in reachable if m.__name__.endswith(("Options", "OptionsModel", "Timing"))}
    assert named == set(OPTION_MODELS)
    assert all(issubclass(m, S.SolverOptions) for m in named)


@pytest.mark.parametrize("model", OPTION_MODELS, ids=lambda m: m.__name__)
def test_defaults_equal_the_solvers(model: type[S.SolverOptions]) -> None:
    solver = _solver_options(model.solver_options)
    for field, name in model.solver_names().items():
        assert name in solver, f"{model.__name__}.{field} -> {name}: not an option of {model.solver_options}"
        assert model.model_fields[field].get_default(call_default_factory=True) == solver[name], f"{model.__name__}.{field}"
    for field in model.converted:
        assert model.renamed.get(field, field) in solver, f"{model.__name__}.{field} is converted into no solver option"


@pytest.mark.parametrize("model", OPTION_MODELS, ids=lambda m: m.__name__)
def test_every_solver_option_is_mapped_or_excluded(model: type[S.SolverOptions]) -> None:
    solver = set(_solver_options(model.solver_options))
    mapped = set(model.solver_names().values()) | {model.renamed.get(f, f) for f in model.converted}
    assert not mapped & model.excluded, "an option both mapped and excluded"
    assert solver == mapped | model.excluded, f"unmapped: {sorted(solver - mapped - model.excluded)}; " \
                                              f"excluded but unknown: {sorted(model.excluded - solver)}"
    # and every request field is mapped, converted or declared service-only
    assert set(model.model_fields) == set(model.solver_names()) | model.converted | model.service_only
    assert not model.service_only & (set(model.solver_names()) | model.converted)


def test_plan_options_reach_the_planner_unchanged() -> None:
    """Values unlike every default (so a field dropped or crossed would show)."""
    given = {"step_deg": 3.5, "time_limit_s": 7.25, "include_surface": True, "max_pairs": 11, "method": "complete",
             "resolution_deg": 4.5, "reposition": True, "include_token": True}
    opts = S.PlanOptionsModel.model_validate(given).to_solver()
    assert isinstance(opts, PlanOptions)
    defaults = PlanOptions()
    for f in dataclasses.fields(PlanOptions):
        expected = given.get(f.name, getattr(defaults, f.name))
        assert getattr(opts, f.name) == expected, f.name
    assert S.PlanOptionsModel().to_solver() == PlanOptions()


def test_simulation_options_reach_the_simulator_with_the_operations_own() -> None:
    o = S.SimulationOptions.model_validate({"dt": 0.001, "record_dt": 0.02, "stop_time": 0.5, "settle_time": 1.0})
    got = o.to_solver(deadline=123.0)
    assert (got.dt, got.record_dt, got.stop_time, got.settle_time, got.deadline) == (0.001, 0.02, 0.5, 1.0, 123.0)
    assert (got.omega, got.zeta, got.max_steps) == (SimOptions().omega, SimOptions().zeta, SimOptions().max_steps)


def test_timing_and_workspace_options_become_the_solvers_keywords() -> None:
    t = S.TimingOptions.model_validate({"velocity_limits": [1.0, 2.0], "acceleration_limits": [3.0, 4.0], "samples_dt": 0.05})
    assert t.solver_kwargs() == {"velocity": [1.0, 2.0], "acceleration": [3.0, 4.0], "dt": 0.05}
    w = S.FTWorkspaceOptions(step_deg=3.0, time_limit_s=5.0, seeds=4)
    assert w.solver_kwargs() == {"step_deg": 3.0, "time_limit_s": 5.0, "seeds": 4}
    assert w.solver_kwargs(rank_locations) == {"step_deg": 3.0, "time_limit_s": 5.0}  # the ranking takes no seeds


#: request fields (not option models) whose defaults are the solver function's: (model, field, function, parameter)
REQUEST_DEFAULTS = [
    (S.SelfMotionRequest, "step_deg", self_motion, "step_deg"),
    (S.WorkspaceMapRequest, "step_deg", workspace_map, "step_deg"),
    (S.WorkspaceMapRequest, "refine_bounds", workspace_map, "refine"),
    (S.JointConstraintsRequest, "step_deg", joint_constraints, "step_deg"),
    (S.JointConstraintsRequest, "method", joint_constraints, "method"),
    (S.JointConstraintsRequest, "seeds", joint_constraints, "seeds"),
    (S.TaskLocationsRequest, "ik_samples", rank_locations, "ik_samples"),
    (S.TrajectoryRequest, "dt", control.trajectory, "dt"),
    (S.TrajectoryRequest, "max_joint_speed", control.trajectory, "max_joint_speed"),
    (S.CellRequest, "seed", generate_cell, "seed"),
    (S.CellRequest, "goals", generate_cell, "goals"),
]


@pytest.mark.parametrize(("model", "field", "function", "parameter"), REQUEST_DEFAULTS,
                         ids=[f"{m.__name__}.{f}" for m, f, _, _ in REQUEST_DEFAULTS])
def test_request_defaults_equal_the_solver_functions(model, field, function, parameter) -> None:
    assert model.model_fields[field].get_default() == inspect.signature(function).parameters[parameter].default
