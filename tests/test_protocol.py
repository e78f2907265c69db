"""The testbed wire protocol, version 3: messages round-trip, the layout and the worked example are
the documented ones (checked against OpenSSL's own HMAC), and any other datagram is refused with
a reason and a kind, never a crash (property tests over random and mutated bytes)."""
import math
import re
import shutil
import struct
import subprocess
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from testbed import protocol
from testbed.protocol import COMMAND, HELLO, STATE, WELCOME, Authenticator, Command, ProtocolError, Session, State

DOC = Path(__file__).resolve().parents[1] / "docs" / "testbed-protocol.md"
finite = st.floats(allow_nan=False, allow_infinity=False)
sequence = st.integers(0, 2 ** 64 - 1)
SESSION = Session(0x12345678, Authenticator(bytes(range(32))))


def worked_example():
    """The hex lines of the worked example in docs/testbed-protocol.md, by name."""
    block = re.search(r"## Worked example.*?```\n(.*?)```", DOC.read_text(), re.S).group(1)
    return {name: bytes.fromhex(value) for name, value in (line.split() for line in block.splitlines())}


@given(sequence, finite, finite)
def test_command_round_trip(number, time, force):
    command = Command(number, time, force)
    assert protocol.decode(protocol.encode_command(SESSION, command), COMMAND, SESSION.auth, SESSION.number) == command


@given(sequence, finite, finite, finite, finite, finite, st.integers(0, 15))
def test_state_round_trip(number, time, x, theta, x_dot, theta_dot, flags):
    state = State(number, time, x, theta, x_dot, theta_dot, flags)
    assert protocol.decode(protocol.encode_state(SESSION, state), STATE, SESSION.auth, SESSION.number) == state


def test_the_documented_layout():
    data = protocol.encode_command(SESSION, Command(7, 0.25, -3.5))
    assert len(data) == protocol.COMMAND_SIZE == 60
    assert data[:20] == struct.pack("<IHHIQ", 0x59525243, 3, 1, 0x12345678, 7)
    assert struct.unpack("<ddd", data[20:44]) == (0.25, -3.5, 0.0)
    data = protocol.encode_state(SESSION, State(7, 1.0, 0.5, 0.1, 0.0, 0.0, protocol.RATES_VALID))
    assert len(data) == protocol.STATE_SIZE == 84
    assert struct.unpack("<II", data[60:68]) == (8, 0)
    assert (protocol.HELLO_SIZE, protocol.WELCOME_SIZE) == (60, 116)
    auth = Authenticator(bytes(32))
    data = protocol.encode_hello(auth, protocol.Hello(b"n" * 16, 0.2))
    assert data[20:36] == b"n" * 16 and struct.unpack("<d", data[36:44]) == (0.2,)
    data = protocol.encode_welcome(auth, protocol.Welcome(5, b"b" * 16, b"t" * 16, "rig \u00e9", 0.4, 12.5))
    assert data[52:84] == "rig \u00e9".encode() + bytes(32 - 6) and struct.unpack("<dd", data[84:100]) == (0.4, 12.5)


def test_the_worked_example_is_what_the_protocol_sends():
    example = worked_example()
    key, nonce_b, nonce_t = example["key"], bytes(range(0xb0, 0xc0)), bytes(range(0x70, 0x80))
    assert key == bytes(range(32))
    auth = Authenticator(key)
    assert protocol.encode_hello(auth, protocol.Hello(nonce_b, 0.2)) == example["hello"]
    welcome = protocol.decode(example["welcome"], WELCOME, auth)
    assert welcome == protocol.Welcome(0x12345678, nonce_b, nonce_t, "lab rig 1", 0.4, 0.0)
    session = Session.derive(key, welcome)
    assert session.auth.key == example["session_key"]
    assert protocol.encode_command(session, Command(1, 0.005, 2.5, 0.01)) == example["command"]
    state = State(1, 0.005, 0.0001, -math.radians(0.1), 0.0, 0.0, 0)
    assert protocol.encode_state(session, state) == example["state"]


