"""Bench profiles: find, merge, override and validate the YAML files of `bench_profiles/`.

A profile may start with `extends: NAME` and then carries only what differs from that profile; the
merged tree is validated as a whole against `SCHEMA`. Validation collects every mistake, one message
each, prefixed with the path of the field (`axes.pitch.limits_deg: expected two numbers`), and raises
one `ProfileError` holding them all — never a traceback.
"""

from __future__ import annotations

import copy
import datetime as dt
import math
import re
import reprlib
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import yaml

from arssp_hil import AXES
from arssp_hil.control.axis import CONTROLLER_NAMES
from arssp_hil.control.knowledge import MODEL_ERROR_KEYS
from arssp_hil.control.estimator import GYRO_OUTPUTS
from arssp_hil.drivers.can_cia402 import MODES
from arssp_hil.drivers.can_object_map import DEFAULT_MODE, OBJECT_MAPS
from arssp_hil.drivers.device_models import autocollimator_model, turntable_model
from arssp_hil.drivers.serial_port import port_problem
from arssp_hil.drivers.serial_tables import TERMINATORS, turntable_table
from arssp_hil.drivers.serial_turntable import late_window_problem
from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.profile_limits import KEY_CHARS, check_limits, load_yaml_file
from arssp_hil.protocols import catalog
from arssp_hil.runtime.still_base import DEFAULT_TOLERANCE_ARCSEC, tolerance_problem
from arssp_hil.text import excerpt

DEFAULT_PROFILE = "sim"
PROTOCOL_NAMES = ("paper-sim", "pointing-accuracy", "tracking", "identify", "isolation")
SHOWN_CHARS = 60  # the most of a bad value a message quotes
_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)[eE][+-]?\d+")  # exponent forms YAML 1.1 leaves as strings


# --- schema vocabulary -------------------------------------------------------------------------

@dataclass(frozen=True)
class Num:
    """A real number, optionally bounded (inclusive) or strictly positive."""

    low: float = -math.inf
    high: float = math.inf
    positive: bool = False
    integer: bool = False

    def check(self, value, path, problems):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{path}: expected a number, got {_show(value)}")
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
            problems.append(f"{path}: expected a string, got {_show(value)}")
        elif self.choices and value not in self.choices:
            problems.append(f"{path}: unknown value {_show(value)}; expected one of {', '.join(self.choices)}")


@dataclass(frozen=True)
class Line:
    """One printable line of 1 to `max_chars` characters: a label the record, the reports and the
    console show (no line break, no control character)."""

    max_chars: int = 64

    def check(self, value, path, problems):
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {_show(value)}")
        elif not value.strip() or len(value) > self.max_chars or not value.isprintable():
            problems.append(f"{path}: expected one printable line of 1 to {self.max_chars} characters, "
                            f"got \"{excerpt(value)}\"")


@dataclass(frozen=True)
class Port:
    """A serial port: a device path, `virtual`, `auto`, or a pyserial URL (socket://HOST:PORT, rfc2217://…)."""

    def check(self, value, path, problems):
        if not isinstance(value, str):
            problems.append(f"{path}: expected a device path or URL, got {_show(value)}")
        elif problem := port_problem(value):
            problems.append(f"{path}: {problem}, got {_show(value)}")


@dataclass(frozen=True)
class Bool:
    def check(self, value, path, problems):
        if not isinstance(value, bool):
            problems.append(f"{path}: expected true or false, got {_show(value)}")


@dataclass(frozen=True)
class Date:
    """A calendar date: YAML's `2027-06-30` or the same as a string (`--set …=2027-06-30`)."""

    def check(self, value, path, problems):
        if isinstance(value, dt.date):
            return
        try:
            dt.date.fromisoformat(value if isinstance(value, str) else "")
        except ValueError:
            problems.append(f"{path}: expected a date YYYY-MM-DD, got {_show(value)}")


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
            problems.append(f"{path}: {expect}, got {_show(value)}")
            return
        for i, v in enumerate(value):
            self.item.check(v, f"{path}[{i}]", problems)
        if self.ordered and value != sorted(value):
            problems.append(f"{path}: expected increasing numbers (low, high), got {_show(value)}")


