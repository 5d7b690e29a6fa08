"""The whole plan of a pick-and-place: candidates, MuJoCo verification, simulated execution, and
the seed that is returned.

``plan(scene, mode="one-step")`` plans the whole task as one trajectory (the paper: 10 waypoints,
pick pose at waypoint 5, place pose at 10); ``mode="two-step"`` is the classical pipeline: it
plans pick trajectories (5 waypoints), takes the cheapest one that MuJoCo verifies, as a pick
planner on its own would, and then plans the place trajectory (5 waypoints, the object in the
hand) from where it ends. The candidates come from ``jaxplan.planner`` (every seed in one
compiled call); MuJoCo's collision detection on the real geometry checks them
(``jaxplan.verify``); with simulation on (the default) the verified seeds that would run fastest
are timed (``jaxplan.execution``) and executed in MuJoCo with a real grasp
(``jaxplan.rollout``), quickest first and as many at a time as the backend runs side by side,
until one is executable (``simulate_in_rounds``), and the fastest executable one is returned;
without it, the cheapest verified seed. When no converged seed gives a plan, the seeds that
reach their poses but that the conservative spheres leave short of clear get the same
treatment, verified with every pair that may not touch ``VerificationConfig.fallback_clearance``
apart on the real geometry (``Plan.fallback``). A task is planned in rounds until one plans it
(``planning_rounds``): first at the coarse collision check points
(``ProblemConfig.coarse_interp_points``), then from the same seeds at the fine ones, then with
new seeds (``SeedingConfig.rounds``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import numpy as np
from jax.sharding import Mesh

from . import compile_cache
from .config import PlanConfig
from .errors import ConfigurationError
from .execution import Execution, concatenate_executions, motion_times
from .grasps import Grasp
from .planner import (
    Candidates,
    Prepared,
    by_cost,
    check_arguments,
    one_step_candidates,
    pick_candidates,
    place_candidates,
    prepare,
    reached_poses,
    seed_integer,
)
from .progress import Progress, silent
from .rollout import Tolerances, Verdict, evaluate, fastest_executable, parallel_width
from .scene import Scene
from .solver import Status
from .task import Task
from .timing import TimingLimits
from .verify import Verification, verify_execution, verify_trajectory

SIMULATED_TILT_ALLOWANCE_DEG = 5.0
"""How much more the simulated object may tilt in the pads than the plan tilts the palm
[deg]: the planned tilt bound holds kinematically (the problem and the verification), the
grip of a real gripper lets the object turn a little in it."""


@dataclasses.dataclass(frozen=True)
class Plan:
    """Every seed's result and the returned one."""

    mode: str
    scene: str
    """The scene's MJCF file."""
    joint_names: tuple[str, ...]
    waypoints: np.ndarray
    """(S, T+1, 8) every seed's waypoints, start included."""
    status: np.ndarray
    """(S,) solver status per seed (``Status``), on the sphere model."""
    cost: np.ndarray
    """(S,) sum of squared joint steps [m^2 + rad^2]."""
    position_error: np.ndarray
    """(S,) largest palm position error at the pose waypoints [m]."""
    rotation_error: np.ndarray
    """(S,) largest palm rotation error [rad]."""
    min_clearance: np.ndarray
    """(S,) smallest sphere-model clearance over all check points [m]."""
    grasp: np.ndarray
    """(S,) index into ``grasps`` of the grasp each seed uses."""
    grasps: tuple[Grasp, ...]
    verifications: tuple[Verification | None, ...]
    """Per seed: its MuJoCo verification, None where it was not checked."""
    best: int | None
    """The returned seed: the fastest one whose simulated execution is executable (with
    simulation), else the cheapest verified one; None when no seed passed."""
    pick_waypoint: int
    place_waypoint: int
    planning_time_s: float
    simulation_time_s: float = 0.0
    """Time spent timing and simulating the candidates (after planning) [s]."""
    verdicts: tuple[Verdict | None, ...] = ()
    """Per seed: its simulated execution's verdict, None where it was not simulated (empty
    without simulation)."""
    simulated_seeds: tuple[int, ...] = ()
    """The simulated seeds, quickest timed motion first, in the order of ``executions``: the
    rounds of ``candidate_seeds`` until one held an executable seed
    (``ExecutionConfig.simulate_all``: all of them)."""
    candidate_seeds: tuple[int, ...] = ()
    """The verified seeds chosen for simulation (``ExecutionConfig.candidates`` quickest and
    the cheapest), quickest first; empty without simulation."""
    executions: Execution | None = None
    """The timed executions of ``simulated_seeds`` (``execution.Execution``); None without
    simulation."""
    lowest_cost: int | None = None
    """What taking the lowest cost would return: the first of the verification candidates
    (cheapest converged seeds) that passes verification (None if none does)."""
    fallback_seeds: tuple[int, ...] = ()
    """Seeds verified by the fallback (``VerificationConfig.fallback_clearance``: no converged
    seed gave a plan): not converged on the sphere model, they reach their poses, and passed
    verification on the real geometry with every pair that may not touch that far apart;
    the quickest first (the cheapest alone without simulation). Empty when a converged seed
    gave the plan or no fallback seed passed."""
    fallback_clearance: float | None = None
    """The clearance the fallback seeds were verified at [m] (None: no fallback seed)."""
    place_planning_time_s: float | None = None
    """Two-step: the part of ``planning_time_s`` after the pick plan was chosen: the place
    plan's solve and verification, what a robot that plans the place where its pick stopped
    spends in that second planning call, standing at the pick [s] (of the round of seeds that
    planned it, ``SeedingConfig.rounds``); None for one-step."""

    @property
    def success(self) -> bool:
        return self.best is not None

    @property
    def fallback(self) -> bool:
        """The returned seed is a fallback seed (see ``fallback_seeds``), not a converged one."""
        return self.best is not None and self.best in self.fallback_seeds

    @property
    def best_waypoints(self) -> np.ndarray | None:
        return None if self.best is None else self.waypoints[self.best]

    def path_length(self, seed: int | None = None) -> float:
        """Sum of joint-space step norms of a seed's waypoints (default: the best) [m + rad]."""
        seed = self.best if seed is None else seed
        if seed is None:
            return float("nan")
        return float(np.sum(np.linalg.norm(np.diff(self.waypoints[seed], axis=0), axis=1)))

    def status_names(self) -> list[str]:
        return [Status(int(s)).name.lower() for s in self.status]

    @property
    def verified_seeds(self) -> tuple[int, ...]:
        """Seeds that were checked in MuJoCo (passed or not)."""
        return tuple(s for s, v in enumerate(self.verifications) if v is not None)

    @property
    def best_verdict(self) -> Verdict | None:
        """The returned seed's simulated verdict (None if it was not simulated)."""
        if self.best is None or not self.verdicts:
            return None
        return self.verdicts[self.best]

    @property
    def execution_time_s(self) -> float | None:
        """Simulated execution time of the returned seed [s] (None if not simulated)."""
        verdict = self.best_verdict
        return None if verdict is None else float(verdict.execution_time_s)

    @property
    def task_time_s(self) -> float | None:
        """The whole task [s]: planning, the simulated selection of the candidates
        (``simulation_time_s``) and the returned seed's simulated execution, each measured
        (None if not simulated). Both modes alike: a two-step robot plans its place standing at
        the pick (``place_planning_time_s``), so it waits for that call too."""
        execution = self.execution_time_s
        if execution is None:
            return None
        return self.planning_time_s + self.simulation_time_s + execution

    @property
    def best_execution(self) -> Execution | None:
        """The returned seed's timed execution (one candidate), or None if not simulated."""
        if self.best is None or self.best not in self.simulated_seeds:
            return None
        return self.executions[self.simulated_seeds.index(self.best)]

    @property
    def spline(self) -> str | None:
        """The path of the returned seed's execution: ``natural`` (the C2 spline) or
        ``monotone`` (the shape-preserving one, ``ExecutionConfig.monotone_retry``); None if
        it was not simulated."""
        executed = self.best_execution
        if executed is None:
            return None
        return "monotone" if bool(np.asarray(executed.monotone)[0]) else "natural"