@pytest.mark.skipif(not shutil.which("openssl"), reason="needs the openssl command (Debian package openssl)")
@pytest.mark.parametrize("name, key", [("hello", "key"), ("welcome", "key"), ("command", "session_key"),
                                       ("state", "session_key")])
def test_the_worked_examples_macs_are_openssls_hmac_sha256(name, key):
    """A second implementation of HMAC-SHA256: OpenSSL's command line tool."""
    example = worked_example()
    datagram = example[name]
    session_key = protocol.session_key(example["key"], bytes(range(0xb0, 0xc0)), bytes(range(0x70, 0x80)), 0x12345678)
    assert session_key == example["session_key"]
    digest = subprocess.run(["openssl", "dgst", "-sha256", "-mac", "HMAC", "-macopt", f"hexkey:{example[key].hex()}"],
                            input=datagram[:-16], capture_output=True, check=True).stdout.decode().split()[-1]
    assert datagram[-16:] == bytes.fromhex(digest)[:16]


@given(st.binary(max_size=128), st.sampled_from([COMMAND, STATE, HELLO, WELCOME]))
def test_random_bytes_are_refused_never_a_crash(data, expected):
    with pytest.raises(ProtocolError) as refused:
        protocol.decode(data, expected, SESSION.auth, SESSION.number)
    assert str(refused.value) and refused.value.kind in (protocol.MALFORMED, protocol.OLD_VERSION,
                                                         protocol.OTHER_SESSION, protocol.BAD_MAC)


@given(st.data())
def test_any_change_to_an_authentic_datagram_is_refused(data):
    original = protocol.encode_command(SESSION, Command(3, 0.015, 1.5))
    position = data.draw(st.integers(0, len(original) - 1))
    flip = data.draw(st.integers(1, 255))
    changed = original[:position] + bytes([original[position] ^ flip]) + original[position + 1:]
    with pytest.raises(ProtocolError):
        protocol.decode(changed, COMMAND, SESSION.auth, SESSION.number)


def _resealed(data, start, replacement, auth=SESSION.auth):
    """``data`` with bytes from ``start`` replaced and the MAC computed again (an authentic peer's
    datagram with a bad field)."""
    body = data[:start] + replacement + data[start + len(replacement):-16]
    return auth.seal(body)


@pytest.mark.parametrize("mutate, reason, kind", [
    (lambda d: d[:-1], "size 59 bytes, expected 60 for a COMMAND", "malformed"),
    (lambda d: d[:10], "shorter than the 20-byte header", "malformed"),
    (lambda d: b"XXXX" + d[4:], "magic", "malformed"),
    (lambda d: struct.pack("<IHHIdd", protocol.MAGIC, 1, 1, 7, 0.0, 1.0), "protocol version 1, which is no longer "
     "spoken: this end speaks only version 3", "old_version"),
    (lambda d: d[:4] + struct.pack("<H", 2) + d[6:], "protocol version 2, which is no longer spoken", "old_version"),
    (lambda d: d[:4] + struct.pack("<H", 4) + d[6:], "protocol version 4, expected 3", "malformed"),
    (lambda d: (d[:6] + struct.pack("<H", 3) + d[8:-16]).ljust(protocol.HELLO_SIZE - 16, b"\0") + d[-16:],
     "message type 3 (HELLO), expected 1 (COMMAND)", "malformed"),
    (lambda d: d[:8] + struct.pack("<I", 5) + d[12:], "session 5, expected 305419896", "other_session"),
    (lambda d: d[:-1] + bytes([d[-1] ^ 1]), "the MAC of this COMMAND does not match", "bad_mac"),
    (lambda d: d[:20] + struct.pack("<d", 0.5) + d[28:], "does not match", "bad_mac"),
    (lambda d: _resealed(d, 28, struct.pack("<d", math.nan)), "non-finite", "malformed"),
])
def test_each_kind_of_bad_command_names_its_reason(mutate, reason, kind):
    with pytest.raises(ProtocolError, match=re.escape(reason)) as refused:
        protocol.decode(mutate(protocol.encode_command(SESSION, Command(1, 0.0, 1.0))), COMMAND, SESSION.auth,
                        SESSION.number)
    assert refused.value.kind == kind


