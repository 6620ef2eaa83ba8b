"""Fault campaigns: episodes, resumption after an interruption, executors, spec errors."""

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dmfftc import ConfigError
from dmfftc.campaign import (
    FIELDS,
    SweepSpec,
    episodes,
    load_sweep_spec,
    read_rows,
    run_campaign,
    summarize,
)
from dmfftc.cli import main

SMALL = dict(
    name="small",
    base="paper-B",
    duration=0.3,
    min_faults=1,
    max_faults=2,
    fault_joints=(3, 4, 5),
    poses=3,
    min_sigma=0.02,
)


def _spec_file(tmp_path: Path, **over) -> Path:
    p = tmp_path / "spec.toml"
    items = {**SMALL, **over}
    lines = []
    for k, v in items.items():
        if isinstance(v, str):
            lines.append(f'{k} = "{v}"')
        elif isinstance(v, tuple | list):
            lines.append(f"{k} = {list(v)!r}".replace("'", '"'))
        else:
            lines.append(f"{k} = {v}")
    p.write_text("\n".join(lines) + "\n")
    return p


def test_every_subset_and_pose_is_an_episode_with_a_stable_key():
    spec = SweepSpec(**SMALL)
    eps = episodes(spec)
    # subsets of {3, 4, 5} of size 1 and 2: 3 + 3 = 6; × 3 poses
    assert len(eps) == 18
    assert len({e.key for e in eps}) == 18
    assert {e.faults for e in eps} == {(3,), (4,), (5,), (3, 4), (3, 5), (4, 5)}
    assert [e.key for e in episodes(spec)] == [e.key for e in eps]  # deterministic
    assert [e.seed for e in episodes(spec)] == [e.seed for e in eps]


def test_start_poses_are_away_from_singularities_and_limits():
    spec = SweepSpec(**SMALL)
    robot = spec.base_config().robot
    import numpy as np

    for ep in episodes(spec):
        q = np.array(ep.theta0)
        free = np.array([j not in ep.faults for j in range(1, 7)])
        assert np.linalg.svd(robot.jacobian(q)[:, free], compute_uv=False)[2] >= 0.02 - 1e-12
        for i in (1, 2):  # joints 2 and 3 have finite limits
            assert robot.lower[i] + 0.2 - 1e-12 <= q[i] <= robot.upper[i] - 0.2 + 1e-12


def test_results_do_not_depend_on_the_executor(tmp_path):
    spec = SweepSpec(**{**SMALL, "max_faults": 1})
    serial = run_campaign(spec, tmp_path / "a", workers=1, progress=False)
    procs = run_campaign(
        spec, tmp_path / "b", workers=2, progress=False, chunk_size=2, threads=False
    )
    dask = run_campaign(spec, tmp_path / "c", dask_workers=2, progress=False, chunk_size=2)
    threads = run_campaign(spec, tmp_path / "d", workers=2, progress=False, chunk_size=4)

    def metrics(rows):
        return {r["key"]: {k: v for k, v in r.items() if k != "seconds"} for r in rows}

    assert len(serial) == 9
    # every column but the wall time, as the CSV text: equal digit for digit
    assert metrics(serial) == metrics(procs) == metrics(dask) == metrics(threads)
    assert all(math.isfinite(float(r["rmse_mm"])) for r in serial)


def test_threads_rows_equal_one_by_one(tmp_path):
    """The threaded executor (episodes one at a time on threads, GIL released) and one
    episode after another in this process give the same rows, digit for digit, and in the
    same order, whatever the chunk size."""
    spec = SweepSpec(**{**SMALL, "poses": 2})
    keys = [e.key for e in episodes(spec)]
    serial = run_campaign(spec, tmp_path / "a", workers=1, progress=False, threads=False)
    threads = run_campaign(spec, tmp_path / "b", workers=2, progress=False, chunk_size=3)
    other = run_campaign(spec, tmp_path / "c", workers=2, progress=False, chunk_size=5,
                         threads=True)  # fmt: skip

    def columns(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert [r["key"] for r in serial] == keys == [r["key"] for r in threads]
    assert columns(serial) == columns(threads) == columns(other)


def test_the_threaded_executor_reports_failures_as_the_serial_one(tmp_path):
    """An episode the free joints cannot serve fails alike on the threads."""
    spec = SweepSpec(**{**SMALL, "fault_joints": (1, 2, 3, 4, 5, 6), "min_faults": 3,
                        "max_faults": 4, "poses": 1})  # fmt: skip
    serial = run_campaign(spec, tmp_path / "a", workers=1, progress=False, threads=False)
    threads = run_campaign(spec, tmp_path / "b", workers=2, progress=False, threads=True)

    def columns(rows):
        return {r["key"]: {k: v for k, v in r.items() if k != "seconds"} for r in rows}

    assert columns(serial) == columns(threads)
    assert any(r["error"] for r in serial)  # the case is exercised
    assert any(r["success"] == "True" for r in serial)


def test_resume_skips_finished_episodes_and_drops_a_torn_row(tmp_path):
    spec = SweepSpec(**SMALL)
    out = tmp_path / "camp"
    first = run_campaign(spec, out, workers=1, progress=False, limit=5)
    assert len(first) == 5
    # simulate an interruption in the middle of writing a row
    with (out / "episodes.csv").open("a") as fh:
        fh.write("base|t-1|f9|p0,half a row")
    rows = run_campaign(spec, out, workers=1, progress=False)
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) == 18
    assert {r["key"] for r in first} <= set(keys)


