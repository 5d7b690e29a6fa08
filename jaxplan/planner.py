"""One-step and two-step pick-and-place planning over many seeds, verified in MuJoCo.

``plan(scene, mode="one-step")`` plans the whole task as one trajectory (the paper: 10
waypoints, pick pose at waypoint 5, place pose at 10); ``mode="two-step"`` is the classical
pipeline: it plans pick trajectories (5 waypoints), takes the cheapest one that MuJoCo
verifies, as a pick planner on its own would, and then plans the place trajectory (5 waypoints,
the object in the hand) from where it ends. Every seed is optimised by the augmented-Lagrangian solver in one
vmapped call; the best seed is the cheapest one that MuJoCo's own collision detection on the real
geometry confirms (no contact along the waypoints and their straight-line interpolation other
than the intended ones, poses within 1 mm and 0.01 rad, limits held).
"""

from __future__ import annotations

import dataclasses
import itertools
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.sharding import Mesh

from .collision import attach_object, point_obstacle_distance
from .errors import ConfigurationError, SceneError, choose
from .grasps import Grasp, grasp_candidates
from .kinematics import joint_values
from .problem import PlanningProblem, build_problem, rotation_log
from .scene import Scene
from .seeds import ik_restarts, interpolate_seeds, wrap_near
from .sharding import map_sharded
from .solver import SolverConfig, Status, solve

MODES = ("one-step", "two-step")
HAND_GEOM_LINKS = ("wrist_roll_link", "hand_palm_link", "hand_l_finger_link", "hand_r_finger_link")