def plan_many(
    scenes: list[Scene],
    mode: str = "one-step",
    num_seeds: int = 16,
    key: int | jax.Array = 0,
    config: PlanConfig | None = None,
    mesh: Mesh | None = None,
    tasks: list[Task | None] | None = None,
    progress: Progress = silent,
) -> list[Plan]:
    """Plan several tasks (e.g. one scene with its object at different places) at once: the
    seeds of all tasks are optimised together, one compiled call per problem structure (tasks
    with the same obstacle count share one; all share the robot and settings). Each ``Plan``'s
    planning time is the time until the whole batch was done. The seeds are sharded over ``mesh`` (default:
    every local device; see ``jaxplan.sharding``). ``tasks`` (one per scene, None for the
    scene's own) plans for a task modelled otherwise, e.g. ``perception.perceived_task``.
    ``progress(phase, message)`` is told each phase as it starts (``jaxplan.progress``)."""
    config = config or PlanConfig()
    check_arguments(mode, num_seeds, config)
    compile_cache.enable()
    if not scenes:
        raise ConfigurationError("plan_many needs at least one scene")
    tasks = [None] * len(scenes) if tasks is None else list(tasks)
    if len(tasks) != len(scenes):
        raise ConfigurationError(f"{len(tasks)} tasks given for {len(scenes)} scenes")
    rounds = planning_rounds(config, key)
    first_config, first_key, _ = rounds[0]
    plans = plan_round(scenes, mode, num_seeds, first_key, first_config, mesh, tasks, progress)
    for round_config, round_seed, why in rounds[1:]:
        failed = [i for i, p in enumerate(plans) if not p.success]
        if not failed:
            break
        progress("retry", f"{len(failed)} task(s) planned again {why}")
        again = plan_round(
            [scenes[i] for i in failed], mode, num_seeds, round_seed, round_config, mesh,
            [tasks[i] for i in failed], progress, size=len(scenes),
        )  # fmt: skip
        for i, p in zip(failed, again, strict=True):
            spent = plans[i].planning_time_s + plans[i].simulation_time_s
            plans[i] = dataclasses.replace(p, planning_time_s=spent + p.planning_time_s)
    done = sum(p.success for p in plans)
    progress("done", f"{done} of {len(plans)} task(s) planned")
    return plans