@dataclass(frozen=True)
class ListOf:
    """A list whose items each follow `item` (a schema node); `nonempty`: at least one item."""

    item: object
    nonempty: bool = False

    def check(self, value, path, problems):
        if not isinstance(value, list):
            problems.append(f"{path}: expected a list, got {_show(value)}")
            return
        if self.nonempty and not value:
            problems.append(f"{path}: expected at least one item (with none, nothing is measured)")
            return
        for i, v in enumerate(value):
            _check(self.item, v, f"{path}[{i}]", problems)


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
            problems.append(f"{path}: expected a mapping, got {_show(value)}")
            return
        for key, v in value.items():
            _check(self.value, v, _join(path, key), problems)


@dataclass(frozen=True)
class BusKwargs:
    """python-can bus keywords: a mapping from keyword names to strings, numbers or booleans,
    except the channel's own fields (interface, channel, bitrate)."""

    OWN = ("interface", "channel", "bitrate")

    def check(self, value, path, problems):
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a mapping of python-can bus keywords, got {_show(value)}")
            return
        for key, v in value.items():
            if not isinstance(key, str) or not key.isidentifier():
                problems.append(f"{path}: {_show(key)} is not a keyword name")
            elif key in self.OWN:
                problems.append(f"{path}.{key}: set it on the channel itself, not in bus_kwargs")
            elif not isinstance(v, (str, int, float, bool)):
                problems.append(f"{path}.{key}: expected a string, number or true/false, got {_show(v)}")


@dataclass(frozen=True)
class OrPlant:
    """The word `plant` (copy the plant: section) or a mapping following `node`."""

    node: object

    def check(self, value, path, problems):
        if value != "plant":
            if isinstance(value, str):
                problems.append(f"{path}: expected `plant` or a mapping, got {value!r}")
            else:
                _check(self.node, value, path, problems)


def _show(value):
    if isinstance(value, (dict, list)):  # reprlib: bounded however large or deep (YAML aliases)
        return type(value).__name__ if not value else reprlib.repr(value)[:40]
    return excerpt(repr(value), SHOWN_CHARS)


def _check(node, value, path, problems):
    """Check `value` against schema `node`, appending one message per mistake to `problems`."""
    if isinstance(node, Opt):
        node = node.node
    if isinstance(node, dict):
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a mapping, got {_show(value)}")
            return
        for key in value:
            if key not in node:
                known = ", ".join(k for k in node)
                problems.append(f"{_join(path, key)}: unknown key; known keys here: {known}")
        for key, sub in node.items():
            if key in value:
                _check(sub, value[key], _join(path, key), problems)
            elif not isinstance(sub, Opt):
                problems.append(f"{_join(path, key)}: missing")
        return
    node.check(value, path, problems)


def _join(path, key):
    key = excerpt(key, KEY_CHARS)
    return f"{path}.{key}" if path else key


def _per_axis(node):
    return {axis: node for axis in AXES}


# --- the schema ----------------------------------------------------------------------------------

_MOTOR = {"k_t": Num(positive=True), "k_e": Num(low=0), "n": Num(positive=True),
          "R_ohm": Num(positive=True), "L_H": Num(low=0), "b_m": Num(low=0)}
_FRICTION = {"F_c_Nm": Num(low=0), "F_m_Nm": Num(low=0), "v_s_rad_s": Num(positive=True),
             "k_v_Nms": Num(low=0), "alpha_rad_s": Num(positive=True)}
_CMAC = {"levels": Num(low=2, integer=True), "generalization": Num(low=1, integer=True),
         "memory": Num(low=1, integer=True), "input_range_deg": Vec(2, ordered=True),
         "eta": Num(low=0, high=1), "momentum": Num(low=0, high=1),
         "learning": Str(("plain", "ca", "os", "ca-os")), "q": Num(low=0), "beta": Num(low=0, high=1)}
_PID = {"kp": Num(low=0), "ki": Num(low=0), "kd": Num(low=0), "derivative_filter_hz": Num(positive=True),
        "integral_limit_V": Num(low=0)}
_SMC = {"c": Num(positive=True), "eta": Num(low=0), "delta0": Num(positive=True), "delta1": Num(low=0)}


def _with_overrides(block):
    params = {k: Opt(v) for k, v in block.items()}
    return {**block, "per_axis": Opt({axis: Opt(params) for axis in AXES})}


