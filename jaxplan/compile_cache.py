"""JAX's persistent compilation cache, on by default for ``plan()`` and the command line.

The first plan in a process compiles the solver (about a minute on a 2-core CPU); with the
cache on, a later process loads the compiled program from disk instead. The folder is
``$JAXPLAN_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxplan/jax``, else ``~/.cache/jaxplan/jax``;
``JAXPLAN_NO_CACHE=1`` (the command line's ``--no-cache``) turns it off. A cache folder that the
user configured in JAX itself (``jax_compilation_cache_dir``) is left as it is.

The folder jaxplan configures holds at most ``MAX_BYTES`` of JAX's entries (the least recently
used go first). The bound also makes JAX take a file lock around each read and write of the
folder, so processes that share it (Ray workers, the test suite's parallel workers, a user's
shell beside a batch run) never read an entry another one is half-way through writing. JAX's
eviction reads an access-time file beside every entry; entries written without the bound (by
an earlier jaxplan, or by JAX alone) have none, and would make every later write fail, so
``enable`` gives them one (their modification time) first.
"""

from __future__ import annotations

import os
from pathlib import Path

_ENTRY, _ACCESS_TIME = "-cache", "-atime"  # JAX's file suffixes (jax._src.lru_cache)

MAX_BYTES = 4 << 30


def cache_dir() -> Path | None:
    """The cache folder jaxplan uses, or None when it is turned off."""
    if os.environ.get("JAXPLAN_NO_CACHE", "") not in ("", "0"):
        return None
    if os.environ.get("JAXPLAN_CACHE_DIR"):
        return Path(os.environ["JAXPLAN_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxplan" / "jax"


def enable() -> Path | None:
    """Turn the persistent cache on (once per process; see the module docstring). Returns the
    folder in use, or None (off, or the folder cannot be created: planning works uncached)."""
    import jax

    configured = jax.config.jax_compilation_cache_dir
    if configured:
        return Path(configured)
    directory = cache_dir()
    if directory is None:
        return None
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    backfill_access_times(directory)
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return directory


def backfill_access_times(directory: Path) -> int:
    """Give every JAX cache entry in ``directory`` that has no access-time file one (its
    modification time, in JAX's format: nanoseconds, 8 bytes little-endian); returns how many
    it wrote. Entries it cannot stat or write are left as they are."""
    written = 0
    for entry in directory.glob(f"*{_ENTRY}"):
        stamp = entry.with_name(entry.name[: -len(_ENTRY)] + _ACCESS_TIME)
        if stamp.exists():
            continue
        try:
            stamp.write_bytes(entry.stat().st_mtime_ns.to_bytes(8, "little"))
            written += 1
        except OSError:
            continue
    return written
