"""Drive a simulated arm from one's own loop with the public runtime (docs/runtime.md)."""

import numpy as np

import dmfftc

robot = dmfftc.jaco2()  # the "hardware": the controller never sees its model
arm = dmfftc.SensedPlant(
    dmfftc.KinematicPlant(robot), dmfftc.SensorConfig(joint_noise=1e-6, position_noise=1e-6)
)
limits = dmfftc.JointLimits([f"j{i + 1}" for i in range(robot.n)], robot.lower, robot.upper, 1.0)
ctrl = dmfftc.Controller(limits, dt=1e-3, joint_noise=1e-6, position_noise=1e-6)

meas = arm.reset(np.array(dmfftc.get_scenario("paper-B").theta0))
ctrl.start(meas)  # no J0: the first steps babble
while ctrl.state == "babbling":
    meas = arm.step(ctrl.step(meas), 1e-3)
center, errors = meas.position.copy(), []
ctrl.set_known_faults(locked=[3])  # joint 3 fails; the caller knows it
arm.set_faults(np.arange(robot.n) == 2, np.full(robot.n, np.inf))
for k in range(3000):  # a 2 cm circle in 3 s
    w, t = 2 * np.pi / 3, k * 1e-3
    r_d = center + 0.02 * np.array([np.cos(w * t) - 1, np.sin(w * t), 0])
    v_d = 0.02 * w * np.array([-np.sin(w * t), np.cos(w * t), 0])
    meas = arm.step(ctrl.step(meas, dmfftc.Target(r_d, v_d)), 1e-3)
    errors.append(np.linalg.norm(arm.true_measurement.position - r_d))
rmse = 1e3 * np.sqrt(np.mean(np.square(errors)))
print(f"state {ctrl.state}, status {ctrl.health.status}, RMSE {rmse:.3f} mm")