def _tamper(out: Path, key: str, **cells: str) -> None:
    """Rewrite the stored row ``key`` as another computation would have written it."""
    path = out / "episodes.csv"
    rows = [({**r, **cells} if r["key"] == key else r) for r in read_rows(path)]
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)


def test_a_resume_refuses_rows_this_dmfftc_does_not_reproduce(tmp_path, capsys):
    from dmfftc.campaign.resume import REL_TOL, probe_rows

    spec = SweepSpec(**SMALL)
    out = tmp_path / "camp"
    first = run_campaign(spec, out, workers=1, progress=False, limit=3)
    record = json.loads((out / "sweep.json").read_text())
    assert record["made_by"].startswith("dmfftc ")
    assert probe_rows(first) == first[:1] and first[0]["status"] == "ok"
    probe = first[0]  # the first row, tracked: every cell of it is compared
    lost = dict(first[0], status="tracking_lost")
    assert probe_rows([lost, *first[1:]]) == [lost, first[1]]  # and the first tracked one
    rmse = float(probe["rmse_mm"])
    _tamper(out, probe["key"], rmse_mm=repr(rmse * (1 + 100 * REL_TOL)))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ConfigError, match=rf"episode {probe['key']}: rmse_mm .*stored"):
        run_campaign(spec, out, workers=1, progress=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing written
    spec_path = _spec_file(tmp_path)
    cli = ["sweep", str(spec_path), "--out", str(out), "--jobs", "1", "--no-progress"]
    assert main(cli) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "does not reproduce" in err[-1] and "Traceback" not in "".join(err)
    _tamper(out, probe["key"], rmse_mm=probe["rmse_mm"], status="tracking_lost")
    with pytest.raises(ConfigError, match="status 'ok', stored 'tracking_lost'"):
        run_campaign(spec, out, workers=1, progress=False)
    # a difference of rounding resumes; the row is kept as stored
    close = repr(rmse * (1 + REL_TOL / 100))
    _tamper(out, probe["key"], rmse_mm=close, status="ok")
    rows = run_campaign(spec, out, workers=1, progress=False)
    assert len(rows) == 18 and next(r for r in rows if r["key"] == probe["key"])["rmse_mm"] == close


def test_a_lost_episode_is_run_again_for_its_status_not_its_chaotic_numbers(tmp_path):
    spec = load_sweep_spec(Path(__file__).resolve().parents[1] / "examples" / "sweep.toml")
    out = tmp_path / "lost"
    (row,) = run_campaign(spec, out, workers=1, progress=False, limit=1)
    assert row["status"] == "tracking_lost"  # the first start pose of the sweep loses it
    _tamper(out, row["key"], rmse_mm=repr(2 * float(row["rmse_mm"])))  # another CPU's libm
    assert len(run_campaign(spec, out, workers=1, progress=False, limit=1)) == 2
    _tamper(out, row["key"], status="ok")
    with pytest.raises(ConfigError, match="status 'tracking_lost', stored 'ok'"):
        run_campaign(spec, out, workers=1, progress=False, limit=1)


def test_a_finished_or_older_folder_resumes(tmp_path):
    spec = SweepSpec(**{**SMALL, "poses": 1})
    out = tmp_path / "camp"
    rows = run_campaign(spec, out, workers=1, progress=False)
    # nothing left to run: nothing is appended, so nothing is run again to check
    _tamper(out, rows[0]["key"], rmse_mm="123.0")
    assert len(run_campaign(spec, out, workers=1, progress=False)) == len(rows)
    # a sweep.json written before made_by existed resumes, and gains it
    record = json.loads((out / "sweep.json").read_text())
    del record["made_by"]
    (out / "sweep.json").write_text(json.dumps(record))
    kept = [r for r in read_rows(out / "episodes.csv") if r["key"] != rows[0]["key"]]
    with (out / "episodes.csv").open("w", newline="") as fh:  # one episode left to run
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(kept)
    assert len(run_campaign(spec, out, workers=1, progress=False)) == len(rows)
    assert "made_by" in json.loads((out / "sweep.json").read_text())


def test_killed_campaign_resumes_without_duplicates_or_gaps(tmp_path):
    spec_path = _spec_file(tmp_path, duration=5.0, poses=10)
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "dmfftc",
        "sweep",
        str(spec_path),
        "--out",
        str(out),
        "--jobs",
        "1",
        "--no-progress",
        "--chunk",
        "1",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    path = out / "episodes.csv"
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until some rows are on disk, then kill hard
        if path.exists() and len(read_rows(path)) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = read_rows(path)
    assert 2 <= len(before) < 60
    assert main(["sweep", str(spec_path), "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    after = read_rows(path)
    keys = [r["key"] for r in after]
    assert len(keys) == len(set(keys)) == 60
    assert {e.key for e in episodes(load_sweep_spec(spec_path))} == set(keys)
    assert (out / "summary.md").exists() and (out / "rmse_by_subset.png").stat().st_size > 0
    with path.open() as fh:
        assert next(csv.reader(fh)) == list(FIELDS)


def test_summary_groups_by_fault_subset(tmp_path):
    rows = run_campaign(
        SweepSpec(**{**SMALL, "max_faults": 1}), tmp_path, workers=1, progress=False
    )
    summary = summarize(rows)
    assert [s["faults"] for s in summary] == ["3", "4", "5"]
    assert all(s["episodes"] == 3 for s in summary)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"poses": 0}, "sweep.poses"),
        ({"min_faults": 3, "max_faults": 1}, "min_faults"),
        ({"controllers": ["mpc"]}, "sweep.controllers"),
        ({"noise": [-1.0]}, "sweep.noise"),
        ({"fault_kind": "jam"}, "sweep.fault_kind"),
        ({"duration": -1.0}, "sweep.duration"),
        ({"colour": "red"}, "unknown key 'colour'"),
    ],
)
def test_spec_validation(tmp_path, over, match):
    with pytest.raises(ConfigError, match=match):
        load_sweep_spec(_spec_file(tmp_path, **over))


