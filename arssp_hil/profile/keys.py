"""Every key path of the profile schema, with the type and the values its node allows.

A path is dotted from the top (`devices.turntable.port`); `{axis}` stands for each of roll, pitch,
azimuth where the schema has the same node for all three, and `[]` for each item of a list of
mappings (`protocols.isolation.limits[].band_hz`). A `per_axis` block that overrides the keys of the
block it sits in is one key (`controllers.pid.per_axis`). docs/profiles.md documents each path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from arssp_hil import AXES
from arssp_hil.profile.vocabulary import (AnyMap, Anything, Bool, BusKwargs, Date, Line, ListOf, Num, Opt, OrPlant,
                                          Port, Str, Vec)


@dataclass(frozen=True)
class Key:
    """One key of the schema: its `path`, its `node`, and whether a profile must give it."""

    path: str
    node: object
    required: bool


def keys(schema: dict) -> list[Key]:
    """The leaf keys of `schema` in its order (a key whose value is a mapping of keys is not one)."""
    out: list[Key] = []
    _walk(schema, "", True, out)
    return out


def _walk(node, path, required, out):
    if isinstance(node, Opt):
        node, required = node.node, False
    if isinstance(node, ListOf) and isinstance(node.item, dict):
        _walk(node.item, f"{path}[]", required, out)
    elif not isinstance(node, dict):
        out.append(Key(path, node, required))
    elif _per_axis_node(node) is not None:
        _walk(_per_axis_node(node), f"{path}.{{axis}}", required, out)
    else:
        for key, sub in node.items():
            sub_path = f"{path}.{key}" if path else key
            if key == "per_axis" and _overrides(node, sub):
                out.append(Key(sub_path, sub, False))
            else:
                _walk(sub, sub_path, required, out)


def _per_axis_node(node: dict):
    """The one node every axis has when `node` is exactly {roll: N, pitch: N, azimuth: N}, else None."""
    if tuple(node) == AXES and all(node[axis] == node[AXES[0]] for axis in AXES):
        return node[AXES[0]]
    return None


def _overrides(block: dict, per_axis) -> bool:
    """`per_axis` of `block` overrides (some of) the block's own keys per axis."""
    inner = per_axis.node if isinstance(per_axis, Opt) else per_axis
    axes = _per_axis_node(inner) if isinstance(inner, dict) else None
    axes = axes.node if isinstance(axes, Opt) else axes
    return isinstance(axes, dict) and set(axes) <= set(block) - {"per_axis"}


_FIXED = {  # (type, allowed values) of the nodes without parameters
    Port: ("string", "device path, `virtual`, `auto`, `socket://HOST:PORT`, `rfc2217://HOST:PORT`"),
    Bool: ("bool", "`true`, `false`"),
    Date: ("date", "YYYY-MM-DD"),
    BusKwargs: ("mapping", "python-can bus keywords but interface, channel, bitrate"),
    OrPlant: ("`plant` or mapping", "`plant`, or inertia_kg_m2, motors, friction as in plant"),
    Anything: ("any", "any"),
}


def describe(node) -> tuple[str, str]:
    """(type, allowed values) of a leaf node, as docs/profiles.md writes them."""
    if isinstance(node, Opt):
        return describe(node.node)
    if isinstance(node, Num):
        return ("integer" if node.integer else "number"), _range(node)
    if isinstance(node, Str):
        return "string", (", ".join(f"`{c}`" for c in node.choices) if node.choices else "any")
    if isinstance(node, Line):
        return "string", f"one printable line, 1–{node.max_chars} characters"
    if type(node) in _FIXED:
        return _FIXED[type(node)]
    if isinstance(node, Vec):
        size = {0: "list of numbers", 2: "2 numbers", 3: "3 numbers"}.get(node.size, f"{node.size} numbers")
        allowed = _range(node.item)
        if node.ordered:
            allowed = "increasing" if allowed == "any" else f"{allowed}, increasing"
        return size, allowed
    if isinstance(node, ListOf):
        item_type, allowed = describe(node.item)
        return f"list of {item_type}", (f"at least one; {allowed}" if node.nonempty else allowed)
    if isinstance(node, AnyMap):
        value_type, allowed = describe(node.value)
        return f"mapping NAME: {value_type}", allowed
    if isinstance(node, dict):
        return "mapping", "the keys of the block above, per axis"
    raise TypeError(f"no description for schema node {node!r}")


def _range(node: Num) -> str:
    low = "> 0" if node.positive and node.low <= 0 else (f"≥ {_number(node.low)}" if node.low > -math.inf else "")
    high = f"≤ {_number(node.high)}" if node.high < math.inf else ""
    return ", ".join(part for part in (low, high) if part) or "any"


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"
