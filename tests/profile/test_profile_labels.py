"""The profile's station labels and the `--dut`/`--operator` flags follow one label rule."""

import copy

import pytest

from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.profile import load_profile, validate
from arssp_hil.runtime.provenance import check_label


def station_problem(label: str) -> str | None:
    """The message validation gives for `station.id: label` (without its path), or None."""
    tree = copy.deepcopy(load_profile("sim").data)
    tree["station"] = {"id": label}
    try:
        validate(tree)
    except ProfileError as exc:
        return str(exc).removeprefix("station.id: ")
    return None


def flag_problem(label: str) -> str | None:
    try:
        check_label("--dut", label)
    except UsageError as exc:
        return str(exc).removeprefix("--dut: ")
    return None


@pytest.mark.parametrize("label", ["", "   ", "x" * 65, "bench\n# heading", "bench\x1b[2J", "é" * 64, "bench-3"])
def test_a_station_id_and_a_dut_are_refused_alike_and_in_the_same_words(label):
    assert station_problem(label) == flag_problem(label)
    assert (flag_problem(label) is None) == (label in ("é" * 64, "bench-3"))
