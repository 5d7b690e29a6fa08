"""What every ``jaxplan`` command shares: its parser's format, its common options, the checks and
settings before it plans (device, output folder, compilation cache). The commands themselves are in ``cli`` (and ``batch``, ``viewer``, which add theirs to
``cli``'s parser); this module imports nothing heavy, so that ``--help`` answers at once.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .choices import BACKENDS, DEVICES
from .errors import ConfigurationError


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every option's default shown (unless its help says it, or it is a flag); the description
    and examples kept as written."""

    def _fill_text(self, text, width, indent):
        import textwrap

        return "\n".join(
            line
            if line.startswith(" ") or not line
            else textwrap.fill(line, width, initial_indent=indent, subsequent_indent=indent)
            for line in text.splitlines()
        )

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        if action.option_strings or action.nargs in ("?", "*"):
            value = action.default
            shown = " ".join(map(str, value)) if isinstance(value, list) else value
            return f"{text} (default: {shown})"
        return text


def add_command(sub, name: str, help: str, description: str, examples: list[str]):
    """A subcommand's parser in ``sub`` (an argparse subparsers object): its one-line ``help``,
    its ``description`` and its ``examples`` (shown after the options), with ``HelpFormatter``."""
    epilog = "examples:\n" + "\n".join(f"  {line}" for line in examples)
    return sub.add_parser(
        name, help=help, description=description, epilog=epilog, formatter_class=HelpFormatter
    )


def device_option(parser: argparse.ArgumentParser) -> None:
    """``--device cpu|gpu`` (see ``select_device``)."""
    parser.add_argument(
        "--device",
        choices=DEVICES,
        default=None,
        help="run JAX on the CPU or the GPU (default: JAX's choice, a GPU if there is one)",
    )


def backend_option(parser: argparse.ArgumentParser) -> None:
    """``--backend c|mjx|warp``: the simulated execution's rollout backend."""
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="simulated execution: c (MuJoCo's multi-threaded mujoco.rollout, the default on "
        "every device: faster than MJX at the counts a plan simulates), mjx (MJX, jitted) or "
        'warp (MuJoCo Warp on a CUDA GPU; pip install -e ".[warp]")',
    )


def cache_option(parser: argparse.ArgumentParser) -> None:
    """``--no-cache`` (see ``enable_caching``)."""
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="do not use the persistent compilation cache (JAXPLAN_CACHE_DIR, default "
        "~/.cache/jaxplan/jax)",
    )


def select_device(device: str | None) -> None:
    """Make JAX use ``device`` (before any computation); a clear error if there is none."""
    if device is None:
        return
    import jax

    if device not in DEVICES:
        raise ConfigurationError(f"unknown device {device!r}; valid: {', '.join(DEVICES)}")
    try:
        jax.config.update("jax_platforms", platforms(device))
        default = jax.devices()[0].platform
        problem = f"its default device is a {default.upper()}"
    except RuntimeError as err:
        default, problem = None, str(err)
    if default != device:
        raise ConfigurationError(
            f"--device {device}: JAX finds no {device.upper()} ({problem}); install jaxplan[cuda] "
            "on a machine with an NVIDIA GPU, or use --device cpu"
        )


def platforms(device: str) -> str:
    """JAX's platforms for ``device``: the GPU's with the CPU's beside it (the planner runs its
    small host-side work there, ``planner.on_the_host``), or the CPU's alone."""
    return "cuda,cpu" if device == "gpu" else "cpu"


def writable_folder(folder: str | Path, option: str = "--out") -> Path:
    """A folder that exists (or can be made) and can be written to; checked before any
    planning, so that a bad ``--out`` costs no planning time."""
    import os
    import tempfile

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".jaxplan-write-check-"):
            pass
    except OSError as err:
        reason = err.strerror or str(err)
        raise ConfigurationError(
            f"{option} {str(folder)!r} is not a folder jaxplan can write to ({reason}); "
            "choose another folder"
        ) from err
    if not os.access(folder, os.W_OK):
        raise ConfigurationError(f"{option} {str(folder)!r} is not writable; choose another folder")
    return folder


def enable_caching(args: argparse.Namespace) -> None:
    """The persistent compilation cache: on unless ``--no-cache`` (see ``compile_cache``)."""
    import os

    if getattr(args, "no_cache", False):
        os.environ["JAXPLAN_NO_CACHE"] = "1"
    from .compile_cache import enable

    enable()
