"""Which objects the bench writes, reads and maps on one CiA 402 drive: its object map and settings.

Two object maps (`devices.amplifiers.object_map`, per drive `devices.amplifiers.per_axis.<axis>`):

- `cia402` (the default): standard objects only (CiA 301, CiA 402). CST on 0x6071 and CSP on
  0x607A/0x60B1 in the drive's position unit (`position_counts_per_rev` or 0x608F × 0x6091);
  TPDO1 statusword 0x6041, current actual 0x6078 (‰ of 0x6075), torque actual 0x6077 (CST,
  ‰ of 0x6076) or position actual 0x6064 (CSP). Written: 0x1019 (the bench's SYNC counter
  overflow), 0x1006 (the bench's period), 0x6007, 0x605A, 0x6072, 0x6073, the RPDO deadline
  0x1400:5; read: 0x6075, 0x6076. Of these, 0x1019 (CiA 301), 0x605A and 0x6073 (CiA 402) are
  optional in their standards (`OPTIONAL_OBJECTS`): a drive without one is run without it.
- `arssp-twin`: this project's drive (amplifier.eds, the twins), whose manufacturer extension is
  the voltage mode (-1, 0x2000 mV) with 0x2010 (RPDO timeout), 0x2002/0x2003 (voltage and current
  limits) and TPDO1 0x6041 + 0x2001 (current actual mA) in every mode; CSP in µrad (0x60A8 checked).

`DriveSettings` is one drive's map plus the profile's timeouts and limits for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import canopen
from canopen.objectdictionary import ODRecord, ODVariable
from canopen.objectdictionary import datatypes as dt

from arssp_hil.errors import UsageError

from . import can_cia402 as cia402
from . import files

CST, CSP, VOLTAGE = (cia402.MODE_CYCLIC_SYNC_TORQUE, cia402.MODE_CYCLIC_SYNC_POSITION,
                     cia402.MODE_VOLTAGE)
SYNC_COUNTER_OVERFLOW = 240  # the bench's SYNC counter runs 1..240 (`can_bench.sync_counter`)
MICRORAD_PER_RAD = 1e6


@dataclass(frozen=True)
class ObjectMap:
    """The objects of one kind of drive: `pdo` mode → (RPDO1 objects, TPDO1 objects), each mapped
    whole (sub-index 0); `manufacturer`: the 0x2xxx writes of the arssp-twin map instead of the
    standard ones."""

    name: str
    pdo: dict
    manufacturer: bool

    @property
    def modes(self) -> tuple[int, ...]:
        return tuple(self.pdo)


ARSSP_TWIN = ObjectMap("arssp-twin", {
    VOLTAGE: ((0x6040, 0x2000), (0x6041, 0x2001)),      # controlword, mV; statusword, mA
    CST: ((0x6040, 0x6071), (0x6041, 0x2001)),          # controlword, ‰
    CSP: ((0x607A, 0x60B1), (0x6041, 0x2001)),          # µrad, µrad/s
}, manufacturer=True)
CIA402 = ObjectMap("cia402", {
    CST: ((0x6040, 0x6071), (0x6041, 0x6078, 0x6077)),  # controlword, ‰; statusword, ‰ I, ‰ T
    CSP: ((0x607A, 0x60B1), (0x6041, 0x6078, 0x6064)),  # counts, counts/s; statusword, ‰ I, counts
}, manufacturer=False)
OBJECT_MAPS = {m.name: m for m in (CIA402, ARSSP_TWIN)}
DEFAULT_MODE = {"cia402": "cst", "arssp-twin": "voltage"}

# Standard objects the cia402 map uses that amplifier.eds does not describe: (index, sub) → type, access, name
STANDARD_OBJECTS = {
    (0x605A, 0): (dt.INTEGER16, "rw", "Quick stop option code"),
    (0x6064, 0): (dt.INTEGER32, "ro", "Position actual value"),
    (0x6072, 0): (dt.UNSIGNED16, "rw", "Max torque"),
    (0x6073, 0): (dt.UNSIGNED16, "rw", "Max current"),
    (0x6075, 0): (dt.UNSIGNED32, "rw", "Motor rated current"),
    (0x6077, 0): (dt.INTEGER16, "ro", "Torque actual value"),
    (0x6078, 0): (dt.INTEGER16, "ro", "Current actual value"),
    (0x608F, 1): (dt.UNSIGNED32, "rw", "Position encoder resolution: encoder increments"),
    (0x608F, 2): (dt.UNSIGNED32, "rw", "Position encoder resolution: motor revolutions"),
    (0x6091, 1): (dt.UNSIGNED32, "rw", "Gear ratio: motor revolutions"),
    (0x6091, 2): (dt.UNSIGNED32, "rw", "Gear ratio: shaft revolutions"),
    (0x1400, 5): (dt.UNSIGNED16, "rw", "RPDO1 event timer (deadline)"),
    (0x1A00, 3): (dt.UNSIGNED32, "rw", "TPDO1 mapping entry 3"),
}


# Objects the bench writes that CiA 301/402 let a drive leave out: (index, sub) → what the run does without it
OPTIONAL_OBJECTS = {
    (0x1019, 0): "SYNC goes out without a counter (DLC 0) on its channel, as CiA 301 has it for a "
                 "drive without a counter",
    (0x605A, 0): "the drive's own quick stop reaction applies",
    (0x6073, 0): "the profile's current_limit_A is not set on the drive (its own current limit applies)",
}


def object_dictionary(node_id: int) -> canopen.ObjectDictionary:
    """The bench's view of a drive's dictionary (types for the SDO client): amplifier.eds plus the
    standard objects of `STANDARD_OBJECTS` it lacks."""
    od = canopen.import_od(str(files.path("amplifier.eds")), node_id)
    for (index, sub), (data_type, access, name) in STANDARD_OBJECTS.items():
        if sub == 0:
            if index not in od:
                od.add_object(_variable(name, index, 0, data_type, access))
            continue
        if index not in od:
            record = ODRecord(name.partition(":")[0], index)
            record.add_member(_variable("Number of entries", index, 0, dt.UNSIGNED8, "ro"))
            od.add_object(record)
        if sub not in od[index]:
            od[index].add_member(_variable(name, index, sub, data_type, access))
    return od


def _variable(name: str, index: int, sub: int, data_type: int, access: str) -> ODVariable:
    var = ODVariable(name, index, sub)
    var.data_type, var.access_type = data_type, access
    return var


@dataclass(frozen=True)
class DriveSettings:
    """One drive's object map, timeouts (s) and limits as the profile gives them."""

    object_map: ObjectMap = CIA402
    sdo_timeout_s: float = 0.5
    enable_timeout_s: float = 2.0       # each CiA 402 transition confirmed by the statusword
    mode_timeout_s: float = 1.0         # 0x6061 polled until it shows the mode written to 0x6060
    cycle_period_us: int = 1000         # 0x1006
    max_torque_permille: int = 1000     # 0x6072, ‰ of the rated torque 0x6076
    abort_connection_option: int = 3    # 0x6007: quick stop on a lost connection
    quick_stop_option: int = 2          # 0x605A: quick stop ramp, then SWITCH ON DISABLED
    position_counts_per_rev: int | None = None  # CSP unit, per axis revolution; None: 0x608F × 0x6091

    @classmethod
    def for_mode(cls, mode: int) -> "DriveSettings":
        """Defaults for a drive running `mode`: the voltage mode exists only on the arssp-twin map."""
        return cls(object_map=ARSSP_TWIN if mode == VOLTAGE else CIA402)

    @classmethod
    def from_profile(cls, data: dict, axis: str) -> "DriveSettings":
        """The settings of `axis`'s drive from profile `data` (`devices.amplifiers`)."""
        amps = data["devices"]["amplifiers"]
        drive = {**amps, **amps.get("per_axis", {}).get(axis, {})}
        return cls(object_map=OBJECT_MAPS[drive.get("object_map", CIA402.name)],
                   cycle_period_us=int(round(float(data["sample_time_s"]) * 1e6)),
                   **{key: kind(drive[key]) for key, kind in PROFILE_KEYS.items() if key in drive})

    def counts_per_rad(self, read) -> float:
        """The drive's position unit per radian: µrad on the arssp-twin map, else counts per revolution
        from `position_counts_per_rev` or from the drive (`read(index, sub)`: 0x608F increments per
        motor revolution × 0x6091 motor per shaft revolutions where the drive has it)."""
        if self.object_map.manufacturer:
            return MICRORAD_PER_RAD
        if self.position_counts_per_rev is not None:
            return self.position_counts_per_rev / (2 * math.pi)
        counts = read(0x608F, 1) / read(0x608F, 2)
        gear = read(0x6091, 1, optional=True)
        if gear is not None:
            counts *= gear / read(0x6091, 2)
        return counts / (2 * math.pi)


