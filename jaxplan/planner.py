"""Candidate trajectories of a task, for many seeds at once: problems, IK, seeds, the solve.

For each grasp of a ``Task`` the planner builds the trajectory problems (``jaxplan.problem``) of a
mode: one-step plans the whole pick-and-place as one trajectory (the paper: 10 waypoints, pick
pose at waypoint 5, place pose at 10); two-step plans a pick trajectory and a place trajectory
(5 waypoints each). Seeds come from IK of the pick and place poses (``jaxplan.seeds``), spread
over the grasps by how reachable they are, and every seed is optimised by the
augmented-Lagrangian solver in one vmapped, compiled call (``solve_seeds``), sharded over the
devices. What the planner returns are candidates on the sphere model; ``jaxplan.pipeline``
verifies them in MuJoCo, simulates them and picks the one to execute.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh
from jaxtyping import Array

from . import program_store
from .choices import MODES
from .collision import SphereSet, attach_object
from .config import PlanConfig
from .errors import ConfigurationError, choose
from .grasps import Grasp
from .problem import PlanningProblem, build_problem
from .progress import Progress, silent
from .scene import Scene
from .seeds import BaseRouter, ik_restarts, interpolate_seeds, translated, wrap_near
from .sharding import map_sharded
from .solver import SolverConfig, SolveResult, Status, solve_seeds
from .task import Task, resolve_task

_solve_seeds = program_store.stored(solve_seeds, "solver.solve_seeds")
"""``solve_seeds`` through the program store: a new process loads the compiled solver."""


def _solve_grouped(robot, problems, seeds, groups, solver: SolverConfig) -> SolveResult:
    """``solve_seeds`` with each task's seeds a group (its batched arguments first, for
    ``map_sharded``)."""
    return _solve_seeds(robot, problems, seeds, solver, groups)


def pose_targets(
    grasp: Grasp, pick: int | None, place: int | None, pre_poses: bool, lift_at: int | None = None
) -> list:
    """Palm pose equalities: the pick at waypoint ``pick`` and the place at ``place`` (either
    may be None), each preceded by its pre-pose at the waypoint before when ``pre_poses``; and
    the post-grasp pose (the object lifted off its support) at ``lift_at``."""
    targets = []
    if pick is not None:
        if pre_poses and pick >= 2:
            targets.append((pick - 1, grasp.pre_pick_pos, grasp.pick_rot))
        targets.append((pick, grasp.pick_pos, grasp.pick_rot))
    if lift_at is not None:
        targets.append((lift_at, grasp.post_pick_pos, grasp.pick_rot))
    if place is not None:
        if pre_poses and place - 1 > (pick or 0):
            targets.append((place - 1, grasp.pre_place_pos, grasp.place_rot))
        targets.append((place, grasp.place_pos, grasp.place_rot))
    return targets


def lift_waypoints(shape) -> dict[str, int | None]:
    """Where the post-grasp pose goes (``pre_poses`` on and a free waypoint between the pick and
    the place's pre-pose): one-step right after the pick, the two-step place plan at its first
    waypoint (it starts at the pick)."""
    T, p, T2 = shape.num_waypoints, shape.pick_waypoint, shape.two_step_waypoints
    one = p + 1 if shape.pre_poses and p + 1 < T - 1 else None
    place = 1 if shape.pre_poses and 1 < T2 - 1 else None
    return {"one-step": one, "place": place}


def ik_waypoints(shape) -> int:
    """Waypoints of an IK problem: the pose alone, or (``pre_poses``) its pre-pose and the
    pose, solved together so that both configurations are clear (a pre-pose moved back from a
    clear pose can drive the base into a table leg)."""
    return 2 if shape.pre_poses else 1


def trajectory_problems(
    task: Task, grasp: Grasp, config: PlanConfig, q_start: np.ndarray, mode: str
) -> dict[str, PlanningProblem]:
    """The IK problems of one grasp (``ik_pick``, ``ik_place``) and the trajectory problems of
    ``mode`` (``one-step``; or ``pick`` and ``place``)."""
    scene, obstacles, rules = task.scene, task.obstacles, task.contacts
    robot, spheres = scene.robot, scene.spheres
    shape = config.problem
    carried = attach_object(task.object_spheres, grasp.palm_T_object)
    carried_up = np.asarray(grasp.pick_rot).T @ np.array([0.0, 0.0, 1.0])  # world up, palm frame
    tilt = dict(carried_up=carried_up, tilt_limit_deg=shape.tilt_limit_deg)
    slots = dict(obstacle_slots=shape.obstacle_slots)
    common = dict(interp_points=shape.interp_points, margin=shape.margin, sweep=shape.sweep,
                  weights=shape.weights, **slots)  # fmt: skip
    T, p, T2 = shape.num_waypoints, shape.pick_waypoint, shape.two_step_waypoints
    pre = shape.pre_poses
    lift = lift_waypoints(shape)
    K = ik_waypoints(shape)
    problems = {
        "ik_pick": build_problem(robot, spheres, obstacles, q_start, K, pose_targets(grasp, K, None, pre),
                                 interp_points=0, margin=shape.margin, contacts=rules, pick_waypoint=K, **slots),
        "ik_place": build_problem(robot, spheres, obstacles, q_start, K, pose_targets(grasp, None, K, pre),
                                  interp_points=0, margin=shape.margin, contacts=rules, carried=carried,
                                  pick_waypoint=0, place_waypoint=K, **tilt, **slots),
    }  # fmt: skip
    if mode == "one-step":
        problems["one-step"] = build_problem(robot, spheres, obstacles, q_start, T, pose_targets(grasp, p, T, pre, lift["one-step"]),
                                             contacts=rules, pick_waypoint=p, place_waypoint=T, carried=carried,
                                             **tilt, **common)  # fmt: skip
    else:
        problems["pick"] = build_problem(robot, spheres, obstacles, q_start, T2, pose_targets(grasp, T2, None, pre),
                                         contacts=rules, pick_waypoint=T2, **common)  # fmt: skip
        problems["place"] = build_problem(robot, spheres, obstacles, q_start, T2, pose_targets(grasp, None, T2, pre, lift["place"]),
                                          contacts=rules, carried=carried, pick_waypoint=0, place_waypoint=T2,
                                          **tilt, **common)  # fmt: skip
    return problems


@jax.jit
def _stacked_and_gathered(items: tuple[PlanningProblem, ...], index: Array) -> PlanningProblem:
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs)[index], *items)


def select_problems(items: list[PlanningProblem], index) -> PlanningProblem:
    """``items[index[0]], items[index[1]], ...`` stacked along a new leading axis: the few
    distinct items are stacked once, then gathered (stacking one copy per seed costs an XLA
    concatenation of as many operands, whose compile time grows faster than the seed count),
    in one compiled call (run op by op, every leaf's stack and gather would be a program of
    its own to compile in a new process)."""
    return _stacked_and_gathered(tuple(items), jnp.asarray(np.asarray(index, dtype=np.int32)))


def ik_solutions(
    task: Task, problems: list[dict], config: PlanConfig, target: str, rng: np.random.Generator
) -> tuple[list[np.ndarray], np.ndarray]:
    """IK solutions of the ``pick`` or ``place`` pose per grasp, cheapest first, each (K, N)
    (``ik_waypoints``: with pre-poses the pre-pose's configuration, then the pose's): the
    converged ones (the best few if none converged), and how many converged. Every grasp's
    restarts are solved in one call."""
    robot = task.scene.robot
    restarts = config.seeding.ik_restarts
    pre = config.problem.pre_poses
    starts = []
    for grasp in task.grasps:
        pos, rot, pre_pos = (
            (grasp.pick_pos, grasp.pick_rot, grasp.pre_pick_pos)
            if target == "pick"
            else (grasp.place_pos, grasp.place_rot, grasp.pre_place_pos)
        )
        q = ik_restarts(robot, pos, rot, restarts, rng, float(task.scene.q_start[2]))
        starts.append(np.stack([translated(robot, q, pre_pos - pos), q], 1) if pre else q[:, None])
    batch = select_problems(
        [probs[f"ik_{target}"] for probs in problems],
        np.repeat(np.arange(len(problems)), restarts),
    )
    result = _solve_seeds(
        robot, batch, jnp.asarray(np.concatenate(starts)), config.seeding.ik_solver
    )
    q_all = np.asarray(result.waypoints)
    ok_all = np.asarray(result.status) == Status.CONVERGED
    cost_all = np.asarray(result.cost)
    out, counts = [], []
    for g in range(len(task.grasps)):
        part = slice(g * restarts, (g + 1) * restarts)
        q, ok, cost = q_all[part], ok_all[part], cost_all[part]
        order = np.argsort(np.where(ok, cost, np.inf))
        good = order[ok[order]]
        out.append(q[good] if len(good) else q[order[:2]])
        counts.append(len(good))
    return out, np.array(counts)


def pair_solutions(sols_a, sols_b, grasp_of_seed, rng, yaw0, nearest: int | None = 3):
    """Per seed, a pick solution (K, N) of its grasp at random and, for it, one of the
    ``nearest`` place solutions closest in the arm joints (of the poses, the last of the K): the seed's carrying segment then turns the
    wrist as little as it can (an interpolation between far-apart wrist solutions turns the
    carried object over on the way); ``nearest=None``: any place solution, at random."""
    a = np.stack([sols_a[g][rng.integers(len(sols_a[g]))] for g in grasp_of_seed])  # (S, K, N)
    a[:, -1, 2] = wrap_near(a[:, -1, 2], yaw0)
    a[:, :-1, 2] = wrap_near(a[:, :-1, 2], a[:, -1:, 2])  # a pre-pose's yaw near its pose's
    b = np.empty((len(a), *np.shape(sols_b[grasp_of_seed[0]])[1:]))
    for i, g in enumerate(grasp_of_seed):
        options = np.array(sols_b[g])
        gap = np.linalg.norm(options[:, -1, 3:] - a[i, -1, 3:], axis=1)
        near = np.argsort(gap, kind="stable")[: nearest or len(options)]
        b[i] = options[near[rng.integers(len(near))]]
    b[:, -1, 2] = wrap_near(b[:, -1, 2], a[:, -1, 2])
    b[:, :-1, 2] = wrap_near(b[:, :-1, 2], b[:, -1:, 2])
    return a, b


def _nearest(config: PlanConfig) -> int | None:
    """``pair_solutions``' ``nearest`` for ``config.seeding.pairing``."""
    pairing = choose("pairing", config.seeding.pairing, ("nearest", "random"))
    return {"nearest": 3, "random": None}[pairing]


@dataclasses.dataclass
class Prepared:
    """One task's host-side preparation: problems, IK and seeds."""

    scene: Scene
    task: Task
    mode: str
    config: PlanConfig
    problems: list[dict[str, PlanningProblem]]
    """Per grasp: its problems (``trajectory_problems``)."""
    grasp_of_seed: np.ndarray
    """(S,) the grasp each seed plans for."""
    places: list[np.ndarray]
    """Place IK solutions per grasp (cheapest first), each (K, N) (``ik_solutions``)."""
    seeds: np.ndarray
    """(S, T, 8) seed waypoints of the first solve."""
    rng: np.random.Generator
    start: float
    """``time.perf_counter()`` when the preparation began."""
    router: BaseRouter
    """Base paths around the task's furniture, for the seeds."""


@dataclasses.dataclass(frozen=True)
class Candidates:
    """Every seed's solved trajectory of one task (start included), on the sphere model."""

    waypoints: np.ndarray
    """(S, T + 1, 8) waypoints, start first."""
    result: SolveResult
    """The solver's per-seed outcome (status, cost, errors, clearance); for two-step the worst
    of the two plans (costs added)."""
    pick_waypoint: int
    place_waypoint: int


def check_arguments(mode: str, num_seeds, config: PlanConfig) -> None:
    """Raise ``ConfigurationError`` for a bad mode, seed count or waypoint layout."""
    choose("mode", mode, MODES)
    if not isinstance(num_seeds, int | np.integer) or num_seeds < 1:
        raise ConfigurationError(f"num_seeds must be a positive integer; got {num_seeds!r}")
    shape = config.problem
    if not 1 <= shape.pick_waypoint < shape.num_waypoints:
        raise ConfigurationError(
            f"pick_waypoint must be in 1..{shape.num_waypoints - 1}; got {shape.pick_waypoint}"
        )
    coarse = shape.coarse_interp_points
    if coarse is not None and (
        isinstance(coarse, bool) or not isinstance(coarse, int | np.integer) or coarse < 0
    ):
        raise ConfigurationError(
            f"coarse_interp_points must be None (no coarse round) or a count >= 0; got {coarse!r}"
        )
    stop = config.seeding.coarse_ik_stop_fraction
    if stop is not None and (
        isinstance(stop, bool) or not isinstance(stop, int | float) or not 0.0 < stop <= 1.0
    ):
        raise ConfigurationError(
            f"coarse_ik_stop_fraction must be None (the coarse round's IK is ik_solver's) or a "
            f"fraction in (0, 1]; got {stop!r}"
        )
    fallback = config.verification.fallback_clearance
    if fallback is not None and not (isinstance(fallback, int | float) and fallback >= 0.0):
        raise ConfigurationError(
            f"fallback_clearance must be None (converged seeds only) or a distance >= 0 [m]; "
            f"got {fallback!r}"
        )
    retry = config.execution.monotone_retry
    if not isinstance(retry, bool | np.bool_):
        raise ConfigurationError(f"monotone_retry must be True or False; got {retry!r}")


def fixed_shapes(task: Task, config: PlanConfig) -> Task:
    """The task with a fixed number of grasps (the ``config.seeding.grasps`` best, repeated
    cyclically when there are fewer) and its carried spheres padded to a multiple of
    ``config.problem.carried_spheres`` with spheres of radius -1 m at the object's first
    sphere (their clearances are a metre more than the centre's distance: never within the
    margin, so they add no constraint), so that tasks with other objects plan in the same
    compiled programs."""
    count = config.seeding.grasps
    if count < 1:
        raise ConfigurationError(f"grasps must be at least 1; got {count}")
    grasps = tuple(task.grasps[i % len(task.grasps)] for i in range(count))
    spheres = task.object_spheres
    k = spheres.radius.shape[0]
    bucket = config.problem.carried_spheres
    if bucket < 1:
        raise ConfigurationError(f"carried_spheres must be at least 1; got {bucket}")
    pad = max(bucket, -(-k // bucket) * bucket) - k
    center = jnp.concatenate([jnp.asarray(spheres.center), jnp.repeat(spheres.center[:1], pad, 0)])
    radius = jnp.concatenate([jnp.asarray(spheres.radius), jnp.full((pad,), -1.0)])
    return dataclasses.replace(
        task, grasps=grasps, object_spheres=SphereSet(center=center, radius=radius)
    )


def on_the_host():
    """A context in which JAX's eager operations run on the CPU: the task's resolution and its
    problems are thousands of small operations, each a kernel launch and a wait on a GPU
    (there the task phase took 0.58 s of a 0.99 s plan at 64 seeds, an H200). The arrays it
    makes are not committed to the CPU: the jitted solves move them to their own device."""
    if jax.default_backend() == "cpu":
        return contextlib.nullcontext()
    try:
        return jax.default_device(jax.devices("cpu")[0])
    except RuntimeError:  # JAX started without its CPU platform
        return contextlib.nullcontext()


def seed_integer(key: int | jax.Array) -> int:
    """The host random seed of a ``key`` (an int or a JAX PRNG key)."""
    if isinstance(key, jax.Array):
        return int(jax.random.randint(key, (), 0, 2**31 - 1))
    return int(key)


def prepare(
    scene: Scene,
    mode: str,
    num_seeds: int,
    key,
    config: PlanConfig,
    task: Task | None = None,
    progress: Progress = silent,
) -> Prepared:
    """Resolve the task (unless given), build every grasp's problems, solve the IK of the pick
    and place poses and make the seeds of the first solve."""
    start = time.perf_counter()
    rng = np.random.default_rng(seed_integer(key))
    progress("task", f"{scene.pick_object} to {scene.place_target} ({Path(scene.path).name})")
    q0 = scene.q_start
    with on_the_host():
        task = fixed_shapes(resolve_task(scene) if task is None else task, config)
        problems = [trajectory_problems(task, g, config, q0, mode) for g in task.grasps]
    progress(
        "ik",
        f"pick and place poses of {len(task.grasps)} grasps, "
        f"{config.seeding.ik_restarts} restarts each",
    )
    picks, pick_ok = ik_solutions(task, problems, config, "pick", rng)
    places, place_ok = ik_solutions(task, problems, config, "place", rng)
    places = [np.array(q) for q in places]
    grasp_of_seed = seed_grasps(pick_ok, place_ok, num_seeds, rng)
    q_pick, q_place = pair_solutions(
        picks, places, grasp_of_seed, rng, float(q0[2]), _nearest(config)
    )
    noise = np.asarray(config.seeding.noise)
    shape = config.problem
    grasps = [task.grasps[g] for g in grasp_of_seed]
    router = BaseRouter(task.obstacles)
    if mode == "one-step":
        T, p = shape.num_waypoints, shape.pick_waypoint
        anchors = pose_anchors(scene.robot, grasps, q_pick, q_place, p, T, shape.pre_poses,
                               lift_waypoints(shape)["one-step"])  # fmt: skip
        seeds = interpolate_seeds(q0, anchors, T, noise, rng, router)
    else:
        T2 = shape.two_step_waypoints
        anchors = pose_anchors(scene.robot, grasps, q_pick, None, T2, None, shape.pre_poses)
        seeds = interpolate_seeds(q0, anchors, T2, noise, rng, router)
    return Prepared(
        scene, task, mode, config, problems, grasp_of_seed, places, seeds, rng, start, router
    )


def seed_grasps(
    pick_ok: np.ndarray, place_ok: np.ndarray, num_seeds: int, rng: np.random.Generator
) -> np.ndarray:
    """The grasp of each seed: the grasps whose pick and place poses both have converged IK
    solutions get the seeds, one each first (most solutions first), the rest in proportion to
    their fewer solutions; a grasp with an unreachable pose gets none. When no grasp has both,
    every grasp is tried in proportion to its solutions (the seeds then fail honestly)."""
    both = np.minimum(pick_ok, place_ok).astype(float)
    if not np.any(both > 0):
        both = (np.asarray(pick_ok) + np.asarray(place_ok)).astype(float) + 1e-3
    grasp_of_seed = rng.choice(len(both), size=num_seeds, p=both / both.sum())
    usable = np.argsort(-both, kind="stable")[: int(np.count_nonzero(both))]
    first = min(num_seeds, len(usable))
    grasp_of_seed[:first] = usable[:first]
    return grasp_of_seed


def pose_anchors(
    robot,
    grasps: list[Grasp],
    q_pick: np.ndarray | None,
    q_place: np.ndarray | None,
    pick: int | None,
    place: int | None,
    pre_poses: bool,
    lift_at: int | None = None,
) -> list[tuple[int, np.ndarray]]:
    """The seed configurations at the pose waypoints (``pose_targets``' layout): the pick and
    place IK solutions (S, K, N) (``ik_solutions``: each pose's pre-pose first when K = 2),
    and the post-grasp pose at ``lift_at`` (the pick solution moved by its translation,
    ``seeds.translated``; ``q_pick`` is where the two-step place plan starts). A pre-pose that
    IK did not solve (K = 1) is its pose's solution translated likewise."""
    anchors = []
    if pick is not None:
        if pre_poses and pick >= 2:
            offset = np.stack([g.pre_pick_pos - g.pick_pos for g in grasps])
            anchors.append((pick - 1, _pre_pose(robot, q_pick, offset)))
        anchors.append((pick, q_pick[:, -1]))
    if lift_at is not None:
        offset = np.stack([g.post_pick_pos - g.pick_pos for g in grasps])
        anchors.append((lift_at, _translated_each(robot, q_pick[:, -1], offset)))
    if place is not None:
        if pre_poses and place - 1 > (pick or 0):
            offset = np.stack([g.pre_place_pos - g.place_pos for g in grasps])
            anchors.append((place - 1, _pre_pose(robot, q_place, offset)))
        anchors.append((place, q_place[:, -1]))
    return anchors


def _pre_pose(robot, q: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The pre-pose configurations of IK solutions (S, K, N): IK's own where it solved them."""
    return q[:, 0] if q.shape[1] == 2 else _translated_each(robot, q[:, -1], offsets)


def _translated_each(robot, q: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Configurations (S, N), each moved by its own offset (S, 3) (``seeds.translated``)."""
    if len(q) != len(offsets):
        raise ValueError(f"{len(q)} configurations but {len(offsets)} offsets")
    return translated(robot, q, offsets)


_SOLVED: set = set()
"""Structures (pytree, shapes, dtypes) solved before in this process: a new one compiles."""


def _signature(tree, solver: SolverConfig) -> tuple:
    """What a compiled solve depends on: the pytree structure (static fields included), the
    leaves' shapes and dtypes, the solver settings' structure."""
    return (
        jax.tree_util.tree_structure(tree),
        tuple((np.shape(x), str(jnp.result_type(x))) for x in jax.tree_util.tree_leaves(tree)),
        jax.tree_util.tree_structure(solver),
    )


def solve_stacked(
    robot,
    batches: list,
    seeds: list[np.ndarray],
    solver: SolverConfig,
    mesh: Mesh | None,
    progress: Progress = silent,
) -> list[SolveResult]:
    """The seeds of several tasks solved together, one compiled call per problem structure
    (tasks whose problems differ in shape, e.g. in their obstacle count, are solved in separate
    calls); results split back per task, in order."""
    groups: dict[tuple, list[int]] = {}
    for i, b in enumerate(batches):
        groups.setdefault(_signature(b, solver), []).append(i)
    results: list = [None] * len(batches)
    for members in groups.values():
        found = solve_group(
            robot, [batches[i] for i in members], [seeds[i] for i in members], solver, mesh,
            progress,
        )  # fmt: skip
        for i, r in zip(members, found, strict=True):
            results[i] = r
    return results


def solve_group(robot, batches, seeds, solver, mesh, progress) -> list[SolveResult]:
    """One compiled call over tasks of one problem structure."""
    batch = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *batches)
    count, steps = sum(len(s) for s in seeds), seeds[0].shape[1]
    signature = _signature(batch, solver)
    if signature not in _SOLVED:
        progress(
            "compile",
            f"the solver for {count} seeds x {steps} waypoints (once per process and problem "
            "shape; the persistent cache keeps it for later runs)",
        )
    progress("solve", f"{count} seeds x {steps} waypoints")
    groups = np.repeat(np.arange(len(seeds), dtype=np.int32), [len(s) for s in seeds])
    result = map_sharded(
        _solve_grouped, (robot,), (batch, jnp.asarray(np.concatenate(seeds)), groups), mesh,
        (solver,),
    )  # fmt: skip
    _SOLVED.add(signature)
    bounds = np.cumsum([0] + [len(s) for s in seeds])
    return [
        jax.tree_util.tree_map(lambda x, a=a, b=b: x[a:b], result)
        for a, b in itertools.pairwise(bounds)
    ]


def _with_start(q0: np.ndarray, *parts) -> np.ndarray:
    num_seeds = parts[0].shape[0]
    return np.concatenate(
        [np.broadcast_to(q0, (num_seeds, 1, q0.shape[-1]))] + [np.asarray(x) for x in parts],
        axis=1,
    )


def one_step_candidates(
    preps: list[Prepared], mesh: Mesh | None = None, progress: Progress = silent
) -> list[Candidates]:
    """Solve the one-step problems of prepared tasks, every seed of every task in one call."""
    config = preps[0].config
    robot = preps[0].scene.robot
    batches = [
        select_problems([pr["one-step"] for pr in p.problems], p.grasp_of_seed) for p in preps
    ]
    results = solve_stacked(robot, batches, [p.seeds for p in preps], config.solver, mesh, progress)
    shape = config.problem
    return [
        Candidates(
            _with_start(p.scene.q_start, r.waypoints), r, shape.pick_waypoint, shape.num_waypoints
        )
        for p, r in zip(preps, results, strict=True)
    ]


def pick_candidates(
    preps: list[Prepared], mesh: Mesh | None = None, progress: Progress = silent
) -> list[Candidates]:
    """Two-step, first call: the pick plans of prepared tasks (they end at the pick)."""
    config = preps[0].config
    robot = preps[0].scene.robot
    T2 = config.problem.two_step_waypoints
    batches = [select_problems([pr["pick"] for pr in p.problems], p.grasp_of_seed) for p in preps]
    results = solve_stacked(robot, batches, [p.seeds for p in preps], config.solver, mesh, progress)
    return [
        Candidates(_with_start(p.scene.q_start, r.waypoints), r, T2, T2)
        for p, r in zip(preps, results, strict=True)
    ]


def place_candidates(
    preps: list[Prepared],
    picks: list[Candidates],
    chosen: list[int],
    mesh: Mesh | None = None,
    progress: Progress = silent,
) -> list[Candidates]:
    """Two-step, second call: every seed plans the place from where the chosen pick plan ends
    (the robot holding the object there); returns the whole two-step candidates (the chosen pick
    plan followed by each seed's place plan). Sets each task's ``grasp_of_seed`` to the chosen
    plan's grasp."""
    config = preps[0].config
    robot = preps[0].scene.robot
    T2 = config.problem.two_step_waypoints
    batches, seeds = [], []
    for p, first, c in zip(preps, picks, chosen, strict=True):
        num_seeds = len(p.grasp_of_seed)
        g = int(p.grasp_of_seed[c])
        p.grasp_of_seed = np.full(num_seeds, g)
        q_mid = np.asarray(first.waypoints[c, -1])
        _, q_place = pair_solutions({g: q_mid[None, None]}, p.places, np.full(num_seeds, g), p.rng,
                            float(q_mid[2]), _nearest(config))  # fmt: skip
        grasps = [p.task.grasps[g]] * num_seeds
        anchors = pose_anchors(robot, grasps, np.broadcast_to(q_mid, (num_seeds, 1, len(q_mid))), q_place,
                               None, T2, config.problem.pre_poses,
                               lift_waypoints(config.problem)["place"])  # fmt: skip
        noise = np.asarray(config.seeding.noise)
        seeds.append(interpolate_seeds(q_mid, anchors, T2, noise, p.rng, p.router))
        place = dataclasses.replace(p.problems[g]["place"], q_start=jnp.asarray(q_mid))
        batches.append(select_problems([place], np.zeros(num_seeds, dtype=int)))
    seconds = solve_stacked(robot, batches, seeds, config.solver, mesh, progress)
    out = []
    for p, first, c, second in zip(preps, picks, chosen, seconds, strict=True):
        chosen_first = jax.tree_util.tree_map(
            lambda x, c=c: jnp.broadcast_to(x[c], x.shape), first.result
        )
        # worst of the two plans (status codes: 0 is success), costs added
        fields = jax.tree_util.tree_map(jnp.maximum, chosen_first, second)
        fields = dataclasses.replace(
            fields,
            cost=chosen_first.cost + second.cost,
            min_clearance=jnp.minimum(chosen_first.min_clearance, second.min_clearance),
        )
        pick_part = np.broadcast_to(first.waypoints[c, 1:], (len(p.grasp_of_seed), T2, 8))
        out.append(
            Candidates(
                _with_start(p.scene.q_start, pick_part, second.waypoints), fields, T2, 2 * T2
            )
        )
    return out


def by_cost(status, cost) -> tuple[np.ndarray, np.ndarray]:
    """Every seed, the converged ones first, each group cheapest first; and which converged."""
    converged = np.asarray(status) == Status.CONVERGED
    return np.lexsort((np.asarray(cost), ~converged)), converged


def reached_poses(candidates: Candidates, solver: SolverConfig) -> np.ndarray:
    """(S,) the seeds that did not converge but reach their poses within the solver's
    tolerances, with finite waypoints: short of clear on the sphere model alone
    (``VerificationConfig.fallback_clearance`` verifies them on the real geometry)."""
    result = candidates.result
    finite = np.all(np.isfinite(candidates.waypoints), axis=(1, 2))
    return (
        (np.asarray(result.status) != Status.CONVERGED)
        & finite
        & (np.asarray(result.position_error) <= float(solver.position_tolerance))
        & (np.asarray(result.rotation_error) <= float(solver.rotation_tolerance))
    )
