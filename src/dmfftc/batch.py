"""Many fast-engine episodes at once, on Python threads with the GIL released.

:func:`simulate_many` runs every scenario as :func:`~dmfftc.engine.simulate_fast` does:
``threads`` Python threads take the episodes one at a time, each preparing its episode in
Python and running its loop in the engine's kernel, which releases the GIL
(:mod:`dmfftc.batch_pool`). One episode's preparation overlaps the others' loops, and no
thread waits for a slow episode. An episode that reaches a change of its locked joints pauses
(the controller's rank check runs in Python, as in :func:`~dmfftc.engine.simulate_fast`) and
goes on in the same thread. Each episode runs the kernel of
:func:`~dmfftc.engine.simulate_fast` on the same arguments, so the results are the same bit
for bit whatever the number of threads.

This is the local executor of a campaign (:mod:`dmfftc.campaign.threaded`); Dask stays the
executor for many machines.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba

from dmfftc.batch_pool import simulate_pooled, warm
from dmfftc.engine import unsupported_reason
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["simulate_many"]


def simulate_many(
    configs: Sequence[ScenarioConfig], threads: int | None = None
) -> list[Result | Exception]:
    """Run every scenario with the fast engine, the episodes in parallel on threads.

    Args:
        configs: Scenarios the fast engine supports (see
            :func:`~dmfftc.engine.unsupported_reason`).
        threads: Threads to use (default: numba's, one per core or ``NUMBA_NUM_THREADS``); the
            results do not depend on it.

    Returns:
        For each scenario, in order, its :class:`~dmfftc.result.Result` (equal to
        :func:`~dmfftc.engine.simulate_fast`'s) or the exception ``simulate_fast`` would
        have raised (a ConfigError, InfeasibleError or ValueError). ``loop_seconds`` [s] is
        the wall time of the episode's own loop on its thread. ``compile_seconds`` [s] is the
        compilation (or cache load) of the kernel, in the first result only.
    """
    default = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    count = default if threads is None else max(1, int(threads))
    first = next((c for c in configs if unsupported_reason(c) is None), None)
    warm_s = warm(first) if first is not None else 0.0
    return simulate_pooled(configs, count, warm_s)
