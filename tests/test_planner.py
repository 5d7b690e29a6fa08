"""``jaxplan.planner``: tasks whose problems differ in structure are solved in separate calls,
each task's results back in its place."""

import numpy as np

from jaxplan import planner
from jaxplan.solver import SolverConfig


def test_tasks_of_different_structures_are_solved_in_separate_calls(monkeypatch):
    calls = []

    def fake_group(robot, batches, seeds, solver, mesh, progress):
        calls.append([b["x"].shape for b in batches])
        return [{"task": b["id"]} for b in batches]

    monkeypatch.setattr(planner, "solve_group", fake_group)
    shapes = [(2, 113), (2, 113), (2, 129), (2, 113), (2, 129)]
    batches = [{"x": np.zeros(s), "id": np.full(2, i)} for i, s in enumerate(shapes)]
    seeds = [np.zeros((2, 10, 8))] * len(batches)
    results = planner.solve_stacked(None, batches, seeds, SolverConfig(), None)
    assert calls == [[(2, 113)] * 3, [(2, 129)] * 2]  # one call per structure, in order
    assert [int(r["task"][0]) for r in results] == [0, 1, 2, 3, 4]  # each task's own result
