"""From plan to motion: timed trajectories along proven paths, and the recovery a robot computes on board.

- :mod:`ftplan.solver.motion.limits`    joint velocity and acceleration limits and their sources (URDF, request, default)
- :mod:`ftplan.solver.motion.polyline`  the proven polyline, collinear pieces merged, parametrised by arc length
- :mod:`ftplan.solver.motion.topp`      the TOPP-RA call (``toppra``, imported only when a path is timed)
- :mod:`ftplan.solver.motion.timing`    the time law and its samples (t, q, qd, qdd), JointTrajectory-shaped output
- :mod:`ftplan.solver.motion.plans`     a guaranteed plan's nominal path and recoveries, timed
- :mod:`ftplan.solver.motion.recovery_table`  a guaranteed plan's recovery table (JSON, .npz)
- :mod:`ftplan.solver.motion.onboard`   numpy only: any recovery from a recovery table, on the robot
- :mod:`ftplan.solver.motion.mjcf`      a MuJoCo model (MJCF text) of the robot's chain, collision model and obstacles
- :mod:`ftplan.solver.motion.simulate`  a plan and a failure executed in MuJoCo (``mujoco`` imported only when one runs)

The names below are loaded on first use (PEP 562), so that importing :mod:`.onboard` needs numpy
alone and the planner, which uses :mod:`.onboard`, does not import itself through this package.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DEFAULT_ACCELERATION": "limits", "DEFAULT_VELOCITY": "limits", "Limits": "limits", "motion_limits": "limits",
    "MAX_SAMPLES": "plans", "PlanTiming": "plans", "TimedRecovery": "plans", "time_plan": "plans",
    "merge_collinear": "polyline",
    "DEFAULT_DT": "timing", "TimedPath": "timing", "TimeLaw": "timing", "joint_trajectory": "timing", "parametrize": "timing",
    "evaluate": "timing", "sample": "timing", "time_at": "timing", "time_path": "timing",
    "SimOptions": "simulate", "Simulation": "simulate", "simulate": "simulate", "simulate_motion": "simulate",
    "read_table": "recovery_table", "recovery_table": "recovery_table", "table_bytes": "recovery_table",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
