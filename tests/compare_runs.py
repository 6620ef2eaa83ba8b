"""The check that two runs of one scenario agree: the fast engine against the readable loop."""

from __future__ import annotations

import numpy as np

from dmfftc.result import Result

#: Largest difference allowed between the two loops' arrays [their units].
TOL = 1e-9
ARRAYS = ("theta", "command", "r_e", "J_est", "residual", "theta_measured", "r_measured")


def assert_same_runs(fast: Result, readable: Result, runtime: bool = False) -> None:
    """The arrays agree to :data:`TOL`, the gate's counts and ``Result.health`` exactly;
    with ``runtime`` the runtime's own verdict (status, first loss, reason) too."""
    for name in ARRAYS:
        a, b = getattr(fast, name), getattr(readable, name)
        assert a.shape == b.shape, name
        diff = float(np.max(np.abs(a - b)))
        assert diff <= TOL, f"{name}: max |fast - readable| = {diff:.3g}"
    assert fast.rejected_measurements == readable.rejected_measurements
    assert fast.outlier_measurements == readable.outlier_measurements
    assert fast.stale_measurements == readable.stale_measurements
    assert fast.status == readable.status
    assert fast.health == readable.health  # the runtime's warnings too (late samples, ...)
    if runtime:
        ours, theirs = fast.runtime_health, readable.runtime_health
        assert ours is not None and theirs is not None
        assert (ours.status, ours.first_loss_s, ours.reason) == (
            theirs.status,
            theirs.first_loss_s,
            theirs.reason,
        )