# controllers.friction_compensation.breakaway (control/breakaway.py); a wait over 10 s is longer than
# any protocol holds still, so it would turn the ramp off unnoticed: refused as the typo it is
_BREAKAWAY = {"enabled": Bool(), "error_arcsec": Num(positive=True),
              "ramp_breakaways_per_s": Num(positive=True), "rest_rate_rad_s": Num(positive=True),
              "wait_s": Num(low=0, high=10.0)}


_LIMITS = AnyMap(Vec(2, ordered=True))
MAX_DURATION_S = 3600.0  # a protocol's simulated time: an hour is 3.6 M cycles, far beyond any test
MAX_FRICTION_SCALE = 10.0  # paper-sim's claims: plant friction torques × at most this
_CAN_CHANNEL = {"interface": Str(), "channel": Str(), "bitrate": Num(low=10_000, high=8_000_000, integer=True),
                "bus_kwargs": Opt(BusKwargs())}  # more python-can bus keywords (udp_multicast port, …)
_SERIAL = {"port": Port(), "baudrate": Num(positive=True, integer=True), "timeout_s": Num(positive=True),
           "framing": Opt(Str())}

_SERIAL_LINE = {"command_terminator": Opt(Str(tuple(TERMINATORS))), "reply_terminator": Opt(Str(tuple(TERMINATORS)))}
# a drive's object map (drivers/can_object_map.py), the limit it writes to 0x6072, its CSP position unit
_DRIVE_OBJECTS = {"object_map": Opt(Str(tuple(OBJECT_MAPS))),
                  "max_torque_permille": Opt(Num(low=1, high=0xFFFF, integer=True)),
                  "position_counts_per_rev": Opt(Num(positive=True, high=2**40, integer=True))}

_MODEL = {"inertia_kg_m2": _per_axis(Vec(3, Num(positive=True))), "motors": _per_axis(_MOTOR),
          "friction": _per_axis(_FRICTION)}

