"""Run one fault subset of a campaign spec and add its rows to the campaign's folder.

    python examples/coverage_subset.py examples/sweep_kalman_hessian.toml 3+6 \\
        docs/campaigns/kalman-hessian --jobs 2

`dmfftc sweep` runs a spec's episodes in a fixed order (the single locks, then the
two-joint locks θ1+θ2, θ1+θ3, ...), so a campaign stopped early has no rows of the later
subsets. This runs the episodes of one subset (the same episodes, keys and seeds as
`dmfftc sweep`: :func:`dmfftc.campaign.spec.episodes`) with
:func:`dmfftc.campaign.runner.run_episode` and appends the rows whose keys the folder
lacks to its ``episodes.csv`` (run it when no `dmfftc sweep` writes to that folder; a
later `dmfftc sweep` resumes past them), then rewrites its ``summary.md``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from dmfftc.campaign.runner import FIELDS, read_rows, run_episode
from dmfftc.campaign.spec import Episode, SweepSpec, episodes, load_sweep_spec
from dmfftc.campaign.summary import summarize, write_summary


def _one(args: tuple[Episode, SweepSpec]) -> dict[str, Any]:
    return run_episode(*args)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("spec")
    ap.add_argument("subset", help='the locked joints, 1-based, joined by "+" (e.g. 3+6)')
    ap.add_argument("out", help="the campaign folder (dmfftc sweep --out)")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    spec = load_sweep_spec(a.spec)
    out = Path(a.out)
    csv_path = out / "episodes.csv"
    have = {r["key"] for r in read_rows(csv_path)}
    todo = [
        e for e in episodes(spec) if "+".join(map(str, e.faults)) == a.subset and e.key not in have
    ]
    rows = []
    with ProcessPoolExecutor(a.jobs) as pool, csv_path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        for r in pool.map(_one, [(e, spec) for e in todo]):
            w.writerow(r)  # row by row: a stopped run keeps what it finished
            fh.flush()
            rows.append(r)
    write_summary(summarize(read_rows(csv_path)), out)
    ok = sum(bool(r["success"]) for r in rows)
    print(f"{a.subset}: {len(rows)} episodes added to {csv_path}, {ok} succeeded")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
