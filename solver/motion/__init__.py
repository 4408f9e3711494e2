"""From plan to motion: timed trajectories along proven paths.

- :mod:`ftplan.solver.motion.limits`    joint velocity and acceleration limits and their sources (URDF, request, default)
- :mod:`ftplan.solver.motion.polyline`  the proven polyline, collinear pieces merged, parametrised by arc length
- :mod:`ftplan.solver.motion.topp`      the TOPP-RA call (``toppra``, imported only when a path is timed)
- :mod:`ftplan.solver.motion.timing`    the time law and its samples (t, q, qd, qdd), JointTrajectory-shaped output
- :mod:`ftplan.solver.motion.plans`     a guaranteed plan's nominal path and recoveries, timed
"""

from .limits import DEFAULT_ACCELERATION, DEFAULT_VELOCITY, Limits, motion_limits
from .plans import MAX_SAMPLES, PlanTiming, TimedRecovery, time_plan
from .polyline import merge_collinear
from .timing import DEFAULT_DT, TimedPath, TimeLaw, joint_trajectory, parametrize, sample, time_path

__all__ = [
    "DEFAULT_ACCELERATION",
    "DEFAULT_DT",
    "DEFAULT_VELOCITY",
    "MAX_SAMPLES",
    "Limits",
    "PlanTiming",
    "TimeLaw",
    "TimedPath",
    "TimedRecovery",
    "joint_trajectory",
    "merge_collinear",
    "motion_limits",
    "parametrize",
    "sample",
    "time_path",
    "time_plan",
]
