"""The testbed wire protocol, version 3: fixed little-endian UDP datagrams, each authenticated by
HMAC-SHA256 (docs/testbed-protocol.md).

Every datagram starts with the same header: magic, protocol version, message type, session,
sequence; and ends with a 16-byte MAC over everything before it. A session starts with a
handshake: the bridge's HELLO carries its nonce and its patience (how long it tries a step), the
testbed's WELCOME its own nonce, the session number, its rig's name, the session's idle limit and
its clock, both MACed with the pre-shared key; the session key is derived from the pre-shared key
and both nonces. Within the session the bridge sends COMMANDs (its communication point, the
actuator force F_a, and when it sent them on the testbed's clock) with growing sequence numbers, and the testbed answers each with a STATE
(its clock, the encoder positions, the rates where it measures them, status flags), MACed with
the session key.

``decode`` refuses anything that is not a valid, authentic message of the expected type and
session, with the reason and a ``kind`` by which a receiver counts what it drops. Freshness
(a sequence number that only grows) is the receiver's business: it holds the session.
"""
import hashlib
import hmac
import math
import struct
from typing import NamedTuple

MAGIC = 0x59525243  # b"CRRY" little-endian: "crane, reply/request"
VERSION = 3
COMMAND, STATE, HELLO, WELCOME = 1, 2, 3, 4

KEY_SIZE = 32    # [bytes] of the pre-shared key
NONCE_SIZE = 16  # [bytes] of each side's handshake nonce
MAC_SIZE = 16    # [bytes]: HMAC-SHA256 truncated to its first 128 bits (docs/testbed-protocol.md says why)
RIG_SIZE = 32    # [bytes] of a rig's name in a WELCOME: UTF-8, padded with NUL bytes
#: [s] the longest patience of a bridge and idle limit of a session a datagram may carry
MAX_PATIENCE = 1e4
#: the key of a loopback link without a key file: the datagrams are checked for integrity and
#: freshness, but they authenticate nothing, which is why a key is mandatory off loopback
NO_KEY = bytes(KEY_SIZE)
#: prefix of the session key derivation's message
SESSION_LABEL = b"CRRY v3 session key"

_HEADER = struct.Struct("<IHHIQ")  # magic, version, type, session, sequence
HEADER_SIZE = _HEADER.size  # 20
_BODIES = {
    COMMAND: struct.Struct("<ddd"),         # time [s], F_a [N], sent [s] on the testbed's clock
    STATE: struct.Struct("<dddddII"),      # time [s], x [m], theta [rad], x_dot [m/s], theta_dot [rad/s], flags, 0
    HELLO: struct.Struct(f"<{NONCE_SIZE}sd"),  # the bridge's nonce, its patience [s]
    # the bridge's nonce, the testbed's nonce, the rig's name, the session's idle limit [s], the
    # testbed's clock [s]
    WELCOME: struct.Struct(f"<{NONCE_SIZE}s{NONCE_SIZE}s{RIG_SIZE}sdd"),
}
SIZES = {kind: HEADER_SIZE + body.size + MAC_SIZE for kind, body in _BODIES.items()}
NAMES = {COMMAND: "COMMAND", STATE: "STATE", HELLO: "HELLO", WELCOME: "WELCOME"}
COMMAND_SIZE, STATE_SIZE, HELLO_SIZE, WELCOME_SIZE = (SIZES[k] for k in (COMMAND, STATE, HELLO, WELCOME))

# status flags of a STATE
WATCHDOG = 1 << 0        # no valid command for the watchdog time: the drive force is zero
TRAVEL_LIMIT = 1 << 1    # the cart is at an end of its travel
EMERGENCY_STOP = 1 << 2  # the emergency stop is pressed
RATES_VALID = 1 << 3     # x_dot and theta_dot are measured (an encoder-only testbed clears it)
_KNOWN_FLAGS = WATCHDOG | TRAVEL_LIMIT | EMERGENCY_STOP | RATES_VALID

# the kinds of ProtocolError, by which receivers count what they drop
MALFORMED = "malformed"          # size, magic, type, reserved bits or a non-finite value
OLD_VERSION = "old_version"      # a version 1 or 2 datagram
OTHER_SESSION = "other_session"  # a session that is not (or no longer) the receiver's
BAD_MAC = "bad_mac"              # the MAC does not match: another key, a forgery, or corruption


