"""The coverage table of docs/campaigns.md from one or more campaign folders.

    python examples/coverage_table.py sweep-oracle sweep-kalman-all sweep-kalman-excite

Episodes shared by the folders (same robot, path, faults, start pose) pool their
witnesses and their true-model reference (see dmfftc.campaign.coverage.coverage_table).
When any folder ran the oracle, only the episodes it has a verdict for are counted
(a campaign still running, or one of more episodes, is cut to the oracle's); the
number of rows left out goes to stderr.
"""

import sys
from pathlib import Path

from dmfftc.campaign import read_rows
from dmfftc.campaign.coverage import coverage_markdown, coverage_table, physical

rows = [r for folder in sys.argv[1:] for r in read_rows(Path(folder) / "episodes.csv")]
judged = {physical(r) for r in rows if r.get("feasible")}
if judged:
    kept = [r for r in rows if physical(r) in judged]
    if len(kept) < len(rows):
        print(f"{len(rows) - len(kept)} rows without an oracle verdict left out", file=sys.stderr)
    rows = kept
print(coverage_markdown(coverage_table(rows)), end="")
