"""Typed CAN errors: bus-level failures and amplifier faults reported by EMCY (CiA 301 §7.2.7)."""

from arssp_hil.errors import DeviceError, DeviceFault


class CanBusError(DeviceError):
    """The bus itself failed: the receive thread died, the interface went away."""


class TxBufferFull(CanBusError):
    """A send hit ENOBUFS (SocketCAN transmit queue full; `ip link set vcanN txqueuelen 1000`)."""


class AmplifierFault(DeviceFault):
    """An amplifier reported a fault by EMCY; `node_id`, `axis`, `code` (EMCY error code) name it."""

    def __init__(self, node_id: int, axis: str, code: int, register: int = 0, detail: str = ""):
        self.node_id, self.axis, self.code, self.register = node_id, axis, code, register
        what = detail or EMCY_DESCRIPTIONS.get(code, "device-specific fault")
        super().__init__(f"amplifier node {node_id} ({axis}): EMCY 0x{code:04X} {what}")


class OvercurrentFault(AmplifierFault):
    """EMCY 0x23xx: output current above the current limit (0x2003)."""


class OvervoltageFault(AmplifierFault):
    """EMCY 0x32xx: DC-link overvoltage."""


class OvertemperatureFault(AmplifierFault):
    """EMCY 0x43xx: drive temperature."""


class CommunicationFault(AmplifierFault):
    """EMCY 0x81xx/0x82xx: bench heartbeat lost (0x8130) or RPDO timeout (0x8250)."""


EMCY_DESCRIPTIONS = {
    0x2310: "output overcurrent",
    0x3210: "DC-link overvoltage",
    0x4310: "drive overtemperature",
    0x8130: "bench heartbeat lost",
    0x8250: "RPDO timeout",
}

_BY_CODE_CLASS = {0x23: OvercurrentFault, 0x32: OvervoltageFault, 0x43: OvertemperatureFault,
                  0x81: CommunicationFault, 0x82: CommunicationFault}


def amplifier_fault(node_id: int, axis: str, code: int, register: int = 0) -> AmplifierFault:
    """The typed fault for one EMCY error code (by its high byte)."""
    cls = _BY_CODE_CLASS.get(code >> 8, AmplifierFault)
    return cls(node_id, axis, code, register)


class DriveStateFault(DeviceFault):
    """A drive the bench watches left the state the run needs (statusword, heartbeat, NMT state)
    without an EMCY the bench could raise; `node_id` and `axis` name it."""

    def __init__(self, node_id: int, axis: str, message: str):
        self.node_id, self.axis = node_id, axis
        super().__init__(message)


class DriveNotStopped(DeviceFault):
    """The safe state was commanded but one or more drives did not confirm it (statusword read
    back); the message names them and the state each showed."""