class ProtocolError(ValueError):
    """A datagram that is not a valid, authentic message; the text says why, ``kind`` is one of
    MALFORMED, OLD_VERSION, OTHER_SESSION, BAD_MAC."""

    def __init__(self, message, kind=MALFORMED):
        super().__init__(message)
        self.kind = kind


class Command(NamedTuple):
    """The bridge's command for one step: sequence, bridge time [s], actuator force F_a [N], and
    when the bridge sent it [s] on the testbed's clock, as it estimates that clock from the
    handshake (a real-time testbed drops a command that took too long: docs/testbed-protocol.md)."""

    sequence: int
    time: float
    F_a: float
    sent: float = 0.0


class State(NamedTuple):
    """The testbed's answer to a command: its clock [s], encoder positions x [m] and theta [rad],
    rates x_dot [m/s] and theta_dot [rad/s] (valid only with RATES_VALID), status flags."""

    sequence: int
    time: float
    x: float
    theta: float
    x_dot: float
    theta_dot: float
    flags: int = 0


class Hello(NamedTuple):
    """The bridge's opening of a session: its random nonce (16 bytes), and its patience [s]: how
    long it tries one step before it gives up, (retries + 1) x timeout."""

    nonce: bytes
    patience: float = 0.2  # the bridge FMU's defaults: 4 attempts of 50 ms


class Welcome(NamedTuple):
    """The testbed's answer to a HELLO: the session number it chose (not 0), the bridge's nonce
    repeated, its own random nonce, the name its owner gave the rig (at most RIG_SIZE bytes of
    UTF-8, no NUL; "" for none), the idle limit [s] after which the session ends, and its
    monotonic clock [s] as it sent the WELCOME."""

    session: int
    bridge_nonce: bytes
    testbed_nonce: bytes
    rig: str
    idle: float
    clock: float = 0.0


class Authenticator:
    """HMAC-SHA256 under one key, truncated to MAC_SIZE bytes: the key's HMAC state is computed
    once and copied for each datagram (a third cheaper than ``hmac.digest``)."""

    def __init__(self, key):
        if len(key) != KEY_SIZE:
            raise ValueError(f"a key has {KEY_SIZE} bytes, got {len(key)}")
        self.key = bytes(key)
        self._keyed = hmac.new(self.key, digestmod=hashlib.sha256)

    def mac(self, data):
        h = self._keyed.copy()
        h.update(data)
        return h.digest()[:MAC_SIZE]

    def seal(self, data):
        """``data`` followed by its MAC."""
        return data + self.mac(data)

    def verifies(self, datagram):
        """Whether the datagram's last MAC_SIZE bytes are the MAC of the rest (constant time)."""
        return hmac.compare_digest(self.mac(datagram[:-MAC_SIZE]), datagram[-MAC_SIZE:])


def session_key(key, bridge_nonce, testbed_nonce, session):
    """The session key [32 bytes]: HMAC-SHA256(key, SESSION_LABEL | bridge nonce | testbed nonce |
    session as uint32 little-endian)."""
    return hmac.digest(key, SESSION_LABEL + bridge_nonce + testbed_nonce + struct.pack("<I", session), "sha256")


class Session:
    """One end's view of a session: its number, and the authenticator of its key."""

    def __init__(self, number, auth):
        self.number, self.auth = number, auth

    @classmethod
    def derive(cls, key, welcome):
        return cls(welcome.session, Authenticator(session_key(key, welcome.bridge_nonce, welcome.testbed_nonce,
                                                              welcome.session)))


def _encode(auth, kind, session, sequence, *body):
    return auth.seal(_HEADER.pack(MAGIC, VERSION, kind, session, sequence) + _BODIES[kind].pack(*body))


def encode_hello(auth, hello):
    """A HELLO, MACed with the pre-shared key's authenticator; session and sequence 0."""
    return _encode(auth, HELLO, 0, 0, hello.nonce, hello.patience)


def encode_welcome(auth, welcome):
    """A WELCOME, MACed with the pre-shared key's authenticator; sequence 0."""
    return _encode(auth, WELCOME, welcome.session, 0, welcome.bridge_nonce, welcome.testbed_nonce,
                   rig_bytes(welcome.rig), welcome.idle, welcome.clock)


def rig_bytes(rig):
    """A rig's name as a WELCOME carries it; ValueError for one that does not fit."""
    data = rig.encode("utf-8")
    if len(data) > RIG_SIZE or b"\0" in data:
        raise ValueError(f"a rig's name is at most {RIG_SIZE} bytes of UTF-8 without NUL; {rig!r} is "
                         f"{len(data)} bytes" + (" with a NUL" if b"\0" in data else ""))
    return data


