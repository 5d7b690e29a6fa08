"""Typed errors raised at the host boundary; every message names what was wrong and what is valid."""

from __future__ import annotations

from collections.abc import Iterable


class JaxplanError(Exception):
    """Base class of every error jaxplan raises on purpose."""


class FrameNotFoundError(JaxplanError, KeyError):
    """A body, site or joint name that the model does not have."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]):
        self.kind, self.name, self.valid = kind, name, tuple(valid)
        super().__init__(f"{kind} {name!r} not found; available: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return self.args[0]


class ConfigurationError(JaxplanError, ValueError):
    """A joint configuration of the wrong shape or an invalid option value."""


class SceneError(JaxplanError, ValueError):
    """A scene file that is missing, malformed or lacks what jaxplan needs."""


def choose(kind: str, name: str, valid: Iterable[str]) -> str:
    """Return ``name`` if it is one of ``valid``, else raise a ``ConfigurationError`` listing them."""
    valid = tuple(valid)
    if name not in valid:
        raise ConfigurationError(f"unknown {kind} {name!r}; valid choices: {', '.join(valid)}")
    return name
