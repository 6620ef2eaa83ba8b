"""What dmfftc.kernel_options promises: leaf kernels allocate nothing per call, and a
SELF_CONTAINED kernel called from a leaf kernel frees what it allocates; and that the
compiled loop allocates nothing per step in the settings that claim it.

numba's runtime counts its allocations and frees when its statistics are on
(``memsys_enable_stats``); the counts are read around compiled calls. Arrays handed in from
Python are wrapped once per call from Python, whatever the kernel does inside, so "nothing
per step" is checked as: the counts of a run of many steps equal those of a run of one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

import dmfftc
from dmfftc.engine import prepare, simulate_fast
from dmfftc.estimator.revolute import revolute_predict, revolute_transition
from dmfftc.sensors import SensorConfig


@pytest.fixture
def nrt_stats() -> Iterator[None]:
    """numba's allocation counters on: ``NUMBA_NRT_STATS=1`` switched at run time (the
    function numba's own tests call; the environment variable is read at import only)."""
    enabled = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    yield
    if not enabled:
        _nrt_python.memsys_disable_stats()


def _counts() -> tuple[int, int]:
    stats = rtsys.get_allocation_stats()
    return stats.alloc, stats.free


@njit(cache=False, _nrt=True)  # SELF_CONTAINED without the cache: allocates and frees
def _allocating(F, P):  # type: ignore[no-untyped-def]
    Pn = F @ P @ F.T
    for a in range(P.shape[0]):
        for b in range(P.shape[1]):
            P[a, b] = Pn[a, b]


@njit(cache=False, _nrt=False)
def _leaf_allocating(F, P, count):  # type: ignore[no-untyped-def]
    for _ in range(count):
        _allocating(F, P)


@njit(cache=False, _nrt=False)
def _leaf_calls(x, P, dtheta, F, w, s, G, count):  # type: ignore[no-untyped-def]
    """A leaf kernel calling the SELF_CONTAINED ``revolute_predict`` ``count`` times."""
    for _ in range(count):
        revolute_predict(x, P, dtheta, 3, 1e-8, 1e-6, 1e-5, 1.0, F, w, s, G)


