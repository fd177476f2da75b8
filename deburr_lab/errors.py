"""Exceptions shared by every stage. The command line turns these into one-line messages."""

__all__ = ["DeburrLabError", "DataError", "PlanError"]


class DeburrLabError(Exception):
    """Base class of every error deburr_lab raises on purpose (bad input, bad options)."""


class DataError(DeburrLabError, ValueError):
    """Input data that cannot be used: unreadable, malformed, empty, wrong units.

    Parameters
    ----------
    path : str or os.PathLike or None
        The file the problem is in (named in the message), or None for in-memory data.
    message : str
        What is wrong, in words a user can act on.
    """

    def __init__(self, path, message):
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


class PlanError(DataError):
    """A region plan that is malformed or inconsistent (overlaps, unknown model, ...)."""
