"""``jaxplan.pipeline``: planning on the default scene, batched tasks, recompilation, the
two-step pipeline, simulated selection and honest failures.

Successes are checked by MuJoCo on the real geometry (``verify_trajectory``), independently of
the sphere model the solver used.
"""

import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT_BESIDE_LONG

import jaxplan
from jaxplan import pipeline, plan_file, planner, program_store, rollout
from jaxplan.choices import MODES
from jaxplan.config import PlanConfig
from jaxplan.execution import Execution, motion_profile
from jaxplan.pipeline import plan, plan_many
from jaxplan.scenarios import random_scene
from jaxplan.solver import Status
from jaxplan.task import resolve_task
from jaxplan.verify import verify_trajectory

SEEDS = 8  # every seed converges on the default scene in both modes (8 of 8 at this revision)


def solver_programs() -> tuple[int, int]:
    """The solver's compiled programs so far: jit's (a call outside the program store) and the
    store's (``program_store``: on with the compilation cache, as in these tests)."""
    return planner.solve_seeds._cache_size(), program_store.events["compiled"]


@pytest.fixture(scope="module")
def plans(scene):
    return {mode: plan(scene, mode=mode, num_seeds=SEEDS, key=0) for mode in MODES}


def test_task_time_counts_every_phase_and_two_step_stands_at_the_pick(plans, scene):
    """The task time adds the measured planning, simulated selection and execution; two-step's
    place call is the part of its planning after the pick plan was chosen; its execution stops
    once (at the pick, while the gripper closes), one-step's passes the pick moving."""
    one, two = plans["one-step"], plans["two-step"]
    assert one.place_planning_time_s is None
    assert 0.0 < two.place_planning_time_s < two.planning_time_s
    for planned in (one, two):
        assert planned.task_time_s == pytest.approx(
            planned.planning_time_s + planned.simulation_time_s + planned.execution_time_s
        )
    assert motion_profile(scene.robot, two.best_execution).stops == 1
    assert motion_profile(scene.robot, one.best_execution).stops == 0


@pytest.mark.parametrize("mode", MODES)
def test_both_modes_succeed_on_the_default_scene(plans, mode, scene):
    planned = plans[mode]
    assert planned.success, [v.problems for v in planned.verifications if v is not None]
    T = 10
    assert planned.waypoints.shape == (SEEDS, T + 1, 8)
    # one-step: pick at 5 of 10; two-step: 5 + 5 waypoints, the pick plan ending at 5
    assert (planned.pick_waypoint, planned.place_waypoint) == (5, 10)
    np.testing.assert_allclose(planned.waypoints[:, 0], np.tile(scene.q_start, (SEEDS, 1)))
    # an independent re-check of the returned best with MuJoCo's collision detection
    task = resolve_task(scene)
    best = planned.best
    report = verify_trajectory(
        task,
        planned.waypoints[best],
        planned.pick_waypoint,
        planned.place_waypoint,
        planned.grasps[planned.grasp[best]],
        resolution=0.0025,
    )
    assert report.ok, report.problems
    assert max(report.pose_errors["pick"]) < 1e-2
    assert report.pose_errors["pick"][0] <= 1e-3
    assert report.pose_errors["place"][0] <= 1e-3
    lower, upper = np.asarray(scene.robot.q_lower), np.asarray(scene.robot.q_upper)
    assert np.all(planned.waypoints[best] >= lower - 1e-9)
    assert np.all(planned.waypoints[best] <= upper + 1e-9)


def test_two_step_executes_the_cheapest_verified_pick_plan_then_plans_the_place(plans, scene):
    """Two-step is the classical pipeline: every seed shares one pick plan, the cheapest of the
    pick plans that MuJoCo verifies on its own, and plans its place from where it ends."""
    planned = plans["two-step"]
    pick_part = planned.waypoints[:, : planned.pick_waypoint + 1]
    np.testing.assert_array_equal(pick_part, np.broadcast_to(pick_part[:1], pick_part.shape))
    assert len(set(planned.grasp.tolist())) == 1
    grasp = planned.grasps[planned.grasp[0]]
    report = verify_trajectory(
        resolve_task(scene), pick_part[0], planned.pick_waypoint, None, grasp
    )
    assert report.ok, report.problems
    assert set(report.pose_errors) == {"pick"}
    # the place plans differ (their own seeds) and start at the pick
    assert not np.allclose(planned.waypoints[0, -3:-1], planned.waypoints[1, -3:-1])