PROFILE_KEYS = {"sdo_timeout_s": float, "enable_timeout_s": float, "mode_timeout_s": float,
                "max_torque_permille": int, "abort_connection_option": int, "quick_stop_option": int,
                "position_counts_per_rev": int}  # devices.amplifiers keys (also per axis) → type


def mode_of(object_map: ObjectMap, mode: int, where: str) -> int:
    """`mode` if `object_map` has it, else a UsageError naming the drive (`where`)."""
    if mode not in object_map.pdo:
        raise UsageError(f"{where}: mode of operation {mode} is not one of the {object_map.name} "
                         f"object map's {sorted(object_map.pdo)}")
    return mode


def objects_used(settings: DriveSettings, mode: int) -> list[tuple[int, int]]:
    """Every (index, sub-index) the bench writes, reads or maps on a drive running `mode` with
    `settings` (configuration, mapping, the mapped objects, the state machine), in that order."""
    object_map = settings.object_map
    rpdo, tpdo = object_map.pdo[mode]
    used = [(0x1000, 0), (0x1017, 0), (0x1016, 1)]
    if object_map.manufacturer:
        used += [(0x2010, 0), (0x2002, 0), (0x2003, 0)]
    else:
        used += [(0x1006, 0), (0x1019, 0), (0x6007, 0), (0x605A, 0), (0x6075, 0), (0x6072, 0),
                 (0x6073, 0), (0x1400, 5)]
    for comm, mapping, objects in ((0x1400, 0x1600, rpdo), (0x1800, 0x1A00, tpdo)):
        used += [(comm, 1), (comm, 2), *((mapping, sub) for sub in range(len(objects) + 1))]
        used += [(index, 0) for index in objects]
    if mode == CST:
        used.append((0x6076, 0))
    if mode == CSP and object_map.manufacturer:
        used += [(0x60A8, 0), (0x60A9, 0)]
    elif mode == CSP and settings.position_counts_per_rev is None:
        used += [(0x608F, 1), (0x608F, 2)]
    used += [(0x6040, 0), (0x6041, 0), (0x6060, 0), (0x6061, 0)]
    return list(dict.fromkeys(used))
