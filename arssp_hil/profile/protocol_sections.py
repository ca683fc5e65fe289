"""The profile's `protocols:` section, as the registered protocols declare it.

Each protocol plug-in (`plugins.PROTOCOLS`, looked up at call time: the profile never imports the
protocols) gives the schema fragment of its section `protocols.<name>` (`schema`), the section a
profile without one gets (`defaults`; None: the section is required) and the rules between the
section's fields (`check_section(section, problems)`).
"""

from __future__ import annotations

import copy

from arssp_hil import plugins
from arssp_hil.profile.vocabulary import Opt


def _protocols() -> list:
    """The registered protocols in listing order."""
    return sorted(plugins.registered(plugins.PROTOCOLS).values(), key=lambda p: (p.listed, p.name))


def names() -> tuple[str, ...]:
    return tuple(p.name for p in _protocols())


def schema() -> dict:
    """The `protocols:` section of the profile schema: one mapping per protocol."""
    return {p.name: p.schema if p.defaults is None else Opt(p.schema) for p in _protocols()}


def with_defaults(tree: dict) -> dict:
    """`tree` with the defaults of each protocol section it lacks (a protocol installed later than the
    profile was written), unchanged if it has them all or is no mapping there."""
    sections = tree.get("protocols") if isinstance(tree, dict) else None
    if not isinstance(sections, dict):
        return tree
    missing = {p.name: copy.deepcopy(p.defaults) for p in _protocols() if p.defaults is not None and p.name not in sections}
    return {**tree, "protocols": {**sections, **missing}} if missing else tree


def check(protocols: dict, problems: list) -> None:
    """The rules between the fields of a schema-valid `protocols` tree."""
    for p in _protocols():
        if p.name in protocols:
            p.check_section(protocols[p.name], problems)