def test_two_step_chooses_the_cheapest_pick_plan_that_verifies(scene):
    """The two-step pick-plan choice against MuJoCo: its pick plan converged and verifies on
    its own, and every cheaper converged pick plan fails verification."""
    config = PlanConfig()
    p = planner.prepare(scene, "two-step", SEEDS, 0, config)
    first = planner.pick_candidates([p])[0]
    T2 = config.problem.two_step_waypoints
    chosen, ok = pipeline.choose_pick_plan(p, first)
    status, cost = np.asarray(first.result.status), np.asarray(first.result.cost)
    task = resolve_task(scene)

    def verifies(s):
        grasp = p.task.grasps[p.grasp_of_seed[s]]
        return verify_trajectory(task, first.waypoints[s], T2, None, grasp).ok

    assert ok and status[chosen] == Status.CONVERGED and verifies(chosen)
    cheaper = [s for s in range(SEEDS) if status[s] == Status.CONVERGED
               and cost[s] < cost[chosen]]  # fmt: skip
    assert not any(verifies(s) for s in cheaper)


def test_two_step_without_a_verified_pick_plan_fails_honestly(scene, monkeypatch):
    """No pick plan verified: nothing is verified or simulated, and the plan is no success."""
    monkeypatch.setattr(
        pipeline, "choose_pick_plan", lambda p, first, exclude=frozenset(): (0, False)
    )
    result = plan(scene, mode="two-step", num_seeds=SEEDS, key=0)
    assert not result.success and not result.verified_seeds and not result.simulated_seeds


def test_two_step_whose_place_fails_tries_the_pick_plan_of_another_grasp(scene, monkeypatch):
    """The first grasp's place plans are made to fail (no seed converged): the place is planned
    again from the cheapest verified pick plan of another grasp, and that plan is returned."""
    calls = []
    real = pipeline.place_candidates

    def first_fails(preps, picks, chosen, mesh=None, progress=None):
        out = real(preps, picks, chosen, mesh, progress)
        calls.append(int(preps[0].grasp_of_seed[0]))
        if len(calls) == 1:
            result = out[0].result
            failed = dataclasses.replace(  # not converged, nor near its poses
                result,
                status=jnp.full_like(result.status, Status.INFEASIBLE),
                position_error=jnp.full_like(result.position_error, jnp.inf),
            )
            out[0] = dataclasses.replace(out[0], result=failed)
        return out

    monkeypatch.setattr(pipeline, "place_candidates", first_fails)
    result = plan(scene, mode="two-step", num_seeds=SEEDS, key=0)
    assert len(calls) == 2 and calls[0] != calls[1]
    assert result.success
    assert set(result.grasp.tolist()) == {calls[1]}


def _none_converged(candidates):
    """Candidates whose every seed the sphere model calls infeasible (waypoints kept)."""

    def infeasible(c):
        failed = jnp.full_like(c.result.status, Status.INFEASIBLE)
        return dataclasses.replace(c, result=dataclasses.replace(c.result, status=failed))

    return lambda *args, **kwargs: [infeasible(c) for c in candidates(*args, **kwargs)]


