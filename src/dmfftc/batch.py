"""Many fast-engine episodes in one compiled call: threads over episodes (numba ``prange``).

:func:`simulate_many` prepares each scenario in Python as :func:`~dmfftc.engine.simulate_fast`
does (motor babbling, path sampling, the controller), then runs the control loops of all of
them in one ``@njit(parallel=True)`` call whose ``prange`` spreads the episodes over numba's
threads. An episode that reaches a change of its locked joints pauses (the controller's rank
check runs in Python, as in :func:`~dmfftc.engine.simulate_fast`) and resumes in the next
parallel round with the others that paused. Each episode's arithmetic is that of
:func:`~dmfftc.engine.simulate_fast` (the same kernel, the same order of operations), so the
results are the same bit for bit whatever the number of threads.

This is the local executor of a campaign (:mod:`dmfftc.campaign.runner`); Dask stays the
executor for many machines.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numba
import numpy as np
from numba import njit, prange
from numba.typed import List

from dmfftc.engine import (
    _BAD_PROBLEM,
    _DONE,
    _KERNEL_MODULES,
    _episode_kernel,
    _prepare,
    _Prepared,
    _rank_check,
    refresh_kernel_cache,
    unsupported_reason,
)
from dmfftc.errors import ConfigError
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.solver.base import raise_for_problem_code
from dmfftc.warmup import compiling

__all__ = ["simulate_many"]


@njit(cache=True, parallel=True)
def _batch_kernel(jobs, k0, resume, code, k_out, problem):  # type: ignore[no-untyped-def]
    """``_episode_kernel`` of every job from its ``k0[i]``, the jobs spread over threads."""
    for i in prange(len(jobs)):
        c, k, pr = _episode_kernel(*jobs[np.int64(i)], k0[i], resume[i])
        code[i] = c
        k_out[i] = k
        problem[i] = pr


def _run_group(preps: list[_Prepared], errors: list[Exception | None], index: list[int]) -> None:
    """Run the episodes ``preps`` (same argument types) to the end, pausing for rank checks.

    An episode whose rank check or QP fails gets its exception in ``errors[index[i]]``.
    """
    jobs = List()
    for prep in preps:
        jobs.append(prep.args)
    count = len(preps)
    k0 = np.zeros(count, np.int64)
    resume = np.zeros(count, np.bool_)
    live = list(range(count))
    while live:
        if len(live) < count:  # the episodes that paused go on; the others are done
            jobs = List()
            for i in live:
                jobs.append(preps[i].args)
        sel = np.array(live)
        kk, rr = k0[sel].copy(), resume[sel].copy()
        cc, ko, pp = np.zeros_like(kk), np.zeros_like(kk), np.zeros_like(kk)
        _batch_kernel(jobs, kk, rr, cc, ko, pp)
        nxt = []
        for j, i in enumerate(live):
            if cc[j] == _DONE:
                continue
            try:
                if cc[j] == _BAD_PROBLEM:
                    raise_for_problem_code(int(pp[j]))
                _rank_check(preps[i], int(ko[j]))
            except Exception as exc:  # reported for this episode only, as simulate_fast raises
                errors[index[i]] = exc
                continue
            k0[i], resume[i] = ko[j], True
            nxt.append(i)
        live = nxt


def _noop(prep: _Prepared) -> None:
    """Call the parallel kernel on ``prep`` at its last step only (it records, changes nothing)."""
    jobs = List()
    jobs.append(prep.args)
    last = np.array([prep.config.steps], np.int64)
    scratch = np.zeros(1, np.int64)
    _batch_kernel(jobs, last, np.zeros(1, np.bool_), scratch, scratch.copy(), scratch.copy())


def simulate_many(
    configs: Sequence[ScenarioConfig], threads: int | None = None
) -> list[Result | Exception]:
    """Run every scenario with the fast engine, the episodes in parallel on numba's threads.

    Args:
        configs: Scenarios the fast engine supports (see
            :func:`~dmfftc.engine.unsupported_reason`).
        threads: Threads to use (default: numba's default, one per core); the results do not
            depend on it.

    Returns:
        For each scenario, in order, its :class:`~dmfftc.result.Result` (equal to
        :func:`~dmfftc.engine.simulate_fast`'s) or the exception ``simulate_fast`` would
        have raised (a ConfigError, InfeasibleError or ValueError). ``loop_seconds`` [s] is
        the episode's share of the parallel loop's wall time (the wall time times the
        threads, divided by the episodes); ``compile_seconds`` [s] is the compilation (or
        cache load) of the parallel kernel, in the first result only.
    """
    out: list[Result | Exception | None] = [None] * len(configs)
    errors: list[Exception | None] = [None] * len(configs)
    preps: list[_Prepared] = []
    index: list[int] = []
    for i, config in enumerate(configs):
        reason = unsupported_reason(config)
        try:
            if reason is not None:
                raise ConfigError(reason)
            preps.append(_prepare(config))
            index.append(i)
        except Exception as exc:  # this episode's error, as simulate_fast raises it
            errors[i] = exc
    groups: dict[str, list[int]] = {}
    for j, prep in enumerate(preps):  # one typed List per numba type of the arguments
        groups.setdefault(str(numba.typeof(prep.args)), []).append(j)
    previous = numba.get_num_threads()
    if threads is not None:
        most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        numba.set_num_threads(max(1, min(threads, most)))
    used = numba.get_num_threads()
    compile_s, loop_s = 0.0, 0.0
    try:
        for members in groups.values():
            group = [preps[j] for j in members]
            with compiling() as warm:  # compile or load the kernel outside the timed loop
                refresh_kernel_cache(
                    (("_batch_kernel", _batch_kernel),), (*_KERNEL_MODULES, "dmfftc.engine")
                )
                _noop(group[0])
            compile_s += warm.seconds
            start = time.perf_counter()
            _run_group(group, errors, [index[j] for j in members])
            loop_s += time.perf_counter() - start
    finally:
        numba.set_num_threads(previous)
    share = loop_s * used / max(len(preps), 1)
    for j, prep in enumerate(preps):
        i = index[j]
        if errors[i] is None:
            out[i] = prep.result(share, compile_s if j == 0 else 0.0)
    for i, err in enumerate(errors):
        if err is not None:
            out[i] = err
    return [r for r in out if r is not None]
