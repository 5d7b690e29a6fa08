"""JAX's persistent compilation cache, on by default for ``plan()`` and the command line.

The first plan in a process compiles the solver (about a minute on a 2-core CPU); with the
cache on, a later process loads the compiled program from disk instead. The folder is
``$JAXPLAN_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxplan/jax``, else ``~/.cache/jaxplan/jax``;
``JAXPLAN_NO_CACHE=1`` (the command line's ``--no-cache``) turns it off. A cache folder that the
user configured in JAX itself (``jax_compilation_cache_dir``) is left as it is.
"""

from __future__ import annotations

import os
from pathlib import Path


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
    return directory
