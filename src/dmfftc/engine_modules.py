"""The modules whose kernels are compiled into the fast engine's loop.

numba invalidates its cache of a function when the function's own file changes, not when a
callee's does, so a change in one of these flushes the engine's cached kernels
(:func:`dmfftc.kernel_cache.refresh_kernel_cache`, called by :mod:`dmfftc.engine_episode`).
"""

from __future__ import annotations

__all__ = ["KERNEL_MODULES"]

#: The modules, by import name.
KERNEL_MODULES = (
    "dmfftc.kernel_options",
    "dmfftc.robot",
    "dmfftc.task",  # the pose task's plant step (pose_vector)
    "dmfftc.controller",
    "dmfftc.estimator.zeroing",
    "dmfftc.estimator.broyden",
    "dmfftc.estimator.rls",
    "dmfftc.estimator.kalman",  # kalman_update, and rls_update's helpers
    "dmfftc.estimator.kalman_hessian",
    "dmfftc.solver.base",
    "dmfftc.solver.lvi",
    "dmfftc.solver.lvi_unrolled",
    "dmfftc.solver.exact",
    "dmfftc.solver.exact_kernel",
    "dmfftc.solver.exact_parts",
    "dmfftc.solver.exact_line_search",
    "dmfftc.engine_sensors",
    "dmfftc.engine_fused",
    "dmfftc.detector_zones",
    "dmfftc.engine_detect",
    "dmfftc.engine_settle",
    "dmfftc.engine_glue",
    "dmfftc.engine_plain",
    "dmfftc.objective.kernels",
    "dmfftc.observer",
    "dmfftc.observer_kernel",
    "dmfftc.displacement_prune",  # the displacement scan compiled into the loop
    "dmfftc.estimator.fused_kernels",
    "dmfftc.estimator.fused_axis",
    "dmfftc.estimator.joint_filter",
    "dmfftc.estimator.revolute",
    "dmfftc.runtime.guard",
    "dmfftc.runtime.safety",
    "dmfftc.pseudoinverse",
)
