"""Resuming a campaign folder: the same spec, and rows this dmfftc still reproduces.

A folder records its spec and base scenario in ``sweep.json`` (:func:`check_spec`); rows of
two specs are never mixed. The code is a setting too: a dmfftc whose numerics changed since
the rows were written would append rows of another computation. ``sweep.json`` therefore
names the dmfftc that began it (``made_by``, for the messages), and before appending,
:func:`check_reproduced` runs two stored episodes again and compares their rows: the first
row, and the first whose episode kept its path (``status = ok``). A tracked episode
contracts its errors, so its row is the same to rounding on any machine, and every cell is
compared. An episode that lost its path is chaotic: a difference of rounding (another CPU's
libm) changes its numbers, so only its text (status, error, success) is compared. A change
of the numerics that alters only lost episodes' numbers therefore goes unnoticed here.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from dmfftc.campaign.spec import Episode, SweepSpec, spec_digest
from dmfftc.errors import ConfigError
from dmfftc.validation import one_line

__all__ = ["MADE_BY", "REL_TOL", "SPEC_FILE", "check_reproduced", "check_spec", "probe_rows"]

#: The campaign folder's record of its spec.
SPEC_FILE = "sweep.json"

#: Relative tolerance of a probed row's numbers (a tracked episode: rounding only).
REL_TOL = 1e-6

#: Columns a run again may change: wall time.
_UNCOMPARED = frozenset({"seconds"})


#: The key of ``sweep.json`` that names the dmfftc which began the campaign.
MADE_BY = "made_by"


def this_dmfftc() -> str:
    """What ``sweep.json`` records of the code that writes its rows."""
    from dmfftc import __version__

    return f"dmfftc {__version__}"


def check_spec(spec: SweepSpec, out: Path, rows: Sequence[dict[str, str]]) -> dict[str, Any]:
    """Refuse to resume into ``out`` a campaign of another spec; the record to write.

    Only the spec and the base scenario's hash are compared (``made_by`` is not: folders
    written before it existed resume).
    """
    current: dict[str, Any] = spec_digest(spec)
    current["spec"].pop("name", None)
    record = {**current, MADE_BY: this_dmfftc()}
    if not rows:
        return record
    path = out / SPEC_FILE
    shown = one_line(str(out))
    if not path.is_file():
        raise ConfigError(
            f"{shown} holds episodes.csv of an unknown spec (no {SPEC_FILE}; an older dmfftc "
            f"or another tool); use another --out, or delete {shown}"
        )
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        stored = {}
    if not isinstance(stored, dict):
        stored = {}
    if {k: stored.get(k) for k in current} != current:
        found = stored.get("spec")
        old: dict[str, Any] = found if isinstance(found, dict) else {}
        changed = sorted(k for k, v in current["spec"].items() if old.get(k) != v)
        if stored.get("base_config") != current["base_config"]:
            changed.append("the base scenario's settings")
        raise ConfigError(
            f"{shown} holds a campaign of another spec (changed: {', '.join(changed) or '?'}); "
            f"a resumed campaign must have the same spec: use another --out, or delete {shown}"
        )
    return {**record, MADE_BY: stored.get(MADE_BY, record[MADE_BY])}


def probe_rows(rows: Sequence[dict[str, str]]) -> list[dict[str, str]]:
    """The stored rows :func:`check_reproduced` runs again: the first, and the first tracked."""
    first_ok = next((r for r in rows if r.get("status") == "ok"), None)
    chosen = list(rows[:1])
    if first_ok is not None and first_ok is not rows[0]:
        chosen.append(first_ok)
    return chosen


def check_reproduced(
    spec: SweepSpec,
    out: Path,
    rows: Sequence[dict[str, str]],
    planned: Sequence[Episode],
    run_rows: Callable[[Sequence[Episode], SweepSpec], list[dict[str, Any]]],
    fields: Sequence[str],
) -> None:
    """Refuse to append to ``rows`` if this dmfftc gives another row for a stored episode.

    The episodes of :func:`probe_rows` are run by ``run_rows`` (the campaign's own chunk
    runner), and each new row is written and read back as CSV, as the stored one was. Text
    must be equal; numbers within :data:`REL_TOL` (NaN equals NaN) where the stored episode
    kept its path, and are not compared where it lost it (chaotic: see the module's doc).
    ``seconds`` is not compared, nor a column the stored file lacks (written before the
    column was added; its cells read empty).
    """
    probes = probe_rows(rows)
    by_key = {ep.key: ep for ep in planned}
    episodes = [by_key[r["key"]] for r in probes if r["key"] in by_key]
    if not episodes:
        return
    with (out / "episodes.csv").open(newline="") as fh:
        columns = set(next(csv.reader(fh), []))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(fields))
    writer.writeheader()
    writer.writerows(run_rows(episodes, spec))
    again = {r["key"]: r for r in csv.DictReader(io.StringIO(buffer.getvalue()))}
    for stored in probes:
        new = again.get(stored["key"])
        if new is None:
            continue
        tracked = stored.get("status") == "ok"
        for field in sorted(fields, key=lambda f: f != "status"):  # the status said first
            if field in _UNCOMPARED or field not in columns:
                continue
            if _same(stored.get(field, ""), new.get(field, ""), numbers=tracked):
                continue
            raise ConfigError(_message(out, stored, new, field))


def _message(out: Path, stored: dict[str, str], new: dict[str, str], field: str) -> str:
    """The one-line refusal of :func:`check_reproduced`."""
    shown = one_line(str(out))
    try:
        writer = json.loads((out / SPEC_FILE).read_text()).get(MADE_BY, "an older dmfftc")
    except (OSError, ValueError, AttributeError):
        writer = "an older dmfftc"
    return (
        f"{shown} holds rows this {this_dmfftc()} does not reproduce (episode {stored['key']}: "
        f"{field} {new.get(field)!r}, stored {stored.get(field)!r}; rows by {writer}); a "
        f"resumed campaign must not mix two computations: use another --out, or delete {shown}"
    )


def _same(stored: str, again: str, *, numbers: bool) -> bool:
    """Whether two CSV cells agree: equal text, or numbers within :data:`REL_TOL`.

    ``numbers=False``: any two numbers agree (an episode that lost its path).
    """
    if stored == again:
        return True
    try:
        a, b = float(stored), float(again)
    except ValueError:
        return False
    if not numbers:
        return True
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=REL_TOL, abs_tol=1e-12)
