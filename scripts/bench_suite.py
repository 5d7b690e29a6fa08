"""The test suite's wall time and memory: runs ``python3 -m pytest`` (the README's test command's
pytest) and samples the resident memory of it and every process it starts (pytest-xdist's
workers, the Ray test's cluster, the command-line runs) every ``--interval`` seconds.

Records the wall time, pytest's exit status and summary line, the peak of the summed resident
memory with the processes that made it up at that moment, and the largest single process (what
``/usr/bin/time -v`` reports as its maximum resident set size), and a timeline of the summed
memory (a point every ``--timeline-every`` seconds, with the largest processes at that moment:
where the suite's other peaks lie), and each test file's worker, times and memory (at its start,
its peak, what its released programs left: ``tests/conftest.py``'s ``FileMemoryLog``). Linux
only (``/proc``). Run from the repository root, nothing else running::

    python3 scripts/bench_suite.py                       # the suite as configured (-n auto)
    python3 scripts/bench_suite.py --out results/bench_suite_serial.json -- -n 0
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from jaxplan.results import run_metadata, write_json_atomic


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench_suite.json"))
    parser.add_argument("--interval", type=float, default=0.5, help="sampling period [s]")
    parser.add_argument(
        "--timeline-every", type=float, default=5.0, help="timeline point period [s]"
    )
    parser.add_argument("pytest_args", nargs="*", help="passed to pytest (after --)")
    return parser.parse_args()


def process_table() -> dict[int, tuple[int, int, str]]:
    """pid -> (parent pid, resident bytes, command line) of every process we may read."""
    page = os.sysconf("SC_PAGE_SIZE")
    table = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                parent = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{name}/statm") as f:
                resident = int(f.read().split()[1]) * page
            with open(f"/proc/{name}/cmdline", "rb") as f:
                command = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, ValueError, IndexError):
            continue
        table[int(name)] = (parent, resident, command)
    return table


def without_paths(command: str) -> str:
    """A command line with every absolute path in it (a word or an option's value) cut to its
    last part: no machine's folders in the record."""
    return re.sub(r"/[^\s=:,;'\"]+", lambda m: Path(m.group(0)).name, command)


def descendants(root: int, table: dict) -> set[int]:
    children: dict[int, list[int]] = {}
    for pid, (parent, _, _) in table.items():
        children.setdefault(parent, []).append(pid)
    found, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid in found:
            continue
        found.add(pid)
        todo.extend(children.get(pid, []))
    return found


def main() -> None:
    args = parse_args()
    if not Path("/proc/self/statm").exists():
        raise SystemExit("bench_suite.py samples /proc: it runs on Linux only")
    if args.interval <= 0 or args.timeline_every <= 0:
        raise SystemExit(
            "--interval and --timeline-every must be positive; "
            f"got {args.interval} and {args.timeline_every}"
        )
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args.pytest_args]
    log = tempfile.TemporaryFile(mode="w+")
    file_log = tempfile.NamedTemporaryFile(mode="r", suffix=".jsonl")
    env = dict(os.environ, JAXPLAN_TEST_MEMORY_LOG=file_log.name)  # tests/conftest.py writes it
    start, epoch = time.perf_counter(), time.time()
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, text=True, env=env)
    peak_total, peak_at, peak_processes, peak_single, samples = 0, 0.0, [], 0, 0
    timeline, next_point = [], 0.0
    while proc.poll() is None:
        table = process_table()
        tree = [pid for pid in descendants(proc.pid, table) if pid in table]
        total = sum(table[pid][1] for pid in tree)
        samples += 1
        peak_single = max([peak_single] + [table[pid][1] for pid in tree])
        now = time.perf_counter() - start
        if total > peak_total or now >= next_point:
            processes = sorted(
                ({"resident_mb": round(table[pid][1] / 2**20), "command": without_paths(table[pid][2])[:120]}
                 for pid in tree),
                key=lambda p: -p["resident_mb"],
            )  # fmt: skip
        if total > peak_total:
            peak_total, peak_at, peak_processes = total, now, processes
        if now >= next_point:
            largest = [f"{p['resident_mb']} {p['command'][:40]}" for p in processes[:4]]
            timeline.append([round(now, 1), round(total / 2**20), largest])
            next_point = now + args.timeline_every
        time.sleep(args.interval)
    wall = time.perf_counter() - start
    log.seek(0)
    text = log.read()
    sys.stdout.write(text[-20000:])
    lines = text.strip().splitlines()
    summary = next((line for line in reversed(lines) if " in " in line and "passed" in line), "")
    files = [json.loads(line) for line in file_log.read().splitlines() if line.strip()]
    for record in files:
        record["start"], record["end"] = (round(record[k] - epoch, 1) for k in ("start", "end"))
    files.sort(key=lambda record: record["start"])
    record = {
        "meta": run_metadata(),
        "settings": {
            "command": " ".join(["python3", "-m", "pytest", *command[3:]]),
            "interval_s": args.interval,
        },
        "results": {
            "wall_time_s": wall,
            "exit_status": proc.returncode,
            "pytest_summary": summary,
            "peak_total_resident_mb": round(peak_total / 2**20),
            "peak_at_s": peak_at,
            "peak_processes": peak_processes[:12],
            "peak_files": [r["file"] for r in files if r["start"] <= peak_at <= r["end"]],
            "largest_process_mb": round(peak_single / 2**20),
            "samples": samples,
        },
        "timeline": {
            "columns": ["t_s", "total_resident_mb", "largest_processes_mb_and_command"],
            "points": timeline,
        },
        "files": {
            "columns": "per test file: its worker, start and end [s], the worker's resident memory "
            "at its start, its peak while it ran and what was left after its programs were "
            "released [MiB]",
            "records": files,
        },
    }
    write_json_atomic(args.out, record)
    print(
        f"{summary}\nwall {wall:.0f} s, memory at most {peak_total / 2**30:.2f} GB in all "
        f"(at {peak_at:.0f} s), {peak_single / 2**30:.2f} GB in one process -> {args.out}"
    )
    sys.exit(proc.returncode)


if __name__ == "__main__":
    main()
