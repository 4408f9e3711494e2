"""From a plan to a motion: the recovery table a robot takes on board
(:mod:`.recovery_table`) and the numpy-only module that computes its recoveries (:mod:`.onboard`).
Nothing is imported here, so that :mod:`.onboard` loads with numpy alone."""
