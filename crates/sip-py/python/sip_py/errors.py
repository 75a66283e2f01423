"""The exception tree of sip_py. Every error the package raises on purpose is a `SipError`,
except wrong shapes, dtypes and non-finite numbers, which raise the built-in `ValueError` /
`TypeError` that numpy and Gymnasium users expect."""

from __future__ import annotations

__all__ = ["SipError", "ConfigError", "WeightFileError", "TrainingError", "EpisodeOverError"]


class SipError(Exception):
    """Base class of sip_py's own errors."""


class ConfigError(SipError, ValueError):
    """An environment or training setting is invalid; the message names it."""


class WeightFileError(SipError, OSError):
    """A weight file could not be read, parsed or written; the message names the problem."""


class TrainingError(SipError, RuntimeError):
    """Training failed (e.g. diverged to a non-finite action or gradient)."""


class EpisodeOverError(SipError, RuntimeError):
    """`step()` was called after the episode terminated or was truncated; call `reset()`."""
