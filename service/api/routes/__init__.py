"""One router per resource: health (no prefix), and robots, analysis, plans, trajectories under ``/v1``."""