def planning_rounds(config: PlanConfig, key: int | jax.Array) -> list[tuple[PlanConfig, int, str]]:
    """The rounds a task is planned in until one plans it, each (settings, seed, why): with a
    coarse round (``ProblemConfig.coarse_interp_points`` fewer than ``interp_points``) first
    the coarse check points (and the quicker IK of ``SeedingConfig.coarse_ik_stop_fraction``),
    then the fine ones with the full IK from the same seed; then
    ``SeedingConfig.rounds`` - 1 rounds of new seeds."""
    shape = config.problem
    coarse = shape.coarse_interp_points
    fine = [
        (config, round_key(key, r), f"with new seeds (round {r + 1})")
        for r in range(max(1, config.seeding.rounds))
    ]
    if coarse is None or coarse >= shape.interp_points:
        return fine
    points = f"{shape.interp_points} check points between waypoints, from the same seeds"
    quick = config.replace(interp_points=coarse)
    stop = config.seeding.coarse_ik_stop_fraction
    if stop is not None:
        quick = quick.replace(
            ik_solver=dataclasses.replace(config.seeding.ik_solver, stop_fraction=stop)
        )
    return [(quick, fine[0][1], "coarse"),
            (config, fine[0][1], f"at {points}"), *fine[1:]]  # fmt: skip


def round_key(key: int | jax.Array, round_: int) -> int:
    """The seed of a later round of seeds (``SeedingConfig.rounds``): round 0 is ``key``'s."""
    if round_ == 0:
        return seed_integer(key)
    return int(np.random.SeedSequence([seed_integer(key), round_]).generate_state(1)[0] >> 1)


def plan_round(
    scenes, mode, num_seeds, key, config, mesh, tasks, progress, size: int | None = None
) -> list[Plan]:
    """One round of seeds for every task (``plan_many`` without the later rounds). ``size``:
    the solves are padded to this many tasks (the last one repeated, planned once), so that a
    later round of fewer tasks runs the first round's compiled calls."""
    preps = [
        prepare(sc, mode, num_seeds, key, config, task, progress)
        for sc, task in zip(scenes, tasks, strict=True)
    ]
    size = max(size or len(preps), len(preps))
    padded = preps + [preps[-1]] * (size - len(preps))
    if mode == "one-step":
        candidates = one_step_candidates(padded, mesh, progress)
        plans = [_finish(p, c, True, progress) for p, c in zip(preps, candidates, strict=False)]
    else:
        # the classical two-step: the pick plan is chosen on its own (the cheapest one that
        # MuJoCo verifies), then every seed plans the place from where it ends (and from
        # another grasp's pick plan where no place succeeds)
        picks = pick_candidates(padded, mesh, progress)[: len(preps)]
        plans = _two_step_places(preps, picks, mesh, progress, size)
    return plans


