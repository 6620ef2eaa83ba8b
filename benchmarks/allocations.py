"""What the compiled loop allocates per step, setting by setting (numba's runtime counters).

Each row runs paper-B in the fast engine for 1 s and for 3 s with one setting changed and
prints the runtime's allocations inside ``PreparedEpisode.run`` (compiled or loaded first, so
compilation is outside), and the allocations per extra step: ``(a₃ − a₁) / 2000``. Zero
means the loop allocates only its scratch and what it is handed, whatever the run's length
(``tests/test_kernel_options.py`` asserts it for several of these settings). Run from the
repository root::

    python benchmarks/allocations.py

Nothing here is a test, and nothing here is timed.
"""

from __future__ import annotations

import warnings
from typing import Any

from numba.core.runtime import _nrt_python, rtsys

from dmfftc import ScenarioConfig, get_scenario
from dmfftc.engine import prepare, simulate_fast

#: Settings over paper-B (``ScenarioConfig.with_overrides`` keywords).
CASES: dict[str, dict[str, Any]] = {
    "ideal sensors, DS-I, exact": {},
    "lvi×50": {"solver": "lvi", "iterations": 50},
    "kalman, σr = 1e-4 m": {"estimator": "kalman", "position_noise": 1e-4},
    "rls, σr = 1e-4 m": {"estimator": "rls", "position_noise": 1e-4},
    "broyden": {"estimator": "broyden"},
    "fused (per-axis), σr = 1e-4 m, detect = true": {
        "estimator": "auto",
        "position_noise": 1e-4,
        "detect": True,
    },
    "fused (revolute chain), σr = 1e-4 m, σθ = 1e-5 rad": {
        "estimator": "auto",
        "position_noise": 1e-4,
        "joint_noise": 1e-5,
    },
    "model-based baseline": {"controller": "model-based"},
    "pseudoinverse baseline": {"controller": "pseudoinverse"},
}


def allocations(config: ScenarioConfig) -> int:
    """The runtime's allocations inside one compiled run of ``config``."""
    prep = prepare(config)
    before = rtsys.get_allocation_stats().alloc
    prep.run()
    return rtsys.get_allocation_stats().alloc - before


def main() -> int:
    """Print the table (Markdown)."""
    warnings.simplefilter("ignore")
    _nrt_python.memsys_enable_stats()  # NUMBA_NRT_STATS=1 at run time
    base = get_scenario("paper-B")
    print("| setting over paper-B | allocations, 1 s | 3 s | per extra step |")
    print("|---|---|---|---|")
    for name, overrides in CASES.items():
        short = base.with_overrides(duration=1.0, **overrides)
        long = base.with_overrides(duration=3.0, **overrides)
        simulate_fast(long)  # compile or load the kernels first (the cache refreshed)
        a1, a3 = allocations(short), allocations(long)
        print(f"| {name} | {a1} | {a3} | {(a3 - a1) / (long.steps - short.steps):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
