"""Compiling numba's kernels ahead of use: timed, announced, and kept out of ``loop_seconds``.

The control loops are numba functions cached on disk (``cache=True``): the first use after an
install (or a change of a kernel's source) compiles them, minutes on a small machine (a fresh
install's ``dmfftc warmup``: 169 s on 2 cores at rest); later processes load them
from the cache in a fraction of a second. This module

* times that step so that a run reports it as ``Result.compile_seconds``, apart from
  ``loop_seconds`` (:func:`compiling`, :func:`warm_readable`);
* prints one line on stderr when it takes long (a cold cache), so that a first run does not
  sit silent (:func:`compiling`);
* compiles everything a typical session needs in one go: :func:`warmup`, the ``dmfftc warmup``
  command.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import threading
import time
from collections.abc import Iterator
from typing import TextIO

from dmfftc.scenario.config import ScenarioConfig

__all__ = ["NOTICE_AFTER_S", "Stopwatch", "compiling", "warm_readable", "warmup"]

#: A compilation (or cache load) still running after this long [s] is announced on stderr.
NOTICE_AFTER_S = 2.5  # a warm cache loads in 0.3-0.6 s (up to 2 s on a loaded machine)
#: The notice line (printed once per compilation that takes long).
NOTICE = (
    "dmfftc: compiling the numba kernels (first use after an install or a change; "
    "a few minutes on a small machine, cached for later runs; `dmfftc warmup` does it ahead)..."
)


@dataclasses.dataclass
class Stopwatch:
    """The wall time [s] of a :func:`compiling` block and whether it was announced."""

    seconds: float = 0.0
    announced: bool = False


@contextlib.contextmanager
def compiling(stream: TextIO | None = None, after: float = NOTICE_AFTER_S) -> Iterator[Stopwatch]:
    """Time a block that compiles (or loads) numba kernels; announce it if it takes long.

    Args:
        stream: Where the notice goes (default ``sys.stderr`` at the time of the call).
        after: Seconds after which the notice is printed if the block is still running.

    Yields:
        A :class:`Stopwatch`, filled when the block ends (``seconds`` [s]; ``announced``: the
        notice was printed, and then a closing ``done in … s`` line too).
    """
    out = sys.stderr if stream is None else stream
    watch = Stopwatch()
    lock = threading.Lock()
    quiet = _QUIET.is_set()

    def announce() -> None:
        if quiet:
            return
        with lock:
            watch.announced = True
            print(NOTICE, file=out, flush=True)

    timer = threading.Timer(after, announce)
    timer.daemon = True
    start = time.perf_counter()
    timer.start()
    try:
        yield watch
    finally:
        timer.cancel()
        watch.seconds = time.perf_counter() - start
        with lock:
            if watch.announced:
                print(f"dmfftc: compiled in {watch.seconds:.1f} s", file=out, flush=True)


#: Set while :func:`warmup` runs (it prints its own progress lines).
_QUIET = threading.Event()

#: Kernel sets of the readable loop already compiled or loaded in this process.
_READABLE_WARM: set[tuple[object, ...]] = set()


def _readable_key(config: ScenarioConfig) -> tuple[object, ...]:
    """What decides which numba kernels (and type signatures) the readable loop compiles."""
    c, e, s = config.controller, config.estimator, config.sensors
    # the objective and the estimator's params choose kernels too (the objectives' kernels,
    # the Kalman and fused filters' Hessian state, ...)
    params = tuple(sorted((k, repr(v)) for k, v in e.params.items()))
    return (c.kind, c.solver, c.objective, e.kind, params, e.filter_tau > 0, config.plant.kind,
            config.task, config.detect, s.ideal, config.integrator, config.robot.n,
            tuple(sorted({f.kind for f in config.faults})))  # fmt: skip


def warm_readable(config: ScenarioConfig) -> float:
    """Compile (or load) the kernels :func:`dmfftc.simulate` needs for ``config``.

    Runs ``config`` for two steps once per kind of scenario and process (the first steps
    call every kernel of the loop), inside :func:`compiling`. Its faults start at the first
    step there: a change of the locked set takes the controller's Python step for a step
    (its own kernels), which a fault at 10 s would otherwise compile inside the timed loop.

    Args:
        config: The scenario about to be run.

    Returns:
        The time it took [s] (0 if this kind of scenario was already run in this process).
    """
    key = _readable_key(config)
    if key in _READABLE_WARM:
        return 0.0
    from dmfftc.simulation import simulate

    at_start = tuple(dataclasses.replace(f, start=0.0) for f in config.faults)
    # all faults at once; if the free joints cannot serve that, each alone
    attempts = [at_start] + ([(f,) for f in at_start] if len(at_start) > 1 else [])
    with compiling() as watch:
        for faults in attempts:
            short = dataclasses.replace(config, faults=faults, duration=2 * config.dt)
            try:
                simulate(short)
            except Exception:  # the real run reports its errors
                continue
            if faults is at_start:
                break
    _READABLE_WARM.add(key)
    return watch.seconds


def warmup(stream: TextIO | None = None) -> dict[str, float]:
    """Compile (or load from numba's cache) the kernels of the common runs; time each.

    The fast engine (both solvers; campaigns on threads run the same kernel) and the readable
    loop of paper-B, and the readable loop of paper-H (the observer and detector), each for
    0.01 s of simulated time.

    Args:
        stream: Where the progress lines go (default ``sys.stderr``).

    Returns:
        ``{what: seconds}`` for each part.
    """
    from dmfftc.engine import simulate_fast
    from dmfftc.scenario import get_scenario
    from dmfftc.simulation import simulate

    out = sys.stderr if stream is None else stream
    base = get_scenario("paper-B").with_overrides(duration=0.01)
    parts = {
        "fast engine, exact solver": lambda: simulate_fast(base),
        "fast engine, lvi solver": lambda: simulate_fast(base.with_overrides(solver="lvi")),
        "readable loop, exact solver": lambda: simulate(base),
        "readable loop, lvi solver": lambda: simulate(base.with_overrides(solver="lvi")),
        "readable loop, observer and detector (paper-H)": lambda: simulate(
            get_scenario("paper-H").with_overrides(duration=0.01)
        ),
    }
    times: dict[str, float] = {}
    _QUIET.set()
    try:
        for what, call in parts.items():
            print(f"dmfftc: warming up {what}...", file=out, end=" ", flush=True)
            start = time.perf_counter()
            call()
            times[what] = time.perf_counter() - start
            print(f"{times[what]:.1f} s", file=out, flush=True)
    finally:
        _QUIET.clear()
    return times