def plan(
    scene: Scene,
    mode: str = "one-step",
    num_seeds: int = 16,
    key: int | jax.Array = 0,
    config: PlanConfig | None = None,
    mesh: Mesh | None = None,
    task: Task | None = None,
    progress: Progress = silent,
) -> Plan:
    """Plan a pick-and-place for ``num_seeds`` seeds and return every seed's result (seeds
    sharded over ``mesh``, default every local device). ``task`` replaces the scene's own
    task (e.g. ``perception.perceived_task(scene)``: plan on what the robot sees, verify on the
    truth). ``progress``: see ``plan_many``."""
    return plan_many(
        [scene], mode=mode, num_seeds=num_seeds, key=key, config=config, mesh=mesh,
        tasks=[task], progress=progress,
    )[0]  # fmt: skip


TWO_STEP_GRASP_TRIES = 3
"""Two-step: grasps tried, one pick plan each, until the place planned from its end succeeds."""


def _two_step_places(preps, picks, mesh, progress, size: int | None = None) -> list[Plan]:
    """Two-step, the place: planned from where the chosen pick plan ends (``choose_pick_plan``);
    where no place plan of that grasp succeeds, from the next verified pick plan of another
    grasp (at most ``TWO_STEP_GRASP_TRIES`` grasps), as a pick-and-place pipeline does that
    checks the place before it commits to a grasp (a tall object grasped low may not fit
    under the board above its rack). A retry plans the place of the tasks that need one,
    repeated to the batch's task count (or ``size``), so that it runs the compiled call of the
    first."""
    pick_grasps = [p.grasp_of_seed.copy() for p in preps]
    tried: list[set[int]] = [set() for _ in preps]
    plans: list[Plan | None] = [None] * len(preps)
    todo = list(range(len(preps)))
    for attempt in range(TWO_STEP_GRASP_TRIES):
        choices = {}
        for i in todo:
            preps[i].grasp_of_seed = pick_grasps[i].copy()
            choices[i] = choose_pick_plan(preps[i], picks[i], exclude=tried[i])
        if attempt:
            todo = [i for i in todo if choices[i][1]]
            if not todo:
                break
            progress("verify", f"{len(todo)} place(s) failed: the next pick plan, another grasp")
        else:
            progress("verify", "the pick plans, cheapest first, until one passes")
            place_from = time.perf_counter()  # the pick plan is chosen: the place call begins
        order = todo + [todo[0]] * ((size or len(preps)) - len(todo))
        found = place_candidates(
            [preps[i] for i in order], [picks[i] for i in order],
            [choices[i][0] for i in order], mesh, progress,
        )  # fmt: skip
        for i, c in zip(todo, found, strict=False):
            tried[i].add(int(pick_grasps[i][choices[i][0]]))
            plans[i] = _finish(preps[i], c, choices[i][1], progress, place_from)
        todo = [i for i in todo if plans[i].best is None and choices[i][1]]
        if not todo:
            break
    return plans


def choose_pick_plan(
    p: Prepared, picks: Candidates, exclude: set[int] = frozenset()
) -> tuple[int, bool]:
    """Two-step: the seed whose pick plan is executed, chosen as a pick planner on its own
    would: the cheapest converged pick plan that MuJoCo verifies (at most the verification's
    ``candidates`` are checked), of a grasp not in ``exclude``, and whether one did; when
    none does, the cheapest pick plan that reaches its pose and verifies at the
    ``fallback_clearance`` (``VerificationConfig``); else the cheapest pick plan, converged
    ones first (the plan then fails: no pick plan to execute)."""
    order, _ = by_cost(picks.result.status, picks.result.cost)
    check = p.config.verification
    allowed = ~np.isin(p.grasp_of_seed, list(exclude))
    for eligible, clearance in verification_tiers(picks, p.config):
        for s in order[eligible[order] & allowed[order]][: check.candidates]:
            grasp = p.task.grasps[p.grasp_of_seed[s]]
            if verify_trajectory(
                p.task.real,
                picks.waypoints[s],
                picks.pick_waypoint,
                None,
                grasp,
                check.resolution,
                p.config.problem.tilt_limit_deg,
                clearance,
            ).ok:
                return int(s), True
    return int(order[0]), False


