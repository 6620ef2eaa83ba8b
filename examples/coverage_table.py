"""The coverage table of docs/campaigns.md from one or more campaign folders.

    python examples/coverage_table.py sweep-coverage sweep-objectives

Episodes shared by the folders (same robot, path, faults, start pose) pool their
witnesses and their true-model reference (see dmfftc.campaign.coverage.coverage_table).
"""

import sys
from pathlib import Path

from dmfftc.campaign import read_rows
from dmfftc.campaign.coverage import coverage_markdown, coverage_table

rows = [r for folder in sys.argv[1:] for r in read_rows(Path(folder) / "episodes.csv")]
print(coverage_markdown(coverage_table(rows)), end="")
