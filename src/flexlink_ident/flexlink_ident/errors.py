"""Exceptions of :mod:`flexlink_ident` (one module, built-in bases)."""

from __future__ import annotations

__all__ = ["DataError", "FitError", "IdentError"]


class IdentError(ValueError):
    """Base of every identification error; the message names the bad input."""


class DataError(IdentError):
    """A record cannot be used: missing column or topic, NaN, time not increasing, too short."""


class FitError(IdentError):
    """A fit cannot be set up or run: unknown parameter name, bad band, nothing free."""
