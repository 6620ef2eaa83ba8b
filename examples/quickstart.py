"""Quick start: run the paper's θ3-locked scenario with both solvers and compare.

Run:  python examples/quickstart.py [--duration SECONDS]
"""

from __future__ import annotations

import argparse

import dmfftc
from dmfftc.result import Result


def main(duration: float = 20.0) -> list[Result]:
    """Run paper-B with the paper's projection solver and the exact solver."""
    base = dmfftc.get_scenario("paper-B").with_overrides(duration=duration)
    results = []
    for solver in ("lvi", "exact"):
        result = dmfftc.simulate(base.with_overrides(solver=solver, iterations=50))
        print(result.summary())
        results.append(result)
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=20.0, help="task duration [s]")
    main(parser.parse_args().duration)
