"""Scoring trajectories as given: a planner's candidates or a logged drive, every rule, no refit.

:func:`drivemrp.sim.scoring.api.score_trajectories` takes ``(scenes, candidates, time)`` ego poses on any
time grid, resamples them onto the rules' grid, derives the kinematics (:mod:`.kinematics`) and runs every
risk rule in one jitted batch (:mod:`.kernel`): the same rule functions the synthesis kernel uses.
"""
