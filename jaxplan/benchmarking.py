"""What every benchmark script shares: timing calls and summarising the times.

The scripts under ``scripts/bench_*.py`` stay thin: they build their inputs, call
``time_calls`` per cell, summarise with ``timing_summary`` and write JSON through
``jaxplan.results``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np


def time_calls(fn: Callable[[], object], max_repeats: int, budget_s: float) -> list[float]:
    """Warm ``fn`` up once, then time calls until ``budget_s`` is spent (3 to ``max_repeats``).
    ``fn`` must block until its result is ready (``jax.block_until_ready``)."""
    fn()
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < max(3, max_repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if len(times) >= 3 and (len(times) >= max_repeats or t0 - start > budget_s):
            break
    return times


def timing_summary(times: list[float], batch: int, timed: int | None = None) -> dict:
    """Median and p95 seconds per call of ``batch`` items, scaled from ``timed`` items when only
    a subset was timed, with items per second and microseconds per item."""
    timed = batch if timed is None else timed
    scale = batch / timed
    median = statistics.median(times) * scale
    return {
        "batch": batch,
        "timed_configs": timed,
        "extrapolated": timed != batch,
        "repeats": len(times),
        "median_s": median,
        "p95_s": float(np.percentile(times, 95)) * scale,
        "configs_per_s": batch / median,
        "us_per_config": median / batch * 1e6,
    }


HSR_EXAMPLE_PATHS: dict[str, list[list[float]]] = {
    # start, pre-grasp above the table, pick (waypoint 2), lift away, place at the shelf
    "table_to_shelf": [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.57, 0.0],
        [0.3, 0.0, 0.0, 0.1, -1.2, 0.0, -0.4, 0.0],
        [0.4, 0.05, 0.0, 0.12, -1.5, 0.0, -0.1, 0.0],
        [0.35, 0.1, 0.5, 0.3, -1.2, 0.0, -0.3, 0.0],
        [0.3, 0.6, 1.57, 0.6, -0.5, 0.0, -1.0, 0.0],
    ],
    # a low pick to the side, then turning round to place behind the start
    "turn_around": [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.57, 0.0],
        [0.5, -0.2, -0.4, 0.05, -1.0, 0.3, -0.6, 0.5],
        [0.55, -0.25, -0.45, 0.02, -1.8, 0.0, 0.2, 0.0],
        [0.2, 0.2, 1.0, 0.3, -0.8, 0.0, -0.8, 0.0],
        [-0.2, 0.8, 2.0, 0.45, -0.6, 0.0, -0.9, 1.57],
    ],
}
"""HSR-like pick-and-place waypoint paths (planning joints), shared by the timing test and
benchmark."""
