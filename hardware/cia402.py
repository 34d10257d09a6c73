"""CiA 402 (drives and motion control) on CANopen: the master's view of a wheel drive.

Holds the state machine decoding (statusword -> state), the controlword commands, the object indices
the base driver uses, EMCY error-code descriptions, and the drive's object dictionary as the
``canopen`` stack needs it (built in code, the subset of a vendor EDS the driver touches).
The emulator in ``sim/emulators/cia402.py`` implements the device side on its own, so protocol tests
compare two independent readings of the standard.
"""

from __future__ import annotations

import enum

from canopen import ObjectDictionary
from canopen.objectdictionary import (
    INTEGER8,
    INTEGER16,
    INTEGER32,
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
    VISIBLE_STRING,
    ODRecord,
    ODVariable,
)

# CiA 301 communication objects
DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
DEVICE_NAME = 0x1008
PRODUCER_HEARTBEAT_TIME = 0x1017
IDENTITY = 0x1018
RPDO_COMM, RPDO_MAP = 0x1400, 0x1600
TPDO_COMM, TPDO_MAP = 0x1800, 0x1A00
N_PDOS = 2  # per direction, on the drives this driver supports

# CiA 402 device profile objects
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION_CODE = 0x605A
FAULT_REACTION_OPTION_CODE = 0x605E
MODES_OF_OPERATION = 0x6060
MODES_OF_OPERATION_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
VELOCITY_ACTUAL = 0x606C
MAX_PROFILE_VELOCITY = 0x607F
PROFILE_ACCELERATION = 0x6083
PROFILE_DECELERATION = 0x6084
QUICK_STOP_DECELERATION = 0x6085
TARGET_VELOCITY = 0x60FF
SUPPORTED_DRIVE_MODES = 0x6502

CIA402_PROFILE = 402  # low 16 bits of the device type
PROFILE_VELOCITY_MODE = 3
SUPPORTED_MODE_PV = 1 << 2  # bit of 0x6502
QUICK_STOP_RAMP_AND_HOLD = 6  # 0x605A: quick-stop ramp, then stay in QUICK STOP ACTIVE
FAULT_REACTION_QUICK_STOP_RAMP = 2  # 0x605E: a fault stops the motor on the quick-stop ramp


class Cia402State(enum.Enum):
    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


# (mask, value) pairs of the statusword, CiA 402 table "state coding"
_STATE_CODING = (
    (0x4F, 0x00, Cia402State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, Cia402State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, Cia402State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, Cia402State.SWITCHED_ON),
    (0x6F, 0x27, Cia402State.OPERATION_ENABLED),
    (0x6F, 0x07, Cia402State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, Cia402State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, Cia402State.FAULT),
)

SW_FAULT = 1 << 3
SW_WARNING = 1 << 7
SW_TARGET_REACHED = 1 << 10
SW_SPEED_ZERO = 1 << 12  # profile velocity mode: |velocity| below the zero threshold


def decode_state(statusword: int) -> Cia402State | None:
    """The CiA 402 state a statusword encodes; None for a bit pattern no state has."""
    for mask, value, state in _STATE_CODING:
        if statusword & mask == value:
            return state
    return None


class Controlword(enum.IntEnum):
    """Controlword commands (bits 0-3 and 7; halt bit 8 clear)."""

    DISABLE_VOLTAGE = 0x00
    QUICK_STOP = 0x02
    SHUTDOWN = 0x06
    SWITCH_ON = 0x07  # also "disable operation" from OPERATION ENABLED
    ENABLE_OPERATION = 0x0F
    FAULT_RESET = 0x80  # acts on the rising edge of bit 7


# The command that moves a drive one step towards OPERATION ENABLED from each state.
NEXT_COMMAND_TO_ENABLE = {
    Cia402State.SWITCH_ON_DISABLED: Controlword.SHUTDOWN,
    Cia402State.READY_TO_SWITCH_ON: Controlword.SWITCH_ON,
    Cia402State.SWITCHED_ON: Controlword.ENABLE_OPERATION,
    Cia402State.QUICK_STOP_ACTIVE: Controlword.ENABLE_OPERATION,  # with quick-stop option 5-8
}

# CiA 301 / CiA 402 emergency error codes a wheel drive reports (a vendor adds its own).
EMCY_DESCRIPTIONS = {
    0x0000: "error reset or no error",
    0x1000: "generic error",
    0x2310: "continuous over-current",
    0x3210: "DC-link over-voltage",
    0x3220: "DC-link under-voltage",
    0x4310: "drive over-temperature",
    0x7305: "incremental encoder fault",
    0x8100: "communication error (NMT state left OPERATIONAL while enabled)",
    0x8110: "CAN overrun (frames lost)",
    0x8130: "life guard or heartbeat error",
    0x8140: "recovered from bus-off",
    0x8210: "PDO not processed: length error",
    0x8250: "RPDO timeout (no command within the RPDO deadline)",
}


