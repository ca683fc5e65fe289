"""`--vary PATH=SPEC`: which profile keys a campaign varies, and how each run draws them.

SPEC is `±P%` (uniform relative: value × U(1 − P/100, 1 + P/100)), `a..b` (uniform absolute) or
`[v1, v2, …]` (a grid: every value; several grids combine as a product). PATH is dotted; `*` matches
any key at one level (`plant.motors.*.k_t`), a number names a list element
(`plant.inertia_kg_m2.roll.1`). Each matched key gets its own independent draw; a key holding a list
(an axis's three inertias) is scaled as a whole by one draw. A path matching nothing, a spec that
does not parse, or a spec that does not fit the value (an absolute range on a list) is a UsageError
naming it.
"""

from __future__ import annotations

import copy
import math
import re
import sys
from dataclasses import dataclass

import yaml

from arssp_hil.errors import UsageError
from arssp_hil.profile import yaml_value
from arssp_hil.text import excerpt

_RELATIVE = re.compile(r"^(?:±|\+-|\+/-)\s*(\d+(?:\.\d*)?|\.\d+)\s*%$")
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_ABSOLUTE = re.compile(rf"^({_NUMBER})\s*\.\.\s*({_NUMBER})$")


@dataclass(frozen=True)
class Draw:
    """How one matched key is varied: `kind` relative | absolute | grid, with its numbers."""

    path: tuple  # the concrete key path (str keys, int list indices)
    kind: str
    low: float = 0.0
    high: float = 0.0
    values: tuple = ()

    @property
    def name(self) -> str:
        return ".".join(str(p) for p in self.path)


def parse_vary(text: str, tree: dict) -> list[Draw]:
    """The draws of one `--vary PATH=SPEC` against the unvaried profile `tree`."""
    path, sep, spec = text.partition("=")
    path, spec = path.strip(), spec.strip()
    if not sep or not path or not spec:
        raise UsageError(f"--vary {excerpt(text)!r}: expected PATH=SPEC, e.g. plant.motors.*.k_t=±20%")
    matched = _match(tree, path.split("."), ())
    if not matched:
        raise UsageError(f"--vary {excerpt(text)!r}: the path {excerpt(path)} matches nothing in the profile")
    kind, low, high, values = _parse_spec(text, spec)
    for concrete in matched:
        value = get_path(tree, concrete)
        numbers = value if isinstance(value, list) else [value]
        if not numbers or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers):
            raise UsageError(f"--vary {excerpt(text)!r}: {'.'.join(map(str, concrete))} holds "
                             f"{excerpt(repr(value))}, not a number or a list of numbers")
        if kind == "absolute" and isinstance(value, list):
            raise UsageError(f"--vary {excerpt(text)!r}: {'.'.join(map(str, concrete))} is a list; an absolute "
                             "range needs one number (name an element, or use ±P%)")
    return [Draw(concrete, kind, low, high, values) for concrete in matched]


def _parse_spec(text: str, spec: str):
    if m := _RELATIVE.match(spec):
        p = float(m.group(1)) / 100.0
        if not 0 < p < 1:
            raise UsageError(f"--vary {excerpt(text)!r}: a relative spread must lie between 0 and 100 %")
        return "relative", 1.0 - p, 1.0 + p, ()
    if m := _ABSOLUTE.match(spec):
        low, high = float(m.group(1)), float(m.group(2))
        if not (math.isfinite(low) and math.isfinite(high) and math.isfinite(high - low)):
            raise UsageError(f"--vary {excerpt(text)!r}: the range a..b must be finite, its width below "
                             f"{sys.float_info.max:.3g}")
        if not low < high:
            raise UsageError(f"--vary {excerpt(text)!r}: the range a..b needs a < b")
        return "absolute", low, high, ()
    if spec.startswith("["):
        try:
            values = yaml_value(spec)
        except (yaml.YAMLError, ValueError, RecursionError):
            values = None
        if isinstance(values, list) and values:
            return "grid", 0.0, 0.0, tuple(values)
    raise UsageError(f"--vary {excerpt(text)!r}: expected ±P%, a..b or [v1, v2, …] after =")


def _match(node, parts, prefix) -> list[tuple]:
    if not parts:
        return [prefix]
    head, rest = parts[0], parts[1:]
    if isinstance(node, dict):
        keys = list(node) if head == "*" else [head] if head in node else []
        return [m for key in keys for m in _match(node[key], rest, prefix + (key,))]
    if isinstance(node, list) and head.isdigit() and int(head) < len(node):
        return _match(node[int(head)], rest, prefix + (int(head),))
    return []


def get_path(tree, path):
    node = tree
    for part in path:
        node = node[part]
    return node


def apply_values(tree: dict, values: dict[tuple, object]) -> dict:
    """A copy of `tree` with each concrete path set to its value."""
    out = copy.deepcopy(tree)
    for path, value in values.items():
        node = get_path(out, path[:-1])
        node[path[-1]] = value
    return out
