"""The project's plug-in registries: entry point groups, as python-can finds its interfaces.

A protocol, a turntable model or an autocollimator model is one module and one registration: an
entry point in the group below, in this project's `pyproject.toml` or in any installed distribution.
Lower layers look plug-ins up here by group at call time, so none of them imports the layer that
defines them. An entry point whose module does not import or lacks its object is a UsageError naming
it (a broken plug-in installed: exit 2).
"""

from __future__ import annotations

import functools
import importlib
from importlib.metadata import EntryPoint, entry_points

from arssp_hil.errors import UsageError
from arssp_hil.text import excerpt

PROTOCOLS = "arssp_hil.protocols"
TURNTABLES = "arssp_hil.turntables"
AUTOCOLLIMATORS = "arssp_hil.autocollimators"


@functools.cache
def registered(group: str) -> dict[str, object]:
    """Every plug-in of `group`, loaded, by entry point name (sorted by name)."""
    found = {ep.name: ep for ep in entry_points(group=group)}
    return {name: _load(group, found[name]) for name in sorted(found)}


def forget() -> None:
    """Drop the loaded registries, so the next lookup sees distributions installed since."""
    registered.cache_clear()


def _load(group: str, ep: EntryPoint) -> object:
    """The object `ep` names (`module:attr`); UsageError when its module cannot be imported or has no
    such object. An error raised while the module runs, other than an ImportError, is a bug: it
    propagates."""
    where = f"entry point {ep.name} = {ep.value} of {group}"
    try:
        found = importlib.import_module(ep.module)
    except ImportError as exc:
        raise UsageError(f"{where}: cannot import {ep.module} ({excerpt(exc)}); a broken plug-in installed?") from None
    for attr in ep.attr.split(".") if ep.attr else ():
        try:
            found = getattr(found, attr)
        except AttributeError:
            raise UsageError(f"{where}: {ep.module} has no {ep.attr}; a broken plug-in installed?") from None
    return found
