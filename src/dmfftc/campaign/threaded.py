"""The threaded local executor of a campaign: one process, the episodes on ``n`` threads.

Each thread takes the next episode, builds its configuration and prepares it in Python, runs
its compiled loop with the GIL released (:func:`dmfftc.batch_pool.simulate_in_thread`) and
builds its row; so one episode's Python part runs while the other threads' loops do, and a
thread done with a short episode takes the next at once (a parallel call over a batch of
episodes waits for its slowest one: an episode that loses its path costs 2–6× a tracked one).
The rows are those of the other executors (:func:`dmfftc.campaign.runner.run_episode` from
the same results).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from dmfftc.campaign.spec import Episode, SweepSpec
from dmfftc.errors import DmfftcError
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["threaded_rows"]


def threaded_rows(
    chunks: list[list[Episode]], spec: SweepSpec, threads: int
) -> Iterator[list[dict[str, Any]]]:
    """The rows of each of ``chunks``, in order, the episodes run on ``threads`` threads."""
    from dmfftc.batch_pool import warm

    base = spec.base_config()
    if chunks and chunks[0]:  # compiles or loads the kernel before the threads start
        with contextlib.suppress(DmfftcError):  # that episode's row reports it
            warm(chunks[0][0].config(base, spec))
    yield from _pooled_rows(chunks, spec, base, threads)


def _thread_row(ep: Episode, spec: SweepSpec, base: ScenarioConfig) -> dict[str, Any]:
    """The row of ``ep``, its loop run in this thread (:mod:`dmfftc.batch_pool`)."""
    from dmfftc.batch_pool import simulate_in_thread
    from dmfftc.campaign.runner import run_episode
    from dmfftc.engine import supports

    try:
        cfg: ScenarioConfig | None = ep.config(base, spec)
    except DmfftcError:
        cfg = None  # run_episode reports it
    # an episode the compiled loop does not cover runs alone through run() (readable)
    outcome = simulate_in_thread(cfg) if cfg is not None and supports(cfg) else None
    return run_episode(ep, spec, base, outcome)


def _pooled_rows(
    chunks: list[list[Episode]], spec: SweepSpec, base: ScenarioConfig, threads: int
) -> Iterator[list[dict[str, Any]]]:
    """The rows of each chunk, in order, its episodes taken one at a time by ``threads`` threads.

    Two chunks are queued at a time, so that a thread that is done takes an episode of the
    next chunk while the others finish this one; an interruption waits only for the episodes
    running (the queued ones are cancelled).
    """
    pool = ThreadPoolExecutor(max_workers=max(1, threads))
    try:
        queued = [[pool.submit(_thread_row, ep, spec, base) for ep in c] for c in chunks[:2]]
        for i in range(len(chunks)):
            rows = [f.result() for f in queued[i]]
            queued[i] = []
            if i + 2 < len(chunks):
                queued.append([pool.submit(_thread_row, ep, spec, base) for ep in chunks[i + 2]])
            yield rows
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
