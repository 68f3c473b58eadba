"""Errors with one clear line of text: the CLI prints ``str(err)`` and exits non-zero."""


class DrgmmError(Exception):
    """Base class of every error drgmm raises on purpose."""


class DrgmmInputError(DrgmmError, ValueError):
    """Bad input data or argument (wrong shape, NaN, out-of-range setting)."""


class ModelFormatError(DrgmmError, ValueError):
    """A model or data file that cannot be read: truncated, corrupt, wrong kind or newer version."""