SCHEMA = {
    "name": Str(),
    "description": Opt(Str()),
    "extends": Opt(Str()),
    "backend": Str(("virtual", "external")),
    "results_db": Opt(Str()),  # the results database (a path or URL; docs/results.md)
    "sample_time_s": Num(low=1e-4, high=0.1),
    "plant": {
        **_MODEL,
        "friction_enabled": Opt(Bool()),
        "substeps": Num(low=1, high=100, integer=True),
        "other_axes": Str(("prescribed", "controlled")),
    },
    "model": Opt(OrPlant(_MODEL)),
    "model_error": Opt({key: Opt(Num(positive=True)) for key in MODEL_ERROR_KEYS}),
    "axes": _per_axis({"limits_deg": Vec(2, ordered=True), "voltage_limit_V": Num(positive=True)}),
    "controllers": {
        "default": Str(CONTROLLER_NAMES),
        "pid": _with_overrides(_PID),
        "cmac-pid": _with_overrides({**_PID, "cmac": _CMAC}),
        "smc": _with_overrides(_SMC),
        "smc-cmac": _with_overrides({**_SMC, "cmac": _CMAC}),
        "decoupler": {"derivative_filter_hz": Num(positive=True), "back_emf": Bool()},
        "friction_compensation": {"enabled": Bool(), "smooth_rate_rad_s": Num(positive=True),
                                  "breakaway": Opt(_BREAKAWAY)},
    },
    "sensors": {"gyro_noise_rad_s": Num(low=0), "gyro_bias_rad_s": Num(), "encoder_noise_rad": Num(low=0),
                "gyro_output": Opt(Str(GYRO_OUTPUTS)),
                "turntable_dither_arcsec": Opt(Num(low=0, high=15.0))},
    "devices": {
        "can": {"actuators": _CAN_CHANNEL, "sensors": _CAN_CHANNEL},
        "clock": Opt(Str(("wall", "sync"))),  # external devices: wall time (default) or one period per SYNC
        "amplifiers": {
            "node_ids": _per_axis(Num(low=1, high=127, integer=True)),
            # 0x1017 and 0x1400:5 are UNSIGNED16 ms; the consumer time 0x1016 is twice the bench's
            "heartbeat_ms": Num(low=1, high=0xFFFF, integer=True),
            "bench_heartbeat_ms": Num(low=1, high=0xFFFF // 2, integer=True),
            "rpdo_timeout_ms": Num(low=1, high=0xFFFF, integer=True), "current_limit_A": Num(positive=True),
            "boot_timeout_s": Num(positive=True),
            "mode": Opt(Str(("voltage", "cst"))),
            **_DRIVE_OBJECTS,
            "sdo_timeout_s": Opt(Num(positive=True, high=60.0)),
            "enable_timeout_s": Opt(Num(positive=True, high=60.0)),
            "mode_timeout_s": Opt(Num(positive=True, high=60.0)),
            "abort_connection_option": Opt(Num(low=1, high=3, integer=True)),  # 0x6007
            "quick_stop_option": Opt(Num(low=0, high=8, integer=True)),        # 0x605A
            "per_axis": Opt({axis: Opt(_DRIVE_OBJECTS) for axis in AXES}),
        },
        "sensor_boards": {"board_ids": _per_axis(Num(low=0, high=15, integer=True)),
                          "frame_deadline_ms": Num(positive=True), "calibration_due": Opt(Date())},
        "turntable": {**_SERIAL, **_SERIAL_LINE, "retries": Num(low=0, high=10, integer=True),
                      "calibration_due": Opt(Date()), "still_tolerance_arcsec": Opt(Num(low=0)),
                      "remote_arming": Opt(Bool()), "commands": Opt(Str()), "echo": Opt(Bool()),
                      "late_reply_s": Opt(Num(positive=True, high=60.0)), "model": Opt(Str())},
        "autocollimator": {**_SERIAL, **_SERIAL_LINE, "line_format": Str(), "calibration_due": Opt(Date()),
                           "model": Opt(Str())},
    },
    "require_calibration": Opt(Bool()),
    "station": Opt({"id": Line(), "location": Opt(Line(200))}),
    "protocols": {
        "paper-sim": {"duration_s": Num(positive=True, high=MAX_DURATION_S), "coupling_window_s": Vec(2, ordered=True),
                      "settling_band_pct": Num(positive=True),
                      "claims": {"friction_scales": Vec(0, Num(low=0, high=MAX_FRICTION_SCALE)),
                                 "binding_friction_scales": Vec(0, Num(low=0, high=MAX_FRICTION_SCALE))},
                      "limits": _LIMITS},
        "pointing-accuracy": {
            "axes": ListOf(Str(("pitch", "roll")), nonempty=True), "beta_deg": Vec(0, Num(low=-45, high=45)),
            "move_rate_deg_s": Num(positive=True), "settle_s": Num(positive=True),
            "window_s": Num(positive=True), "limits": _LIMITS,
        },
        "tracking": {
            "axes": ListOf(Str(("pitch", "roll")), nonempty=True), "amplitude_deg": Num(positive=True),
            "segment_s": Num(low=1.0, high=MAX_DURATION_S / 3), "sine_hz": Num(positive=True),
            "turntable_excitation": {"amplitude_deg": Num(low=0), "frequency_hz": Num(positive=True)},
            "settling_band_pct": Num(positive=True), "limits": _LIMITS,
        },
        "identify": {
            "axes": ListOf(Str(AXES), nonempty=True), "amplitude_fraction": Num(positive=True, high=0.9),
            "voltage_fraction": Num(positive=True, high=0.49), "multisine_s": Num(low=0.5, high=MAX_DURATION_S / 10),
            "validation_s": Num(low=0.5, high=MAX_DURATION_S / 10), "multisine_hz": Vec(2, Num(positive=True), ordered=True),
            "pass_rates_deg_s": Vec(0, Num(positive=True)), "pass_amplitude_deg": Num(positive=True),
            "coupled_s": Num(low=0, high=MAX_DURATION_S / 10),
            "bandwidth_hz": Num(positive=True, high=100.0), "abort_error_deg": Num(positive=True),
            "torque_constant": Str(("k_e", "prior")), "limits": _LIMITS,
        },
        "isolation": {
            "axes": ListOf(Str(("pitch", "roll")), nonempty=True),
            "frequencies_hz": Vec(0, Num(positive=True), ordered=True), "amplitude_deg": Num(positive=True),
            "cycles_per_point": Num(low=1, high=1000, integer=True), "settle_cycles": Num(low=0, high=100, integer=True),
            "limits": ListOf({"band_hz": Vec(2, Num(low=0), ordered=True), "limits": _LIMITS}),
        },
    },
    "imaging": Opt({"focal_length_m": Num(positive=True), "pixel_pitch_m": Num(positive=True),
                    "exposure_s": Num(positive=True), "edge_threshold": Opt(Num(positive=True))}),
    "faults": ListOf(AnyMap(Anything())),
}


# --- loading ---------------------------------------------------------------------------------------

@dataclass
class Profile:
    """A validated bench profile: `name`, where it came from, and the merged tree `data`."""

    name: str
    source: str
    data: dict


def builtin_names() -> list[str]:
    """Names of the profiles shipped in `arssp_hil.bench_profiles`."""
    folder = resources.files("arssp_hil.bench_profiles")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("arssp_hil.bench_profiles").joinpath(f"{name}.yaml")))