def encode_command(session, command):
    return _encode(session.auth, COMMAND, session.number, command.sequence, command.time, command.F_a, command.sent)


def encode_state(session, state):
    return _encode(session.auth, STATE, session.number, state.sequence, state.time, state.x, state.theta,
                   state.x_dot, state.theta_dot, state.flags, 0)


def header(data):
    """(type, session) of a datagram whose header is well formed; ProtocolError otherwise.

    Cheap, and authenticates nothing: a receiver uses it to choose the key to check with.
    """
    if len(data) < HEADER_SIZE:
        raise ProtocolError(f"size {len(data)} bytes, shorter than the {HEADER_SIZE}-byte header")
    magic, version, kind, session, _ = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"magic 0x{magic:08x}, expected 0x{MAGIC:08x}")
    if version != VERSION:
        if version in (1, 2):
            raise ProtocolError(f"protocol version {version}, which is no longer spoken: this end speaks only "
                                f"version {VERSION} (docs/testbed-protocol.md); update the other end", OLD_VERSION)
        raise ProtocolError(f"protocol version {version}, expected {VERSION}")
    if kind not in _BODIES:
        raise ProtocolError(f"message type {kind}, expected one of {sorted(_BODIES)}")
    if len(data) != SIZES[kind]:
        raise ProtocolError(f"size {len(data)} bytes, expected {SIZES[kind]} for a {NAMES[kind]}")
    return kind, session


def decode(data, expected, auth, session=0, parsed=None):
    """The message in ``data`` if it is a valid message of type ``expected`` of ``session`` (0 for
    a HELLO; a WELCOME's session is its content), MACed by ``auth``. ``parsed`` is what
    ``header(data)`` returned, for a receiver that has read the header already.

    Raises ProtocolError for a wrong size, magic, version or type, another session, a MAC that
    does not match, a non-finite value, unknown flags or a WELCOME's session 0.
    """
    kind, number = parsed or header(data)
    if kind != expected:
        raise ProtocolError(f"message type {kind} ({NAMES[kind]}), expected {expected} ({NAMES[expected]})")
    if expected != WELCOME and number != session:
        raise ProtocolError(f"session {number}, expected {session}", OTHER_SESSION)
    if not auth.verifies(data):
        raise ProtocolError(f"the MAC of this {NAMES[kind]} does not match: another key, a forgery or corruption",
                            BAD_MAC)
    _, _, _, number, sequence = _HEADER.unpack_from(data)
    fields = _BODIES[kind].unpack_from(data, HEADER_SIZE)
    if kind in (HELLO, WELCOME) and sequence:
        raise ProtocolError(f"a {NAMES[kind]} of sequence {sequence}, not 0")
    if kind == HELLO:
        _check_duration("a HELLO's patience", fields[1])
        return Hello(*fields)
    if kind == WELCOME:
        if number == 0:
            raise ProtocolError("a WELCOME of session 0, which no session has")
        _check_duration("a WELCOME's idle limit", fields[3])
        name = fields[2].rstrip(b"\0")
        try:
            rig = name.decode("utf-8") if b"\0" not in name else None
        except UnicodeDecodeError:
            rig = None
        if rig is None:
            raise ProtocolError(f"a WELCOME's rig name {fields[2]!r} is not UTF-8 padded with NUL bytes")
        if not math.isfinite(fields[4]):
            raise ProtocolError(f"a WELCOME's clock {fields[4]!r} s is not finite")
        return Welcome(number, fields[0], fields[1], rig, fields[3], fields[4])
    values = fields if kind == COMMAND else fields[:5]
    if not all(map(math.isfinite, values)):
        raise ProtocolError(f"non-finite value in {values}")
    if kind == COMMAND:
        return Command(sequence, *values)
    flags, reserved = fields[5:]
    if flags & ~_KNOWN_FLAGS or reserved:
        raise ProtocolError(f"unknown flags 0x{flags:x}" if flags & ~_KNOWN_FLAGS else f"reserved field {reserved}, not 0")
    return State(sequence, *values, flags)


def _check_duration(what, seconds):
    if not (math.isfinite(seconds) and 0.0 < seconds <= MAX_PATIENCE):
        raise ProtocolError(f"{what} {seconds!r} s, expected a time in (0, {MAX_PATIENCE:g}] s")
