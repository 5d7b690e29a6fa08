"""Planning under the default settings and under changed ones (``--set NAME=VALUE``, the flat
names of ``PlanConfig.replace``), the two alternating task by task in one process, so that a
machine whose speed drifts slows both alike: ``random_scene(0..N-1)``, one task per call,
simulation off; per setting the verified tasks, the tasks planned again (a later round), the
median time per task and per phase (the first task, which compiles, left out) and the path
lengths of the tasks both plan. Run from the repository root::

    python scripts/bench_settings.py --mode one-step --tasks 100 --set coarse_interp_points=null

A value is read as JSON (``null``, ``2``, ``0.5``, ``true``, ``[1, 2]``), else as a string.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

from bench_plan import PhaseClock  # scripts/ is on the path of a script run from it

import jaxplan
from jaxplan import MODES, PlanConfig, plan
from jaxplan.errors import ConfigurationError
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene


def parse_setting(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` -> (name, value), the value JSON where it parses, else the string."""
    name, sep, raw = text.partition("=")
    if not sep or not name:
        raise ConfigurationError(f"a setting is NAME=VALUE (e.g. interp_points=3); got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return name.strip(), tuple(value) if isinstance(value, list) else value


def interleaved(
    configs: dict[str, PlanConfig], mode: str, tasks: int, seeds: int
) -> dict[str, list[dict]]:
    """Each of ``random_scene(0..tasks-1)`` planned under every config, their order reversed
    every other task; per config one record per task."""
    base = jaxplan.default_scene()
    runs: dict[str, list[dict]] = {name: [] for name in configs}
    for i in range(tasks):
        names = list(configs) if i % 2 == 0 else list(configs)[::-1]
        for name in names:
            phases = PhaseClock()
            start = time.perf_counter()
            result = plan(random_scene(i, base), mode=mode, num_seeds=seeds, key=i,
                          config=configs[name], progress=phases)  # fmt: skip
            done = phases.done()
            runs[name].append({
                "task": i, "success": bool(result.success), "wall_s": time.perf_counter() - start,
                "phases_s": done, "replanned": "retry" in done,
                "path_length": float(result.path_length()) if result.success else None,
            })  # fmt: skip
        print(i, " ".join(f"{n}: {runs[n][-1]['wall_s']:.2f} s" for n in configs), flush=True)
    return runs


def summarise(runs: dict[str, list[dict]], baseline: str, changed: str) -> dict:
    """Per config: verified and replanned tasks, median time per task and per phase (warm);
    the path length ratio changed / baseline over the tasks both plan, in all."""
    summary: dict[str, Any] = {}
    for name, rows in runs.items():
        warm = rows[1:]
        summary[name] = {
            "verified": sum(r["success"] for r in rows),
            "failed_tasks": [r["task"] for r in rows if not r["success"]],
            "replanned_tasks": [r["task"] for r in rows if r.get("replanned")],
            "median_per_task_s": statistics.median(r["wall_s"] for r in warm),
            "median_phases_s": {
                phase: statistics.median(r["phases_s"].get(phase, 0.0) for r in warm)
                for phase in ("task", "ik", "solve", "verify")
            },
        }
    both = zip(runs[baseline], runs[changed], strict=True)
    pairs = [(a["path_length"], b["path_length"]) for a, b in both
             if a["path_length"] and b["path_length"]]  # fmt: skip
    if pairs:
        summary["path_length_ratio_in_all"] = sum(b for _, b in pairs) / sum(a for a, _ in pairs)
        summary["tasks_over_5_percent_longer"] = sum(b > 1.05 * a for a, b in pairs)
        summary["tasks_over_5_percent_shorter"] = sum(b < 0.95 * a for a, b in pairs)
    return summary


def write(out: Path, settings: dict, runs: dict, summary: dict) -> None:
    write_json_atomic(out, {"meta": run_metadata(), "settings": settings, "summary": summary,
                            "runs": runs})  # fmt: skip
    print(summary)
    print(f"-> {out}")


def parse_arguments(parser: argparse.ArgumentParser, out: str) -> argparse.Namespace:
    """The comparison's own options (mode, tasks, seeds, ``--out`` defaulting to ``out``)
    added to ``parser``, parsed and checked."""
    parser.add_argument("--mode", choices=MODES, default="one-step")
    parser.add_argument("--tasks", type=int, default=30, help="randomised tasks (at least 2)")
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--out", type=Path, default=Path(out))
    args = parser.parse_args()
    if args.tasks < 2:
        parser.error(f"--tasks must be at least 2 (the first compiles); got {args.tasks}")
    return args


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", dest="settings", action="append", required=True,
                        metavar="NAME=VALUE", help="a changed setting (repeat for more)")  # fmt: skip
    args = parse_arguments(parser, "results/bench_settings.json")
    default = PlanConfig().replace(simulate=False)
    try:
        changes = dict(parse_setting(s) for s in args.settings)
        changed = default.replace(**changes)
    except (ConfigurationError, TypeError) as err:
        parser.error(str(err))
    runs = interleaved({"default": default, "changed": changed}, args.mode, args.tasks, args.seeds)
    record = {"mode": args.mode, "tasks": args.tasks, "seeds": args.seeds,
              "changed": {k: list(v) if isinstance(v, tuple) else v for k, v in changes.items()}}  # fmt: skip
    write(args.out, record, runs, summarise(runs, "default", "changed"))


if __name__ == "__main__":
    main()
