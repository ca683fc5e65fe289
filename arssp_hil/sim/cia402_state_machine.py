"""The virtual amplifier's CiA 402 state machine: controlword commands, the transitions they make and
the statusword each state shows (CiA 402-2; the states' names and patterns are drivers/can_cia402.py).

Statusword: the state's pattern plus bit 4 voltage enabled where the bridge is powered. The fault
states and fault reset are the drive's own (`VirtualAmplifier`): no command leaves FAULT.
"""

from arssp_hil.drivers import can_cia402 as cia402

_S, _R, _O, _E, _Q = (cia402.SWITCH_ON_DISABLED, cia402.READY_TO_SWITCH_ON, cia402.SWITCHED_ON,
                      cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE)

STATUSWORD = {  # state pattern + bit 4 voltage enabled where the bridge is powered
    cia402.NOT_READY: 0x0000, _S: 0x0040, _R: 0x0021, _O: 0x0033, _E: 0x0037, _Q: 0x0017,
    cia402.FAULT_REACTION_ACTIVE: 0x001F, cia402.FAULT: 0x0008,
}

_TRANSITIONS = {  # (state, command) -> state, CiA 402 transitions 2-12, 16
    (_S, "shutdown"): _R,
    (_R, "switch_on"): _O, (_R, "enable"): _E, (_R, "disable_voltage"): _S, (_R, "quick_stop"): _S,
    (_O, "enable"): _E, (_O, "shutdown"): _R, (_O, "disable_voltage"): _S, (_O, "quick_stop"): _S,
    (_E, "switch_on"): _O, (_E, "shutdown"): _R, (_E, "disable_voltage"): _S, (_E, "quick_stop"): _Q,
    (_Q, "enable"): _E, (_Q, "disable_voltage"): _S,
}


def command_of(controlword: int) -> str | None:
    """The command a controlword gives (bits 0-3, quick stop active low); None for none."""
    if not controlword & 0x02:
        return "disable_voltage"
    if not controlword & 0x04:
        return "quick_stop"
    if controlword & 0x07 == 0x06:
        return "shutdown"
    if controlword & 0x0F == 0x07:
        return "switch_on"
    if controlword & 0x0F == 0x0F:
        return "enable"
    return None


def next_state(state: str, command_name: str | None) -> str | None:
    """The state `command_name` takes `state` to; None when it makes no transition there."""
    return _TRANSITIONS.get((state, command_name))
