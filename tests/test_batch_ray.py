"""The Ray engine of ``jaxplan batch`` on a local cluster of 2 CPU workers started by the test
gives the plans of one process (``tests/test_batch.py``'s first run, planned again here).

The file runs first and alone (``tests/conftest.py``: ``SCHEDULE_FIRST``, the ``alone``
marker): the other pytest-xdist worker's first file waits for it, so that the cluster's
processes run beside workers that hold nothing yet."""

import dataclasses
import json
import warnings

import pytest
from batch_tasks import (
    BATCH,
    CONFIG,
    SEEDS,
    assert_same_plans,
    plan_first_tasks,
    read_plan,
)

from jaxplan.batch import BatchProgress, LocalEngine, RayEngine, run_batch
from jaxplan.task_file import read_tasks


@pytest.fixture(scope="module")
def first_run(tmp_path_factory, scene):
    """``plan_first_tasks`` in this process: the plans the cluster's must equal."""
    return plan_first_tasks(tmp_path_factory.mktemp("batch"), scene)


@pytest.mark.alone
def test_ray_on_two_local_workers_gives_theassert_same_plans(first_run, planner_released, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[cluster]')")
    tasks, out_local, _ = first_run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # JAX's warning that ray.init forks its processes
        try:
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        except Exception as err:  # only the sandbox's refusal to start Ray skips the test
            pytest.skip(f"Ray cannot start here: {type(err).__name__}: {err}")
    told = []

    class Recorded(BatchProgress):
        def __call__(self, phase, message=""):
            told.append((phase, message))

    try:
        engine = RayEngine(workers=2)
        out = tmp_path / "out"
        specs = read_tasks([tasks])
        summary = run_batch(
            specs, out, num_seeds=SEEDS, batch_size=BATCH, config=CONFIG, engine=engine,
            progress=Recorded(len(specs), quiet=True),
        )  # fmt: skip
    finally:
        ray.shutdown()
    # the progress bar's phases come from the engine: the actors started, the chunks left
    assert ("start", "2 Ray worker(s), each compiling its planner") in told
    assert any(phase == "solve" and "left on 2 Ray worker(s)" in text for phase, text in told)
    local = json.loads((out_local / "summary.json").read_text())
    assert summary["options"]["engine"] == "ray" and summary["options"]["workers"] == 2
    rows = [
        dataclasses.asdict(_Row(**{k: r[k] for k in _Row.__annotations__}))
        for r in summary["tasks"]
    ]
    want = [
        dataclasses.asdict(_Row(**{k: r[k] for k in _Row.__annotations__})) for r in local["tasks"]
    ]
    assert rows == want
    workers = set()
    for name in ("r1", "r2", "r4"):
        ray_record, local_record = read_plan(out, name), read_plan(out_local, name)
        assert_same_plans(ray_record, local_record)
        assert ray_record["batch"]["key"] == local_record["batch"]["key"]
        workers.add(ray_record["batch"]["worker"])
    assert len(workers) == 2  # the two chunks went to the two actors
    assert LocalEngine().describe() == {"engine": "local"}


@dataclasses.dataclass
class _Row:
    """The summary row fields that do not depend on timing."""

    task: str
    status: str
    success: bool
    reason: str | None
    path_length: float | None
    chunk_tasks: int | None