def describe_error(code: int) -> str:
    """``0x2310 continuous over-current``; unknown codes are named by their class."""
    text = EMCY_DESCRIPTIONS.get(code) or EMCY_DESCRIPTIONS.get(code & 0xFF00) or "manufacturer-specific"
    return f"0x{code:04X} {text}"


def _var(
    name: str,
    index: int,
    subindex: int,
    data_type: int,
    access: str = "rw",
    *,
    default: int | str | None = None,
    mappable: bool = False,
) -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type = data_type
    var.access_type = access
    var.default = default
    var.pdo_mappable = mappable
    return var


def _pdo_records(od: ObjectDictionary, comm_base: int, map_base: int, kind: str) -> None:
    for k in range(N_PDOS):
        comm = ODRecord(f"{kind}PDO{k + 1} communication parameter", comm_base + k)
        comm.add_member(_var("Highest sub-index supported", comm_base + k, 0, UNSIGNED8, "ro"))
        comm.add_member(_var("COB-ID", comm_base + k, 1, UNSIGNED32))
        comm.add_member(_var("Transmission type", comm_base + k, 2, UNSIGNED8))
        comm.add_member(_var("Inhibit time", comm_base + k, 3, UNSIGNED16))  # 100 us units
        comm.add_member(_var("Event timer", comm_base + k, 5, UNSIGNED16))  # ms (RPDO: deadline)
        od.add_object(comm)
        mapping = ODRecord(f"{kind}PDO{k + 1} mapping parameter", map_base + k)
        mapping.add_member(_var("Number of mapped objects", map_base + k, 0, UNSIGNED8))
        for sub in range(1, 9):
            mapping.add_member(_var(f"Mapped object {sub}", map_base + k, sub, UNSIGNED32))
        od.add_object(mapping)


def drive_object_dictionary() -> ObjectDictionary:
    """The objects of a CiA 402 wheel drive that :class:`hardware.canopen_base.CanopenBase` uses."""
    od = ObjectDictionary()
    for var in (
        _var("Device type", DEVICE_TYPE, 0, UNSIGNED32, "ro"),
        _var("Error register", ERROR_REGISTER, 0, UNSIGNED8, "ro"),
        _var("Manufacturer device name", DEVICE_NAME, 0, VISIBLE_STRING, "const"),
        _var("Producer heartbeat time", PRODUCER_HEARTBEAT_TIME, 0, UNSIGNED16),  # ms
        _var("Error code", ERROR_CODE, 0, UNSIGNED16, "ro", mappable=True),
        _var("Controlword", CONTROLWORD, 0, UNSIGNED16, mappable=True),
        _var("Statusword", STATUSWORD, 0, UNSIGNED16, "ro", mappable=True),
        _var("Quick stop option code", QUICK_STOP_OPTION_CODE, 0, INTEGER16),
        _var("Fault reaction option code", FAULT_REACTION_OPTION_CODE, 0, INTEGER16),
        _var("Modes of operation", MODES_OF_OPERATION, 0, INTEGER8, mappable=True),
        _var("Modes of operation display", MODES_OF_OPERATION_DISPLAY, 0, INTEGER8, "ro", mappable=True),
        _var("Position actual value", POSITION_ACTUAL, 0, INTEGER32, "ro", mappable=True),  # counts
        _var("Velocity actual value", VELOCITY_ACTUAL, 0, INTEGER32, "ro", mappable=True),  # counts/s
        _var("Max profile velocity", MAX_PROFILE_VELOCITY, 0, UNSIGNED32),  # counts/s
        _var("Profile acceleration", PROFILE_ACCELERATION, 0, UNSIGNED32),  # counts/s^2
        _var("Profile deceleration", PROFILE_DECELERATION, 0, UNSIGNED32),  # counts/s^2
        _var("Quick stop deceleration", QUICK_STOP_DECELERATION, 0, UNSIGNED32),  # counts/s^2
        _var("Target velocity", TARGET_VELOCITY, 0, INTEGER32, mappable=True),  # counts/s
        _var("Supported drive modes", SUPPORTED_DRIVE_MODES, 0, UNSIGNED32, "ro"),
    ):
        od.add_object(var)
    identity = ODRecord("Identity object", IDENTITY)
    identity.add_member(_var("Highest sub-index supported", IDENTITY, 0, UNSIGNED8, "ro"))
    for sub, name in enumerate(("Vendor-ID", "Product code", "Revision number", "Serial number"), 1):
        identity.add_member(_var(name, IDENTITY, sub, UNSIGNED32, "ro"))
    od.add_object(identity)
    _pdo_records(od, RPDO_COMM, RPDO_MAP, "R")
    _pdo_records(od, TPDO_COMM, TPDO_MAP, "T")
    return od
