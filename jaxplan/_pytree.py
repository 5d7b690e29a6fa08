"""The one helper every pytree dataclass of jaxplan uses."""

import dataclasses


def static_field(**kwargs):
    """A dataclass field that is part of the pytree's structure (hashed, not traced): sizes,
    names, loop counts. Changing it recompiles; array fields are leaves and do not."""
    return dataclasses.field(metadata={"static": True}, **kwargs)
