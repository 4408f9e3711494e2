"""Units and limits shared by the solver, defined once.

Angles are radians in every interface; degrees appear only in step sizes named ``*_deg`` and in
reported lengths ``length_deg``.  Lengths are in the robot's own length unit.
"""

from __future__ import annotations

import math

#: one degree [rad]
DEG = math.pi / 180.0
#: a full turn [rad]
TWO_PI = 2.0 * math.pi
#: default joint-space step of the self-motion tracer [deg]
DEFAULT_STEP_DEG = 2.0
#: most joints a robot may have
MAX_JOINTS = 12
#: largest link length / offset / tool coordinate accepted (keeps every computation far from overflow)
MAX_LENGTH = 1e6
#: largest ratio of the longest to the shortest non-zero length of one robot.  Every tolerance of
#: the solver is relative to the reach (e.g. the task tolerance ``1e-9 * reach``), so a link much
#: shorter than ``1e-4 * reach`` is below the resolution at which pre-images are told apart.
MAX_LENGTH_RATIO = 1e4
#: largest |alpha|, |offset| of a DH link and norm of a target rotation vector [rad]
MAX_ANGLE = 100.0
#: names of the preset robots (:func:`ftplan.solver.robots.preset`)
PRESET_NAMES = ("planar3", "planar3-100", "puma560", "panda", "panda-dh", "xarm7")
