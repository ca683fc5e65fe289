"""CiA 402 drive state machine vocabulary shared by the bench driver and the virtual amplifier.

Controlword 0x6040 commands and statusword 0x6041 state patterns as in CiA 402-2 (tables 5-7):
bits 0 switch on, 1 enable voltage, 2 quick stop (active low), 3 enable operation, 7 fault reset.
"""

# Controlword commands (the canonical values the bench writes).
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_FAULT_RESET = 0x0080

# States and their (mask, value) statusword patterns.
NOT_READY = "NOT READY TO SWITCH ON"
SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
READY_TO_SWITCH_ON = "READY TO SWITCH ON"
SWITCHED_ON = "SWITCHED ON"
OPERATION_ENABLED = "OPERATION ENABLED"
QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
FAULT = "FAULT"

STATE_BITS = {
    NOT_READY: (0x4F, 0x00),
    SWITCH_ON_DISABLED: (0x4F, 0x40),
    READY_TO_SWITCH_ON: (0x6F, 0x21),
    SWITCHED_ON: (0x6F, 0x23),
    OPERATION_ENABLED: (0x6F, 0x27),
    QUICK_STOP_ACTIVE: (0x6F, 0x07),
    FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    FAULT: (0x4F, 0x08),
}

SW_REMOTE = 0x0200
SW_INTERNAL_LIMIT = 0x0800

# Modes of operation 0x6060 / 0x6061.
MODE_VOLTAGE = -1          # manufacturer-specific: armature voltage from 0x2000 (mV)
MODE_CYCLIC_SYNC_POSITION = 8   # target position 0x607A (µrad) + velocity offset 0x60B1 (µrad/s)
MODE_CYCLIC_SYNC_TORQUE = 10    # target torque 0x6071 (‰ of the motor rated torque 0x6076)
MODES = {"voltage": MODE_VOLTAGE, "cst": MODE_CYCLIC_SYNC_TORQUE, "csp": MODE_CYCLIC_SYNC_POSITION}


def state_of(statusword: int) -> str:
    """The CiA 402 state a statusword shows (``"UNKNOWN"`` if none matches)."""
    for state, (mask, value) in STATE_BITS.items():
        if statusword & mask == value:
            return state
    return "UNKNOWN"