def verification_tiers(
    candidates: Candidates, config: PlanConfig
) -> list[tuple[np.ndarray, float]]:
    """The seeds verified, in turn, each with the clearance they are verified at [m]: the
    converged ones (0: not touching), then, unless ``fallback_clearance`` is None, the fallback
    (``planner.reached_poses``) at that clearance."""
    tiers = [(np.asarray(candidates.result.status) == Status.CONVERGED, 0.0)]
    clearance = config.verification.fallback_clearance
    if clearance is not None:
        tiers.append((reached_poses(candidates, config.solver), float(clearance)))
    return tiers


def simulated_tolerances(config: PlanConfig) -> Tolerances:
    """What a simulated execution must keep to be executable under ``config``: the defaults of
    ``rollout.Tolerances``, the carried object's tilt allowed ``SIMULATED_TILT_ALLOWANCE_DEG``
    more than the problem's bound."""
    return Tolerances(carry_tilt_deg=config.problem.tilt_limit_deg + SIMULATED_TILT_ALLOWANCE_DEG)


def execute_seeds(
    scene: Scene,
    task: Task,
    waypoints: np.ndarray,
    seeds: list[int],
    grasp_of_seed: np.ndarray,
    mode: str,
    pick_waypoint: int,
    place_waypoint: int,
    config: PlanConfig,
    *,
    check_all: bool = False,
    monotone: bool = False,
) -> tuple[list[Verdict], Execution]:
    """Time, simulate and judge the seeds ``seeds`` of ``waypoints`` (S, T + 1, 8) as ``plan()``
    does (``config.execution``: grasp speed, dwell, limits, backend), one verdict per listed
    seed with their timed executions. The executed trajectory itself is checked kinematically
    on the real geometry (``verify.verify_execution``): the executable candidates, fastest
    first, until one passes (``check_all``: every one); one that fails is not executable (the
    reason says why). The simulation watches the simulated robot; this watches the commanded
    one. ``monotone``: timed on the shape-preserving spline (``execution.build_executions``)."""
    run, check = config.execution, config.verification
    grasps = [task.grasps[grasp_of_seed[s]] for s in seeds]
    evaluation = evaluate(
        scene,
        waypoints[list(seeds)],
        mode=mode,
        pick_waypoint=pick_waypoint,
        place_waypoint=place_waypoint,
        grasp_speed=run.grasp_speed,
        dwell_s=run.dwell_s,
        limits=TimingLimits.from_robot(scene.robot, run.limit_scale),
        palm_pick_pose=(
            np.stack([g.pick_pos for g in grasps]),
            np.stack([g.pick_rot for g in grasps]),
        ),
        backend=run.backend,
        contacts=task.real.contacts,
        tolerances=simulated_tolerances(config),
        monotone=monotone,
    )
    verdicts = list(evaluation.verdicts)
    ex = evaluation.executions
    order = sorted(
        (i for i, v in enumerate(verdicts) if v.executable),
        key=lambda i: verdicts[i].execution_time_s,
    )
    for i in order:
        report = verify_execution(
            task.real,
            np.asarray(ex.q_ref[i]),
            ex.rate,
            int(ex.close_tick[i]),
            int(ex.release_tick[i]),
            float(ex.pick_support_until[i]),
            float(ex.place_support_from[i]),
            grasps[i],
            check.resolution,
            config.problem.tilt_limit_deg,
        )
        if report.ok and not check_all:
            break
        if not report.ok:
            verdicts[i] = dataclasses.replace(
                verdicts[i], executable=False, reasons=verdicts[i].reasons + report.problems[:3]
            )
    return verdicts, ex