TRAJECTORY_SOLVER = SolverConfig(
    outer_iterations=6,
    inner_iterations=15,
    pose_penalty=1000.0,
    collision_penalty=1e4,
    penalty_growth=3.0,
)
"""Default trajectory solver settings (at most 6 x 15 iterations; chosen on the default scene,
where 5 x 10 left more seeds unconverged; ``jaxplan sweep`` measures such choices)."""
IK_SOLVER = SolverConfig(outer_iterations=5, inner_iterations=8, pose_penalty=1000.0)
"""Default IK solver settings."""


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Planner settings (host-side; the solver's own settings are in ``solver``)."""

    num_waypoints: int = 10
    """One-step: T, the number of waypoints after the start."""
    pick_waypoint: int = 5
    """One-step: the waypoint with the pick pose (the place pose is at T)."""
    two_step_waypoints: int = 5
    """Two-step: waypoints of each of the two plans."""
    interp_points: int = 5
    """Collision check points between consecutive waypoints (besides the waypoints); 5 from
    ``jaxplan sweep interp`` (``results/sweep_interp_cpu``: 2 loses a task, 8 gains none)."""
    pre_poses: bool = True
    """Constrain the waypoints before the pick and the place to the pre-grasp and pre-place
    poses (``jaxplan.grasps``), so the hand closes in on the object, and carries it into the
    rack, on short straight moves. Without them the hand turns on the final approach and
    knocks the object in simulation (``jaxplan.rollout``)."""
    margin: float = 0.005
    """Collision margin of the sphere model [m] (the spheres themselves are conservative)."""
    weights: tuple[float, ...] | None = None
    """Per-joint weights of the joint-step cost (default: all 1, the paper's plain sum)."""
    ik_restarts: int = 32
    """IK restarts per grasp and target."""
    noise: tuple[float, ...] = (0.03, 0.03, 0.1, 0.03, 0.1, 0.1, 0.1, 0.1)
    """Std of the Gaussian noise added to seed waypoints, per joint [m, rad]."""
    verify_candidates: int = 16
    """Converged seeds checked in MuJoCo: the cheapest, at most this many, until one passes;
    with ``simulate`` also the quickest (by timed motion), at most this many; two-step also
    checks at most this many pick plans on their own."""
    simulate: bool = True
    """Time-parameterise and simulate the verified seeds (``jaxplan.rollout``) and return the
    fastest executable one; False: return the cheapest verified seed, unsimulated (faster; its
    timed execution is then unchecked)."""
    simulate_candidates: int = 8
    """Verified seeds simulated: the quickest by their timed motion (``execution.motion_times``),
    at most this many, plus the cheapest verified seed if it is not among them."""
    backend: str | None = None
    """Rollout backend: ``c`` (``mujoco.rollout``) or ``mjx``; default: ``mjx`` on a GPU."""
    solver: SolverConfig = dataclasses.field(default_factory=lambda: TRAJECTORY_SOLVER)
    """Trajectory solver settings."""
    ik_solver: SolverConfig = dataclasses.field(default_factory=lambda: IK_SOLVER)
    """IK solver settings."""


@dataclasses.dataclass(frozen=True)
class Plan:
    """Every seed's result and the best verified one."""

    mode: str
    scene: str
    joint_names: tuple[str, ...]
    waypoints: np.ndarray
    """(S, T+1, 8) every seed's waypoints, start included."""
    status: np.ndarray
    """(S,) solver status per seed (``Status``), on the sphere model."""
    cost: np.ndarray
    """(S,) sum of squared joint steps."""
    position_error: np.ndarray
    """(S,) largest palm position error at the pose waypoints [m]."""
    rotation_error: np.ndarray
    """(S,) largest palm rotation error [rad]."""
    min_clearance: np.ndarray
    """(S,) smallest sphere-model clearance over all check points [m]."""
    grasp: np.ndarray
    """(S,) index into ``grasps`` of the grasp each seed uses."""
    grasps: tuple[Grasp, ...]
    verified: dict[int, dict]
    """Seed -> MuJoCo verification report, for the seeds that were checked."""
    best: int | None
    """The returned seed: the fastest one whose simulated execution is executable (with
    ``simulate``), else the cheapest verified one; None when no seed passed."""
    pick_waypoint: int
    place_waypoint: int
    planning_time_s: float
    simulation_time_s: float = 0.0
    """Time spent timing and simulating the candidates (after planning) [s]."""
    simulated: dict[int, dict] = dataclasses.field(default_factory=dict)
    """Seed -> simulated execution verdict (``rollout.Verdict.to_dict``), for the simulated
    seeds."""
    execution: object | None = None
    """The timed executions of the simulated seeds (``execution.Execution``), in the order of
    ``simulated``; None without simulation."""
    lowest_cost: int | None = None
    """What taking the lowest cost would return: the first of the ``verify_candidates``
    cheapest converged seeds that passes verification (None if none does)."""

    @property
    def success(self) -> bool:
        return self.best is not None

    @property
    def best_waypoints(self) -> np.ndarray | None:
        return None if self.best is None else self.waypoints[self.best]

    def path_length(self, seed: int | None = None) -> float:
        """Sum of joint-space step norms of a seed's waypoints (default: the best)."""
        seed = self.best if seed is None else seed
        if seed is None:
            return float("nan")
        return float(np.sum(np.linalg.norm(np.diff(self.waypoints[seed], axis=0), axis=1)))

    def status_names(self) -> list[str]:
        return [Status(int(s)).name.lower() for s in self.status]

    @property
    def execution_time_s(self) -> float | None:
        """Simulated execution time of the returned seed [s] (None if not simulated)."""
        verdict = self.simulated.get(self.best) if self.best is not None else None
        return None if verdict is None else float(verdict["execution_time_s"])

    @property
    def best_execution(self):
        """The returned seed's timed execution (``execution.Execution`` of one candidate), or
        None if it was not simulated."""
        if self.best is None or self.best not in self.simulated:
            return None
        return self.execution[list(self.simulated).index(self.best)]


# --------------------------------------------------------------------------- the task


@dataclasses.dataclass(frozen=True)
class Task:
    """What a scene asks for, resolved on the host: obstacles, grasps, supports."""

    scene: Scene
    obstacles: object
    grasps: tuple[Grasp, ...]
    object_spheres: object
    pick_support: str
    place_support: str
    truth: Task | None = None
    """The scene's true task when this one was perceived: verification runs on the real
    geometry and names of ``truth`` (the poses aimed at stay the perceived ones)."""


def perceived_task(scene: Scene, seed: int = 0) -> Task:
    """The task as the robot's head camera sees it (``jaxplan.perception``): obstacles, grasps
    and supports from a noisy depth point cloud (noise from ``seed``), nothing from the scene
    file's poses. The pick object is recognised by its size (the scene file's box
    dimensions: which object to fetch is the user's instruction, not a pose)."""
    from .perception import matching_scene_object, perceive
    from .perception import perceived_task as from_perception

    seen = from_perception(perceive(scene, seed, pick_rule=matching_scene_object(scene)))
    return Task(
        scene=scene,
        obstacles=seen.obstacles,
        grasps=seen.grasps,
        object_spheres=seen.object_spheres,
        pick_support=seen.pick_support,
        place_support=seen.place_support,
        truth=resolve_task(scene),
    )


def _support_below(obstacles, point: np.ndarray, exclude: str) -> str:
    """The obstacle directly below a point (the surface an object rests on)."""
    best, best_gap = None, np.inf
    for i, name in enumerate(obstacles.names):
        if obstacles.body_names[i] == exclude or bool(obstacles.is_plane[i]):
            continue
        center, rot, half = (
            np.asarray(x[i]) for x in (obstacles.center, obstacles.rot, obstacles.half)
        )
        local = rot.T @ (point - center)
        if np.all(np.abs(local[:2]) <= half[:2]):
            gap = local[2] - half[2]
            if -0.01 <= gap <= 0.02 and gap < best_gap:  # it rests there
                best, best_gap = name, gap
    if best is None:
        raise SceneError(f"nothing supports the point {np.round(point, 3).tolist()}")
    return best


def resolve_task(scene: Scene) -> Task:
    """Grasps, obstacles and support surfaces of a scene's pick-and-place task."""
    model = scene.model
    obstacles = scene.obstacles()
    geoms = [
        g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(scene.pick_object).id
    ]
    if len(geoms) != 1 or model.geom_type[geoms[0]] != mujoco.mjtGeom.mjGEOM_BOX:
        raise SceneError(
            f"pick object {scene.pick_object!r} must be one box geom (its principal axes)"
        )
    data = scene.start_data()
    g = geoms[0]
    obj_pos, obj_rot = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()
    half = np.array(model.geom_size[g])
    place_pos, place_rot = scene.site_pose(scene.place_target)
    inside = np.asarray(point_obstacle_distance(jnp.asarray(place_pos), obstacles)) < 0
    for i in np.flatnonzero(inside):  # the place target must be free space
        if obstacles.body_names[i] != scene.pick_object and not bool(obstacles.is_plane[i]):
            raise SceneError(
                f"place target {scene.place_target!r} lies inside obstacle {obstacles.names[i]!r}"
            )
    grasps = grasp_candidates(obj_pos, obj_rot, half, scene.q_start[:2], place_pos, place_rot)
    bottom = obj_pos - np.array([0.0, 0.0, half[2] + 0.001])
    place_bottom = place_pos - np.array([0.0, 0.0, half[2] + 0.001])
    return Task(
        scene=scene,
        obstacles=obstacles,
        grasps=tuple(grasps),
        object_spheres=scene.object_spheres(scene.pick_object),
        pick_support=_support_below(obstacles, bottom, scene.pick_object),
        place_support=_support_below(obstacles, place_bottom, scene.pick_object),
    )


# --------------------------------------------------------------------------- problems


def _pose_targets(grasp: Grasp, pick: int | None, place: int | None, pre_poses: bool) -> list:
    """Palm pose equalities: the pick at waypoint ``pick`` and the place at ``place`` (either
    may be None), each preceded by its pre-pose at the waypoint before when ``pre_poses``."""
    targets = []
    if pick is not None:
        if pre_poses and pick >= 2:
            targets.append((pick - 1, grasp.pre_pick_pos, grasp.pick_rot))
        targets.append((pick, grasp.pick_pos, grasp.pick_rot))
    if place is not None:
        if pre_poses and place - 1 > (pick or 0):
            targets.append((place - 1, grasp.pre_place_pos, grasp.place_rot))
        targets.append((place, grasp.place_pos, grasp.place_rot))
    return targets


def _problems(
    task: Task, grasp: Grasp, config: PlanConfig, q_start: np.ndarray, mode: str
) -> dict[str, PlanningProblem]:
    """The IK problems of one grasp and the trajectory problems of ``mode``."""
    robot, obstacles, obj = task.scene.robot, task.obstacles, task.scene.pick_object
    carried = attach_object(task.object_spheres, grasp.palm_T_object)
    common = dict(interp_points=config.interp_points, margin=config.margin, weights=config.weights)
    T, p = config.num_waypoints, config.pick_waypoint
    T2 = config.two_step_waypoints
    supports = dict(pick_support=task.pick_support, place_support=task.place_support)
    problems = {
        "ik_pick": build_problem(robot, obstacles, q_start, 1, [(1, grasp.pick_pos, grasp.pick_rot)],
                                 interp_points=0, margin=config.margin, pick_object=obj, pick_waypoint=1),
        "ik_place": build_problem(robot, obstacles, q_start, 1, [(1, grasp.place_pos, grasp.place_rot)],
                                  interp_points=0, margin=config.margin, pick_object=obj, carried=carried,
                                  carry_from=0, **supports),
    }  # fmt: skip
    if mode == "one-step":
        problems["one-step"] = build_problem(robot, obstacles, q_start, T,
                                  _pose_targets(grasp, p, T, config.pre_poses),
                                  pick_object=obj, pick_waypoint=p, carried=carried, carry_from=p,
                                  **supports, **common)  # fmt: skip
    else:
        problems["pick"] = build_problem(robot, obstacles, q_start, T2, _pose_targets(grasp, T2, None, config.pre_poses),
                                         pick_object=obj, pick_waypoint=T2, **common)  # fmt: skip
        problems["place"] = build_problem(robot, obstacles, q_start, T2, _pose_targets(grasp, None, T2, config.pre_poses),
                                          pick_object=obj, carried=carried, carry_from=0, **supports, **common)  # fmt: skip
    return problems


def _stack(items):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *items)


