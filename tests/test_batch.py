"""Episodes in parallel (:func:`dmfftc.batch.simulate_many`) against one at a time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dmfftc import ConfigError, InfeasibleError
from dmfftc.batch import simulate_many
from dmfftc.engine import simulate_fast
from dmfftc.faults import Fault
from dmfftc.result import Result
from dmfftc.scenario import get_scenario

ARRAYS = ("theta", "command", "r_e", "J_est", "r_d", "rd_dot", "J0", "residual", "locked")


def _readable_only(config):  # type: ignore[no-untyped-def]
    """``config`` on a qpsolvers backend, which the fast engine does not run."""
    return config.with_overrides(solver="qpsolvers:daqp")


def _configs() -> list:
    e = get_scenario("paper-E")
    early = tuple(dataclasses.replace(f, start=f.start * 0.1, end=f.end * 0.1) for f in e.faults)
    return [
        get_scenario("paper-B").with_overrides(duration=1.5),
        dataclasses.replace(e, faults=early, duration=2.5),  # pauses twice for rank checks
        get_scenario("paper-B").with_overrides(duration=1.5, solver="lvi", iterations=20),
        _readable_only(get_scenario("paper-B").with_overrides(duration=1.5)),  # unsupported
        get_scenario("paper-A").with_overrides(duration=1.5, estimator="ds2"),
    ]


def test_results_equal_simulate_fast_bit_for_bit_whatever_the_threads():
    configs = _configs()
    one, two = simulate_many(configs, threads=1), simulate_many(configs, threads=2)
    assert len(one) == len(two) == len(configs)
    for config, a, b in zip(configs, one, two, strict=True):
        try:
            ref = simulate_fast(config)
        except ConfigError as exc:
            assert isinstance(a, ConfigError) and isinstance(b, ConfigError)
            assert str(a) == str(b) == str(exc)
            continue
        for res in (a, b):
            assert isinstance(res, Result)
            assert res.config is config
            for name in ARRAYS:
                np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), name)
            assert res.rejected_measurements == ref.rejected_measurements
            assert res.estimator_failures == ref.estimator_failures
            assert res.loop_seconds > 0.0


def test_the_kernel_releases_the_gil():
    """While a thread runs a long episode in the kernel, this thread keeps running Python.

    With the GIL held for the whole compiled call, this thread would stall for the episode's
    loop (about 0.2 s here); the largest gap between two of its iterations must stay below
    half of that loop time.
    """
    import threading
    import time

    from dmfftc.batch_pool import simulate_in_thread

    config = get_scenario("paper-B").with_overrides(duration=8.0)
    simulate_in_thread(config)  # compiled or loaded before the measured call
    box: list = []
    worker = threading.Thread(target=lambda: box.append(simulate_in_thread(config)))
    gaps, last = [], time.perf_counter()
    worker.start()
    while worker.is_alive():
        now = time.perf_counter()
        gaps.append(now - last)
        last = now
    worker.join()
    (res,) = box
    assert isinstance(res, Result)
    assert max(gaps) < 0.5 * res.loop_seconds, (max(gaps), res.loop_seconds)


def test_episodes_on_threads_see_their_own_arrays():
    """Many more episodes than threads, of different lengths and pauses, in one call: each
    result is that episode's (no state shared between the threads' episodes)."""
    configs = _configs()
    order = [1, 0, 4, 2, 1, 0, 2, 4]
    many = simulate_many([configs[i] for i in order], threads=2)
    refs = {i: simulate_fast(configs[i]) for i in set(order)}
    for i, res in zip(order, many, strict=True):
        assert isinstance(res, Result)
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(res, name), getattr(refs[i], name), name)


def test_an_infeasible_episode_fails_alone():
    """θ1-θ3 locked at 0.5 s (the wrist alone cannot move r_e in 3-D): that episode's
    InfeasibleError, from its paused rank check; the others run to the end."""
    base = get_scenario("paper-B").with_overrides(duration=1.0)
    bad = dataclasses.replace(base, faults=(Fault("lock", (1, 2, 3), 0.5),))
    with pytest.raises(InfeasibleError) as raised:
        simulate_fast(bad)
    out = simulate_many([base, bad, base], threads=2)
    assert isinstance(out[0], Result) and isinstance(out[2], Result)
    np.testing.assert_array_equal(out[0].theta, out[2].theta)
    np.testing.assert_array_equal(out[0].theta, simulate_fast(base).theta)
    assert type(out[1]) is InfeasibleError
    assert str(out[1]) == str(raised.value)


def test_one_episode_in_the_calling_thread_gives_simulate_fasts_bits():
    """simulate_in_thread returns simulate_fast's result, and an unsupported scenario's error."""
    from dmfftc.batch_pool import simulate_in_thread

    config = _configs()[0]
    res = simulate_in_thread(config)
    assert isinstance(res, Result)
    np.testing.assert_array_equal(res.theta, simulate_fast(config).theta)
    bad = simulate_in_thread(_configs()[3])  # unsupported: returned, not raised
    assert isinstance(bad, ConfigError)
