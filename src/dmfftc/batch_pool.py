"""Episodes of the fast engine on Python threads, one compiled call per episode, GIL released.

:func:`simulate_pooled` is what :func:`dmfftc.batch.simulate_many` runs: ``threads`` worker
threads take the episodes one at a time, in order; each prepares its episode in Python (motor
babbling, path sampling, the controller: :func:`dmfftc.engine.prepare`) and runs its control
loop in the engine's own kernel (:func:`dmfftc.engine_kernel._episode_kernel`, compiled with
``nogil``: it releases the GIL). So

* one episode's Python preparation runs while the other threads' compiled loops do;
* a thread that finishes a short episode takes the next one at once: an episode that loses
  its path (2–6× the loop time of a tracked one) delays no one;
* no second kernel is compiled for campaigns: the threads call the kernel
  :func:`~dmfftc.engine.simulate_fast` calls, on the same arguments. The kernel has no
  parallel loop, so numba's threading layer (``omp``, ``tbb`` or ``workqueue``) plays no part.

The results are therefore the same bits as :func:`~dmfftc.engine.simulate_fast`'s, whatever
the number of threads and the order in which they finish (``tests/test_batch.py``).
:func:`simulate_in_thread` is one episode of it, for callers with their own threads
(:mod:`dmfftc.campaign.threaded`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

from dmfftc.engine import prepare, unsupported_reason
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.warmup import compiling

__all__ = ["simulate_in_thread", "simulate_pooled", "warm"]


def warm(config: ScenarioConfig) -> float:
    """Compile (or load from numba's cache) the kernel for ``config``'s argument types.

    Returns:
        The time it took [s] (0 if ``config`` cannot run in the fast engine or fails to
        prepare: its episode reports that).
    """
    if unsupported_reason(config) is not None:
        return 0.0
    with compiling() as watch:
        try:
            episode = prepare(config)
        except Exception:  # reported by the episode itself
            return 0.0
        episode.load_kernel()
    return watch.seconds


def simulate_in_thread(config: ScenarioConfig) -> Result | Exception:
    """One episode in the calling thread (the GIL released in the compiled loop).

    Returns:
        The :class:`~dmfftc.result.Result` (``loop_seconds`` [s]: this episode's loop, as
        :func:`~dmfftc.engine.simulate_fast` reports it) or the exception ``simulate_fast``
        would raise (ConfigError, InfeasibleError, ValueError, ...).
    """
    try:
        episode = prepare(config)  # ConfigError if the engine does not support config
        start = time.perf_counter()
        episode.run()
        seconds = time.perf_counter() - start
    except Exception as exc:  # this episode's error, as simulate_fast raises it
        return exc
    return episode.result(seconds, 0.0)


def simulate_pooled(
    configs: Sequence[ScenarioConfig], threads: int, compile_seconds: float = 0.0
) -> list[Result | Exception]:
    """:func:`simulate_in_thread` of every scenario on ``threads`` threads, in order.

    Call :func:`warm` first; its time [s] is given to the first result as
    ``compile_seconds``.
    """
    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        out = list(pool.map(simulate_in_thread, configs))
    if out and isinstance(out[0], Result):
        out[0].compile_seconds = compile_seconds
    return out