def _revolute_state(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    N = 3 + 3 * n + 3 * n
    x = rng.normal(size=N)
    A = rng.normal(size=(N, N))
    return x, A @ A.T / N + np.eye(N), 0.01 * rng.normal(size=n)


def test_a_self_contained_kernel_frees_what_it_allocates_under_a_leaf_caller(nrt_stats):
    rng = np.random.default_rng(5)
    F, P = np.eye(5) + 0.01 * rng.normal(size=(5, 5)), np.eye(5)
    expected = P.copy()
    for _ in range(3):
        expected = F @ expected @ F.T
    _leaf_allocating(F, np.eye(5), 1)  # compile outside the counts
    before = _counts()
    _leaf_allocating(F, P, 3)
    after = _counts()
    np.testing.assert_allclose(P, expected, rtol=1e-14, atol=0.0)
    assert after[0] - before[0] >= 3 * 2  # F P Fᵀ's temporaries, every call
    assert after[0] - before[0] == after[1] - before[1]  # all freed before it returned


def test_the_revolute_prediction_allocates_nothing_under_a_leaf_caller(nrt_stats):
    """``revolute_predict`` writes ``F P Fᵀ`` into its scratch and ``P`` (numpy's product, to
    1e-12), and 50 calls from a leaf kernel make no allocation."""
    n = 6
    x, P, dtheta = _revolute_state(n, 3)
    N = x.shape[0]
    F, w, s, G = np.empty((N, N)), np.empty((n, 3)), np.empty((n, 3)), np.empty((N, N))
    _leaf_calls(x.copy(), P.copy(), dtheta, F, w, s, G, 1)  # compile outside the counts
    # the reference: numpy's F P Fᵀ on the transition the kernel builds, symmetrised, + diag q
    xr, Fr = x.copy(), np.empty((N, N))
    revolute_transition(xr, dtheta, 3, Fr, np.empty((n, 3)), np.empty((n, 3)))
    Pn = Fr @ P @ Fr.T
    q = np.r_[np.full(3, 1e-8), np.full(3 * n, 1e-6), np.full(3 * n, 1e-5)]
    expected = 0.5 * (Pn + Pn.T) + np.diag(q)
    xk, Pk = x.copy(), P.copy()
    before = _counts()
    _leaf_calls(xk, Pk, dtheta, F, w, s, G, 1)
    _leaf_calls(x.copy(), P.copy(), dtheta, F, w, s, G, 50)
    after = _counts()
    np.testing.assert_allclose(Pk, expected, rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(Pk, Pk.T)
    np.testing.assert_allclose(xk, xr, rtol=0.0, atol=1e-15)
    assert after == before


_COLD_CALLER = """
import numpy as np
from numba import njit
from dmfftc.estimator.revolute import revolute_predict

@njit(_nrt=False)
def leaf(x, P, dtheta, F, w, s, G):
    revolute_predict(x, P, dtheta, 3, 1e-8, 1e-6, 1e-5, 1.0, F, w, s, G)

n = 2
N = 3 + 6 * n
leaf(np.zeros(N), np.eye(N), np.full(n, 0.01), np.empty((N, N)), np.empty((n, 3)),
     np.empty((n, 3)), np.empty((N, N)))
print("ok")
"""


def test_a_leaf_kernel_compiles_its_self_contained_callee_from_a_cold_cache(tmp_path: Path):
    """numba gives a callee its caller's runtime setting unless the callee sets it: compiled
    first from a leaf caller (an empty cache), ``revolute_predict`` must still get the
    runtime that ``np.dot`` with an ``out`` array needs (a few seconds: one small kernel)."""
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": src}
    out = subprocess.run(
        [sys.executable, "-c", _COLD_CALLER], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"
    assert any((tmp_path / "numba").rglob("*.nbi")), "the run did not use the fresh cache"


def _noisy_detected(duration: float) -> dmfftc.ScenarioConfig:
    cfg = dmfftc.get_scenario("paper-B").with_overrides(
        duration=duration, position_noise=1e-4, estimator="auto", detect=True
    )
    assert isinstance(cfg.sensors, SensorConfig) and cfg.sensors.position_noise == 1e-4
    return cfg


def _loop_counts(config: dmfftc.ScenarioConfig) -> tuple[int, int, int]:
    """Allocations and frees of the runtime in the compiled loop, and the detector's events."""
    prep = prepare(config)
    before = _counts()
    prep.run()
    after = _counts()
    events = len(prep.result(0.0, 0.0).detections)
    return after[0] - before[0], after[1] - before[1], events


#: Settings over paper-B whose compiled loop allocates nothing per step. One does allocate
#: per step (``python benchmarks/allocations.py``): the pseudoinverse baseline (LAPACK's
#: solve in ``pinv_kernel``).
_NO_STEP_ALLOCATION = {
    "ideal": {},
    "revolute chain": {"estimator": "auto", "position_noise": 1e-4, "joint_noise": 1e-5},
    "lvi": {"solver": "lvi", "iterations": 50},
    "kalman noisy": {"estimator": "kalman", "position_noise": 1e-4},
    "model-based": {"controller": "model-based"},
}


@pytest.mark.parametrize("kind", [*_NO_STEP_ALLOCATION, "noisy detected"])
def test_the_compiled_loop_allocates_nothing_per_step(nrt_stats, kind):
    """paper-B in the fast engine: runs of 1 s and 3 s (1000 and 3000 steps) make the same
    number of allocations (the kernel's scratch, the arrays handed in), for the settings
    above and with the camera noisy, the fused filter and ``detect = true`` (where settling
    a new belief of the detector allocates, once per change: both runs must have the same
    detection events)."""
    if kind == "noisy detected":
        short, long = _noisy_detected(1.0), _noisy_detected(3.0)
    else:
        base = dmfftc.get_scenario("paper-B")
        short, long = (base.with_overrides(duration=d, **_NO_STEP_ALLOCATION[kind])
                       for d in (1.0, 3.0))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_fast(long)  # compile or load (the cache refreshed) outside the counts
        a_short, f_short, e_short = _loop_counts(short)
        a_long, f_long, e_long = _loop_counts(long)
    assert e_short == e_long  # no belief changed between 1 s and 3 s
    assert a_long == a_short > 0
    assert a_short == f_short and a_long == f_long


def test_the_pseudoinverse_baseline_allocates_a_fixed_count_per_step_and_frees_it(nrt_stats):
    """The one setting above that allocates at every step: ``pinv_kernel``'s LAPACK solve and
    its copies (16 allocations per step in ``python benchmarks/allocations.py``). Runs of 1 s
    and 3 s: the extra 2000 steps make the same whole number of allocations each, at most 16,
    and the runtime frees every one of them (no leak over a long run)."""
    base = dmfftc.get_scenario("paper-B")
    short, long = (base.with_overrides(duration=d, controller="pseudoinverse") for d in (1.0, 3.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_fast(long)  # compile or load outside the counts
        a_short, f_short, _ = _loop_counts(short)
        a_long, f_long, _ = _loop_counts(long)
    per_step, rest = divmod(a_long - a_short, 2000)
    assert rest == 0 and 0 < per_step <= 16, (a_short, a_long)
    assert a_short == f_short and a_long == f_long
