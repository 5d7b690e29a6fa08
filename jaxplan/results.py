"""Writing results: atomic JSON files that record what produced them."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def git_revision() -> str:
    """The checkout's commit (with ``-dirty`` if it has uncommitted changes), or ``unknown``."""
    root = Path(__file__).resolve().parent.parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        rev = git("rev-parse", "--short=12", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


@functools.cache
def started_revision() -> str:
    """``git_revision()`` when this process first asked (``jaxplan.results`` asks on import):
    the code a long run executes, not the checkout's state when it writes its results."""
    return git_revision()


def portable_path(text: str) -> str:
    """A path as it may be recorded in a result: relative to the working directory when inside
    it, else only its file name (a machine's absolute paths mean nothing elsewhere)."""
    if not os.path.isabs(text):
        return text
    path = Path(text)
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return path.name


def run_metadata() -> dict[str, Any]:
    """Revision (as this process started: ``started_revision``), package versions, device and
    command line of this process."""
    import jax
    import mujoco

    devices = jax.devices()
    return {
        "jaxplan_revision": started_revision(),
        "jax_version": jax.__version__,
        "mujoco_version": mujoco.__version__,
        "python_version": platform.python_version(),
        "device": f"{devices[0].platform}: {devices[0].device_kind}",
        "num_devices": len(devices),
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "command": " ".join([Path(sys.argv[0]).name, *map(portable_path, sys.argv[1:])]),
    }


def jsonable(value: Any) -> Any:
    """Plain JSON values of dataclasses, mappings, numpy scalars and arrays, tuples; NaN and
    inf -> None (the one conversion of results to JSON)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict) or (hasattr(value, "items") and hasattr(value, "keys")):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.ndarray) or hasattr(value, "__array__"):
        return jsonable(np.asarray(value).tolist())
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _readable_by_all(path: str | os.PathLike) -> None:
    """Give a temporary file the permissions of a normal new file (mkstemp makes it 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block ends
    without an error, removed otherwise (a reader never sees a half-written file, and an
    interrupted write loses nothing that was there). Writers that infer the format from the
    name must be told it (the temporary name ends in ``.tmp``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        _readable_by_all(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: str | Path, payload: Any) -> Path:
    """Write ``payload`` as JSON to ``path`` atomically (``atomic_output``)."""
    path = Path(path)
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        json.dump(payload, handle, indent=2, sort_keys=False)
        handle.write("\n")
        handle.flush()
        os.fsync(handle.fileno())
    return path


started_revision()  # now, before a long run may see the checkout change
