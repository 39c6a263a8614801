"""Risk rules as pure JAX functions over ``(candidates, time)`` arrays; each returns its values, not just a flag.

Shape symbols here: ``N`` candidates, ``F`` future steps, ``A`` agents, ``Nw`` collision windows, ``M`` segment
slots per bin, ``NB`` bins (the scene's own symbols, e.g. ``C`` crosswalks and ``W`` their vertices, keep
their meaning: see :mod:`drivemrp.sim.scene.model`).

Labels and their priority (highest first) are in :mod:`drivemrp.sim.rules.labels`.
"""