def _select(items, index) -> PlanningProblem:
    """``items[index[0]], items[index[1]], ...`` stacked along a new leading axis: the few
    distinct items are stacked once, then gathered (stacking one copy per seed costs an XLA
    concatenation of as many operands, whose compile time grows faster than the seed count)."""
    index = jnp.asarray(np.asarray(index, dtype=np.int32))
    return jax.tree_util.tree_map(lambda x: x[index], _stack(items))


solve_seeds = jax.jit(jax.vmap(solve, in_axes=(None, 0, 0, None)))
"""The pure compiled core: ``solve_seeds(robot, problems, seeds, solver_config)`` optimises one
seed (T, 8) per problem, problems stacked along a leading axis (grasps and tasks differ in data,
not in structure, so seeds of several grasps and tasks share one call)."""


def _ik(task: Task, problems, config: PlanConfig, key: str, target: str, rng, mesh=None):
    """IK solutions per grasp, cheapest first: the converged ones (the best few if none
    converged), and how many converged. Every grasp's restarts are solved in one call."""
    robot = task.scene.robot
    starts = []
    for grasp in task.grasps:
        pos, rot = (
            (grasp.pick_pos, grasp.pick_rot)
            if target == "pick"
            else (grasp.place_pos, grasp.place_rot)
        )
        starts.append(
            ik_restarts(robot, pos, rot, config.ik_restarts, rng, float(task.scene.q_start[2]))
        )
    batch = _select(
        [probs[key] for probs in problems], np.repeat(np.arange(len(problems)), config.ik_restarts)
    )
    result = solve_seeds(
        robot, batch, jnp.asarray(np.concatenate(starts))[:, None], config.ik_solver
    )
    q_all = np.asarray(result.waypoints[:, 0])
    ok_all = np.asarray(result.status) == Status.CONVERGED
    cost_all = np.asarray(result.cost)
    out, counts = [], []
    for g in range(len(task.grasps)):
        part = slice(g * config.ik_restarts, (g + 1) * config.ik_restarts)
        q, ok, cost = q_all[part], ok_all[part], cost_all[part]
        order = np.argsort(np.where(ok, cost, np.inf))
        good = order[ok[order]]
        out.append(q[good] if len(good) else q[order[:2]])
        counts.append(len(good))
    return out, np.array(counts)


