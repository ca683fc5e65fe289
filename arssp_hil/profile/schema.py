"""The profile schema: every key a bench profile has, and the node (vocabulary.py) its value follows.

`schema()` is the whole schema; its `protocols` mapping comes from `protocol_sections.schema()`.
"""

from __future__ import annotations

from arssp_hil import AXES
from arssp_hil.control.axis import CONTROLLER_NAMES
from arssp_hil.control.knowledge import MODEL_ERROR_KEYS
from arssp_hil.drivers.can_object_map import OBJECT_MAPS
from arssp_hil.drivers.serial_tables import TERMINATORS
from arssp_hil.model.gyro_output import GYRO_OUTPUTS
from arssp_hil.profile import protocol_sections
from arssp_hil.profile.vocabulary import (AnyMap, Anything, Bool, BusKwargs, Date, Line, ListOf, Num, Opt, OrPlant,
                                          Port, Str, Vec, per_axis)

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


_CAN_CHANNEL = {"interface": Str(), "channel": Str(), "bitrate": Num(low=10_000, high=8_000_000, integer=True),
                "bus_kwargs": Opt(BusKwargs())}  # more python-can bus keywords (udp_multicast port, …)
_SERIAL = {"port": Port(), "baudrate": Num(positive=True, integer=True), "timeout_s": Num(positive=True),
           "framing": Opt(Str())}

_SERIAL_LINE = {"command_terminator": Opt(Str(tuple(TERMINATORS))), "reply_terminator": Opt(Str(tuple(TERMINATORS)))}
# a drive's object map (drivers/can_object_map.py), the limit it writes to 0x6072, its CSP position unit
_DRIVE_OBJECTS = {"object_map": Opt(Str(tuple(OBJECT_MAPS))),
                  "max_torque_permille": Opt(Num(low=1, high=0xFFFF, integer=True)),
                  "position_counts_per_rev": Opt(Num(positive=True, high=2**40, integer=True))}

_MODEL = {"inertia_kg_m2": per_axis(Vec(3, Num(positive=True))), "motors": per_axis(_MOTOR),
          "friction": per_axis(_FRICTION)}

_BENCH = {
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
    "axes": per_axis({"limits_deg": Vec(2, ordered=True), "voltage_limit_V": Num(positive=True)}),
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
            "node_ids": per_axis(Num(low=1, high=127, integer=True)),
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
        "sensor_boards": {"board_ids": per_axis(Num(low=0, high=15, integer=True)),
                          "frame_deadline_ms": Num(positive=True), "calibration_due": Opt(Date()),
                          # +1 / -1 per axis (default +1): each reading times its sign as it is decoded
                          "encoder_sign": Opt({axis: Opt(Num(low=-1, high=1, integer=True)) for axis in AXES}),
                          "gyro_sign": Opt({axis: Opt(Num(low=-1, high=1, integer=True)) for axis in AXES})},
        "turntable": {**_SERIAL, **_SERIAL_LINE, "retries": Num(low=0, high=10, integer=True),
                      "calibration_due": Opt(Date()), "still_tolerance_arcsec": Opt(Num(low=0)),
                      "remote_arming": Opt(Bool()), "commands": Opt(Str()), "echo": Opt(Bool()),
                      "late_reply_s": Opt(Num(positive=True, high=60.0)), "model": Opt(Str())},
        "autocollimator": {**_SERIAL, **_SERIAL_LINE, "line_format": Str(), "calibration_due": Opt(Date()),
                           "model": Opt(Str())},
    },
    "require_calibration": Opt(Bool()),
    "station": Opt({"id": Line(), "location": Opt(Line(200))}),
    "protocols": None,  # protocol_sections.schema(), filled in by schema()
    "imaging": Opt({"focal_length_m": Num(positive=True), "pixel_pitch_m": Num(positive=True),
                    "exposure_s": Num(positive=True), "edge_threshold": Opt(Num(positive=True))}),
    "faults": ListOf(AnyMap(Anything())),
}


def schema() -> dict:
    """The profile schema: a mapping from each top-level key to its node, in the order messages list them."""
    return {key: protocol_sections.schema() if key == "protocols" else node for key, node in _BENCH.items()}
