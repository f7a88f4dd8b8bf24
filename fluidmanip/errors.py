"""User-facing errors.

Anything raised as a :class:`FluidmanipError` is reported by the command line as one line
("error: ...") without a traceback, so its message must say what is wrong and how to fix it.
"""


class FluidmanipError(Exception):
    """Base class for errors caused by user input (files, configs, arguments)."""


class ConfigError(FluidmanipError):
    """A config file or value is invalid."""


class MeshError(FluidmanipError):
    """A mesh is unusable (not watertight, degenerate, unreadable)."""


class DataError(FluidmanipError):
    """A data file is missing, corrupt or not a fluidmanip file."""


class NonFiniteError(FluidmanipError):
    """A computation (a rollout, a training step, the ground truth) produced NaN or infinite values."""


class NoSpaceError(FluidmanipError):
    """The disk (or a quota, or the file-size limit) is full; nothing half-written was left behind."""


class ResourceError(FluidmanipError):
    """A request would need more memory (or particles) than this machine or the set limit allows."""