def _pairs(sols_a, sols_b, grasp_of_seed, rng, yaw0):
    a = np.stack([sols_a[g][rng.integers(len(sols_a[g]))] for g in grasp_of_seed])
    b = np.stack([sols_b[g][rng.integers(len(sols_b[g]))] for g in grasp_of_seed])
    a[:, 2] = wrap_near(a[:, 2], yaw0)
    b[:, 2] = wrap_near(b[:, 2], a[:, 2])
    return a, b


@dataclasses.dataclass
class _Prepared:
    """One task's host-side preparation: problems, IK and seeds."""

    scene: Scene
    task: Task
    mode: str
    config: PlanConfig
    problems: list[dict[str, PlanningProblem]]
    grasp_of_seed: np.ndarray
    places: list[np.ndarray]
    """Place IK solutions per grasp (cheapest first)."""
    seeds: np.ndarray
    rng: np.random.Generator
    start: float


def _check_arguments(mode: str, num_seeds, config: PlanConfig) -> None:
    choose("mode", mode, MODES)
    if not isinstance(num_seeds, int | np.integer) or num_seeds < 1:
        raise ConfigurationError(f"num_seeds must be a positive integer; got {num_seeds!r}")
    if not 1 <= config.pick_waypoint < config.num_waypoints:
        raise ConfigurationError(
            f"pick_waypoint must be in 1..{config.num_waypoints - 1}; got {config.pick_waypoint}"
        )


