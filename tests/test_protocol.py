"""The testbed wire protocol: messages round-trip, the layout is the documented one, and any
other datagram is refused with a reason, never a crash (property tests over random bytes)."""
import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from testbed import protocol
from testbed.protocol import COMMAND, STATE, Command, ProtocolError, State

finite = st.floats(allow_nan=False, allow_infinity=False)
sequence = st.integers(0, 2 ** 32 - 1)


@given(sequence, finite, finite)
def test_command_round_trip(number, time, force):
    command = Command(number, time, force)
    assert protocol.decode(protocol.encode_command(command), COMMAND) == command


@given(sequence, finite, finite, finite, finite, finite, st.integers(0, 15))
def test_state_round_trip(number, time, x, theta, x_dot, theta_dot, flags):
    state = State(number, time, x, theta, x_dot, theta_dot, flags)
    assert protocol.decode(protocol.encode_state(state), STATE) == state


def test_the_documented_layout():
    data = protocol.encode_command(Command(7, 0.25, -3.5))
    assert len(data) == protocol.COMMAND_SIZE == 28
    assert data[:12] == struct.pack("<IHHI", 0x59525243, 1, 1, 7)
    assert struct.unpack("<dd", data[12:]) == (0.25, -3.5)
    data = protocol.encode_state(State(7, 1.0, 0.5, 0.1, 0.0, 0.0, protocol.RATES_VALID))
    assert len(data) == protocol.STATE_SIZE == 60
    assert struct.unpack("<I", data[52:56]) == (8,)


@given(st.binary(max_size=128), st.sampled_from([COMMAND, STATE]))
def test_random_bytes_are_refused_or_decoded_never_a_crash(data, expected):
    try:
        message = protocol.decode(data, expected)
    except ProtocolError as error:
        assert str(error)
    else:
        assert len(data) == (protocol.COMMAND_SIZE if expected == COMMAND else protocol.STATE_SIZE)
        assert all(math.isfinite(v) for v in vars(message).values() if isinstance(v, float))


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d[:-1], "size 27 bytes, expected 28"),
    (lambda d: b"XXXX" + d[4:], "magic"),
    (lambda d: d[:4] + struct.pack("<H", 2) + d[6:], "protocol version 2, expected 1"),
    (lambda d: d[:6] + struct.pack("<H", 2) + d[8:], "message type 2, expected 1"),
    (lambda d: d[:20] + struct.pack("<d", math.nan), "non-finite"),
])
def test_each_kind_of_bad_command_names_its_reason(mutate, reason):
    with pytest.raises(ProtocolError, match=reason):
        protocol.decode(mutate(protocol.encode_command(Command(1, 0.0, 1.0))), COMMAND)


def test_unknown_state_flags_are_refused():
    data = protocol.encode_state(State(1, 0.0, 0.0, 0.0, 0.0, 0.0, 0))
    with pytest.raises(ProtocolError, match="unknown flags"):
        protocol.decode(data[:52] + struct.pack("<I", 1 << 9) + data[56:], STATE)
