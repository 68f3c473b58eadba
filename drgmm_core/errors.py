"""Errors with one clear line of text: the CLI prints :func:`error_line` of one and exits non-zero."""


class DrgmmError(Exception):
    """Base class of every error drgmm raises on purpose."""


class DrgmmInputError(DrgmmError, ValueError):
    """Bad input data or argument (wrong shape, NaN, out-of-range setting)."""


class ModelFormatError(DrgmmError, ValueError):
    """A model or data file that cannot be read: truncated, corrupt, wrong kind or newer version."""


def error_line(exc: BaseException) -> str:
    """One line of text for ``exc``, for a log line, a status or a command's error.

    Parameters
    ----------
    exc : BaseException
        Any exception.

    Returns
    -------
    str
        The first line of its message; prefixed with its type (``RuntimeError: rcl failed``) when it is not one of
        ours nor an OS error, whose messages say what went wrong on their own; the type alone for an empty message.
    """
    text = str(exc).strip().splitlines()
    if not text:
        return type(exc).__name__
    if isinstance(exc, (DrgmmError, OSError)):
        return text[0]
    return f"{type(exc).__name__}: {text[0]}"
