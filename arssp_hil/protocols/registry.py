"""The registered protocols (`plugins.PROTOCOLS` entry points), in listing order."""

from __future__ import annotations

from dataclasses import is_dataclass

from arssp_hil import plugins
from arssp_hil.errors import UsageError
from arssp_hil.protocols.plugin import Protocol
from arssp_hil.runtime.record import RunRecord, VariantRecord


def protocols() -> dict[str, Protocol]:
    """Every registered protocol by name, in listing order (`Protocol.listed`, then name); UsageError
    naming an entry point that is not a `Protocol` of its name, or whose record extension does not
    extend the run record (a broken plug-in installed)."""
    found = plugins.registered(plugins.PROTOCOLS)
    for name, plugin in found.items():
        if not isinstance(plugin, Protocol) or plugin.name != name:
            raise UsageError(f"entry point {name} of {plugins.PROTOCOLS} is not a Protocol named {name!r}")
        if not (_subclass(plugin.record_type, RunRecord) and _subclass(plugin.variant_type, VariantRecord)):
            raise UsageError(f"entry point {name} of {plugins.PROTOCOLS}: its record_type and variant_type "
                             "are not dataclasses extending RunRecord and VariantRecord")
    return dict(sorted(found.items(), key=lambda item: (item[1].listed, item[0])))


def _subclass(cls, base: type) -> bool:
    return isinstance(cls, type) and issubclass(cls, base) and is_dataclass(cls)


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