def _read(name_or_path: str, chain: tuple = ()) -> dict:
    """Read one profile file (by built-in name or path) and resolve its `extends` chain; `chain`
    holds (file, name as written) of the files that extend this one, for a loop's message."""
    path = Path(name_or_path)
    if name_or_path in builtin_names():
        path = builtin_path(name_or_path)
    elif not (path.suffix in (".yaml", ".yml") or path.exists()):
        known = ", ".join(builtin_names())
        raise ProfileError([f"profile {excerpt(name_or_path)!r}: no such built-in profile or file; built-in: {known}"])
    if not path.is_file():
        what = "not a regular file" if path.exists() else "file not found"
        raise ProfileError([f"profile {excerpt(name_or_path)!r}: {what}"])
    chain = chain + ((_identity(path), name_or_path),)
    tree = load_yaml_file(path)
    if not isinstance(tree, dict):
        raise ProfileError([f"{excerpt(path, 200)}: expected a mapping at the top level"])
    if tree and not any(isinstance(key, str) and key in SCHEMA for key in tree):
        raise ProfileError([f"{excerpt(path, 200)}: not a bench profile (none of its {len(tree)} top-level keys "
                            "is a profile key: name, backend, plant, …)"])
    check_limits(tree, excerpt(path, 200))
    parent = tree.get("extends")
    if parent is None:
        return tree
    if not isinstance(parent, str):
        raise ProfileError([f"extends: expected a profile name, got {_show(parent)}"])
    parent = _beside(path, parent)
    parent_path = builtin_path(parent) if parent in builtin_names() else Path(parent)
    if any(identity == _identity(parent_path) for identity, _ in chain):
        names = " extends ".join(excerpt(name) for _, name in chain + ((None, parent),))
        raise ProfileError([f"extends: {names} (a loop)"])
    base = _read(parent, chain)
    return merge(base, tree)


def _identity(path: Path) -> str:
    """One name per file however it is reached (relative, through links)."""
    try:
        return str(path.resolve())
    except (OSError, RuntimeError):
        return str(path)


def _beside(path: Path, parent: str) -> str:
    """`extends: PARENT` of the file at `path`: a built-in name, an absolute path, or a path relative
    to that file's directory, else to the working directory."""
    if parent in builtin_names() or Path(parent).is_absolute():
        return parent
    beside = path.parent / parent
    return str(beside) if beside.exists() or not Path(parent).exists() else parent


def merge(base: dict, over: dict) -> dict:
    """Deep-merge `over` onto a copy of `base`: mappings merge key by key, everything else replaces."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def apply_overrides(tree: dict, assignments) -> dict:
    """Apply `--set KEY=VALUE` assignments (dotted keys, YAML values) to a copy of `tree`."""
    out = copy.deepcopy(tree)
    problems = []
    for text in assignments:
        key, sep, raw = text.partition("=")
        if not sep or not key.strip():
            problems.append(f"--set {excerpt(text)!r}: expected KEY=VALUE, e.g. axes.pitch.voltage_limit_V=12")
            continue
        try:
            value = yaml_value(raw) if raw.strip() else ""
        except (yaml.YAMLError, ValueError, RecursionError):  # as in _read
            value = raw
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        node[parts[-1]] = value
    if problems:
        raise ProfileError(problems)
    return out


def yaml_value(text: str):
    """The YAML value a command-line `text` means: yaml.safe_load, with an exponent YAML 1.1 leaves
    as a string (2e-5, no dot) read as the number a user means, alone or as a list's item."""
    value = yaml.safe_load(text)
    if isinstance(value, list):
        return [_exponent_float(v) for v in value]
    return _exponent_float(value)


def _exponent_float(value):
    if isinstance(value, str) and _FLOAT.fullmatch(value.strip()):
        return float(value)
    return value