def _prepare(
    scene: Scene, mode: str, num_seeds: int, key, config: PlanConfig, mesh, task: Task | None
) -> _Prepared:
    start = time.perf_counter()
    seed_int = (
        int(jax.random.randint(key, (), 0, 2**31 - 1)) if isinstance(key, jax.Array) else int(key)
    )
    rng = np.random.default_rng(seed_int)
    task = resolve_task(scene) if task is None else task
    q0 = scene.q_start
    problems = [_problems(task, g, config, q0, mode) for g in task.grasps]
    picks, pick_ok = _ik(task, problems, config, "ik_pick", "pick", rng, mesh)
    places, place_ok = _ik(task, problems, config, "ik_place", "place", rng, mesh)
    places = [np.array(q) for q in places]
    # seeds go to the grasps in proportion to how reachable both of their poses are
    weight = np.minimum(pick_ok, place_ok).astype(float) + 1e-3
    grasp_of_seed = rng.choice(len(task.grasps), size=num_seeds, p=weight / weight.sum())
    first = min(num_seeds, len(task.grasps))
    grasp_of_seed[:first] = np.argsort(-weight)[:first]
    q_pick, q_place = _pairs(picks, places, grasp_of_seed, rng, float(q0[2]))
    noise = np.asarray(config.noise)
    if mode == "one-step":
        T, p = config.num_waypoints, config.pick_waypoint
        seeds = interpolate_seeds(q0, [(p, q_pick), (T, q_place)], T, noise, rng)
    else:
        T2 = config.two_step_waypoints
        seeds = interpolate_seeds(q0, [(T2, q_pick)], T2, noise, rng)
    return _Prepared(scene, task, mode, config, problems, grasp_of_seed, places, seeds, rng, start)


def _solve_stacked(
    robot, batches: list, seeds: list[np.ndarray], solver: SolverConfig, mesh
) -> list:
    """One compiled call over the seeds of several tasks; results split back per task."""
    try:
        batch = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *batches)
    except ValueError as err:
        raise ConfigurationError(
            "tasks planned together must have the same structure (obstacles, spheres, "
            f"waypoints); plan them separately: {err}"
        ) from err
    result = map_sharded(
        solve_seeds, (robot,), (batch, jnp.asarray(np.concatenate(seeds))), mesh, (solver,)
    )
    bounds = np.cumsum([0] + [len(s) for s in seeds])
    return [
        jax.tree_util.tree_map(lambda x, a=a, b=b: x[a:b], result)
        for a, b in itertools.pairwise(bounds)
    ]


def plan_many(
    scenes: list[Scene],
    mode: str = "one-step",
    num_seeds: int = 16,
    key: int | jax.Array = 0,
    config: PlanConfig | None = None,
    mesh: Mesh | None = None,
    tasks: list[Task | None] | None = None,
) -> list[Plan]:
    """Plan several tasks (e.g. one scene with its object at different places) at once: the
    seeds of all tasks are optimised in one compiled call. The tasks must share their
    structure (the same robot, obstacle count and settings). Each ``Plan``'s planning time is
    the time until the whole batch was done. The seeds are sharded over ``mesh`` (default:
    every local device; see ``jaxplan.sharding``). ``tasks`` (one per scene, None for the
    scene's own) plans for a task modelled otherwise, e.g. ``perceived_task``."""
    config = config or PlanConfig()
    _check_arguments(mode, num_seeds, config)
    if not scenes:
        raise ConfigurationError("plan_many needs at least one scene")
    robot = scenes[0].robot
    tasks = [None] * len(scenes) if tasks is None else list(tasks)
    if len(tasks) != len(scenes):
        raise ConfigurationError(f"{len(tasks)} tasks given for {len(scenes)} scenes")
    preps = [
        _prepare(sc, mode, num_seeds, key, config, mesh, task)
        for sc, task in zip(scenes, tasks, strict=True)
    ]
    pick_verified = [True] * len(preps)  # two-step: whether a pick plan passed on its own
    if mode == "one-step":
        batches = [_select([pr["one-step"] for pr in p.problems], p.grasp_of_seed) for p in preps]
        results = _solve_stacked(robot, batches, [p.seeds for p in preps], config.solver, mesh)
        outcomes = []
        for p, result in zip(preps, results, strict=True):
            q0 = p.scene.q_start
            waypoints = np.concatenate(
                [np.broadcast_to(q0, (num_seeds, 1, 8)), np.asarray(result.waypoints)], axis=1
            )
            outcomes.append((waypoints, result, config.pick_waypoint, config.num_waypoints))
    else:
        T2 = config.two_step_waypoints
        batches = [_select([pr["pick"] for pr in p.problems], p.grasp_of_seed) for p in preps]
        firsts = _solve_stacked(robot, batches, [p.seeds for p in preps], config.solver, mesh)
        # the classical two-step: the pick plan is chosen on its own (the cheapest one that
        # MuJoCo verifies), then every seed plans the place from where it ends
        choices = [_choose_pick_plan(p, f, T2) for p, f in zip(preps, firsts, strict=True)]
        chosen = [c for c, _ in choices]
        pick_verified = [ok for _, ok in choices]
        batches2, seeds2 = [], []
        for p, first, c in zip(preps, firsts, chosen, strict=True):
            g = int(p.grasp_of_seed[c])
            p.grasp_of_seed = np.full(num_seeds, g)
            q_mid = np.asarray(first.waypoints[c, -1])
            places = p.places[g]
            q_place = places[p.rng.integers(len(places), size=num_seeds)]
            q_place[:, 2] = wrap_near(q_place[:, 2], np.full(num_seeds, q_mid[2]))
            seeds2.append(
                interpolate_seeds(q_mid, [(T2, q_place)], T2, np.asarray(config.noise), p.rng)
            )
            place = dataclasses.replace(p.problems[g]["place"], q_start=jnp.asarray(q_mid))
            batches2.append(_select([place], np.zeros(num_seeds, dtype=int)))
        firsts = [
            jax.tree_util.tree_map(lambda x, c=c: jnp.broadcast_to(x[c], x.shape), first)
            for first, c in zip(firsts, chosen, strict=True)
        ]
        seconds = _solve_stacked(robot, batches2, seeds2, config.solver, mesh)
        outcomes = []
        for p, first, second in zip(preps, firsts, seconds, strict=True):
            q0 = p.scene.q_start
            waypoints = np.concatenate(
                [
                    np.broadcast_to(q0, (num_seeds, 1, 8)),
                    np.asarray(first.waypoints),
                    np.asarray(second.waypoints),
                ],
                axis=1,
            )
            fields = jax.tree_util.tree_map(
                lambda a, b: jnp.maximum(a, b), first, second
            )  # worst of the two plans (status codes: 0 is success)
            fields = dataclasses.replace(
                fields,
                cost=first.cost + second.cost,
                min_clearance=jnp.minimum(first.min_clearance, second.min_clearance),
            )
            outcomes.append((waypoints, fields, T2, 2 * T2))
    return [
        _finish(p, waypoints, fields, pick_wp, place_wp, verify)
        for p, (waypoints, fields, pick_wp, place_wp), verify in zip(
            preps, outcomes, pick_verified, strict=True
        )
    ]


