"""Exceptions of dmfftc: one root, :class:`DmfftcError`, and a few families.

Every message says what was wrong and how to fix it, in one line, so that the
command-line tool can print it as is (exit code 2, no traceback).
"""

from __future__ import annotations


class DmfftcError(Exception):
    """Root of every error raised on purpose by dmfftc."""


class ConfigError(DmfftcError, ValueError):
    """A configuration value is invalid: the message names the field and what is allowed."""


class UnknownNameError(ConfigError, KeyError):
    """A name (scenario, solver, estimator, robot preset, ...) is not in its registry."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0]) if self.args else ""


class BackendNotInstalledError(DmfftcError, ImportError):
    """A registered backend needs an optional dependency that is not installed."""


class InfeasibleError(DmfftcError):
    """The constraints cannot be met (for example too many locked joints for the task)."""


class MeasurementError(DmfftcError):
    """A measurement handed to the controller is not finite or has the wrong shape."""


class EstimatorDivergedError(DmfftcError):
    """The Jacobian estimate blew up (non-finite or implausibly large): not a fault-set problem."""
