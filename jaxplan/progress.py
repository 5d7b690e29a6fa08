"""Progress of long commands: the phases of a plan (task, IK, solving, verifying, simulating)
reported to a callback, and the command line's reporter.

``plan(..., progress=callback)`` calls ``callback(phase, message)`` as each phase starts
(``task``, ``ik``, ``compile`` when the solve has to compile first, ``solve``, ``verify``,
``simulate``) and ``callback("done", summary)`` at the end. ``StatusLine`` is the command line's
reporter: on a terminal it rewrites one line on stderr with the phase and the elapsed time; when
stderr is not a terminal it prints nothing (``verbose``: one line per phase, anywhere).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

Progress = Callable[[str, str], None]
"""``progress(phase, message)``."""


def silent(phase: str, message: str = "") -> None:
    """The library's default: report nothing."""


class StatusLine:
    """The command line's progress reporter (see the module docstring)."""

    def __init__(self, stream: TextIO | None = None, verbose: bool = False, quiet: bool = False):
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.verbose = verbose and not quiet
        self.quiet = quiet
        self.start = time.perf_counter()
        self._width = 0

    def __call__(self, phase: str, message: str = "") -> None:
        if self.quiet or not (self.tty or self.verbose):
            return
        line = f"[{time.perf_counter() - self.start:6.1f} s] {phase}: {message}"
        if self.tty and not self.verbose:
            pad = max(0, self._width - len(line))
            end = "\n" if phase == "done" else ""
            self.stream.write("\r" + line + " " * pad + end)
            self._width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End a status line left open (e.g. after an error)."""
        if self.tty and self._width and not self.verbose and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