def validate(tree: dict) -> None:
    """Raise ProfileError with one message per mistake, or return None when `tree` is valid."""
    problems: list[str] = []
    _check(SCHEMA, tree, "", problems)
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
    boards = tree["devices"]["sensor_boards"]["board_ids"]
    if len(set(boards.values())) != len(boards):
        problems.append(f"devices.sensor_boards.board_ids: board IDs must differ, got {boards}")
    for axis in AXES:
        low, high = tree["axes"][axis]["limits_deg"]
        if not low < 0 < high:
            problems.append(f"axes.{axis}.limits_deg: the range must contain 0, got {[low, high]}")
    paper = tree["protocols"]["paper-sim"]
    if paper["coupling_window_s"][1] > paper["duration_s"]:
        problems.append(f"protocols.paper-sim.duration_s: shorter than the coupling window "
                        f"{paper['coupling_window_s']} it measures, got {paper['duration_s']}")
    _check_paper_claims(paper, problems)
    for protocol in ("pointing-accuracy", "tracking", "identify"):
        for key in tree["protocols"][protocol]["limits"]:
            if not catalog.declared(protocol, key):
                problems.append(f"{_join(f'protocols.{protocol}.limits', key)}: {protocol} measures no such quantity; "
                                f"it measures {catalog.names(protocol)} (axis: {' or '.join(catalog.axes(protocol))})")
    _check_isolation(tree["protocols"]["isolation"], problems)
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


def _check_paper_claims(paper, problems):
    """paper-sim's claims: judged with friction off, which always binds; limits of declared names."""
    scales, binding = paper["claims"]["friction_scales"], paper["claims"]["binding_friction_scales"]
    where = "protocols.paper-sim.claims"
    if len(set(scales)) != len(scales):
        problems.append(f"{where}.friction_scales: each scale once, got {scales}")
    if 0 not in scales:
        problems.append(f"{where}.friction_scales: must include 0 (friction off, where a failing claim fails "
                        f"the run), got {scales}")
    if 0 not in binding:
        problems.append(f"{where}.binding_friction_scales: must include 0 (a claim failing with friction off "
                        f"always fails the run), got {binding}")
    if extra := [s for s in binding if s not in scales]:
        problems.append(f"{where}.binding_friction_scales: {extra} not among friction_scales {scales}")
    for key in paper["limits"]:
        if not catalog.declared("paper-sim", key):
            problems.append(f"{_join('protocols.paper-sim.limits', key)}: paper-sim measures no such quantity; "
                            f"it measures {catalog.names('paper-sim')}")


def _check_isolation(cfg, problems):
    """isolation: distinct frequencies within MAX_DURATION_S, bands that do not overlap, declared limits."""
    path = "protocols.isolation"
    freqs = cfg["frequencies_hz"]
    if len(set(freqs)) != len(freqs):
        problems.append(f"{path}.frequencies_hz: each frequency once, got {freqs}")
    duration_s = len(cfg["axes"]) * sum((cfg["cycles_per_point"] + cfg["settle_cycles"]) / f for f in freqs)
    if duration_s > MAX_DURATION_S:
        problems.append(f"{path}: {duration_s:.0f} s of sines, beyond {MAX_DURATION_S:.0f} s (fewer low "
                        f"frequencies or cycles_per_point)")
    bands = sorted(band["band_hz"] for band in cfg["limits"])
    for (_, high), (low, _) in zip(bands, bands[1:]):
        if low < high:
            problems.append(f"{path}.limits: frequency bands overlap ({high:g} Hz > {low:g} Hz); a band holds "
                            f"low ≤ f < high")
    for i, band in enumerate(cfg["limits"]):
        for key in band["limits"]:
            if not catalog.band_declared("isolation", key):
                problems.append(f"{_join(f'{path}.limits[{i}].limits', key)}: isolation takes no band limit of that name; "
                                f"it takes {', '.join(p for p, _ in catalog.BAND_LIMITS['isolation'])} "
                                f"(axis: {' or '.join(catalog.axes('isolation'))})")


def load_profile(name_or_path: str | None = None, overrides=()) -> Profile:
    """Load a built-in profile by name or a YAML file by path, apply overrides, validate."""
    name_or_path = name_or_path or DEFAULT_PROFILE
    tree = apply_overrides(_read(name_or_path), overrides)
    if overrides:
        check_limits(tree, "the profile with --set applied")
    validate(tree)
    return Profile(name=tree["name"], source=name_or_path, data=tree)
