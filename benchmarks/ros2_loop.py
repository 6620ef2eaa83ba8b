"""The ROS 2 bridge's loop over loopback: measurement-to-command latency and period jitter.

A robot stand-in in this process publishes ``JointState`` + ``PointStamped`` at 500 Hz
(a kinematic Jaco2 stepping with the commands it gets back) and times, for every sample,
the arrival of the command that answers it. Two controllers answer, one after the other:

* **echo** (the baseline): a node that answers each ``JointState`` with a zero
  ``Float64MultiArray`` at once: DDS transport and Python alone;
* **dmfftc ros2**: the controller node (paper-A: healthy Jaco2, 500 Hz, detection off).

Reported: the latency p50/p99 [ms] (robot's publish → the command's arrival, both hops),
the ratio to the echo baseline, and the period jitter of the commands (p99 of
|inter-arrival − 2 ms|). Each command is paired with the sample it answers by the stamp
in its layout label. Goal: p99 latency < 1 ms. ``--runs`` echo/node pairs run alternately
and the medians over runs are printed last. ``--realtime PRIO`` runs the robot, the echo
and the node SCHED_FIFO (the node's ``realtime_priority`` key): on a shared, loaded host
ordinary processes wait for the others' time slices. The machine may be shared and
loaded: the load average is printed; nothing here is a test.

    python benchmarks/ros2_loop.py [--seconds 10] [--rate 500] [--runs 3] [--realtime 10]
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from dmfftc.bridge import cdr  # noqa: E402
from dmfftc.bridge import messages as msg  # noqa: E402
from dmfftc.bridge.wire import Endpoints, set_realtime, use_loopback  # noqa: E402


def echo(seconds: float, priority: int = 0) -> None:
    """The baseline controller: a zero command for every JointState, at once.

    As lean as Python over DDS gets: one raw take, the stamp read at its fixed offset,
    a pre-built command (labelled with the stamp it answers) written raw.
    """
    from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.util import duration

    set_realtime(priority)
    ep = Endpoints()
    js = ep.reader("/joint_states", msg.JointState)
    cmd = ep.writer("/dmfftc_controller/commands", msg.Float64MultiArray)
    ws = WaitSet(ep.participant)
    ws.attach(ReadCondition(js, SampleState.Any | ViewState.Any | InstanceState.Any))
    print("dmfftc ros2 echo ready", file=sys.stderr, flush=True)
    end = time.monotonic() + seconds
    zero = np.zeros(6)
    encoder = cdr.CommandEncoder(6)
    wait = duration(milliseconds=10)
    while time.monotonic() < end:
        ws.wait(wait)
        buf, _, _ = cdr.take_newest(js)
        if buf is not None:
            sec, nanosec = struct.unpack_from("<iI", buf, 4)
            cdr.write_raw(cmd, encoder.encode(zero, cdr.stamp_label_of(sec, nanosec)))


def robot(seconds: float, rate: float, priority: int = 0) -> dict[str, float]:
    """Publish at ``rate`` and time each answer (after the first one, for ``seconds``).

    Each command is paired with the sample it answers by its label (the sample's stamp),
    so a late answer counts with its true latency (not as a quick answer to the next
    sample). ``missed``: no answer within 0.9 of a gap (the robot then keeps its newest
    command for the gap); ``unanswered``: never answered.
    """
    from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.util import duration

    from dmfftc.plant.kinematic import KinematicPlant
    from dmfftc.robot import jaco2
    from dmfftc.scenario import load_scenario

    theta0 = np.array(load_scenario("paper-A").theta0)
    plant = KinematicPlant(jaco2())
    meas = plant.reset(theta0)
    set_realtime(priority)
    ep = Endpoints()
    js = ep.writer("/joint_states", msg.JointState, reliable=False, depth=1)
    ee = ep.writer("/end_effector", msg.PointStamped, reliable=False, depth=1)
    cmds = ep.reader("/dmfftc_controller/commands", msg.Float64MultiArray, reliable=True, depth=64)
    ws = WaitSet(ep.participant)
    ws.attach(ReadCondition(cmds, SampleState.Any | ViewState.Any | InstanceState.Any))
    dt = 1.0 / rate
    names = [f"joint{i}" for i in range(1, 7)]
    sent_at: dict[str, float] = {}
    latency: list[float] = []
    arrivals: list[float] = []
    sent_count = missed = 0
    newest = np.zeros(6)
    start = None
    k = 0
    t0 = time.monotonic()
    while True:
        now = time.monotonic()
        if start is None and now - t0 > 120:
            raise SystemExit("no controller answered within 120 s")
        if start is not None and now - start > seconds:
            break
        stamp = time.time()
        head = msg.header(stamp)
        label = msg.stamp_label(head.stamp)
        ee.write(msg.PointStamped(head, msg.Point(*map(float, meas.position))))
        sent = time.perf_counter()
        js.write(msg.JointState(head, names, [float(x) for x in meas.theta]))
        if start is not None:
            sent_at[label] = sent
            sent_count += 1
        deadline = sent + 0.9 * dt
        answered = False
        while not answered and (left := deadline - time.perf_counter()) > 0:
            ws.wait(duration(microseconds=max(1, int(left * 1e6))))
            for buf, _ in cdr.take(cmds, 64):  # every queued answer, paired with its sample
                arrived = time.perf_counter()
                got_label, got = cdr.decode_command(buf)
                if got.shape == (6,) and np.all(np.isfinite(got)):
                    newest = got
                if start is None:
                    start = time.monotonic()  # timing starts at the first answer
                elif got_label in sent_at:
                    latency.append(arrived - sent_at.pop(got_label))
                    arrivals.append(arrived)
                answered = answered or got_label == label
        if start is not None and not answered:
            missed += 1
        meas = plant.step(newest, dt)
        k += 1
        sleep = t0 + k * dt - time.monotonic()
        if sleep > 0:
            time.sleep(sleep)
        elif sleep < -2 * dt:
            t0 -= sleep  # no catch-up burst
    lat = np.array(latency) * 1e3
    periods = np.diff(np.array(arrivals)) * 1e3
    jitter = np.abs(periods - 1e3 * dt)
    return {
        "samples": sent_count,
        "answered": len(latency),
        "missed": missed,
        "unanswered": sent_count - len(latency),
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p99_ms": float(np.percentile(lat, 99)),
        "latency_max_ms": float(lat.max()),
        "period_jitter_p50_ms": float(np.percentile(jitter, 50)),
        "period_jitter_p99_ms": float(np.percentile(jitter, 99)),
    }


def _controller(
    kind: str, tmp: Path, seconds: float, rate: float, priority: int
) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    if kind == "echo":
        args = [sys.executable, __file__, "--echo", str(seconds + 130)]
        args += ["--realtime", str(priority)]
    else:
        (tmp / "node.toml").write_text(
            f'scenario = "paper-A"\nrate = {rate}\ndetect = false\nmeasurement_timeout = 1.0\n'
            f"realtime_priority = {priority}\n"
        )
        args = [sys.executable, "-m", "dmfftc", "ros2", str(tmp / "node.toml"), "--json"]
    proc = subprocess.Popen(
        args, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    proc.stderr.readline()  # ready (after its warm-up)
    return proc


def _row(kind: str, r: dict[str, float], base: dict[str, float]) -> str:
    return (
        f"{kind:<14}{r['latency_p50_ms']:9.3f}{r['latency_p99_ms']:9.3f}"
        f"{r['latency_max_ms']:9.3f}{r['period_jitter_p50_ms']:9.3f}"
        f"{r['period_jitter_p99_ms']:9.3f}{int(r['missed']):8d}{int(r['unanswered']):8d}"
        f"{r['latency_p99_ms'] / base['latency_p99_ms']:10.2f}"
    )


_HEAD = (
    f"{'controller':<14}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'jit p50':>9}"
    f"{'jit p99':>9}{'missed':>8}{'unansw':>8}{'p99/echo':>10}"
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="timed seconds per controller")
    p.add_argument("--rate", type=float, default=500.0, help="robot rate [Hz]")
    p.add_argument("--runs", type=int, default=3, help="echo/dmfftc pairs, run alternately")
    p.add_argument(
        "--realtime",
        type=int,
        default=0,
        metavar="PRIO",
        help="run robot, echo and node SCHED_FIFO at PRIO (1-99; needs root): 0 off",
    )
    p.add_argument("--echo", type=float, help=argparse.SUPPRESS)
    args = p.parse_args()
    use_loopback()
    os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    if args.echo is not None:
        echo(args.echo, args.realtime)
        return
    kinds = ("echo", "dmfftc ros2")
    runs: list[dict[str, dict[str, float]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            load = os.getloadavg()[0]
            rows = {}
            for kind in kinds:
                proc = _controller(kind, Path(tmp), args.seconds, args.rate, args.realtime)
                try:
                    rows[kind] = robot(args.seconds, args.rate, args.realtime)
                finally:
                    if args.realtime:  # back to an ordinary process between runs
                        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
                    proc.terminate()
                    out, _ = proc.communicate(timeout=30)
                if kind != "echo":  # what the controller did: it must have tracked
                    node = json.loads(out.strip().splitlines()[-1])
                    keep = ("steps", "state", "status", "rmse_mm", "uncertain_gaps")
                    print("controller:", {k: node.get(k) for k in keep})
            print(f"\nrun {i + 1}: load average {load:.1f} → {os.getloadavg()[0]:.1f} (2 cores)")
            print(_HEAD)
            for kind in kinds:
                print(_row(kind, rows[kind], rows["echo"]))
            runs.append(rows)
    medians = {
        kind: {key: float(np.median([r[kind][key] for r in runs])) for key in runs[0][kind]}
        for kind in kinds
    }
    print(
        f"\n{args.rate:g} Hz over loopback, {args.seconds:g} s per controller, medians over "
        f"{args.runs} run(s), SCHED_FIFO {args.realtime or 'off'} (the machine may be shared):"
    )
    print(_HEAD)
    for kind in kinds:
        print(_row(kind, medians[kind], medians["echo"]))
    goal = medians["dmfftc ros2"]["latency_p99_ms"] < 1.0
    print(f"\ngoal p99 < 1 ms (median over runs): {'met' if goal else 'NOT met'}")
    print(json.dumps({"runs": runs, "medians": medians}))


if __name__ == "__main__":
    main()
