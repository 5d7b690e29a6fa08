"""Planner settings, composed by concern: the problem's shape, seeding, the solver, verification
and execution, each a small frozen dataclass that ``plan()`` takes inside one ``PlanConfig``.

``PlanConfig().replace(interp_points=3, grasp_speed=0.02)`` changes settings by their flat names
(each name belongs to one layer); ``PlanConfig.to_record()`` is the flat record that result files
store and that keys the trials of resumable experiments; ``PlanConfig.from_record`` reads it back
(also the records of runs made before the layers existed: their names are the same).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .errors import ConfigurationError
from .results import jsonable
from .solver import SolverConfig

# --------------------------------------------------------------------------- execution defaults

GRASP_SPEED = 0.01
"""Default one-step bound on the palm speed at the pick [m/s], chosen by the grasp-speed study
(``jaxplan sweep grasp-speed``, ``jaxplan.grasp_speed``; ``results/sweep_grasp_speed_*``): the
fastest speed whose share of executable candidates stays within one point of the slowest
speed's (0.005 m/s) on the 22 random and varied tasks studied on the GPU; from 0.02 m/s on a
candidate of each set failed (the palm lifting while the pads closed, the object was set down
2.3 cm from the place target). The gripper needs up to ``CLOSE_TIME_S`` to close and grip, and the timing bounds the speed
at the pick waypoint only, so the palm keeps accelerating while the pads close: on a hand-made
path an unbounded grasp pushes the object
(``tests/test_rollout.py::test_grasp_too_fast_to_hold_fails_and_is_not_selected``)."""
CLOSE_TIME_S = 0.5
"""Time the gripper needs to close on an object from open and build up its grip [s] (the
two-step dwell at the pick): on the default scene's pick both pads touch the object and the
gripper motor has stopped (the grip is built) within it, in MuJoCo
(``tests/test_rollout.py::test_gripper_closes_and_grips_within_the_two_step_dwell``)."""
OPEN_TIME_S = 0.4
"""Time the gripper needs to open off a held object [s]: the robot holds still at the place."""
SETTLE_TIME_S = 0.6
"""Extra simulated time after the place is complete, to check that the object is at rest [s]."""

# --------------------------------------------------------------------------- solver defaults

TRAJECTORY_SOLVER = SolverConfig(
    outer_iterations=6,
    inner_iterations=15,
    pose_penalty=1000.0,
    collision_penalty=1e4,
    penalty_growth=3.0,
    stop_fraction=0.5,
)
"""Default trajectory solver settings (at most 6 x 15 iterations; chosen on the default scene,
where 5 x 10 left more seeds unconverged; ``jaxplan sweep`` measures such choices). A task's
seeds stop once half of them are usable (``SolverConfig.stop_fraction``): the verification
checks 16 candidates at most and the simulation 8."""
IK_SOLVER = SolverConfig(
    outer_iterations=5, inner_iterations=8, pose_penalty=1000.0, stop_fraction=0.5
)
"""Default IK solver settings: all restarts of a pose (every grasp's) are one group, which stops
once half of them are usable (the seeds draw 16 pairs from them)."""


@dataclasses.dataclass(frozen=True)
class ProblemConfig:
    """The shape of the trajectory problem."""

    num_waypoints: int = 10
    """One-step: T, the number of waypoints after the start."""
    pick_waypoint: int = 5
    """One-step: the waypoint with the pick pose (the place pose is at T)."""
    two_step_waypoints: int = 5
    """Two-step: waypoints of each of the two plans."""
    interp_points: int = 5
    """Collision check points between consecutive waypoints (besides the waypoints); 5 from
    ``jaxplan sweep interp`` (``results/sweep_interp_cpu``: 2 loses a task, 8 gains none)."""
    coarse_interp_points: int | None = 2
    """A coarse first round: every task's seeds are solved first with this many check points
    between waypoints (fewer rows, a quicker solve), and a task that no coarse seed plans
    (none verified; with simulation, none executable) is planned again from the same seeds at
    ``interp_points``, then with new seeds (``SeedingConfig.rounds``) as without it; so every
    task that the fine check points plan is planned. Used when fewer than ``interp_points``;
    None: no coarse round (the plans before it). At 2 alone (no fine round after it) 8 random
    tasks executed as with 5 (``results/bench_execution_random8_interp2.json``), but 2 of 19
    hard varied tasks were lost in one-step
    (``results/bench_execution_varied_hard19_interp2.json``)."""
    pre_poses: bool = True
    """Constrain the waypoints before the pick and the place to the pre-grasp and pre-place
    poses (``jaxplan.grasps``), so the hand closes in on the object, and carries it into the
    rack, on short straight moves. Without them the hand turns on the final approach and
    knocks the object in simulation (``jaxplan.rollout``)."""
    margin: float = 0.005
    """Collision margin of the sphere model [m] (the spheres themselves are conservative)."""
    sweep: int = 1
    """1: the straight path of every sphere between neighbouring check points is kept clear of
    the obstacles, by a lower bound on its clearance there (``jaxplan.problem.swept_bound``),
    so that a large motion between check points cannot cut through an obstacle between them
    (on the harder varied tasks the verification found hand and carried object 0.2-1.6 mm into
    a neighbouring grocery after such a motion, the sphere model 4 cm deep between check points
    that were clear by the margin); 0: the check points alone (results before it)."""
    weights: tuple[float, ...] | None = None
    """Per-joint weights of the joint-step cost (default: all 1, the paper's plain sum)."""
    tilt_limit_deg: float = 15.0
    """Largest tilt of the carried object from its start-vertical axis while it is carried
    [deg]: a constraint of the problem, checked by verification and simulation."""
    carried_spheres: int = 16
    """The carried object's spheres are padded (repeated) to a multiple of this, so that
    objects of different shapes share one compiled problem."""
    obstacle_slots: int = 24
    """The scene's obstacles are padded (with inactive ones) to a multiple of this, so that
    scenes with other obstacles share one compiled problem: the default scene has 18, its
    perceived model 9, both plan in 24 slots."""


@dataclasses.dataclass(frozen=True)
class SeedingConfig:
    """How the seeds are made: IK of the pick and place poses, then noisy interpolation."""

    ik_restarts: int = 16
    """IK restarts per grasp and target (8 grasps: 128 IK problems per pose). 16, not the 32 of
    earlier revisions: the IK phase of a warm default plan 0.83-0.88 s on the 2-core CPU
    (``results/bench_plan_cpu_tasks100_ik16.json``), with as many verified plans on 100 random
    tasks (95 of 100 in each mode); 12 lost two of them in two-step (see the README)."""
    pairing: str = "nearest"
    """How a seed's place IK solution is paired with its pick solution: ``nearest`` (one of
    the three closest in the arm joints: the carrying segment turns the wrist least) or
    ``random``."""
    grasps: int = 8
    """Grasps planned for: the best ranked ones (``jaxplan.grasps``), repeated cyclically when a
    task has fewer, so that every task has the same shapes and nothing recompiles."""
    noise: tuple[float, ...] = (0.03, 0.03, 0.1, 0.03, 0.1, 0.1, 0.1, 0.1)
    """Std of the Gaussian noise added to seed waypoints, per joint [m, rad]."""
    ik_solver: SolverConfig = dataclasses.field(default_factory=lambda: IK_SOLVER)
    """IK solver settings."""
    coarse_ik_stop_fraction: float | None = 0.25
    """The coarse round's IK (``ProblemConfig.coarse_interp_points``) stops once this fraction
    of a pose's restarts is usable, instead of ``ik_solver``'s (half): on the 2-core CPU the
    IK phase 0.72 s against 1.05 s, the same 60 random one-step tasks planned
    (``results/bench_settings_coarse_ik_one_step.json``); a task that the coarse round does not
    plan gets the full IK in the fine round, from the same seed. None: the coarse round's IK
    is ``ik_solver``'s (the plans before it)."""
    rounds: int = 2
    """Rounds of seeds: a task that no seed of a round plans (no executable plan; without
    simulation, no verified one) is planned again with new seeds, up to this many rounds in
    all, as a robot would replan; its planning time includes every round. The coarse round
    (``ProblemConfig.coarse_interp_points``), where there is one, comes before these."""


@dataclasses.dataclass(frozen=True)
class VerificationConfig:
    """MuJoCo's check of converged seeds (and of the fallback's) on the real geometry
    (``jaxplan.verify``)."""

    candidates: int = 16
    """Converged seeds checked: the cheapest, at most this many, until one passes; with
    simulation also the quickest (by timed motion), at most this many; two-step also checks at
    most this many pick plans on their own."""
    resolution: float = 0.005
    """Largest motion of any point of the robot (or carried object) between two checked
    samples [m]."""
    fallback_clearance: float | None = 0.005
    """When no converged seed gives a plan, the seeds that reach their poses (pose errors within
    the solver's tolerances) but that the sphere model leaves short of clear are verified
    instead, on the real geometry with every pair that may not touch at least this far apart
    [m]: the problem's margin checked exactly where the conservative spheres could not show
    it. Each round of seeds tries them before the next round
    (``SeedingConfig.rounds``). None: converged seeds only (the results before it)."""


@dataclasses.dataclass(frozen=True)
class ExecutionConfig:
    """Timing and simulated execution of the verified seeds (``jaxplan.execution``,
    ``jaxplan.rollout``)."""

    simulate: bool = True
    """Time-parameterise and simulate the verified seeds and return the fastest executable one;
    False: return the cheapest verified seed, unsimulated (faster; its timed execution is then
    unchecked)."""
    candidates: int = 8
    """Verified seeds simulated: the quickest by their timed motion, at most this many, plus
    the cheapest verified seed if it is not among them."""
    simulate_all: bool = False
    """False: the candidates are simulated quickest first, in rounds as wide as the backend
    runs at once (the C backend's threads; MJX: all in one), until a round holds an executable
    one: the plan returned is the same as with every candidate simulated (the quickest
    executable one), the slower candidates of later rounds are left unsimulated (no verdict).
    True: every candidate is simulated (studies that compare them)."""
    backend: str | None = None
    """Rollout backend: ``c`` (``mujoco.rollout``), ``mjx`` or ``warp``; default (None): ``c`` on every
    device (``rollout.DEFAULT_BACKEND``: the faster at the counts a plan simulates)."""
    grasp_speed: float = GRASP_SPEED
    """One-step: the largest palm speed at the pick [m/s]."""
    dwell_s: float = CLOSE_TIME_S
    """Two-step: standing time at the pick while the gripper closes [s]."""
    limit_scale: float = 1.0
    """The timing's velocity and acceleration limits: the robot's planner limits times this."""
    monotone_retry: bool = True
    """When a round of simulated candidates holds no executable one, execute the same seeds
    again on the shape-preserving spline (``execution.build_executions``' ``monotone``: no
    joint overshoots a knot, on ``timing.MONOTONE_KNOTS_PER_SEGMENT`` knots per segment), whose
    path keeps closer to the verified straight segments where a short one meets a long one;
    the C2 spline, smoother and mostly quicker, stays the first choice. False: the C2 spline
    only (the plans before)."""


_FLAT: dict[str, tuple[str | None, str]] = {
    **{f.name: ("problem", f.name) for f in dataclasses.fields(ProblemConfig)},
    **{f.name: ("seeding", f.name) for f in dataclasses.fields(SeedingConfig)},
    "verify_candidates": ("verification", "candidates"),
    "verify_resolution": ("verification", "resolution"),
    "fallback_clearance": ("verification", "fallback_clearance"),
    "simulate": ("execution", "simulate"),
    "simulate_candidates": ("execution", "candidates"),
    "simulate_all": ("execution", "simulate_all"),
    "backend": ("execution", "backend"),
    "grasp_speed": ("execution", "grasp_speed"),
    "dwell_s": ("execution", "dwell_s"),
    "limit_scale": ("execution", "limit_scale"),
    "monotone_retry": ("execution", "monotone_retry"),
    "solver": (None, "solver"),
}
"""Flat setting name -> (layer, field); ``solver`` is a field of ``PlanConfig`` itself."""
_SOLVER_LATER = {"stop_fraction": 1.0, "pose_correction": False, "carry_linearisation": True}
"""``SolverConfig`` fields added after records were written, with the value that a record
without them means (it is left out of a record that has it, so old trial keys stay);
``carry_linearisation`` changes no result, so records before it mean its default."""

_BEFORE = {
    "sweep": 0,
    "coarse_interp_points": None,
    "coarse_ik_stop_fraction": None,
    "rounds": 1,
    "simulate_all": True,
    "fallback_clearance": None,
    "monotone_retry": False,
}
"""Flat names added later whose default changed what a plan does: a record without one means
this value (the runs before it), and one that has it leaves it out at this value."""

_LATER = {
    "verify_resolution",
    "grasp_speed",
    "dwell_s",
    "limit_scale",
    "tilt_limit_deg",
    "grasps",
    "carried_spheres",
    "obstacle_slots",
    "pairing",
}
"""Flat names added after results were first recorded: a record holds them only where they
differ from the default, so that the trial keys of earlier runs stay the same."""


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Every planner setting, by concern (host-side; the solvers' own settings are
    ``SolverConfig`` pytrees)."""

    problem: ProblemConfig = dataclasses.field(default_factory=ProblemConfig)
    seeding: SeedingConfig = dataclasses.field(default_factory=SeedingConfig)
    solver: SolverConfig = dataclasses.field(default_factory=lambda: TRAJECTORY_SOLVER)
    """Trajectory solver settings."""
    verification: VerificationConfig = dataclasses.field(default_factory=VerificationConfig)
    execution: ExecutionConfig = dataclasses.field(default_factory=ExecutionConfig)

    def replace(self, **settings: Any) -> PlanConfig:
        """A copy with settings changed by their flat names (``setting_names()``)."""
        unknown = sorted(set(settings) - set(_FLAT))
        if unknown:
            raise ConfigurationError(f"unknown plan setting(s) {unknown}; valid: {sorted(_FLAT)}")
        out = self
        for name, value in settings.items():
            layer, field = _FLAT[name]
            if layer is None:
                out = dataclasses.replace(out, **{field: value})
            else:
                inner = dataclasses.replace(getattr(out, layer), **{field: value})
                out = dataclasses.replace(out, **{layer: inner})
        return out

    def get(self, name: str) -> Any:
        """A setting by its flat name."""
        if name not in _FLAT:
            raise ConfigurationError(f"unknown plan setting {name!r}; valid: {sorted(_FLAT)}")
        layer, field = _FLAT[name]
        return getattr(self if layer is None else getattr(self, layer), field)

    def to_record(self) -> dict[str, Any]:
        """The flat record (setting name -> value; the solvers as nested dicts), JSON-ready."""
        default = PlanConfig()
        out = {}
        for name in _FLAT:
            value = self.get(name)
            if name in _LATER and value == default.get(name):
                continue
            if name in _BEFORE and value == _BEFORE[name]:
                continue
            out[name] = jsonable(value)
            if isinstance(value, SolverConfig):
                for field, before in _SOLVER_LATER.items():
                    if out[name].get(field) == before:
                        del out[name][field]
        return out

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> PlanConfig:
        """A config from a flat record (``to_record``'s, or one written before the layers)."""
        settings = {**_BEFORE, **record}
        for name in ("solver", "ik_solver"):
            if isinstance(settings.get(name), dict):
                settings[name] = SolverConfig(**{**_SOLVER_LATER, **settings[name]})
        for name in ("weights", "noise"):
            if isinstance(settings.get(name), list):
                settings[name] = tuple(settings[name])
        return cls().replace(**settings)


def setting_names() -> tuple[str, ...]:
    """Every flat setting name that ``PlanConfig.replace`` accepts."""
    return tuple(_FLAT)
