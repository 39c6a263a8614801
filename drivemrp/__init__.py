"""DriveMRP: synthesize, render, train on and evaluate motion-risk samples.

Stages live in their own subpackages and are imported on demand:
``drivemrp.sim`` (JAX, never torch), ``drivemrp.render`` (OpenCV),
``drivemrp.vlm`` (torch, never JAX) and ``drivemrp.eval``.
"""

__version__ = "0.1.0"