def test_seeds_short_of_clear_on_the_spheres_are_verified_at_the_fallback_clearance(
    scene, tmp_path, monkeypatch
):
    """No seed converged (the sphere model made to call every seed infeasible, its waypoints
    kept): without the fallback nothing is verified and the plan fails; with it the seeds that
    reach their poses are verified on the real geometry at the fallback clearance, and the
    cheapest that passes is returned as a fallback seed, which MuJoCo checks at that
    clearance on its own, and the plan file says so; at a clearance nothing keeps (3 cm: the
    base stands 2 cm above the floor) they are verified and rejected."""
    monkeypatch.setattr(
        pipeline, "one_step_candidates", _none_converged(pipeline.one_step_candidates)
    )
    config = PlanConfig().replace(simulate=False, rounds=1)
    off = plan(scene, num_seeds=SEEDS, key=0, config=config.replace(fallback_clearance=None))
    assert not off.success and not off.verified_seeds and not off.fallback_seeds
    on = plan(scene, num_seeds=SEEDS, key=0, config=config)
    clearance = config.verification.fallback_clearance
    assert on.success and on.fallback and on.fallback_seeds == (on.best,)
    assert on.fallback_clearance == clearance
    grasp = on.grasps[on.grasp[on.best]]
    task = resolve_task(scene)
    alone = verify_trajectory(task, on.waypoints[on.best], 5, 10, grasp, clearance=clearance)
    assert alone.ok, alone.problems
    cheaper = [s for s in range(SEEDS) if on.cost[s] < on.cost[on.best]]
    assert all(on.verifications[s] is not None and not on.verifications[s].ok for s in cheaper)
    record = plan_file.plan_record(on, scene, tmp_path)
    plan_file.validate(record)
    assert record["fallback_seeds"] == [on.best] and record["fallback_clearance_m"] == clearance
    far = plan(scene, num_seeds=SEEDS, key=0, config=config.replace(fallback_clearance=0.03))
    assert not far.success and far.verified_seeds
    assert all(not far.verifications[s].ok for s in far.verified_seeds)


def test_two_step_falls_back_to_a_pick_plan_verified_at_the_clearance(scene, monkeypatch):
    """Two-step: no pick plan converged (made so): the pick plan chosen is one that reaches its
    pose and that MuJoCo verifies on its own at the fallback clearance; without the fallback
    there is none."""
    config = PlanConfig()
    p = planner.prepare(scene, "two-step", SEEDS, 0, config)
    first = _none_converged(planner.pick_candidates)([p])[0]
    chosen, ok = pipeline.choose_pick_plan(p, first)
    grasp = p.task.grasps[p.grasp_of_seed[chosen]]
    T2 = config.problem.two_step_waypoints
    clearance = config.verification.fallback_clearance
    task = resolve_task(scene)
    assert ok and verify_trajectory(task, first.waypoints[chosen], T2, None, grasp,
                                    clearance=clearance).ok  # fmt: skip
    off = dataclasses.replace(p, config=config.replace(fallback_clearance=None))
    assert not pipeline.choose_pick_plan(off, first)[1]


def test_select_equals_stacking_one_problem_per_seed(scene):
    """``select_problems`` (stack the grasps' problems once, then gather) builds the same batch
    as stacking one copy per seed."""
    task = resolve_task(scene)
    config = PlanConfig()
    problems = [planner.trajectory_problems(task, g, config, scene.q_start, "one-step")["one-step"]
                for g in task.grasps[:2]]  # fmt: skip
    index = np.array([1, 0, 1, 1])
    gathered = planner.select_problems(problems, index)
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *[problems[i] for i in index])
    assert jax.tree_util.tree_structure(gathered) == jax.tree_util.tree_structure(stacked)
    leaves = zip(
        jax.tree_util.tree_leaves(gathered), jax.tree_util.tree_leaves(stacked), strict=True
    )
    for a, b in leaves:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_batched_tasks_equal_single_plans_and_do_not_recompile(scene):
    """Two randomised tasks in one compiled call give the same seeds' results as planning them
    one by one, and planning another task with the same structure compiles nothing new."""
    scenes = [random_scene(1, scene), random_scene(2, scene)]
    config = PlanConfig().replace(verify_candidates=2)
    together = plan_many(scenes, num_seeds=2, key=3, config=config)
    alone = [plan(s, num_seeds=2, key=3, config=config) for s in scenes]
    for a, b in zip(together, alone, strict=True):
        # two programs (a batch of two tasks, of one), whose sums the compiler may vectorise
        # differently for the CPU at hand: the solver's iterations grow the last bits' difference
        # to 2e-5 on an AMD EPYC (under 1e-6 on the machine this test was written on)
        np.testing.assert_allclose(a.waypoints, b.waypoints, atol=1e-4)
        np.testing.assert_array_equal(a.status, b.status)
    before = solver_programs()
    plan(random_scene(3, scene), num_seeds=2, key=5, config=config)
    assert solver_programs() == before


