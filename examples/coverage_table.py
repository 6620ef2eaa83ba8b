"""The coverage table of docs/campaigns.md from one or more campaign folders.

    python examples/coverage_table.py sweep-oracle sweep-kalman-all sweep-kalman-excite

Episodes shared by the folders (same robot, path, faults, start pose) pool their
witnesses and their true-model reference (dmfftc.campaign.coverage.pooled_rows and
coverage_table).
Folders of campaigns that are not the same physical problem (another robot, path,
plant or sensors in the base scenario, another duration, fault kind or onset, or
success threshold) are refused: one line on stderr,
exit 2. When any folder ran the oracle, only the episodes it has a verdict for are
counted (a campaign still running, or one of more episodes, is cut to the oracle's);
the number of rows left out goes to stderr. Two folders of the same
controller/estimator/objective (e.g. other estimator settings) are told apart by their
folder names.
"""

import sys

from dmfftc.campaign.coverage import coverage_markdown, coverage_table, pooled_rows
from dmfftc.errors import DmfftcError


def main(folders: list[str]) -> int:
    try:
        rows, left = pooled_rows(folders)
    except (DmfftcError, ValueError) as exc:
        print(f"coverage_table: {exc}", file=sys.stderr)
        return 2
    if left:
        print(f"{left} rows without an oracle verdict left out", file=sys.stderr)
    print(coverage_markdown(coverage_table(rows)), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
