"""The ROS 2 bridge's loop over loopback: measurement-to-command latency and period jitter.

A robot stand-in in this process publishes ``JointState`` + ``PointStamped`` at 500 Hz
(a kinematic Jaco2 stepping with the commands it gets back) and times, for every sample,
the arrival of the command that answers it. Two controllers answer, one after the other:

* **echo** (the baseline): a node that answers each ``JointState`` with a zero
  ``Float64MultiArray`` at once: DDS transport and Python alone;
* **dmfftc ros2**: the controller node (paper-A: healthy Jaco2, 500 Hz, detection off).

Reported: the latency p50/p99 [ms] (robot's publish → the command's arrival, both hops),
the ratio to the echo baseline, and the period jitter of the commands (p99 of
|inter-arrival − 2 ms|). Goal: p99 latency < 1 ms. The machine may be shared and loaded:
the load average is printed; nothing here is a test.

    python benchmarks/ros2_loop.py [--seconds 10] [--rate 500]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from dmfftc.bridge import messages as msg  # noqa: E402
from dmfftc.bridge.wire import Endpoints, use_loopback  # noqa: E402


def echo(seconds: float) -> None:
    """The baseline controller: a zero command for every JointState, at once."""
    from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.util import duration

    ep = Endpoints()
    js = ep.reader("/joint_states", msg.JointState)
    cmd = ep.writer("/dmfftc_controller/commands", msg.Float64MultiArray)
    ws = WaitSet(ep.participant)
    ws.attach(ReadCondition(js, SampleState.Any | ViewState.Any | InstanceState.Any))
    print("dmfftc ros2 echo ready", file=sys.stderr, flush=True)
    end = time.monotonic() + seconds
    zero = msg.float64_multi_array(np.zeros(6))
    while time.monotonic() < end:
        ws.wait(duration(milliseconds=10))
        if [s for s in js.take(N=16) if hasattr(s, "name")]:
            cmd.write(zero)


def robot(seconds: float, rate: float) -> dict[str, float]:
    """Publish at ``rate`` and time each answer (after the first one, for ``seconds``)."""
    from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.util import duration

    from dmfftc.plant.kinematic import KinematicPlant
    from dmfftc.robot import jaco2
    from dmfftc.scenario import load_scenario

    theta0 = np.array(load_scenario("paper-A").theta0)
    plant = KinematicPlant(jaco2())
    meas = plant.reset(theta0)
    ep = Endpoints()
    js = ep.writer("/joint_states", msg.JointState, reliable=False, depth=1)
    ee = ep.writer("/end_effector", msg.PointStamped, reliable=False, depth=1)
    cmds = ep.reader("/dmfftc_controller/commands", msg.Float64MultiArray, reliable=True)
    ws = WaitSet(ep.participant)
    ws.attach(ReadCondition(cmds, SampleState.Any | ViewState.Any | InstanceState.Any))
    dt = 1.0 / rate
    names = [f"joint{i}" for i in range(1, 7)]
    latency: list[float] = []
    arrivals: list[float] = []
    answered = missed = 0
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
        ee.write(msg.PointStamped(msg.header(stamp), msg.Point(*map(float, meas.position))))
        sent = time.perf_counter()
        js.write(msg.JointState(msg.header(stamp), names, [float(x) for x in meas.theta]))
        deadline = sent + 0.9 * dt
        got = None
        while got is None and (left := deadline - time.perf_counter()) > 0:
            ws.wait(duration(microseconds=max(1, int(left * 1e6))))
            for s in cmds.take(N=16):
                if hasattr(s, "data"):
                    got = np.asarray(s.data)
        if got is not None:
            arrived = time.perf_counter()
            if start is None:
                start = time.monotonic()  # timing starts at the first answer
            else:
                latency.append(arrived - sent)
                arrivals.append(arrived)
                answered += 1
            if got.shape == (6,) and np.all(np.isfinite(got)):
                meas = plant.step(got, dt)
        elif start is not None:
            missed += 1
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
        "samples": answered + missed,
        "answered": answered,
        "missed": missed,
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p99_ms": float(np.percentile(lat, 99)),
        "latency_max_ms": float(lat.max()),
        "period_jitter_p50_ms": float(np.percentile(jitter, 50)),
        "period_jitter_p99_ms": float(np.percentile(jitter, 99)),
    }


def _controller(kind: str, tmp: Path, seconds: float, rate: float) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    if kind == "echo":
        args = [sys.executable, __file__, "--echo", str(seconds + 130)]
    else:
        (tmp / "node.toml").write_text(
            f'scenario = "paper-A"\nrate = {rate}\ndetect = false\nmeasurement_timeout = 1.0\n'
        )
        args = [sys.executable, "-m", "dmfftc", "ros2", str(tmp / "node.toml"), "--json"]
    proc = subprocess.Popen(
        args, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    proc.stderr.readline()  # ready (after its warm-up)
    return proc


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="timed seconds per controller")
    p.add_argument("--rate", type=float, default=500.0, help="robot rate [Hz]")
    p.add_argument("--echo", type=float, help=argparse.SUPPRESS)
    args = p.parse_args()
    use_loopback()
    os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    if args.echo is not None:
        echo(args.echo)
        return
    print(f"load average before: {os.getloadavg()}  (2 cores, shared)")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("echo", "dmfftc ros2"):
            proc = _controller(kind, Path(tmp), args.seconds, args.rate)
            try:
                rows[kind] = robot(args.seconds, args.rate)
            finally:
                proc.terminate()
                out, _ = proc.communicate(timeout=30)
            if kind != "echo":  # what the controller did: it must have tracked
                node = json.loads(out.strip().splitlines()[-1])
                keep = ("steps", "state", "status", "rmse_mm")
                print("controller:", {k: node[k] for k in keep})
    print(f"load average after:  {os.getloadavg()}")
    base = rows["echo"]
    print(f"\n{args.rate:g} Hz over loopback, {args.seconds:g} s per controller")
    print(
        f"{'controller':<14}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'jit p50':>9}"
        f"{'jit p99':>9}{'missed':>8}{'p50/echo':>10}"
    )
    for kind, r in rows.items():
        print(
            f"{kind:<14}{r['latency_p50_ms']:9.3f}{r['latency_p99_ms']:9.3f}"
            f"{r['latency_max_ms']:9.3f}{r['period_jitter_p50_ms']:9.3f}"
            f"{r['period_jitter_p99_ms']:9.3f}{r['missed']:8d}"
            f"{r['latency_p50_ms'] / base['latency_p50_ms']:10.2f}"
        )
    goal = rows["dmfftc ros2"]["latency_p99_ms"] < 1.0
    print(f"\ngoal p99 < 1 ms: {'met' if goal else 'NOT met'}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