def test_fault_joint_outside_range_and_cli_exit_code(tmp_path, capsys):
    p = _spec_file(tmp_path, fault_joints=[7])
    with pytest.raises(ConfigError, match="joint 7 is outside 1..6"):
        episodes(load_sweep_spec(p))
    assert main(["sweep", str(p), "--out", str(tmp_path / "x")]) == 2
    assert "joint 7 is outside 1..6" in capsys.readouterr().err


def test_detect_campaign_records_the_detection_latency(tmp_path):
    spec = SweepSpec(
        name="d",
        base="paper-B",
        duration=4.0,
        min_faults=1,
        max_faults=1,
        fault_joints=(3,),
        poses=1,
        min_sigma=0.02,
        fault_start=2.0,
        detect=True,
    )
    (row,) = run_campaign(spec, tmp_path, workers=1, progress=False)
    # the controller was not told: the observer found θ3 within a few samples
    assert 0 < float(row["detection_latency_s"]) <= 0.005
    healthy = SweepSpec(**{**SMALL, "max_faults": 1, "fault_joints": (3,), "poses": 1})
    (row,) = run_campaign(healthy, tmp_path / "told", workers=1, progress=False)
    assert row["detection_latency_s"] == ""  # told, nothing to detect


def test_an_interrupted_process_campaign_cancels_its_queued_chunks(monkeypatch):
    """Ctrl-C / SIGTERM in `dmfftc sweep` (workers > 1): the process pool is shut down with
    its queued chunks cancelled, so only the running ones are waited for (before, the pool's
    context manager waited for every chunk of the campaign: the sweep seemed to ignore the
    signal)."""
    from concurrent.futures import Future

    from dmfftc.campaign import runner

    calls: dict[str, object] = {}

    class FakePool:
        def __init__(self, **kwargs):
            calls["init"] = kwargs

        def submit(self, fn, chunk, spec):
            fut: Future = Future()
            fut.set_result([{"chunk": len(chunk)}])
            return fut

        def shutdown(self, wait=True, cancel_futures=False):
            calls["shutdown"] = (wait, cancel_futures)

    monkeypatch.setattr(runner, "ProcessPoolExecutor", FakePool)
    rows = runner._executor_map([[1], [2, 3], [4]], None, 2, None, None)  # type: ignore[arg-type]
    first = next(iter(rows))
    assert first in ([{"chunk": 1}], [{"chunk": 2}])
    rows.close()  # what a KeyboardInterrupt at the consumer does to the generator
    assert calls["shutdown"] == (True, True)
