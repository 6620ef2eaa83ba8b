"""The coverage table of docs/campaigns.md from one or more campaign folders.

    python examples/coverage_table.py sweep-oracle sweep-kalman-all sweep-kalman-excite

Episodes shared by the folders (same robot, path, faults, start pose) pool their
witnesses and their true-model reference (see dmfftc.campaign.coverage.coverage_table).
Folders of campaigns that are not the same physical problem (another robot, path,
plant or sensors in the base scenario, another duration, fault kind or onset, or
success threshold) are refused: one line on stderr,
exit 2. When any folder ran the oracle, only the episodes it has a verdict for are
counted (a campaign still running, or one of more episodes, is cut to the oracle's);
the number of rows left out goes to stderr. Two folders of the same
controller/estimator/objective (e.g. other estimator settings) are told apart by their
folder names.
"""

import json
import sys
from pathlib import Path

from dmfftc.campaign import read_rows
from dmfftc.campaign.coverage import (
    coverage_markdown,
    coverage_table,
    physical,
    poolable,
    run_label,
)
from dmfftc.errors import DmfftcError
from dmfftc.scenario.loader import read_toml


def main(folders: list[str]) -> int:
    try:
        records = []
        for folder in folders:
            spec, base = Path(folder) / "sweep.json", Path(folder) / "config.toml"
            if not (spec.is_file() and base.is_file()):
                raise DmfftcError(
                    f"{folder}: no sweep.json or config.toml; give folders of dmfftc sweep"
                )
            records.append((folder, json.loads(spec.read_text()), read_toml(base, "config")))
        poolable(records)
    except (DmfftcError, ValueError) as exc:
        print(f"coverage_table: {exc}", file=sys.stderr)
        return 2
    per_folder = [read_rows(Path(folder) / "episodes.csv") for folder in folders]
    labels = [{run_label(r) for r in rs} for rs in per_folder]
    rows = []
    for i, (folder, rs) in enumerate(zip(folders, per_folder, strict=True)):
        shared = set().union(*(labels[j] for j in range(len(folders)) if j != i)) & labels[i]
        for r in rs:  # two campaigns of the same run (other settings): named by their folder
            label = run_label(r)
            rows.append({**r, "run": f"{label} ({Path(folder).name})"} if label in shared else r)
    judged = {physical(r) for r in rows if r.get("feasible")}
    if judged:
        kept = [r for r in rows if physical(r) in judged]
        if len(kept) < len(rows):
            left = len(rows) - len(kept)
            print(f"{left} rows without an oracle verdict left out", file=sys.stderr)
        rows = kept
    print(coverage_markdown(coverage_table(rows)), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
