"""CAN bus load from a profile (SPEC §4): refuse a profile that fills a channel beyond 80 %.

Per control period each channel carries: one SYNC (1 byte: the SYNC counter) and, depending on what
sits on it, one RPDO1 and one TPDO1 per amplifier, one frame per sensor board, and the heartbeats
(amplifiers' 0x1017 period and the bench's own, averaged over the period). SDO and EMCY traffic is
acyclic and left out. Frame sizes come from the DBC and, for the PDOs, from the mappings the bench
writes (`amplifier_pdo_bytes`) or else the EDS default mappings.

Bits per classic 11-bit data frame with n data bytes, worst-case bit stuffing (Tindell/Davis):
47 + 8n + floor((34 + 8n - 1) / 4) — SOF through IFS, stuff bits over the 34 + 8n stuffable bits.
"""

import canopen
import cantools

from arssp_hil.errors import ProfileError

from . import files
from .can_channel import bus_key

MAX_LOAD = 0.80
BOARD_FRAME_BASE_ID = 0x100


def frame_bits(n_bytes: int) -> int:
    """Worst-case bits on the wire for one standard-ID data frame with `n_bytes` of data."""
    return 47 + 8 * n_bytes + (34 + 8 * n_bytes - 1) // 4


def pdo_bytes(od: canopen.ObjectDictionary, map_index: int) -> int:
    """Length in bytes of the PDO whose mapping record is `map_index` (0x1600, 0x1A00, ...)."""
    record = od[map_index]
    bits = sum(record[sub].default & 0xFF for sub in range(1, record[0].default + 1))
    return (bits + 7) // 8


def _board_bytes(board_ids) -> int:
    db = cantools.database.load_file(str(files.path("sensor_boards.dbc")))
    total = 0
    for board_id in board_ids:
        try:
            total += frame_bits(db.get_message_by_frame_id(BOARD_FRAME_BASE_ID + board_id).length)
        except KeyError:
            raise ProfileError([f"devices.sensor_boards.board_ids: board {board_id} has no frame "
                                f"0x{BOARD_FRAME_BASE_ID + board_id:X} in sensor_boards.dbc"]) from None
    return total


def check_bus_load(data: dict, amplifier_pdo_bytes=None) -> dict[str, float]:
    """Load fraction per channel name (``actuators``, ``sensors``); ProfileError above 80 %.

    `amplifier_pdo_bytes`: (RPDO1 bytes, TPDO1 bytes) per amplifier, as mapped for its mode;
    default: every amplifier with the EDS default mapping. Two channel entries naming the same
    interface and channel are one bus: their traffic adds up, reported under both names.
    """
    dev = data["devices"]
    dt_s = float(data["sample_time_s"])
    amps, boards = dev["amplifiers"], dev["sensor_boards"]
    n_amps = len(amps["node_ids"])
    if amplifier_pdo_bytes is None:
        od = canopen.import_od(str(files.path("amplifier.eds")), 1)
        amplifier_pdo_bytes = [(pdo_bytes(od, 0x1600), pdo_bytes(od, 0x1A00))] * n_amps
    heartbeat_bits = frame_bits(1) * dt_s * 1000.0 * (
        n_amps / float(amps["heartbeat_ms"]) + 1.0 / float(amps["bench_heartbeat_ms"]))
    per_role = {
        "actuators": sum(frame_bits(rx) + frame_bits(tx) for rx, tx in amplifier_pdo_bytes)
        + heartbeat_bits,
        "sensors": _board_bytes(boards["board_ids"].values()),
    }
    buses: dict[tuple, list[str]] = {}
    for role in per_role:
        buses.setdefault(bus_key(dev["can"][role]), []).append(role)
    loads, problems = {}, []
    for (interface, channel, _), roles in buses.items():
        bitrate = float(dev["can"][roles[0]]["bitrate"])
        bits = frame_bits(1) + sum(per_role[r] for r in roles)  # one SYNC per bus per period
        load = bits / (bitrate * dt_s)
        for role in roles:
            loads[role] = load
        if load > MAX_LOAD:
            problems.append(f"devices.can.{'+'.join(roles)}: bus load {load:.0%} on {interface}:"
                            f"{channel} ({bits:.0f} bits per {dt_s * 1e3:g} ms at {bitrate:g} bit/s) "
                            f"exceeds {MAX_LOAD:.0%}; "
                            + ("put actuators and sensors on separate channels" if len(roles) > 1
                               else "lengthen sample_time_s or send shorter PDOs"))
    if problems:
        raise ProfileError(problems)
    return loads