def test_unknown_state_flags_and_reserved_fields_are_refused():
    data = protocol.encode_state(SESSION, State(1, 0.0, 0.0, 0.0, 0.0, 0.0, 0))
    for replacement, reason in ((struct.pack("<I", 1 << 9), "unknown flags 0x200"),
                                (struct.pack("<II", 0, 4), "reserved field 4, not 0")):
        with pytest.raises(ProtocolError, match=reason):
            protocol.decode(_resealed(data, 60, replacement), STATE, SESSION.auth, SESSION.number)


def test_a_welcome_of_session_zero_is_refused():
    auth = Authenticator(bytes(range(32)))
    data = protocol.encode_welcome(auth, protocol.Welcome(0, b"b" * 16, b"t" * 16, "", 0.4))
    with pytest.raises(ProtocolError, match="session 0"):
        protocol.decode(data, WELCOME, auth)


@pytest.mark.parametrize("offset, replacement, reason", [
    (36, struct.pack("<d", 0.0), "a HELLO's patience 0.0 s, expected a time in (0, 10000] s"),
    (36, struct.pack("<d", math.nan), "a HELLO's patience nan s"),
    (36, struct.pack("<d", 1e4 + 1), "a HELLO's patience 10001.0 s"),
])
def test_a_hello_without_a_patience_is_refused(offset, replacement, reason):
    auth = Authenticator(bytes(range(32)))
    data = _resealed(protocol.encode_hello(auth, protocol.Hello(b"n" * 16, 0.2)), offset, replacement, auth)
    with pytest.raises(ProtocolError, match=re.escape(reason)) as refused:
        protocol.decode(data, HELLO, auth)
    assert refused.value.kind == protocol.MALFORMED


@pytest.mark.parametrize("offset, replacement, reason", [
    (84, struct.pack("<d", -1.0), "a WELCOME's idle limit -1.0 s"),
    (52, b"\xff\xfe" + bytes(30), "is not UTF-8 padded with NUL bytes"),
    (52, b"a\0b" + bytes(29), "is not UTF-8 padded with NUL bytes"),
])
def test_a_welcome_without_an_idle_limit_or_with_a_bad_rig_name_is_refused(offset, replacement, reason):
    auth = Authenticator(bytes(range(32)))
    data = _resealed(protocol.encode_welcome(auth, protocol.Welcome(9, b"b" * 16, b"t" * 16, "rig", 0.4)), offset,
                     replacement, auth)
    with pytest.raises(ProtocolError, match=re.escape(reason)):
        protocol.decode(data, WELCOME, auth)


def test_a_rig_name_that_does_not_fit_is_refused_before_it_is_sent():
    with pytest.raises(ValueError, match="at most 32 bytes"):
        protocol.rig_bytes("r" * 33)
    assert protocol.rig_bytes("\u00e9" * 16) == "\u00e9".encode() * 16


def test_the_session_key_takes_both_nonces_and_the_session():
    key = bytes(range(32))
    base = protocol.session_key(key, b"b" * 16, b"t" * 16, 1)
    assert len(base) == 32
    assert len({base, protocol.session_key(key, b"c" * 16, b"t" * 16, 1),
                protocol.session_key(key, b"b" * 16, b"u" * 16, 1), protocol.session_key(key, b"b" * 16, b"t" * 16, 2),
                protocol.session_key(bytes(32), b"b" * 16, b"t" * 16, 1)}) == 5
