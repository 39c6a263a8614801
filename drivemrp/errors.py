"""User-facing errors: each names the file, the field and what was expected.

The CLI prints these as one line (no traceback unless ``--debug``); anything
else that escapes is a bug and keeps its traceback.
"""


class DriveMRPError(Exception):
    """Base class for errors caused by the user's input, not by our code."""


class ConfigError(DriveMRPError):
    """A config file or ``--set`` override is invalid."""


class SceneFileError(DriveMRPError):
    """A scene file cannot be read: missing, truncated, corrupt or of another schema."""


class SceneValidationError(DriveMRPError):
    """A scene's arrays break the scene contract (shape, dtype, finiteness, frame)."""

    def __init__(self, field: str, problem: str, source: str | None = None):
        self.field = field
        self.problem = problem
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}scene field '{field}': {problem}")
