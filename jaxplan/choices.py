"""The named choices of jaxplan's settings, in a module that imports nothing heavy (the command
line builds its parser, and answers ``--help``, without importing JAX)."""

MODES = ("one-step", "two-step")
"""Planning modes: the whole task as one trajectory, or the classical pick plan then place plan."""
BACKENDS = ("c", "mjx", "warp")
"""Rollout backends of the simulated execution: MuJoCo's C ``mujoco.rollout``, MJX, or MuJoCo
Warp."""
DEVICES = ("cpu", "gpu")
"""Where JAX runs."""
AXES = ("seeds", "solver", "waypoints", "interp")
"""What ``jaxplan sweep`` varies: the seed count, the inner solver, the number of waypoints, the
collision check points between waypoints (``PlanConfig.problem.interp_points``)."""
STUDY_AXES = ("grasp-speed",)
"""What ``jaxplan sweep`` also studies, beside ``AXES``: the palm's speed at the pick of one-step
plans (``jaxplan.grasp_speed``: each task planned once, its candidates executed at every speed)."""
SOLVERS = ("gauss-newton", "lbfgs")
"""Inner solvers of the augmented-Lagrangian SQP."""