def _raised_table_scene(scene, height):
    """The default scene with the table (and everything on it) lifted to ``height``."""
    model = copy.deepcopy(scene.model)
    table = model.body("table").id
    lift = height - 0.40
    model.body_pos[table, 2] += lift
    qpos = scene.qpos_start.copy()
    for name in scene.object_names():
        body = model.body(name).id
        y = model.jnt_qposadr[model.body_jntadr[body]]
        if qpos[y] < 1.0:  # on the table
            qpos[y + 2] += lift
    return dataclasses.replace(scene, model=model, qpos_start=qpos)


def test_unreachable_object_is_reported_not_faked(scene):
    high = _raised_table_scene(scene, 2.3)
    result = plan(high, num_seeds=2)
    assert not result.success and result.best is None
    assert all(not v.ok for v in result.verifications if v is not None)


def test_place_target_inside_an_obstacle_is_an_error(scene):
    model = copy.deepcopy(scene.model)
    site = model.site(scene.place_target).id
    model.site_pos[site] = [0.0, 0.0, 1.04]  # inside the top rack's board
    bad = dataclasses.replace(scene, model=model)
    with pytest.raises(jaxplan.SceneError, match="inside obstacle"):
        plan(bad, num_seeds=1)


def test_object_floating_in_the_air_is_an_error(scene):
    qpos = scene.qpos_start.copy()
    model = scene.model
    body = model.body(scene.pick_object).id
    adr = model.jnt_qposadr[model.body_jntadr[body]]
    qpos[adr + 2] = 1.9
    with pytest.raises(jaxplan.SceneError, match="nothing supports"):
        plan(dataclasses.replace(scene, qpos_start=qpos), num_seeds=1)


def test_malformed_scene_file_is_an_error(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='x'><geom type='box'/></worldbody></mujoco>")
    with pytest.raises(jaxplan.SceneError, match="could not be loaded"):
        jaxplan.load_scene(bad)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mode": "three-step"}, "one-step, two-step"),
        ({"num_seeds": 0}, "num_seeds must be a positive integer"),
        ({"config": PlanConfig().replace(pick_waypoint=10)}, "pick_waypoint must be in 1..9"),
        ({"config": PlanConfig().replace(coarse_interp_points=-1)}, "coarse_interp_points must"),
        ({"config": PlanConfig().replace(coarse_ik_stop_fraction=0.0)}, r"fraction in \(0, 1\]"),
    ],
)
def test_bad_arguments_name_the_choices(scene, kwargs, match):
    with pytest.raises(jaxplan.JaxplanError, match=match):
        plan(scene, **kwargs)


