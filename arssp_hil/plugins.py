"""The project's plug-in registries: entry point groups, as python-can finds its interfaces.

A protocol, a turntable model or an autocollimator model is one module and one registration: an
entry point in the group below, in this project's `pyproject.toml` or in any installed distribution.
Lower layers look plug-ins up here by group at call time, so none of them imports the layer that
defines them.
"""

from __future__ import annotations

import functools
from importlib.metadata import entry_points

PROTOCOLS = "arssp_hil.protocols"
TURNTABLES = "arssp_hil.turntables"
AUTOCOLLIMATORS = "arssp_hil.autocollimators"


@functools.cache
def registered(group: str) -> dict[str, object]:
    """Every plug-in of `group`, loaded, by entry point name (sorted by name)."""
    found = {ep.name: ep for ep in entry_points(group=group)}
    return {name: found[name].load() for name in sorted(found)}


def forget() -> None:
    """Drop the loaded registries, so the next lookup sees distributions installed since."""
    registered.cache_clear()
