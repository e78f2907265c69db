"""The testbed wire protocol: fixed little-endian UDP datagrams (docs/testbed-protocol.md).

Every datagram starts with the same header: magic, protocol version, message type, sequence.
The bridge sends a COMMAND (its clock and the actuator force F_a); the testbed answers the
command's sequence with a STATE (its own clock, the encoder positions, the rates where it
measures them, and status flags). ``decode`` refuses anything that is not a valid message of
the expected type, with the reason; a receiver drops and counts such datagrams.
"""
import math
import struct
from dataclasses import dataclass

MAGIC = 0x59525243  # b"CRRY" little-endian: "crane, reply/request"
VERSION = 1
COMMAND, STATE = 1, 2

_HEADER = struct.Struct("<IHHI")            # magic, version, type, sequence
_COMMAND = struct.Struct("<IHHIdd")         # + time [s], F_a [N]
_STATE = struct.Struct("<IHHIdddddI4x")     # + time [s], x [m], theta [rad], x_dot [m/s], theta_dot [rad/s], flags

# status flags of a STATE
WATCHDOG = 1 << 0        # no valid command for the watchdog time: the drive force is zero
TRAVEL_LIMIT = 1 << 1    # the cart is at an end of its travel
EMERGENCY_STOP = 1 << 2  # the emergency stop is pressed
RATES_VALID = 1 << 3     # x_dot and theta_dot are measured (an encoder-only testbed clears it)
_KNOWN_FLAGS = WATCHDOG | TRAVEL_LIMIT | EMERGENCY_STOP | RATES_VALID

COMMAND_SIZE = _COMMAND.size
STATE_SIZE = _STATE.size


class ProtocolError(ValueError):
    """A datagram that is not a valid message; the text says why."""


@dataclass(frozen=True)
class Command:
    """The bridge's command for one step: sequence, bridge time [s], actuator force F_a [N]."""

    sequence: int
    time: float
    F_a: float


@dataclass(frozen=True)
class State:
    """The testbed's answer to a command: its clock [s], encoder positions x [m] and theta [rad],
    rates x_dot [m/s] and theta_dot [rad/s] (valid only with RATES_VALID), status flags."""

    sequence: int
    time: float
    x: float
    theta: float
    x_dot: float
    theta_dot: float
    flags: int = 0


def encode_command(command):
    return _COMMAND.pack(MAGIC, VERSION, COMMAND, command.sequence, command.time, command.F_a)


def encode_state(state):
    return _STATE.pack(MAGIC, VERSION, STATE, state.sequence, state.time, state.x, state.theta,
                       state.x_dot, state.theta_dot, state.flags)


def decode(data, expected):
    """The message in ``data`` if it is a valid message of type ``expected`` (COMMAND or STATE).

    Raises ProtocolError for a wrong size, magic, version or type, a non-finite value, or
    unknown flags.
    """
    layout = {COMMAND: _COMMAND, STATE: _STATE}[expected]
    if len(data) != layout.size:
        raise ProtocolError(f"size {len(data)} bytes, expected {layout.size}")
    fields = layout.unpack(data)
    magic, version, kind, sequence = fields[:4]
    if magic != MAGIC:
        raise ProtocolError(f"magic 0x{magic:08x}, expected 0x{MAGIC:08x}")
    if version != VERSION:
        raise ProtocolError(f"protocol version {version}, expected {VERSION}")
    if kind != expected:
        raise ProtocolError(f"message type {kind}, expected {expected}")
    values = fields[4:] if expected == COMMAND else fields[4:9]
    if not all(map(math.isfinite, values)):
        raise ProtocolError(f"non-finite value in {values}")
    if expected == COMMAND:
        return Command(sequence, *values)
    flags = fields[9]
    if flags & ~_KNOWN_FLAGS:
        raise ProtocolError(f"unknown flags 0x{flags:x}")
    return State(sequence, *values, flags)