def test_mujoco_sees_a_collision_the_verifier_must_reject(scene):
    """A straight line through the table is rejected by the verification."""
    task = resolve_task(scene)
    grasp = task.grasps[0]
    q0 = scene.q_start
    through = q0 + np.array([0.9, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    waypoints = np.linspace(q0, through, 11)
    report = verify_trajectory(task, waypoints, 5, 10, grasp)
    assert not report.ok
    assert any("contact" in p for p in report.problems)


def test_planning_on_the_perceived_scene_succeeds_on_the_real_one(plans, scene, tmp_path):
    """End to end through the command line: ``jaxplan plan --perceive`` senses (noisy depth),
    models (segmentation, box fits), plans on that model, verifies on the real geometry and
    executes the candidates in a simulation of the real scene; in the solver compiled for the
    real scene (9 perceived obstacles and 18 real ones share the obstacle slots)."""
    import json

    from jaxplan import cli
    from jaxplan.perception import perceived_task

    task = perceived_task(scene, seed=0)  # what the command plans on (its --seed is 0)
    assert task.truth is not None and task.pick_support != task.truth.pick_support
    assert len(task.obstacles) != len(task.truth.obstacles)
    compiled = solver_programs()
    assert cli.main(["plan", "--perceive", "--seeds", str(SEEDS), "--out", str(tmp_path)]) == 0
    assert solver_programs() == compiled  # no new solver program
    record = json.loads((tmp_path / "plan.json").read_text())
    assert record["perceived"] and record["status"] == "success"
    plan_file.validate(record)
    # the pick pose aimed at is the perceived one: within a centimetre of the true grasp
    true_picks = [g.pick_pos for g in task.truth.grasps]
    perceived_pick = np.array(record["pick_pose"]["position"])
    assert min(np.linalg.norm(perceived_pick - p) for p in true_picks) < 0.01
    assert min(np.linalg.norm(perceived_pick - p) for p in true_picks) > 0.0  # not the truth
    # simulated on the real scene: the real object ends at the real place target
    verdict = record["simulation"]["verdict"]
    assert verdict["executable"], verdict["reasons"]
    data = scene.start_data()
    target = data.site_xpos[scene.model.site(scene.place_target).id]
    assert np.linalg.norm(np.array(verdict["final_object_pos"]) - target) < 0.02
    assert record["execution_time_s"] == verdict["execution_time_s"]
    assert len(record["trajectory"]["t"]) == len(record["trajectory"]["q"]) > 100


def test_simulated_selection_returns_only_an_executable_seed(scene):
    """With simulation on, the verified seeds are executed in MuJoCo and the returned seed is
    the fastest executable one; when none is executable the plan is not a success."""
    result = plan(scene, num_seeds=SEEDS, key=0, config=PlanConfig().replace(simulate=True))
    assert result.simulated_seeds
    assert all(result.verifications[s].ok for s in result.simulated_seeds)
    verdicts = [result.verdicts[s] for s in result.simulated_seeds]
    assert all(v.execution_time_s > 0 for v in verdicts)
    if result.best is None:
        assert not any(v.executable for v in verdicts)
    else:
        chosen = result.verdicts[result.best]
        assert chosen.executable
        assert all(v.execution_time_s >= chosen.execution_time_s for v in verdicts if v.executable)
        assert result.execution_time_s == chosen.execution_time_s


def test_simulating_quickest_first_returns_what_simulating_every_candidate_does(scene):
    """``plan()`` simulates its candidates quickest first, a round at a time, until one is
    executable; simulating every one of them (the oracle: ``execute_seeds`` on all the
    candidate seeds in one batch) finds the same quickest executable seed, and the same
    verdict for each seed simulated in both."""
    config = PlanConfig().replace(simulate=True)
    result = plan(scene, num_seeds=SEEDS, key=0, config=config)
    assert result.success and result.candidate_seeds
    simulated = result.simulated_seeds
    assert simulated == result.candidate_seeds[: len(simulated)]
    task = planner.fixed_shapes(resolve_task(scene), config)  # the planner's grasps
    every, _ = pipeline.execute_seeds(
        scene, task, result.waypoints, list(result.candidate_seeds), result.grasp, "one-step",
        result.pick_waypoint, result.place_waypoint, config,
    )  # fmt: skip
    times = [v.execution_time_s for v in every]
    assert times == sorted(times)  # the rounds' premise: the candidates come quickest first
    assert result.best == result.candidate_seeds[rollout.fastest_executable(every)]
    for s, v in zip(result.candidate_seeds, every, strict=True):
        if s in simulated:
            assert result.verdicts[s].executable == v.executable
            assert result.verdicts[s].execution_time_s == v.execution_time_s
    assert result.best_execution.num_candidates == 1
    assert int(result.best_execution.end_tick[0]) / result.best_execution.rate == (
        result.execution_time_s
    )


def _verdict(executable: bool, time_s: float) -> rollout.Verdict:
    return rollout.Verdict(
        executable=executable, reasons=() if executable else ("made up",),
        execution_time_s=time_s, tracking_error=0.0, palm_error_at_close=(0.0, 0.0),
        place_error=0.0, tilt_deg=0.0, carry_tilt_deg=0.0, object_speed=0.0,
        disallowed_contacts=(), displaced_objects=(), final_object_pos=(0.0, 0.0, 0.0),
    )  # fmt: skip


def _executions(ticks: list[int]) -> Execution:
    """Made-up executions, one per entry, each moving for as many ticks as its entry (q_ref
    = the tick, qd_ref = 1) and at rest after them (as ``build_executions`` lays them out)."""
    longest = max(ticks)
    k = np.minimum(np.arange(longest)[None], np.array(ticks)[:, None] - 1).astype(float)
    q = np.repeat(k[..., None], 8, axis=2)
    moving = np.arange(longest)[None, :, None] < np.array(ticks)[:, None, None]
    n = len(ticks)
    return Execution(
        rate=100.0, mode="one-step", q_ref=q, qd_ref=np.where(moving, 1.0, 0.0) + 0 * q,
        gripper=k,
        close_tick=np.zeros(n, int), release_tick=np.array(ticks) - 1,
        end_tick=np.array(ticks) - 1, pick_support_until=np.zeros(n),
        place_support_from=np.zeros(n), palm_pick_pos=np.zeros((n, 3)),
        palm_pick_rot=np.broadcast_to(np.eye(3), (n, 3, 3)), motion_time=np.zeros(n),
        ok=np.ones(n, bool), monotone=np.zeros(n, bool),
    )  # fmt: skip


@pytest.mark.parametrize("width", [1, 2, 3, 16])
def test_rounds_stop_at_the_first_executable_candidate_and_agree_with_all(width):
    """``simulate_in_rounds`` on made-up candidates (quickest first, some executable): the
    quickest executable one is the one of the whole set, the rounds stop after the first one
    that holds it, and the executions are joined, the shorter ones held at their last tick."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(1, 10))
        times = np.sort(rng.integers(100, 110, n)).tolist()  # ties too
        ok = (rng.random(n) < 0.3).tolist()
        seeds = rng.permutation(20)[:n].tolist()
        truth = dict(zip(seeds, zip(ok, times, strict=True), strict=True))
        calls = []

        def execute(round_seeds, truth=truth, calls=calls):
            calls.append(round_seeds)
            verdicts = [_verdict(*truth[s]) for s in round_seeds]
            return verdicts, _executions([truth[s][1] for s in round_seeds])

        done, verdicts, ex = pipeline.simulate_in_rounds(seeds, width, execute)
        every = [_verdict(*truth[s]) for s in seeds]
        best_all = rollout.fastest_executable(every)
        best = rollout.fastest_executable(verdicts)
        assert (None if best is None else done[best]) == (
            None if best_all is None else seeds[best_all]
        )
        assert done == seeds[: len(done)] and all(len(c) <= width for c in calls)
        if best_all is None:
            assert done == seeds
        else:
            assert len(done) == min(n, (best_all // width + 1) * width)
        assert ex.num_candidates == len(done) and ex.num_ticks == max(truth[s][1] for s in done)
        for i, s in enumerate(done):
            q = np.asarray(ex.q_ref)[i, :, 0]
            assert np.array_equal(q, np.minimum(np.arange(ex.num_ticks), truth[s][1] - 1))
            assert np.all(np.asarray(ex.qd_ref)[i, truth[s][1] :] == 0.0)
    with pytest.raises(jaxplan.ConfigurationError, match="width"):
        pipeline.simulate_in_rounds([1], 0, execute)


def test_candidates_none_of_which_executes_are_executed_again_on_the_monotone_spline():
    """``simulate_with_retry`` on made-up outcomes per seed and spline: where any candidate
    executes on the C2 spline, the outcome is ``simulate_in_rounds``' on it and nothing runs
    on the monotone spline; where none does, the candidates are simulated again in rounds on
    the monotone spline, whose outcome is returned if one executes (else the C2 one);
    ``retry=False`` never runs the monotone spline."""
    rng = np.random.default_rng(1)
    for _ in range(60):
        n, width, retry = int(rng.integers(1, 8)), int(rng.integers(1, 4)), bool(rng.random() < 0.8)
        seeds = rng.permutation(20)[:n].tolist()
        ok = {(s, m): bool(rng.random() < (0.15 if not m else 0.4)) for s in seeds for m in (0, 1)}
        calls = []

        def execute(round_seeds, monotone, ok=ok, calls=calls):
            calls.append(monotone)
            verdicts = [
                _verdict(ok[s, int(monotone)], 100.0 + i) for i, s in enumerate(round_seeds)
            ]
            return verdicts, _executions([120 if monotone else 100] * len(round_seeds))

        done, verdicts, ex = pipeline.simulate_with_retry(seeds, width, execute, retry)
        c2 = any(ok[s, 0] for s in seeds)
        mono = any(ok[s, 1] for s in seeds)
        took_again = retry and not c2
        assert (True in calls) == took_again
        on_monotone = took_again and mono
        assert ex.num_ticks == (120 if on_monotone else 100)
        spline = int(on_monotone)
        want = [s for s in seeds if ok[s, spline]]
        best = rollout.fastest_executable(verdicts)
        assert (None if best is None else done[best]) == (want[0] if want else None)


def test_the_monotone_spline_executes_a_plan_the_c2_spline_cuts_into_a_neighbour():
    """A one-step plan of ``random_scene(61)`` (a fallback seed): executed on the C2 spline,
    MuJoCo's check of the executed trajectory on the real geometry finds a finger pad in the
    soup can beside the object (the spline swings off the short segment after the pick); on
    the monotone spline the same waypoints execute (simulated and checked alike), at most a
    tenth slower."""
    scene = random_scene(61, jaxplan.default_scene())
    task = resolve_task(scene)
    w = np.asarray(SHORT_BESIDE_LONG)
    palm = jaxplan.frame_pose(scene.robot, jnp.asarray(w[5]), "hand_palm_link")
    pos, rot = (np.asarray(x) for x in palm)
    errors = [
        np.linalg.norm(g.pick_pos - pos) + np.linalg.norm(g.pick_rot - rot) for g in task.grasps
    ]
    grasp = np.array([int(np.argmin(errors))])  # the grasp the plan reaches at the pick
    outcome = {}
    for monotone in (False, True):
        outcome[monotone] = pipeline.execute_seeds(
            scene, task, w[None], [0], grasp, "one-step", 5, 10, PlanConfig(), monotone=monotone
        )
    (c2,), c2_ex = outcome[False]
    (mono,), mono_ex = outcome[True]
    assert not c2.executable and any("hand_r_pad / soup_can" in r for r in c2.reasons), c2
    assert mono.executable, mono.reasons
    assert bool(mono_ex.monotone[0]) and not bool(c2_ex.monotone[0])
    assert c2.execution_time_s < mono.execution_time_s < 1.10 * c2.execution_time_s


@pytest.mark.parametrize("mode", MODES)
def test_written_plan_files_validate_and_explain_themselves(plans, mode, scene, tmp_path):
    """Every plan file the planner writes validates against the committed schema, carries its
    units and frames, its scene relative to itself, every seed's outcome, the trajectory once,
    and exports to a ROS JointTrajectory with the gripper as a joint."""
    planned = plans[mode]
    out = tmp_path / mode
    record = plan_file.plan_record(planned, scene, out)
    plan_file.validate(record)
    path = plan_file.write_plan(out / "plan.json", record)
    back = plan_file.read_plan(path)
    assert back["schema_version"] == plan_file.SCHEMA_VERSION
    assert back["scene"] == str(scene.path.resolve())
    assert not back["scene"].startswith("/") or not record["scene"].startswith("/")
    assert {"length", "angle", "time", "cost", "path_length"} <= set(back["units"])
    assert "hand_palm_link" in back["frames"]["poses"]
    assert len(back["seeds"]) == len(planned.status)
    assert back["seeds"][planned.best]["verification"]["ok"]
    assert "ros_joint_trajectory" not in back and "ros_joint_trajectory" not in back["trajectory"]
    assert "grasp" in back["grasp"]["label"] or "approach" in back["grasp"]["label"]
    ros = plan_file.ros_joint_trajectory(back)
    assert ros["joint_names"] == [*planned.joint_names, "hand_motor_joint"]
    gripper = {p["positions"][-1] for p in ros["points"]}
    assert {1.24, -0.798} <= gripper  # opens, closes on the object, opens at the place


def test_another_pick_object_plans_without_recompiling():
    """Tasks whose pick object differs (other sphere fits, other grasp counts) share the
    compiled programs: the grasps are a fixed number and the carried spheres padded."""
    from jaxplan.scenarios import varied_scene

    can, bottle = varied_scene(0), varied_scene(3)  # a soup can; a mustard bottle
    tasks = [jaxplan.resolve_task(s) for s in (can, bottle)]
    assert (can.pick_object, bottle.pick_object) == ("soup_can", "mustard_bottle")
    assert len(tasks[0].grasps) != len(tasks[1].grasps)
    assert tasks[0].object_spheres.radius.shape != tasks[1].object_spheres.radius.shape
    config = PlanConfig().replace(simulate=False, verify_candidates=1)
    plan(can, num_seeds=SEEDS, key=1, config=config)
    before = solver_programs()
    plan(bottle, num_seeds=SEEDS, key=1, config=config)
    assert solver_programs() == before


def test_a_task_no_seed_plans_is_planned_again_finer_then_with_new_seeds(scene, monkeypatch):
    """``ProblemConfig.coarse_interp_points``, ``SeedingConfig.coarse_ik_stop_fraction`` and
    ``SeedingConfig.rounds``: the first task of two is made to fail its coarse first round
    (the quicker IK) and then its fine one; only it is planned again, first from the same seeds
    at the fine check points with the full IK (the plan it gets without a coarse round), then with the next round's seeds, each padded to the first round's task
    count (the same compiled calls), and its planning time is that of all three rounds. Two
    seeds a task: the shapes of ``test_batched_tasks_equal_single_plans_and_do_not_recompile``'s
    calls."""
    calls = []
    real = pipeline.plan_round

    def fails_twice(scenes, mode, num_seeds, key, config, mesh, tasks, progress, size=None):
        out = real(scenes, mode, num_seeds, key, config, mesh, tasks, progress, size)
        if len(calls) < 2:
            out[0] = dataclasses.replace(out[0], best=None)
        ik_stop = config.seeding.ik_solver.stop_fraction
        calls.append((len(scenes), key, size, config.problem.interp_points, ik_stop, list(out)))
        return out

    monkeypatch.setattr(pipeline, "plan_round", fails_twice)
    config = PlanConfig().replace(simulate=False)
    fine, full_ik = config.problem.interp_points, config.seeding.ik_solver.stop_fraction
    quick_ik = config.seeding.coarse_ik_stop_fraction
    assert quick_ik is not None and quick_ik < full_ik
    # key 1: both tasks' first round plans (with key 0 the second task's two seeds miss the
    # tilt bound and the clearance since the pose correction; that too would be replanned)
    planned = plan_many([scene, scene], num_seeds=2, key=1, config=config)
    assert [c[:5] for c in calls] == [
        (2, 1, None, config.problem.coarse_interp_points, quick_ik),
        (1, 1, 2, fine, full_ik),
        (1, pipeline.round_key(1, 1), 2, fine, full_ik),
    ]
    coarse, finer, third = (c[5][0] for c in calls)
    assert planned[0].success and planned[1] is calls[0][5][1]
    assert not np.array_equal(finer.waypoints, coarse.waypoints)  # the finer problem
    assert not np.array_equal(third.waypoints, finer.waypoints)  # new seeds
    np.testing.assert_array_equal(planned[0].waypoints, third.waypoints)
    assert planned[0].planning_time_s == pytest.approx(
        sum(p.planning_time_s + p.simulation_time_s for p in (coarse, finer))
        + third.planning_time_s
    )
    # the fine round is the plan without a coarse round (the padded round's batch: the task
    # twice, the same program and inputs)
    calls.append("no coarse round")  # lets every later call's result stand
    alone = plan_many([scene, scene], num_seeds=2, key=1, config=config.replace(
        coarse_interp_points=None, rounds=1))[0]  # fmt: skip
    np.testing.assert_array_equal(alone.waypoints, finer.waypoints)
    np.testing.assert_array_equal(alone.status, finer.status)
    assert len(calls) == 5  # one round only


def test_round_keys_differ_and_the_first_is_the_key():
    keys = [pipeline.round_key(7, r) for r in range(4)]
    assert keys[0] == 7 and len(set(keys)) == 4 and all(0 <= k < 2**63 for k in keys)