def simulate_in_rounds(
    candidates: list[int],
    width: int,
    execute: Callable[[list[int]], tuple[list[Verdict], Execution]],
) -> tuple[list[int], list[Verdict], Execution]:
    """Execute ``candidates`` (seeds, quickest timed motion first) ``width`` at a time with
    ``execute(seeds) -> (verdicts, executions)`` until a round holds an executable one; returns
    the executed seeds, their verdicts and executions (``concatenate_executions``). The
    quickest executable candidate is the one executing all of them would find: every later
    round's candidates take at least as long as this round's (ties go to the earlier one, as
    ``rollout.fastest_executable`` does)."""
    if width < 1:
        raise ConfigurationError(f"width must be at least 1; got {width}")
    done: list[int] = []
    verdicts: list[Verdict] = []
    parts: list[Execution] = []
    for lo in range(0, len(candidates), width):
        seeds = list(candidates[lo : lo + width])
        round_verdicts, executions = execute(seeds)
        done += seeds
        verdicts += round_verdicts
        parts.append(executions)
        if any(v.executable for v in round_verdicts):
            break
    return done, verdicts, concatenate_executions(parts)


def simulate_with_retry(
    candidates: list[int],
    width: int,
    execute: Callable[..., tuple[list[Verdict], Execution]],
    retry: bool,
    progress: Progress = silent,
) -> tuple[list[int], list[Verdict], Execution]:
    """``simulate_in_rounds`` with ``execute(seeds, monotone=False)`` (the C2 spline); when no
    candidate is executable and ``retry`` (``ExecutionConfig.monotone_retry``), the same
    candidates again, in rounds, with ``monotone=True`` (the shape-preserving spline), whose
    outcome is returned if one of them is executable (else the first). Where any candidate
    executes on the C2 spline the outcome is the same as without the retry: the quickest
    executable one, never a slower monotone twin of it."""
    first = simulate_in_rounds(candidates, width, lambda seeds: execute(seeds, monotone=False))
    if not retry or fastest_executable(first[1]) is not None:
        return first
    progress(
        "simulate", f"none of {len(candidates)} executable: again on the shape-preserving spline"
    )
    again = simulate_in_rounds(candidates, width, lambda seeds: execute(seeds, monotone=True))
    return again if fastest_executable(again[1]) is not None else first


def _motion_times(p: Prepared, candidates: Candidates) -> np.ndarray:
    """(S,) every seed's timed motion [s] (``execution.motion_times``), inf for a diverged one."""
    run, waypoints = p.config.execution, candidates.waypoints
    finite = np.all(np.isfinite(waypoints), axis=(1, 2))  # a diverged seed stays out
    times = motion_times(
        p.scene.robot,
        np.where(finite[:, None, None], waypoints, waypoints[:, :1]),
        mode=p.mode,
        pick_waypoint=candidates.pick_waypoint,
        place_waypoint=candidates.place_waypoint,
        limits=TimingLimits.from_robot(p.scene.robot, run.limit_scale),
        grasp_speed=run.grasp_speed,
        dwell_s=run.dwell_s,
    )
    return np.where(finite, times, np.inf)


