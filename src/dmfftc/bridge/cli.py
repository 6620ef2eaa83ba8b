"""The ``ros2`` and ``ros2-sim`` subcommands (wired into :mod:`dmfftc.cli`)."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from pathlib import Path
from typing import Any

from dmfftc.errors import BackendNotInstalledError, ConfigError

__all__ = ["add_parsers", "cmd_ros2", "cmd_ros2_sim"]

ROS2_HINT = "pip install 'dmfftc[ros2]'"


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return value


def add_parsers(sub: Any) -> None:
    """Add ``ros2`` and ``ros2-sim`` to the ``dmfftc`` subparsers."""
    node = sub.add_parser("ros2", help="run the controller as a ROS 2 node (Cyclone DDS)")
    node.add_argument("config", type=Path, help="node configuration (.toml, see docs/ros2.md)")
    node.add_argument("--record", type=Path, help="write the topics to this .mcap file")
    node.add_argument("--json", action="store_true", help="print a JSON summary at the end")
    sim = sub.add_parser("ros2-sim", help="a simulated robot on ROS 2 topics (hardware stand-in)")
    sim.add_argument("scenario", help="scenario name or .toml (plant, sensors, faults)")
    sim.add_argument("--rate", type=_positive, help="step rate [Hz] (default: 1/dt)")
    sim.add_argument("--duration", type=_positive, help="simulated seconds (default: forever)")
    sim.add_argument(
        "--command-timeout",
        type=_positive,
        default=0.1,
        help="hold when no command came for this long [s] (default 0.1)",
    )
    sim.add_argument(
        "--controller", default="dmfftc_controller", help="reads /<controller>/commands"
    )
    sim.add_argument("--joints", help="comma-separated joint names (default joint1..n)")
    sim.add_argument(
        "--lockstep",
        action="store_true",
        help="wait for each command (up to the timeout): simulated time follows the controller",
    )
    sim.add_argument("--json", action="store_true", help="print a JSON summary at the end")


def _need_dds() -> None:
    import importlib.util

    if importlib.util.find_spec("cyclonedds") is None:
        raise BackendNotInstalledError(f"the ROS 2 bridge needs 'cyclonedds': {ROS2_HINT}")


def _stopper() -> Any:
    stopped = {"flag": False}

    def handler(signum: int, frame: Any) -> None:
        stopped["flag"] = True

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return lambda: stopped["flag"]


def cmd_ros2(args: argparse.Namespace) -> int:
    """``dmfftc ros2 CONFIG.toml [--record FILE.mcap]``."""
    _need_dds()
    from dmfftc.bridge.config import load_node_config
    from dmfftc.bridge.node import ControllerNode

    config = load_node_config(args.config)
    if args.record is not None and args.record.suffix != ".mcap":
        raise ConfigError(f"--record must name a .mcap file, got '{args.record}'")
    recorder = None
    if args.record is not None:
        from dmfftc.recording import Recorder

        recorder = Recorder(args.record, joints=config.joints, controller=config.controller)
    node = ControllerNode(config, recorder=recorder)
    print(
        f"dmfftc ros2: {len(config.joints)} joints, commands on {config.commands_topic}, "
        f"status on {config.topics.status}",
        file=sys.stderr,
        flush=True,
    )
    try:
        stats = node.run(stop=_stopper())
    finally:
        if recorder is not None:
            recorder.close()
    errors = stats.errors[len(stats.errors) // 10 :]
    rms = math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else math.nan
    summary = {
        "steps": stats.steps,
        "refused": stats.refused,
        "uncertain_gaps": stats.uncertain_gaps,
        "stale": stats.stale,
        "state": str(node.ctrl.state),
        "status": str(node.ctrl.health.status),
        "reason": str(node.ctrl.health.reason),
        "warnings": [str(w) for w in node.ctrl.health.warnings],
        "rmse_mm": 1e3 * rms,
        "max_error_mm": 1e3 * max(errors, default=math.nan),
        "events": [str(e) for e in node.ctrl.events],
    }
    print(json.dumps(summary) if args.json else " ".join(f"{k}={v}" for k, v in summary.items()))
    return 1 if stats.stale else 0


def cmd_ros2_sim(args: argparse.Namespace) -> int:
    """``dmfftc ros2-sim SCENARIO``."""
    _need_dds()
    from dmfftc.bridge.sim import SimNode
    from dmfftc.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    joints = [j.strip() for j in args.joints.split(",")] if args.joints else None
    node = SimNode(
        scenario,
        joints=joints,
        controller=args.controller,
        command_timeout=args.command_timeout,
        rate=args.rate,
        lockstep=args.lockstep,
    )
    print(
        f"dmfftc ros2-sim: {scenario.name} at {1 / node.dt:g} Hz, joints {list(node.joints)}",
        file=sys.stderr,
        flush=True,
    )
    stats = node.run(duration=args.duration or math.inf, stop=_stopper())
    summary = {
        "steps": stats.steps,
        "commands": stats.commands,
        "held": stats.held,
        "late": stats.late,
        "stale_answers": stats.stale_answers,
        "bad_commands": stats.bad_commands,
    }
    print(json.dumps(summary) if args.json else " ".join(f"{k}={v}" for k, v in summary.items()))
    return 0