def _by_cost(status, cost) -> tuple[np.ndarray, np.ndarray]:
    """Every seed, the converged ones first, each group cheapest first; and which converged."""
    converged = np.asarray(status) == Status.CONVERGED
    return np.lexsort((np.asarray(cost), ~converged)), converged


def _choose_pick_plan(p: _Prepared, first, T2: int) -> tuple[int, bool]:
    """Two-step: the seed whose pick plan is executed, chosen as a pick planner on its own
    would: the cheapest converged pick plan that MuJoCo verifies (at most
    ``verify_candidates`` are checked), and whether one did; else the cheapest pick plan,
    converged ones first (the plan then fails: no pick plan to execute)."""
    order, converged = _by_cost(first.status, first.cost)
    real = p.task.truth or p.task
    q0 = np.asarray(p.scene.q_start)[None]
    for s in order[converged[order]][: p.config.verify_candidates]:
        waypoints = np.concatenate([q0, np.asarray(first.waypoints[s])])
        grasp = p.task.grasps[p.grasp_of_seed[s]]
        if verify_trajectory(real, waypoints, T2, None, grasp)["ok"]:
            return int(s), True
    return int(order[0]), False


def plan(
    scene: Scene,
    mode: str = "one-step",
    num_seeds: int = 16,
    key: int | jax.Array = 0,
    config: PlanConfig | None = None,
    mesh: Mesh | None = None,
    task: Task | None = None,
) -> Plan:
    """Plan a pick-and-place for ``num_seeds`` seeds and return every seed's result (seeds
    sharded over ``mesh``, default every local device). ``task`` replaces the scene's own
    task (e.g. ``perceived_task(scene)``: plan on what the robot sees, verify on the truth).
    The default 16 seeds is the fewest with the best success rate in ``jaxplan sweep seeds``
    (``results/sweep_seeds_gpu``); on that GPU 256 took no longer and 1,024 about a third
    longer."""
    return plan_many(
        [scene], mode=mode, num_seeds=num_seeds, key=key, config=config, mesh=mesh, tasks=[task]
    )[0]


