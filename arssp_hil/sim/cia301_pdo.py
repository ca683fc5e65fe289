"""A twin's PDOs (CiA 301): RPDO1 and TPDO1 as its object dictionary holds them, and the procedure
that changes them.

RPDO1 is decoded and TPDO1 encoded by the twin's OWN 0x1400/0x1600 and 0x1800/0x1A00 as written into
its object dictionary, so a wrong mapping shows as wrong values or lengths. A mapping changes only by
the CiA 301 procedure: entries and sub0 only while the PDO is invalid (COB-ID bit 31) and entries only
while sub0 = 0 (else abort 0x08000022); an entry for a missing object 0x06020000, for one not mappable
in that direction or of another length 0x06040041; sub0 beyond the entries or 64 bits 0x06040042;
another COB-ID while valid or a transmission type other than 1 (synchronous) 0x06090030.
Re-validating (bit 31 = 0) puts the mapping in force. `behaviour` models drives that do not let the
bench choose: "read-only" (every mapping write aborted 0x06010002) or "ignores-writes"
(acknowledged, the EDS mapping stays).
"""

import struct
from typing import NamedTuple

from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from arssp_hil.drivers.can_amplifier import PDO_INVALID, SYNCHRONOUS

SDO_ABORT_READ_ONLY = 0x06010002
SDO_ABORT_NO_OBJECT = 0x06020000
SDO_ABORT_NOT_MAPPABLE = 0x06040041
SDO_ABORT_PDO_LENGTH = 0x06040042
SDO_ABORT_VALUE_RANGE = 0x06090030
SDO_ABORT_DEVICE_STATE = 0x08000022
RPDO1, TPDO1 = 0x1400, 0x1800  # communication records
_MAP_OF = {RPDO1: 0x1600, TPDO1: 0x1A00}  # communication record -> its mapping record
_COMM_OF = {m: c for c, m in _MAP_OF.items()}
_RX_ACCESS, _TX_ACCESS = ("rw", "rww", "wo"), ("ro", "const", "rw", "rwr")


def variable(od, index: int, subindex: int) -> ODVariable:
    """The object dictionary variable at (index, subindex) (a plain variable: its own)."""
    obj = od[index]
    return obj if isinstance(obj, ODVariable) else obj[subindex]


def stored_value(node, index: int, subindex: int):
    """An object's value in LocalNode `node` as an SDO read would show it."""
    return variable(node.object_dictionary, index, subindex).decode_raw(node.get_data(index, subindex))


class Pdo(NamedTuple):
    """A PDO as in force: raw COB-ID (bit 31 = invalid), mapped (index, subindex)s, their struct."""

    cob_id: int
    objects: tuple
    layout: struct.Struct

    @property
    def valid(self) -> bool:
        return not self.cob_id & PDO_INVALID

    @property
    def can_id(self) -> int:
        return self.cob_id & 0x7FF

    def decode(self, data: bytes) -> list[tuple[int, int]] | None:
        """(index, value) of each mapped object in a received frame; None if its length is wrong."""
        if len(data) != self.layout.size:
            return None
        return [(index, value) for (index, _), value in zip(self.objects, self.layout.unpack(data))]

    def encode(self, values) -> bytes:
        """The frame of the mapped objects' `values`, in mapping order."""
        return self.layout.pack(*values)


class PdoMappings:
    """RPDO1 (`rpdo`) and TPDO1 (`tpdo`) of LocalNode `node`, as its objects say from `reload()` on;
    `write` applies the CiA 301 procedure to an SDO write of their objects."""

    def __init__(self, node):
        self.node, self.od = node, node.object_dictionary
        self.behaviour = "configurable"  # or "read-only", "ignores-writes"

    def reload(self) -> None:
        """Both PDOs as the object dictionary holds them (at boot and each reset of communication)."""
        self.rpdo, self.tpdo = self._load(RPDO1), self._load(TPDO1)

    def read(self, index: int, od: ODVariable):
        """What a read of (index, od) shows when the PDO rules decide it (an ignored mapping: the
        EDS default), else None."""
        if index in _COMM_OF and self.behaviour == "ignores-writes":
            return od.default
        return None

    def write(self, index: int, subindex: int, value: int) -> bool:
        """An SDO write of `value` to (index, subindex): checked and applied when it is a PDO object
        (SdoAbortedError when CiA 301 refuses it); is it one?"""
        if index in _MAP_OF:
            self._write_parameter(index, subindex, value)
        elif index in _COMM_OF:
            self._write_mapping(index, subindex, value)
        else:
            return False
        return True

    def _value(self, index: int, subindex: int):
        return stored_value(self.node, index, subindex)

    def _load(self, comm_index: int, cob_id: int | None = None) -> Pdo:
        """The PDO of `comm_index` as its objects now say (`cob_id`: the value being written)."""
        map_index = _MAP_OF[comm_index]
        if cob_id is None:
            cob_id = self._value(comm_index, 1)
        objects = []
        for sub in range(1, self._value(map_index, 0) + 1):
            entry = self._value(map_index, sub)
            objects.append((entry >> 16, (entry >> 8) & 0xFF))
        fmt = "".join(ODVariable.STRUCT_TYPES[variable(self.od, i, s).data_type].format.lstrip("<")
                      for i, s in objects)
        return Pdo(cob_id, tuple(objects), struct.Struct("<" + fmt))

    def _write_parameter(self, comm_index: int, subindex: int, value: int) -> None:
        pdo = self.rpdo if comm_index == RPDO1 else self.tpdo
        if subindex == 2 and value != SYNCHRONOUS:
            raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)  # this drive only does synchronous PDOs
        if subindex != 1:
            return
        if pdo.valid and not value & PDO_INVALID and value != pdo.cob_id:
            raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)  # CiA 301: invalidate before changing it
        pdo = self._load(comm_index, value)
        if comm_index == RPDO1:
            self.rpdo = pdo
        else:
            self.tpdo = pdo

    def _write_mapping(self, map_index: int, subindex: int, value: int) -> None:
        if self.behaviour == "read-only":
            raise SdoAbortedError(SDO_ABORT_READ_ONLY)
        if self.behaviour == "ignores-writes":
            return
        if not self._value(_COMM_OF[map_index], 1) & PDO_INVALID:
            raise SdoAbortedError(SDO_ABORT_DEVICE_STATE)
        if subindex == 0:
            entries = [self._value(map_index, sub) for sub in range(1, value + 1)
                       if sub in self.od[map_index]]
            if len(entries) != value or 0 in entries or sum(e & 0xFF for e in entries) > 64:
                raise SdoAbortedError(SDO_ABORT_PDO_LENGTH)
        elif self._value(map_index, 0) != 0:
            raise SdoAbortedError(SDO_ABORT_DEVICE_STATE)
        elif value:
            self._check_entry(map_index == _MAP_OF[RPDO1], value)

    def _check_entry(self, receive: bool, entry: int) -> None:
        index, subindex, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
        if index not in self.od:
            raise SdoAbortedError(SDO_ABORT_NO_OBJECT)
        obj = self.od[index]
        if subindex != 0 if isinstance(obj, ODVariable) else subindex not in obj:
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)
        var = variable(self.od, index, subindex)
        if (not var.pdo_mappable or bits != len(var)
                or var.access_type not in (_RX_ACCESS if receive else _TX_ACCESS)):
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)
