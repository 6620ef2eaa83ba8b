"""Many fast-engine episodes at once: on Python threads (GIL released), or in one prange call.

:func:`simulate_many` runs every scenario as :func:`~dmfftc.engine.simulate_fast` does. Where
numba's threading layer may be entered from several threads at once (``omp``, ``tbb``), the
episodes are taken one at a time by ``threads`` Python threads, each preparing its episode in
Python and running its loop in the parallel kernel below on a stack of that one episode
(:mod:`dmfftc.batch_pool`): one episode's preparation overlaps the others' loops, and no
thread waits for a slow episode of a batch. Under numba's ``workqueue`` layer the scenarios
are prepared first and their control loops run in one ``@njit(parallel=True)`` call whose
``prange`` spreads the episodes over numba's threads. An episode that reaches a change of
its locked joints pauses (the controller's rank check runs in Python, as in
:func:`~dmfftc.engine.simulate_fast`) and resumes (in the next parallel round with the
others that paused). Each episode's arithmetic is that of
:func:`~dmfftc.engine.simulate_fast` (the same kernel, the same order of operations), so the
results are the same bit for bit whatever the number of threads.

This is the local executor of a campaign (:mod:`dmfftc.campaign.threaded`); Dask stays the
executor for many machines.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from dmfftc.engine import (
    _prepare,
    _Prepared,
    pause,
    unsupported_reason,
)
from dmfftc.engine_kernel import _DONE, _KERNEL_MODULES, _episode_kernel
from dmfftc.errors import ConfigError
from dmfftc.kernel_cache import refresh_kernel_cache
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.warmup import compiling

__all__ = ["simulate_many"]


@njit(cache=True, parallel=True, nogil=True)
def _batch_kernel(b, live, k0, resume, code, k_out, problem):  # type: ignore[no-untyped-def]
    """``_episode_kernel`` of the episodes ``live`` of ``b`` from ``k0``, over the threads.

    ``b`` is the stacked argument tree of :func:`_stack`; it is unpacked into its arrays
    first (numba's parallel loops take arrays, not tuples of arrays).
    """
    dh0, dh1, dh2, dh3, dh4 = b[0]
    path0, path1, path2, path3, path4, path5 = b[1]
    lim0, lim1, lim2 = b[2]
    fpar = b[3]
    ipar = b[4]
    plant0, plant1, plant2, plant3, plant4, plant5 = b[5]
    est0, est1, est2, est3, est4 = b[6]
    ctrl0, ctrl1, ctrl2, ctrl3, ctrl4 = b[7]
    out0, out1, out2, out3, out4 = b[8]
    s0, s1, s2, s3, s4, s5, s6, s7, s8, s9 = b[9][:10]
    s10, s11, s12, s13, s14, s15, s16, s17, s18, s19 = b[9][10:]
    f0, f1, f2, f3, f4, f5, f6, f7, f8, f9 = b[10][:10]
    f10, f11, f12, f13, f14, f15, f16, f17, f18 = b[10][10:]
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9 = b[11][0:10]
    d10, d11, d12, d13, d14, d15, d16, d17, d18, d19 = b[11][10:20]
    d20, d21, d22, d23, d24, d25, d26, d27, d28, d29 = b[11][20:30]
    d30, d31, d32, d33, d34, d35, d36, d37, d38, d39 = b[11][30:40]
    d40, d41 = b[11][40:42]  # the pruned displacement scan's state (engine_detect.T_ORDER ...)
    for t in prange(live.shape[0]):
        i = live[t]
        c, k, pr = _episode_kernel(
            (dh0[i], dh1[i], dh2[i], dh3[i], dh4[i]),
            (path0[i], path1[i], path2[i], path3[i], path4[i], path5[i]),
            (lim0[i], lim1[i], lim2[i]),
            fpar[i],
            ipar[i],
            (plant0[i], plant1[i], plant2[i], plant3[i], plant4[i], plant5[i]),
            (est0[i], est1[i], est2[i], est3[i], est4[i]),
            (ctrl0[i], ctrl1[i], ctrl2[i], ctrl3[i], ctrl4[i]),
            (out0[i], out1[i], out2[i], out3[i], out4[i]),
            (s0[i], s1[i], s2[i], s3[i], s4[i], s5[i], s6[i], s7[i], s8[i], s9[i], s10[i], s11[i],
             s12[i], s13[i], s14[i], s15[i], s16[i], s17[i], s18[i], s19[i]),
            (f0[i], f1[i], f2[i], f3[i], f4[i], f5[i], f6[i], f7[i], f8[i], f9[i], f10[i], f11[i],
             f12[i], f13[i], f14[i], f15[i], f16[i], f17[i], f18[i]),
            (d0[i], d1[i], d2[i], d3[i], d4[i], d5[i], d6[i], d7[i], d8[i], d9[i], d10[i],
             d11[i], d12[i], d13[i], d14[i], d15[i], d16[i], d17[i], d18[i], d19[i], d20[i],
             d21[i], d22[i], d23[i], d24[i], d25[i], d26[i], d27[i], d28[i], d29[i], d30[i],
             d31[i], d32[i], d33[i], d34[i], d35[i], d36[i], d37[i], d38[i], d39[i], d40[i],
             d41[i]),
            k0[i],
            resume[i],
        )  # fmt: skip
        code[i] = c
        k_out[i] = k
        problem[i] = pr


def _stack(preps: list[_Prepared]) -> tuple[Any, ...]:
    """The arguments of ``preps`` stacked along a first axis; each ``prep.args`` then views them.

    Args:
        preps: Episodes whose argument arrays have the same shapes and dtypes.

    Returns:
        The stacked tuple tree (the structure of one ``args``, each array with a leading axis).
    """
    first = preps[0].args
    stacked = tuple(
        np.stack([p.args[g] for p in preps])
        if isinstance(first[g], np.ndarray)
        else tuple(np.stack([p.args[g][a] for p in preps]) for a in range(len(first[g])))
        for g in range(len(first))
    )
    for i, prep in enumerate(preps):  # the Python side (rank checks, Result) sees the same state
        prep.args = tuple(
            stacked[g][i] if isinstance(first[g], np.ndarray) else tuple(x[i] for x in stacked[g])
            for g in range(len(first))
        )
    return stacked


def _layout(prep: _Prepared) -> tuple[tuple[tuple[int, ...], str], ...]:
    """Shapes and dtypes of the argument arrays (episodes alike in these are stacked together)."""
    leaves: list[np.ndarray] = []
    for item in prep.args:
        leaves.extend([item] if isinstance(item, np.ndarray) else item)
    return tuple((leaf.shape, leaf.dtype.str) for leaf in leaves)


def _run_group(preps: list[_Prepared], errors: list[Exception | None], index: list[int]) -> None:
    """Run the episodes ``preps`` (same layout) to the end, pausing for the rank checks.

    An episode whose rank check or QP fails gets its exception in ``errors[index[i]]``.
    """
    b = _stack(preps)
    count = len(preps)
    k0 = np.zeros(count, np.int64)
    resume = np.zeros(count, np.bool_)
    code, k_out, problem = (np.zeros(count, np.int64) for _ in range(3))
    live = np.arange(count)
    while live.shape[0]:
        _batch_kernel(b, live, k0, resume, code, k_out, problem)
        going = []
        for i in live:
            if code[i] == _DONE:
                continue
            try:
                pause(preps[i], int(code[i]), int(k_out[i]), int(problem[i]))
            except Exception as exc:  # reported for this episode only, as simulate_fast raises
                errors[index[i]] = exc
                continue
            k0[i], resume[i] = k_out[i], True
            going.append(i)
        live = np.array(going, np.int64)


def _noop(prep: _Prepared) -> None:
    """Call the parallel kernel on a copy of ``prep`` at its last step (compiles or loads it)."""
    dup = copy.copy(prep)
    b = _stack([dup])
    last = np.array([prep.config.steps], np.int64)
    scratch = [np.zeros(1, np.int64) for _ in range(3)]
    _batch_kernel(b, np.zeros(1, np.int64), last, np.zeros(1, np.bool_), *scratch)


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
        the wall time of the episode's own loop on the threads; under ``workqueue``, its
        share of the parallel loop's wall time (the wall time times the threads, divided by
        the episodes). ``compile_seconds`` [s] is the compilation (or cache load) of the
        parallel kernel, in the first result only.
    """
    from dmfftc.batch_pool import pool_is_safe, simulate_pooled
    from dmfftc.batch_pool import warm as warm_pool

    most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    first = next((c for c in configs if unsupported_reason(c) is None), None)
    warm_s = warm_pool(first) if first is not None else 0.0  # the first parallel call: layer
    if pool_is_safe():  # the episodes one by one on Python threads (dmfftc.batch_pool)
        count = numba.get_num_threads() if threads is None else max(1, min(threads, most))
        return simulate_pooled(configs, count, warm_s)
    # numba's workqueue layer: one parallel call over the episodes, from this thread only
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
    groups: dict[tuple[object, ...], list[int]] = {}
    for j, prep in enumerate(preps):  # one stacked batch per layout of the arguments
        groups.setdefault(_layout(prep), []).append(j)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(threads, most)))
    used = numba.get_num_threads()
    compile_s, loop_s = 0.0, 0.0
    try:
        for members in groups.values():
            group = [preps[j] for j in members]
            with compiling() as warm:  # compile or load the kernel outside the timed loop
                refresh_kernel_cache((("_batch_kernel", _batch_kernel),), _KERNEL_MODULES)
                _noop(group[0])
            compile_s += warm.seconds
            # episodes differ in cost (one that loses its path takes more Newton steps): hand
            # them to the threads one at a time instead of in equal static blocks
            chunk = numba.set_parallel_chunksize(1)
            start = time.perf_counter()
            try:
                _run_group(group, errors, [index[j] for j in members])
            finally:
                loop_s += time.perf_counter() - start
                numba.set_parallel_chunksize(chunk)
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
