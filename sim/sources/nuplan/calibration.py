"""nuPlan's pickled calibration columns, read safely, and the rigid transforms built from them.

``camera.translation / rotation / intrinsic / distortion`` are Python pickles of
the devkit's list subclasses (``nuplan.database.common.data_types``) and numpy
objects. They are read with an unpickler that admits only those classes (the
devkit's are mapped to plain ``list``) and refuses everything else before
anything runs: a data file must never execute code.
"""

from __future__ import annotations

import io
import pickle

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.frames import quaternion_to_matrix

_DEVKIT_LISTS = {("nuplan.database.common.data_types", name) for name in ("Translation", "Rotation", "CameraIntrinsic")}
_NUMPY_ALLOWED = {("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "_reconstruct"),
                  ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
                  ("numpy._core.multiarray", "scalar")}
_BUILTINS_ALLOWED = {("builtins", "list"), ("builtins", "tuple"), ("builtins", "float"), ("builtins", "int"),
                     ("copyreg", "_reconstructor"), ("builtins", "object")}


class CalibrationPickleError(DriveMRPError):
    """A calibration blob that is not what nuPlan writes (or tries to load another class)."""


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) in _DEVKIT_LISTS:
            return list
        if (module, name) in _NUMPY_ALLOWED:
            # numpy.core is numpy 1's spelling of numpy._core: both resolve to the same constructors.
            return getattr(np._core.multiarray, name) if "multiarray" in module else getattr(np, name)
        if (module, name) in _BUILTINS_ALLOWED:
            return getattr(__import__(module, fromlist=[name]), name)
        raise CalibrationPickleError(f"refused class {module}.{name} (only numpy arrays and the devkit's lists "
                                     f"are allowed)")


def load_calibration_blob(blob: bytes, where: str) -> np.ndarray:
    """The numbers of one pickled calibration column as a float64 array; ``where`` names table.column."""
    if blob is None:
        raise DriveMRPError(f"{where}: NULL calibration")
    try:
        value = _RestrictedUnpickler(io.BytesIO(bytes(blob))).load()
    except CalibrationPickleError as exc:
        raise CalibrationPickleError(f"{where}: {exc}") from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError) as exc:
        raise DriveMRPError(f"{where}: unreadable calibration pickle ({type(exc).__name__}: {exc})") from None
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DriveMRPError(f"{where}: calibration is not numeric ({type(value).__name__})") from None


def sensor_to_ego(translation: np.ndarray, rotation_wxyz: np.ndarray) -> np.ndarray:
    """The devkit's ``trans_matrix`` (4, 4): sensor frame -> ego frame."""
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_to_matrix(rotation_wxyz)
    matrix[:3, 3] = translation
    return matrix