def _finish(
    p: Prepared,
    candidates: Candidates,
    verify: bool = True,
    progress: Progress = silent,
    place_from: float | None = None,
) -> Plan:
    """Verify converged seeds and assemble the Plan: the cheapest verified seed; with
    simulation also the quickest ones (by their timed motion) until the execution's
    ``candidates`` pass, which are simulated quickest first (``simulate_in_rounds``, as wide
    as the backend runs at once, unless ``simulate_all``). When none gives a plan, the same
    for the seeds that reach their poses without converging, verified at the
    ``fallback_clearance`` (``VerificationConfig``). ``verify=False`` (a two-step whose pick
    plans all failed verification) checks none: the plan fails. ``place_from``: two-step, when
    the place planning began (``Plan.place_planning_time_s``)."""
    fields = candidates.result
    waypoints = candidates.waypoints
    pick_wp, place_wp = candidates.pick_waypoint, candidates.place_waypoint
    status, cost = np.asarray(fields.status), np.asarray(fields.cost)
    check, run = p.config.verification, p.config.execution
    verifications: list[Verification | None] = [None] * len(status)
    by_cost_all, _ = by_cost(status, cost)
    tiers = verification_tiers(candidates, p.config) if verify else []

    def passes(s: int, clearance: float) -> bool:
        if verifications[s] is None:
            grasp = p.task.grasps[p.grasp_of_seed[s]]
            verifications[s] = verify_trajectory(
                p.task.real, waypoints[s], pick_wp, place_wp, grasp, check.resolution,
                p.config.problem.tilt_limit_deg, clearance,
            )  # fmt: skip
        return verifications[s].ok

    times = None
    best, lowest_cost, fallback = None, None, ()
    candidate_seeds: list[int] = []
    simulated: list[int] = []
    per_seed: list[Verdict | None] = [None] * len(status)
    parts: list[Execution] = []
    simulation_time = 0.0
    for tier, (eligible, clearance) in enumerate(tiers):
        order = [int(s) for s in by_cost_all if eligible[s]]
        if not order:
            continue
        which = (
            "seeds that reach their poses, not converged on the spheres,"
            if tier
            else ("converged seeds")
        )
        where = f", {clearance * 1e3:g} mm apart" if clearance > 0.0 else ""
        progress("verify", f"{len(order)} {which} in MuJoCo, on the real geometry{where}")
        passed: list[int] = []
        if run.simulate:
            # verify the candidates that would run fastest first (the simulation measures
            # time, and the cheapest plans are often not the quickest: the cost weighs base
            # metres and arm radians alike); timed for every seed, so the shapes do not depend
            # on how many converged
            times = _motion_times(p, candidates) if times is None else times
            by_time = [int(s) for s in np.argsort(times, kind="stable") if eligible[s]]
            for s in by_time[: check.candidates]:
                if len(passed) >= run.candidates:
                    break
                if passes(s, clearance):
                    passed.append(s)
        cheapest = next((s for s in order[: check.candidates] if passes(s, clearance)), None)
        if cheapest is not None and cheapest not in passed:
            passed.append(cheapest)  # simulated too: what taking the lowest cost would give
        lowest_cost = cheapest if lowest_cost is None else lowest_cost
        if tier:
            fallback += tuple(passed)
        if not run.simulate:
            best = cheapest
        elif passed:
            began = time.perf_counter()
            candidate_seeds += passed
            width = None if run.simulate_all else parallel_width(run.backend)
            width = len(passed) if width is None else width
            progress(
                "simulate",
                f"{len(passed)} verified seeds, quickest first, executed in MuJoCo"
                + ("" if width >= len(passed) else f" {width} at a time until one is executable"),
            )

            def execute(seeds: list[int], monotone: bool) -> tuple[list[Verdict], Execution]:
                return execute_seeds(
                    p.scene, p.task, waypoints, seeds, p.grasp_of_seed, p.mode, pick_wp,
                    place_wp, p.config, monotone=monotone,
                )  # fmt: skip

            done, checked, executions = simulate_with_retry(
                passed, width, execute, run.monotone_retry, progress
            )
            for s, v in zip(done, checked, strict=True):
                per_seed[s] = v
            simulated += done
            parts.append(executions)
            best = None if (i := fastest_executable(checked)) is None else done[i]
            simulation_time += time.perf_counter() - began
        if best is not None:
            break
    planned = time.perf_counter() - simulation_time
    verdicts = tuple(per_seed) if parts else ()
    executions = concatenate_executions(parts) if parts else None
    return Plan(
        mode=p.mode,
        scene=str(p.scene.path),
        joint_names=p.scene.robot.planning_joint_names,
        waypoints=waypoints,
        status=status,
        cost=cost,
        position_error=np.asarray(fields.position_error),
        rotation_error=np.asarray(fields.rotation_error),
        min_clearance=np.asarray(fields.min_clearance),
        grasp=p.grasp_of_seed,
        grasps=p.task.grasps,
        verifications=tuple(verifications),
        best=best,
        pick_waypoint=pick_wp,
        place_waypoint=place_wp,
        planning_time_s=planned - p.start,
        simulation_time_s=simulation_time,
        verdicts=verdicts,
        simulated_seeds=tuple(simulated),
        candidate_seeds=tuple(candidate_seeds),
        executions=executions,
        lowest_cost=lowest_cost,
        fallback_seeds=fallback,
        fallback_clearance=check.fallback_clearance if fallback else None,
        place_planning_time_s=None if place_from is None else planned - place_from,
    )
