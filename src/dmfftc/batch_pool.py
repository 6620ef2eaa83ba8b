"""Episodes of the fast engine on Python threads, one compiled call per episode, GIL released.

:func:`simulate_pooled` is what :func:`dmfftc.batch.simulate_many` runs where numba's
threading layer is thread-safe (``omp``, ``tbb``): ``threads`` worker threads take the
episodes one at a time, in order; each prepares its episode in Python (motor babbling, path
sampling, the controller: :func:`dmfftc.engine._prepare`) and runs its control loop in the
parallel campaign kernel (:func:`dmfftc.batch._batch_kernel`, which releases the GIL) on a
stack of that one episode and one numba thread. So

* one episode's Python preparation runs while the other threads' compiled loops do (the
  preparation of all episodes before one parallel call left a core idle for it);
* a thread that finishes a short episode takes the next one at once: an episode that loses
  its path (2–6× the loop time of a tracked one) delays no one (a parallel call over a batch
  waits for its slowest episode);
* the episode's arrays are passed as views (``a[None]``), not stacked copies.

Each episode runs the same compiled kernel on the same arguments as
:func:`~dmfftc.engine.simulate_fast`, so the results are the same bits, whatever the number
of threads and the order in which they finish (``tests/test_batch.py``).
:func:`simulate_in_thread` is one episode of it, for callers with their own threads
(:mod:`dmfftc.campaign.runner`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numba
import numpy as np

from dmfftc.engine import _prepare, _Prepared, pause, unsupported_reason
from dmfftc.engine_kernel import _DONE, _KERNEL_MODULES
from dmfftc.errors import ConfigError
from dmfftc.kernel_cache import refresh_kernel_cache
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.warmup import compiling

__all__ = ["THREAD_SAFE_LAYERS", "pool_is_safe", "simulate_in_thread", "simulate_pooled", "warm"]

#: numba threading layers whose parallel kernels may be called from several threads at once
#: (``workqueue`` may not: :func:`dmfftc.batch.simulate_many` then keeps one parallel call).
THREAD_SAFE_LAYERS = ("omp", "tbb")


def _kernel() -> Any:
    """The parallel campaign kernel (imported late: :mod:`dmfftc.batch` imports this module)."""
    from dmfftc.batch import _batch_kernel

    return _batch_kernel


def _leaf(a: np.ndarray) -> np.ndarray:
    """``a`` itself if the kernel can take a view of it, else a C-contiguous writable copy."""
    return a if a.flags.c_contiguous and a.flags.writeable else np.array(a, order="C")


def _views(prep: _Prepared) -> tuple[Any, ...]:
    """The stacked argument tree of the one episode ``prep``: a leading axis of length 1.

    The views have the types of :func:`dmfftc.batch._stack`'s arrays (C-contiguous,
    writable), so the kernel compiled for a stack runs them; ``prep.args`` is kept on the
    same memory (a leaf that had to be copied is replaced there by its copy).
    """
    args = tuple(
        _leaf(item) if isinstance(item, np.ndarray) else tuple(_leaf(a) for a in item)
        for item in prep.args
    )
    prep.args = args
    return tuple(
        item[None] if isinstance(item, np.ndarray) else tuple(a[None] for a in item)
        for item in args
    )


def _run(prep: _Prepared) -> None:
    """Every step of ``prep`` in the kernel (one episode, this thread's numba threads)."""
    kernel = _kernel()
    b = _views(prep)
    live = np.zeros(1, np.int64)
    k0, resume = np.zeros(1, np.int64), np.zeros(1, np.bool_)
    code, k_out, problem = (np.zeros(1, np.int64) for _ in range(3))
    while True:
        kernel(b, live, k0, resume, code, k_out, problem)
        if code[0] == _DONE:
            return
        pause(prep, int(code[0]), int(k_out[0]), int(problem[0]))  # the rank check, or raise
        k0[0], resume[0] = k_out[0], True


def warm(config: ScenarioConfig) -> float:
    """Compile (or load from numba's cache) the kernel for ``config``'s argument types.

    Returns:
        The time it took [s] (0 if ``config`` cannot run in the fast engine or fails to
        prepare: its episode reports that).
    """
    if unsupported_reason(config) is not None:
        return 0.0
    with compiling() as watch:
        refresh_kernel_cache((("_batch_kernel", _kernel()),), _KERNEL_MODULES)
        try:
            prep = _prepare(config)
        except Exception:  # reported by the episode itself
            return 0.0
        b = _views(prep)
        last = np.array([prep.config.steps], np.int64)  # step N only records: a no-op
        scratch = [np.zeros(1, np.int64) for _ in range(3)]
        _kernel()(b, np.zeros(1, np.int64), last, np.zeros(1, np.bool_), *scratch)
    return watch.seconds


def pool_is_safe() -> bool:
    """Whether numba's threading layer lets several threads run parallel kernels at once.

    Call after the first parallel call (:func:`warm`): the layer is chosen then.
    """
    try:
        return numba.threading_layer() in THREAD_SAFE_LAYERS
    except ValueError:  # no parallel kernel has run yet
        return False


def simulate_in_thread(config: ScenarioConfig) -> Result | Exception:
    """One episode in the calling thread (one numba thread, the GIL released in the loop).

    Returns:
        The :class:`~dmfftc.result.Result` (``loop_seconds`` [s]: this episode's loop, as
        :func:`~dmfftc.engine.simulate_fast` reports it) or the exception ``simulate_fast``
        would raise (ConfigError, InfeasibleError, ValueError, ...).
    """
    previous = numba.get_num_threads()
    numba.set_num_threads(1)  # thread-local: this thread's parallel calls run on itself
    try:
        reason = unsupported_reason(config)
        if reason is not None:
            raise ConfigError(reason)
        prep = _prepare(config)
        start = time.perf_counter()
        _run(prep)
        seconds = time.perf_counter() - start
    except Exception as exc:  # this episode's error, as simulate_fast raises it
        return exc
    finally:
        numba.set_num_threads(previous)
    return prep.result(seconds, 0.0)


def simulate_pooled(
    configs: Sequence[ScenarioConfig], threads: int, compile_seconds: float = 0.0
) -> list[Result | Exception]:
    """:func:`simulate_in_thread` of every scenario on ``threads`` threads, in order.

    Call :func:`warm` first (and check :func:`pool_is_safe`); its time [s] is given to the
    first result as ``compile_seconds``.
    """
    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        out = list(pool.map(simulate_in_thread, configs))
    if out and isinstance(out[0], Result):
        out[0].compile_seconds = compile_seconds
    return out
