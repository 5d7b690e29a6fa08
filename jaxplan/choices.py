"""The named choices of jaxplan's settings, in a module that imports nothing heavy (the command
line builds its parser, and answers ``--help``, without importing JAX)."""

MODES = ("one-step", "two-step")
"""Planning modes: the whole task as one trajectory, or the classical pick plan then place plan."""
BACKENDS = ("c", "mjx")
"""Rollout backends of the simulated execution: MuJoCo's C ``mujoco.rollout``, or MJX."""
DEVICES = ("cpu", "gpu")
"""Where JAX runs."""
AXES = ("seeds", "solver", "waypoints", "interp")
"""What ``jaxplan sweep`` varies: the seed count, the inner solver, the number of waypoints, the
collision check points between waypoints (``PlanConfig.problem.interp_points``)."""
SOLVERS = ("gauss-newton", "lbfgs")
"""Inner solvers of the augmented-Lagrangian SQP."""
