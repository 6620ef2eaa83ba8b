"""``dmfftc ros2-sim SCENARIO``: a simulated robot on the ROS 2 wire (a hardware stand-in).

Every gap φ of the scenario (or ``1/rate``) the node

1. applies the scenario's fault schedule at the simulated time (locks, degradations);
2. publishes ``sensor_msgs/JointState`` on ``/joint_states`` (joints by name, in
   *reverse* order, so a controller that matches by position fails visibly; the
   ``velocity`` field is the applied joint velocity) and the end-effector position as
   ``geometry_msgs/PointStamped`` on ``/end_effector``, through the scenario's sensor
   model (noise, camera rate and latency: the point's stamp is when its frame was taken);
3. waits for the command answering the sample (0.8 of a gap; ``--lockstep``: up to
   the command timeout, simulated time then follows the controller) and
   applies the newest ``std_msgs/Float64MultiArray`` from ``/<controller>/commands``
   (one value per joint in ``joints`` order) for the gap; with no command for
   ``command_timeout`` seconds it holds (zero velocity), as ros2_control does.

Stamps are wall-clock time (as ROS 2's); the loop is paced by the wall clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from cyclonedds.util import duration as dds_duration

from dmfftc.bridge import messages as msg
from dmfftc.bridge.wire import Endpoints
from dmfftc.errors import ConfigError
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["SimNode", "SimStats"]


@dataclass
class SimStats:
    """What the simulated robot did: steps, commands applied, gaps held."""

    steps: int = 0
    commands: int = 0
    held: int = 0
    late: int = 0
    stale_answers: int = 0
    bad_commands: int = 0


class SimNode:
    """The scenario's plant behind ROS 2 topics.

    Args:
        scenario: the scenario (plant, sensors, theta0, faults, dt).
        joints: joint names (default ``joint1 … jointn``), the command order.
        controller: commands are read from ``/<controller>/commands``.
        command_timeout: hold when the newest command is older than this [s].
        rate: step rate [Hz] (default ``1/scenario.dt``).
        joint_states, end_effector: topic names.
        lockstep: wait for the command answering each sample (up to
            ``command_timeout``) before stepping: simulated time follows the
            controller, as a simulator with ``use_sim_time`` does. A command whose
            layout label names an earlier sample's stamp (dmfftc's node writes it) is
            dropped as too late. Otherwise a command
            later than 0.8 of a gap applies from the next gap on (``stats.late``).
    """

    def __init__(
        self,
        scenario: ScenarioConfig,
        *,
        joints: Sequence[str] | None = None,
        controller: str = "dmfftc_controller",
        command_timeout: float = 0.1,
        rate: float | None = None,
        joint_states: str = "/joint_states",
        end_effector: str = "/end_effector",
        lockstep: bool = False,
    ) -> None:
        from dmfftc.simulation import make_plant

        self.scenario = scenario
        self.n = scenario.robot.n
        self.joints = tuple(joints) if joints else tuple(f"joint{i + 1}" for i in range(self.n))
        if len(self.joints) != self.n or len(set(self.joints)) != self.n:
            raise ConfigError(f"--joints must be {self.n} distinct names, got {list(self.joints)}")
        if not (math.isfinite(command_timeout) and command_timeout > 0):
            raise ConfigError(f"--command-timeout must be > 0 [s], got {command_timeout}")
        self.dt = scenario.dt if rate is None else 1.0 / rate
        self.command_timeout = command_timeout
        self.lockstep = lockstep
        self.plant = make_plant(scenario)
        self.schedule = scenario.schedule()
        self.ep = Endpoints()
        self._js = self.ep.writer(joint_states, msg.JointState, reliable=False, depth=1)
        self._ee = self.ep.writer(end_effector, msg.PointStamped, reliable=False, depth=1)
        self._cmd = self.ep.reader(f"/{controller}/commands", msg.Float64MultiArray, reliable=True)
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        self._waitset = WaitSet(self.ep.participant)
        self._waitset.attach(
            ReadCondition(self._cmd, SampleState.Any | ViewState.Any | InstanceState.Any)
        )
        self._newest = np.zeros(self.n)
        self._newest_time = -math.inf
        self._label = ""
        self.stats = SimStats()
        self._order = list(range(self.n))[::-1]

    def _publish(self, meas: object, velocity: np.ndarray, now: float) -> None:
        theta = np.asarray(meas.theta)  # type: ignore[attr-defined]
        position = np.asarray(meas.position)  # type: ignore[attr-defined]
        pt = meas.position_t  # type: ignore[attr-defined]
        t = meas.t  # type: ignore[attr-defined]
        lag = 0.0 if pt is None or t is None else t - pt  # a late camera's frame is older
        # the end-effector sample first: a controller wakes on the JointState
        self._ee.write(
            msg.PointStamped(
                header=msg.header(now - lag, "base_link"),
                point=msg.Point(*(float(x) for x in position[:3])),
            )
        )
        head = msg.header(now, "base_link")
        self._label = msg.stamp_label(head.stamp)
        self._js.write(
            msg.JointState(
                header=head,
                name=[self.joints[i] for i in self._order],
                position=[float(theta[i]) for i in self._order],
                velocity=[float(velocity[i]) for i in self._order],
            )
        )

    def _take_commands(self) -> bool:
        """Take the queued commands; True when one answers the current sample.

        A command labelled with an earlier sample's stamp (dmfftc's node writes the
        label) is late: in lockstep it is dropped; on the wall clock it becomes the newest
        command (applied if the current answer misses its deadline) but does not end the
        wait for the current answer. An unlabelled command answers the current sample.
        """
        got = False
        for sample in self._cmd.take(N=64):
            if not hasattr(sample, "data"):  # an InvalidSample: the writer went away
                continue
            dims = sample.layout.dim
            stale = bool(dims and dims[0].label and dims[0].label != self._label)
            if self.lockstep and stale:
                self.stats.stale_answers += 1  # the answer to an earlier sample: too late
                continue
            data = np.asarray(sample.data, dtype=float)
            if data.shape == (self.n,) and np.all(np.isfinite(data)):
                self._newest = data
                self._newest_time = time.monotonic()
                got = got or not stale
                self.stats.commands += 1
            else:
                self.stats.bad_commands += 1
        return got

    def run(self, duration: float = math.inf, stop: Callable[[], bool] | None = None) -> SimStats:
        """Step until ``duration`` [s] of simulated time or ``stop()``; return the stats."""
        meas = self.plant.reset(np.array(self.scenario.theta0))
        cmd, cmd_time = np.zeros(self.n), -math.inf
        condition = None
        start = time.monotonic()
        wall0 = time.time()
        k = 0
        while k * self.dt <= duration and not (stop is not None and stop()):
            t_sim = k * self.dt
            cond = self.schedule.condition(t_sim)
            key = tuple(np.asarray(c).tobytes() for c in cond)
            if key != condition:
                self.plant.set_faults(*cond)
                condition = key
            self._publish(meas, cmd, wall0 + t_sim)
            # the command answering this sample, if it comes within 0.8 of a gap (real
            # time) or within the command timeout (lockstep: simulated time waits)
            got = self._take_commands()
            if self.lockstep and time.monotonic() - cmd_time < self.command_timeout:
                deadline = cmd_time + self.command_timeout  # then the robot holds
            else:
                deadline = start + (k + 0.8) * self.dt
            while not got and (left := deadline - time.monotonic()) > 0:
                self._waitset.wait(dds_duration(microseconds=int(left * 1e6)))
                got = self._take_commands()
            if self._newest_time > cmd_time:  # the answer, or else a late one (wall clock)
                cmd, cmd_time = self._newest, self._newest_time
            if not got and cmd_time > -math.inf:
                self.stats.late += 1
            fresh = time.monotonic() - cmd_time <= self.command_timeout
            applied = cmd if fresh else np.zeros(self.n)
            if not fresh:
                self.stats.held += 1
                cmd = applied
            meas = self.plant.step(applied, self.dt)
            self.stats.steps += 1
            k += 1
            delay = start + k * self.dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -2 * self.dt:  # far behind (a loaded machine): no catch-up burst
                start -= delay
                if not self.lockstep:  # the stamps stay when the samples are taken; in
                    wall0 -= delay  # lockstep they are simulated time (k gaps)
        return self.stats
