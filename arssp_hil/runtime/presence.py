"""Are an external profile's devices there? Checked before anything starts, every device at once.

A run on an external backend (devices in another process or the rig) first opens each CAN channel
once and looks up each serial port, so that with nothing connected the user gets one message naming
every missing device — the channel with the node and board IDs it should carry, the port — instead
of the first failure. `arssp-hil devices check` shows the same findings as table rows.
"""

from __future__ import annotations

import os

import can

from arssp_hil import AXES
from arssp_hil.drivers.can_channel import bus_key
from arssp_hil.errors import DeviceError
from arssp_hil.runtime.instruments import SERIAL_DEVICES, resolve_serial_port


def _channels(data: dict) -> dict:
    """`bus_key` (interface, channel, bus keywords) → (bitrate, the roles and device IDs it carries)."""
    dev = data["devices"]
    carries = {"actuators": "amplifier nodes " + ", ".join(f"{dev['amplifiers']['node_ids'][a]} ({a})" for a in AXES),
               "sensors": "sensor boards " + ", ".join(f"{dev['sensor_boards']['board_ids'][a]} ({a})" for a in AXES)}
    out = {}
    for role, cfg in dev["can"].items():
        key = bus_key(cfg)
        bitrate, what = out.get(key, (int(cfg["bitrate"]), []))
        out[key] = (bitrate, [*what, f"{role}: {carries[role]}"])
    return out


def missing_can(data: dict) -> list[tuple[str, str]]:
    """(device, why) per CAN channel that cannot be opened, naming what should be on it."""
    problems = []
    for (interface, channel, bus_kwargs), (bitrate, what) in _channels(data).items():
        try:
            bus = can.Bus(interface=interface, channel=channel, bitrate=bitrate, **dict(bus_kwargs))
        except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
            problems.append((f"CAN channel {interface}:{channel}", f"cannot be opened ({exc}); it should carry "
                             + "; ".join(what)))
        else:
            bus.shutdown()
    return problems


def serial_ports(data: dict, problems: list[tuple[str, str]]) -> dict:
    """The serial devices' ports; a device whose port cannot be resolved or does not exist is
    appended to `problems` and left out. A profile that cannot work here raises UsageError."""
    ports = {}
    for name in SERIAL_DEVICES:
        try:
            port = resolve_serial_port(data, name)
        except DeviceError as exc:
            problems.append((name, str(exc).removeprefix(f"{name}: ")))
            continue
        if "://" not in port and not os.path.exists(port):
            problems.append((f"{name} {port}", "serial port does not exist"))
            continue
        ports[name] = port
    return ports


def require_present(data: dict, serial: bool) -> dict:
    """Raise one DeviceError naming every missing device; else the serial ports (if `serial`)."""
    problems = missing_can(data)
    ports = serial_ports(data, problems) if serial else {}
    if problems:
        raise DeviceError("devices not found (nothing was started): "
                          + "; ".join(f"{device}: {why}" for device, why in problems))
    return ports



def refuse_missing(data: dict, serial: bool, check_command: str) -> None:
    """Before a run: DeviceError (exit 3, nothing started, no run directory) naming every missing
    device on one line (`check_command`, the
    `devices check` of this profile, says why for each)."""
    problems = missing_can(data)
    if serial:
        serial_ports(data, problems)
    if problems:
        raise DeviceError(f"devices not found, nothing was started: {', '.join(d for d, _ in problems)} "
                         f"(`{check_command}` says why)")
