"""Planning with and without the solver's pose correction (``SolverConfig.pose_correction``, in
the trajectory and the IK solver), the two settings alternating task by task in one process, so
that a machine whose speed drifts slows both alike (``bench_settings.py``'s comparison):
``random_scene(0..N-1)``, one task per call, simulation off; per setting the verified tasks,
the median time per task and per phase (the first task, which compiles, left out) and the path
lengths. Run from the repository root::

    python scripts/bench_pose_correction.py --mode one-step --tasks 30
"""

from __future__ import annotations

import argparse
import dataclasses

from bench_settings import interleaved, parse_arguments, summarise, write  # scripts/ is on the path

from jaxplan import PlanConfig


def settings() -> dict[str, PlanConfig]:
    on = PlanConfig().replace(simulate=False)
    off = on.replace(
        solver=dataclasses.replace(on.solver, pose_correction=False),
        ik_solver=dataclasses.replace(on.seeding.ik_solver, pose_correction=False),
    )
    return {"without": off, "with": on}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    args = parse_arguments(parser, "results/bench_pose_correction.json")
    runs = interleaved(settings(), args.mode, args.tasks, args.seeds)
    record = {"mode": args.mode, "tasks": args.tasks, "seeds": args.seeds}
    write(args.out, record, runs, summarise(runs, "without", "with"))


if __name__ == "__main__":
    main()
