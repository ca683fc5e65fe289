"""The registered protocols (`plugins.PROTOCOLS` entry points), in listing order."""

from __future__ import annotations

from arssp_hil import plugins
from arssp_hil.errors import UsageError
from arssp_hil.protocols.plugin import Protocol


def protocols() -> dict[str, Protocol]:
    """Every registered protocol by name, in listing order (`Protocol.listed`, then name); UsageError
    naming an entry point that is not a `Protocol` of its name (a broken plug-in installed)."""
    found = plugins.registered(plugins.PROTOCOLS)
    for name, plugin in found.items():
        if not isinstance(plugin, Protocol) or plugin.name != name:
            raise UsageError(f"entry point {name} of {plugins.PROTOCOLS} is not a Protocol named {name!r}")
    return dict(sorted(found.items(), key=lambda item: (item[1].listed, item[0])))


def names() -> tuple[str, ...]:
    return tuple(protocols())


def protocol(name: str) -> Protocol:
    """The protocol called `name`; UsageError naming the known ones otherwise."""
    known = protocols()
    if name not in known:
        raise UsageError(f"unknown protocol {name!r}; known: {', '.join(known)}")
    return known[name]


def for_record(name: str) -> Protocol:
    """The protocol a record names, or the generic `Protocol` when it is not installed (its report
    then has the generic parts only)."""
    return protocols().get(name) or Protocol()