def _finish(
    p: _Prepared, waypoints, fields, pick_wp: int, place_wp: int, verify: bool = True
) -> Plan:
    """Verify converged seeds and assemble the Plan: the cheapest verified seed; with
    ``simulate`` also the quickest ones (by their timed motion) until ``simulate_candidates``
    pass, all of which are simulated. ``verify=False`` (a two-step whose pick plans all failed
    verification) checks none: the plan fails."""
    status = np.asarray(fields.status)
    cost = np.asarray(fields.cost)
    verified: dict[int, dict] = {}
    by_cost_all, converged = _by_cost(status, cost)
    order = [int(s) for s in by_cost_all if converged[s]] if verify else []
    real = p.task.truth or p.task

    def passes(s: int) -> bool:
        if s not in verified:
            grasp = p.task.grasps[p.grasp_of_seed[s]]
            verified[s] = verify_trajectory(real, waypoints[s], pick_wp, place_wp, grasp)
        return verified[s]["ok"]

    by_cost = order[: p.config.verify_candidates]
    passed: list[int] = []
    if p.config.simulate and order:
        # verify the candidates that would run fastest first (the simulation measures time,
        # and the cheapest plans are often not the quickest: the cost weighs base metres and
        # arm radians alike); timed for every seed, so the shapes do not depend on how many
        # converged
        from .execution import motion_times

        finite = np.all(np.isfinite(waypoints), axis=(1, 2))  # a diverged seed stays out
        times = motion_times(
            p.scene.robot,
            np.where(finite[:, None, None], waypoints, waypoints[:, :1]),
            mode=p.mode,
            pick_waypoint=pick_wp,
            place_waypoint=place_wp,
        )
        times = np.where(finite, times, np.inf)
        by_time = [int(s) for s in np.argsort(times, kind="stable") if converged[s]]
        for s in by_time[: p.config.verify_candidates]:
            if len(passed) >= p.config.simulate_candidates:
                break
            if passes(s):
                passed.append(s)
    lowest_cost = next((s for s in by_cost if passes(s)), None)
    if lowest_cost is not None and lowest_cost not in passed:
        passed.append(lowest_cost)  # simulated too: what taking the lowest cost would give
    best, simulated, execution = lowest_cost, {}, None
    planned = time.perf_counter()
    if p.config.simulate and passed:
        from .rollout import evaluate

        grasps = [p.task.grasps[p.grasp_of_seed[s]] for s in passed]
        evaluation = evaluate(
            p.scene,
            waypoints[passed],
            mode=p.mode,
            pick_waypoint=pick_wp,
            place_waypoint=place_wp,
            palm_pick_pose=(
                np.stack([g.pick_pos for g in grasps]),
                np.stack([g.pick_rot for g in grasps]),
            ),
            backend=p.config.backend,
        )
        simulated = {s: v.to_dict() for s, v in zip(passed, evaluation.verdicts, strict=True)}
        execution = evaluation.executions
        best = None if evaluation.best is None else passed[evaluation.best]
    simulation_time = time.perf_counter() - planned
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
        verified=verified,
        best=best,
        pick_waypoint=pick_wp,
        place_waypoint=place_wp,
        planning_time_s=planned - p.start,
        simulation_time_s=simulation_time,
        simulated=simulated,
        execution=execution,
        lowest_cost=lowest_cost,
    )


# --------------------------------------------------------------------------- verification


