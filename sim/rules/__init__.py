"""Risk rules as pure JAX functions over ``(candidates, time)`` arrays; each returns its values, not just a flag.

Labels and their priority (highest first) are in :mod:`drivemrp.sim.rules.labels`.
"""
