"""docs/profiles.md documents exactly the schema's keys, with the type and allowed values the schema has."""

import re
from pathlib import Path

import pytest

from arssp_hil.profile import schema
from arssp_hil.profile.keys import describe, keys
from arssp_hil.profile.vocabulary import Num, Opt, Str

DOC = Path(__file__).resolve().parents[2] / "docs" / "profiles.md"
ROW = re.compile(r"^\| `([^`]+)` \|(.*)\|$")


def documented() -> dict[str, list[str]]:
    """Each table row of docs/profiles.md by its key path: the cells after the key."""
    rows: dict[str, list[str]] = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if match := ROW.match(line):
            path, cells = match[1], [cell.strip() for cell in match[2].split(" | ")]
            assert path not in rows, f"docs/profiles.md documents {path} twice"
            assert len(cells) == 5, f"docs/profiles.md: the row of {path} needs type, unit, default, allowed, meaning"
            rows[path] = cells
    return rows


def test_every_schema_key_is_documented_and_every_documented_key_exists():
    in_schema = {key.path for key in keys(schema())}
    in_doc = set(documented())
    assert sorted(in_schema - in_doc) == [], "schema keys missing from docs/profiles.md"
    assert sorted(in_doc - in_schema) == [], "docs/profiles.md names keys the schema does not have"


def test_each_row_states_the_schema_s_type_and_allowed_values_and_a_meaning():
    rows = documented()
    for key in keys(schema()):
        kind, unit, default, allowed, meaning = rows[key.path]
        assert (kind, allowed) == describe(key.node), key.path
        assert unit and default and meaning and "…" not in (unit, default, meaning), key.path


def test_the_key_walk_sees_through_optional_blocks_axes_lists_and_per_axis_overrides():
    tree = {"a": Opt({"roll": Num(), "pitch": Num(), "azimuth": Num()}),
            "b": {"x": Str(), "per_axis": Opt({"roll": Opt({"x": Opt(Str())}), "pitch": Opt({"x": Opt(Str())}),
                                               "azimuth": Opt({"x": Opt(Str())})})},
            "c": {"roll": Num(), "pitch": Num(low=1), "azimuth": Num()}}
    assert [(k.path, k.required) for k in keys(tree)] == [
        ("a.{axis}", False), ("b.x", True), ("b.per_axis", False),
        ("c.roll", True), ("c.pitch", True), ("c.azimuth", True)]


@pytest.mark.parametrize("node, expected", [
    (Num(positive=True, high=60.0), ("number", "> 0, ≤ 60")),
    (Num(low=1, high=127, integer=True), ("integer", "≥ 1, ≤ 127")),
    (Num(), ("number", "any")),
    (Str(("wall", "sync")), ("string", "`wall`, `sync`")),
])
def test_describe_writes_ranges_and_choices(node, expected):
    assert describe(node) == expected
