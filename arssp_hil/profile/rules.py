"""Validation of a merged profile tree: the schema field by field, then the rules between fields.

`validate(tree)` raises one `ProfileError` holding every mistake, one message each; the rules between
fields run only on a tree the schema accepts, so each may read the fields it needs.
"""

from __future__ import annotations

import math

from arssp_hil import AXES
from arssp_hil.drivers.can_cia402 import MODES
from arssp_hil.drivers.can_object_map import DEFAULT_MODE, OBJECT_MAPS
from arssp_hil.drivers.device_models import autocollimator_model, turntable_model
from arssp_hil.drivers.serial_tables import turntable_table
from arssp_hil.drivers.serial_turntable import late_window_problem
from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.profile import protocol_sections
from arssp_hil.profile.schema import schema
from arssp_hil.profile.vocabulary import check_node
from arssp_hil.runtime.still_base import DEFAULT_TOLERANCE_ARCSEC, tolerance_problem


def validate(tree: dict) -> None:
    """Raise ProfileError with one message per mistake, or return None when `tree` is valid."""
    problems: list[str] = []
    check_node(schema(), tree, "", problems)
    if not problems:
        _check_consistency(tree, problems)
    if problems:
        raise ProfileError(problems)


def _check_consistency(tree, problems):
    """Rules between fields that the per-field schema cannot express."""
    if tree["backend"] == "external" and "model" not in tree:
        problems.append("model: missing: with backend: external the controllers need the model of the "
                        "platform on the buses (inertia_kg_m2, motors, friction, as in plant:), or "
                        "`model: plant` when the devices simulate this profile's plant: (sim serve)")
    _check_instrument_models(tree["devices"], problems)
    try:
        section = tree["devices"]["turntable"]
        table = turntable_model(section).table(section)
    except UsageError as exc:
        if str(exc) not in problems:
            problems.append(str(exc))
        table = turntable_table()
    tolerance = tree["devices"]["turntable"].get("still_tolerance_arcsec", DEFAULT_TOLERANCE_ARCSEC)
    if problem := tolerance_problem(tolerance, tree["sample_time_s"], float(table.limits["min_rate_deg_s"])):
        problems.append(f"devices.turntable.still_tolerance_arcsec: {problem}")
    ids = tree["devices"]["amplifiers"]["node_ids"]
    if len(set(ids.values())) != len(ids):
        problems.append(f"devices.amplifiers.node_ids: node IDs must differ, got {ids}")
    _check_drive_modes(tree["devices"]["amplifiers"], problems)
    for kind in ("encoder_sign", "gyro_sign"):
        for axis, sign in (tree["devices"]["sensor_boards"].get(kind) or {}).items():
            if sign == 0:
                problems.append(f"devices.sensor_boards.{kind}.{axis}: expected 1 or -1, got 0")
    boards = tree["devices"]["sensor_boards"]["board_ids"]
    if len(set(boards.values())) != len(boards):
        problems.append(f"devices.sensor_boards.board_ids: board IDs must differ, got {boards}")
    for axis in AXES:
        low, high = tree["axes"][axis]["limits_deg"]
        if not low < 0 < high:
            problems.append(f"axes.{axis}.limits_deg: the range must contain 0, got {[low, high]}")
    protocol_sections.check(tree["protocols"], problems)
    for name in ("cmac-pid", "smc-cmac"):
        cmac = tree["controllers"][name]["cmac"]
        if cmac["generalization"] > cmac["levels"]:
            problems.append(f"controllers.{name}.cmac.generalization: must not exceed levels ({cmac['levels']})")


def _check_instrument_models(dev, problems):
    """Each instrument's model registered; the turntable's late window not shorter than its timeout."""
    for lookup, section in ((turntable_model, dev["turntable"]), (autocollimator_model, dev["autocollimator"])):
        try:
            lookup(section)
        except UsageError as exc:
            problems.append(str(exc))
    turntable = dev["turntable"]
    if turntable.get("late_reply_s", math.inf) < turntable["timeout_s"]:
        problems.append(late_window_problem(turntable["late_reply_s"], turntable["timeout_s"]))


def _check_drive_modes(amps, problems):
    """Each drive's object map has the profile's mode (the voltage mode is arssp-twin's)."""
    for axis in AXES:
        name = {**amps, **amps.get("per_axis", {}).get(axis, {})}.get("object_map", "cia402")
        mode = amps.get("mode", DEFAULT_MODE[name])
        if MODES[mode] not in OBJECT_MAPS[name].modes:
            problems.append(f"devices.amplifiers.mode: {mode} is not a mode of {axis}'s object map "
                            f"{name} (it has {', '.join(m for m in MODES if MODES[m] in OBJECT_MAPS[name].modes)})")
