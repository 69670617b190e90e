"""Exceptions of :mod:`flexlink_record` (rosbags style: one module, built-in bases)."""

from __future__ import annotations

__all__ = [
    "BagError",
    "BagExistsError",
    "BagReadError",
    "BagWriteError",
    "ReportError",
]


class BagError(ValueError):
    """Base of every error about a bag: bad path, bad content, bad argument."""


class BagExistsError(BagError, FileExistsError):
    """The target bag already exists: the writer never overwrites."""


class BagWriteError(BagError, OSError):
    """A bag cannot be written: unwritable directory, disk full, writer already closed."""


class BagReadError(BagError, OSError):
    """A bag cannot be read: missing, not MCAP, truncated (use ``flexlink bag recover``)."""


class ReportError(BagError):
    """A bag does not hold what a report needs (topics, setpoint, link length)."""
