"""The profile schema's vocabulary: the node types a schema is built of, and the walk that checks a
tree against one.

A schema is a dict (a mapping with exactly those keys; a key whose node is `Opt(...)` may be absent)
or a node object with `check(value, path, problems)`. `check_node` appends one message per mistake to
`problems`, each prefixed with the dotted path of the field (`axes.pitch.limits_deg: expected two
numbers`).
"""

from __future__ import annotations

import datetime as dt
import math
import reprlib
import sys
from dataclasses import dataclass

from arssp_hil import AXES
from arssp_hil.drivers.serial_port import port_problem
from arssp_hil.profile_limits import KEY_CHARS
from arssp_hil.runtime.provenance import MAX_LABEL, label_problem
from arssp_hil.text import excerpt

SHOWN_CHARS = 60  # the most of a bad value a message quotes


@dataclass(frozen=True)
class Num:
    """A real number, optionally bounded (inclusive) or strictly positive."""

    low: float = -math.inf
    high: float = math.inf
    positive: bool = False
    integer: bool = False

    def check(self, value, path, problems):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{path}: expected a number, got {show_value(value)}")
            return
        if isinstance(value, int) and abs(value) > sys.float_info.max:  # float(value) would overflow
            problems.append(f"{path}: expected a finite number, got an integer beyond the float range")
        elif self.integer and not float(value).is_integer():
            problems.append(f"{path}: expected a whole number, got {value}")
        elif not math.isfinite(value):
            problems.append(f"{path}: expected a finite number, got {value}")
        elif self.positive and value <= 0:
            problems.append(f"{path}: expected a number > 0, got {value}")
        elif not self.low <= value <= self.high:
            low = "(0" if self.positive and self.low <= 0 else f"[{self.low}"
            problems.append(f"{path}: expected a number in {low}, {self.high}], got {value}")


@dataclass(frozen=True)
class Str:
    """A string, optionally one of fixed choices."""

    choices: tuple = ()

    def check(self, value, path, problems):
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {show_value(value)}")
        elif self.choices and value not in self.choices:
            problems.append(f"{path}: unknown value {show_value(value)}; expected one of {', '.join(self.choices)}")


@dataclass(frozen=True)
class Line:
    """One printable line of 1 to `max_chars` characters: a label the record, the reports and the
    console show (no line break, no control character)."""

    max_chars: int = MAX_LABEL

    def check(self, value, path, problems):
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {show_value(value)}")
        elif problem := label_problem(value, self.max_chars):
            problems.append(f"{path}: {problem}")


@dataclass(frozen=True)
class Port:
    """A serial port: a device path, `virtual`, `auto`, or a pyserial URL (socket://HOST:PORT, rfc2217://…)."""

    def check(self, value, path, problems):
        if not isinstance(value, str):
            problems.append(f"{path}: expected a device path or URL, got {show_value(value)}")
        elif problem := port_problem(value):
            problems.append(f"{path}: {problem}, got {show_value(value)}")


@dataclass(frozen=True)
class Bool:
    def check(self, value, path, problems):
        if not isinstance(value, bool):
            problems.append(f"{path}: expected true or false, got {show_value(value)}")


@dataclass(frozen=True)
class Date:
    """A calendar date: YAML's `2027-06-30` or the same as a string (`--set …=2027-06-30`)."""

    def check(self, value, path, problems):
        if isinstance(value, dt.date):
            return
        try:
            dt.date.fromisoformat(value if isinstance(value, str) else "")
        except ValueError:
            problems.append(f"{path}: expected a date YYYY-MM-DD, got {show_value(value)}")


@dataclass(frozen=True)
class Vec:
    """A list of exactly `size` numbers (or any length ≥ 1 when size is 0)."""

    size: int
    item: Num = Num()
    ordered: bool = False

    def check(self, value, path, problems):
        words = {2: "two", 3: "three"}.get(self.size, str(self.size))
        expect = f"expected {words} numbers" if self.size else "expected a list of numbers"
        if not isinstance(value, list) or (self.size and len(value) != self.size) or not value or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
        ):
            problems.append(f"{path}: {expect}, got {show_value(value)}")
            return
        for i, v in enumerate(value):
            self.item.check(v, f"{path}[{i}]", problems)
        if self.ordered and value != sorted(value):
            problems.append(f"{path}: expected increasing numbers (low, high), got {show_value(value)}")


@dataclass(frozen=True)
class ListOf:
    """A list whose items each follow `item` (a schema node); `nonempty`: at least one item."""

    item: object
    nonempty: bool = False

    def check(self, value, path, problems):
        if not isinstance(value, list):
            problems.append(f"{path}: expected a list, got {show_value(value)}")
            return
        if self.nonempty and not value:
            problems.append(f"{path}: expected at least one item (with none, nothing is measured)")
            return
        for i, v in enumerate(value):
            check_node(self.item, v, f"{path}[{i}]", problems)


@dataclass(frozen=True)
class Opt:
    """An optional field: absent is fine, present must follow `node`."""

    node: object


@dataclass(frozen=True)
class Anything:
    """Any value (checked later by the code that reads it)."""

    def check(self, value, path, problems):
        return None


@dataclass(frozen=True)
class AnyMap:
    """A mapping with free keys, each value following `value`."""

    value: object

    def check(self, value, path, problems):
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a mapping, got {show_value(value)}")
            return
        for key, v in value.items():
            check_node(self.value, v, join_path(path, key), problems)


@dataclass(frozen=True)
class BusKwargs:
    """python-can bus keywords: a mapping from keyword names to strings, numbers or booleans,
    except the channel's own fields (interface, channel, bitrate)."""

    OWN = ("interface", "channel", "bitrate")

    def check(self, value, path, problems):
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a mapping of python-can bus keywords, got {show_value(value)}")
            return
        for key, v in value.items():
            if not isinstance(key, str) or not key.isidentifier():
                problems.append(f"{path}: {show_value(key)} is not a keyword name")
            elif key in self.OWN:
                problems.append(f"{path}.{key}: set it on the channel itself, not in bus_kwargs")
            elif not isinstance(v, (str, int, float, bool)):
                problems.append(f"{path}.{key}: expected a string, number or true/false, got {show_value(v)}")


@dataclass(frozen=True)
class OrPlant:
    """The word `plant` (copy the plant: section) or a mapping following `node`."""

    node: object

    def check(self, value, path, problems):
        if value != "plant":
            if isinstance(value, str):
                problems.append(f"{path}: expected `plant` or a mapping, got {value!r}")
            else:
                check_node(self.node, value, path, problems)


def show_value(value):
    if isinstance(value, (dict, list)):  # reprlib: bounded however large or deep (YAML aliases)
        return type(value).__name__ if not value else reprlib.repr(value)[:40]
    return excerpt(repr(value), SHOWN_CHARS)


def check_node(node, value, path, problems):
    """Check `value` against schema `node`, appending one message per mistake to `problems`."""
    if isinstance(node, Opt):
        node = node.node
    if isinstance(node, dict):
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a mapping, got {show_value(value)}")
            return
        for key in value:
            if key not in node:
                known = ", ".join(k for k in node)
                problems.append(f"{join_path(path, key)}: unknown key; known keys here: {known}")
        for key, sub in node.items():
            if key in value:
                check_node(sub, value[key], join_path(path, key), problems)
            elif not isinstance(sub, Opt):
                problems.append(f"{join_path(path, key)}: missing")
        return
    node.check(value, path, problems)


def join_path(path, key):
    key = excerpt(key, KEY_CHARS)
    return f"{path}.{key}" if path else key


def per_axis(node):
    return {axis: node for axis in AXES}