def verify_trajectory(
    task: Task,
    waypoints: np.ndarray,
    pick_waypoint: int,
    place_waypoint: int | None,
    grasp: Grasp,
    resolution: float = 0.005,
) -> dict:
    """Check a trajectory with MuJoCo on the real geometry: poses at the pick and place
    waypoints (1 mm, 0.01 rad), joint limits, and contacts along the waypoints and their
    straight-line interpolation, sampled so finely that no point of the robot or of the carried
    object moves more than ``resolution`` [m] between two samples (a bound from the joint
    steps and the robot's reach). Allowed contacts: the pick object with the hand (approach and
    carrying), with its support right after the pick and with the rack on the way in.
    ``place_waypoint=None`` checks a pick plan alone (it ends at the pick)."""
    scene = task.scene
    model, robot = scene.model, scene.robot
    data = mujoco.MjData(model)
    adr = robot.qpos_addresses(model)
    obj_body = model.body(scene.pick_object).id
    obj_adr = model.joint(model.body_jntadr[obj_body]).qposadr[0]
    palm = model.body("hand_palm_link").id
    robot_bodies = {model.body(n).id for n in robot.body_names}
    hand_bodies = {model.body(n).id for n in HAND_GEOM_LINKS}
    geom_id = {name: model.geom(name).id for name in (task.pick_support, task.place_support)}
    problems: list[str] = []
    lower, upper = np.asarray(robot.q_lower), np.asarray(robot.q_upper)
    if np.any(waypoints < lower - 1e-9) or np.any(waypoints > upper + 1e-9):
        problems.append("joint limits exceeded")
    T = waypoints.shape[0] - 1
    # robot joint values are affine in q (couplings are linear): interpolate them directly
    waypoint_joints = np.asarray(joint_values(robot, jnp.asarray(waypoints)))
    pose_errors = {}
    targets = [("pick", pick_waypoint, grasp.pick_pos, grasp.pick_rot)]
    if place_waypoint is not None:
        targets.append(("place", place_waypoint, grasp.place_pos, grasp.place_rot))
    for label, t, pos, rot in targets:
        _set_state(
            scene, data, np.asarray(joint_values(robot, waypoints[t])), adr, None, obj_adr, palm
        )
        err_p = float(np.linalg.norm(data.xpos[palm] - pos))
        err_r = float(
            np.linalg.norm(rotation_log(jnp.asarray(rot.T @ data.xmat[palm].reshape(3, 3))))
        )
        pose_errors[label] = (err_p, err_r)
        if err_p > 1e-3 or err_r > 1e-2:
            problems.append(f"{label} pose error {err_p * 1e3:.2f} mm, {err_r:.4f} rad")
    worst = None
    robot_geom = np.isin(model.geom_bodyid, list(robot_bodies))
    hand_geom = np.isin(model.geom_bodyid, list(hand_bodies))
    obj_geom = model.geom_bodyid == obj_body
    for seg in range(T):
        samples = _samples_for(waypoints[seg], waypoints[seg + 1], resolution)
        alpha = np.arange(samples + (seg == T - 1))[:, None] / samples
        joints = (1 - alpha) * waypoint_joints[seg] + alpha * waypoint_joints[seg + 1]
        carrying = seg >= pick_waypoint
        # pairs that are intended on this segment (the object's own, by geom of its partner)
        allowed_partner = np.zeros(model.ngeom, bool)
        if seg >= pick_waypoint - 1:
            allowed_partner |= hand_geom  # the hand around the object: approach and carrying
        if not carrying:
            allowed_partner |= ~robot_geom  # the object resting where it stands
        if seg == pick_waypoint:
            allowed_partner[geom_id[task.pick_support]] = True  # lifting it off its support
        if seg == T - 1 and place_waypoint is not None:
            allowed_partner[geom_id[task.place_support]] = True  # setting it down on the rack
        for k in range(len(joints)):
            _set_state(
                scene,
                data,
                joints[k],
                adr,
                grasp.palm_T_object if carrying else None,
                obj_adr,
                palm,
            )
            n = data.ncon
            if n == 0:
                continue
            g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
            dist = data.contact.dist[:n]
            involved = robot_geom[g1] | robot_geom[g2] | obj_geom[g1] | obj_geom[g2]
            partner = np.where(obj_geom[g1], g2, np.where(obj_geom[g2], g1, -1))
            intended = (partner >= 0) & allowed_partner[np.maximum(partner, 0)]
            bad = np.flatnonzero((dist < 0) & involved & ~intended)
            if len(bad) == 0:
                continue
            c = bad[np.argmin(dist[bad])]
            contact = (model.geom(g1[c]).name, model.geom(g2[c]).name, float(dist[c]))
            if worst is None or contact[2] < worst[2]:
                worst = contact
            problems.append(
                f"contact {contact[0]} / {contact[1]} ({round(contact[2], 4)} m) on segment {seg}"
            )
            break
    return {
        "ok": not problems,
        "problems": problems[:10],
        "pose_errors": pose_errors,
        "worst_contact": worst,
    }


REACH_RADIUS = 1.4
"""Farthest any point of the robot (carried object included) gets from the base's vertical
axis and from the arm's joint axes [m]; it bounds how far a point moves per radian."""


def _samples_for(q_a: np.ndarray, q_b: np.ndarray, resolution: float) -> int:
    """Samples on the straight segment q_a -> q_b so that no point moves more than
    ``resolution`` between two: base translation plus lift (times 1.5: the torso follows at
    half speed) plus reach times the rotation of the yaw and arm joints."""
    step = np.abs(np.asarray(q_b) - np.asarray(q_a))
    bound = step[0] + step[1] + 1.5 * step[3] + REACH_RADIUS * (step[2] + np.sum(step[4:]))
    return max(2, int(np.ceil(bound / resolution)))


def _set_state(scene, data, joints, adr, palm_T_object, obj_adr, palm) -> None:
    """The start state with the robot's joints at ``joints`` (``robot.joint_names`` order) and
    the object in the palm if given; kinematics and collision detection only."""
    model = scene.model
    data.qpos[:] = scene.qpos_start
    data.qpos[adr] = joints
    if palm_T_object is not None:
        mujoco.mj_kinematics(model, data)
        p_palm, r_palm = data.xpos[palm], data.xmat[palm].reshape(3, 3)
        p, r = palm_T_object
        data.qpos[obj_adr : obj_adr + 3] = p_palm + r_palm @ p
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (r_palm @ r).reshape(-1))
        data.qpos[obj_adr + 3 : obj_adr + 7] = quat
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
