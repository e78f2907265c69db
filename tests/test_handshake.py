"""A replayed or reordered HELLO keeps no honest bridge from its session, at the Python emulator
and at the C testbed alike: each HELLO's session pends in a slot of its own (four), so the
session a bridge takes up is still there when its first COMMAND comes (docs/testbed-protocol.md,
"The handshake and the session key")."""
import os
import socket
from contextlib import contextmanager

import pytest

from testbed import protocol

AUTH = protocol.Authenticator(protocol.NO_KEY)  # a link without a key, on loopback


@contextmanager
def _testbed(kind, start_emulator, c_testbed):
    """The address of a lockstep testbed of ``kind``, "python" or "c"."""
    if kind == "python":
        yield start_emulator().address
        return
    from c_testbed import running
    with running(c_testbed, "--clock", "lockstep") as testbed:
        yield testbed.address


def _hello(bridge, address):
    """A HELLO with a new nonce sent from ``bridge``: its nonce."""
    nonce = os.urandom(protocol.NONCE_SIZE)
    bridge.sendto(protocol.encode_hello(AUTH, protocol.Hello(nonce)), address)
    return nonce


def _welcomes(bridge, count):
    """The next ``count`` WELCOMEs, by the nonce they answer."""
    bridge.settimeout(30.0)  # a guard against a hang only
    answers = [protocol.decode(bridge.recv(2048), protocol.WELCOME, AUTH) for _ in range(count)]
    return {answer.bridge_nonce: answer for answer in answers}


def _first_step(bridge, address, welcome):
    """The first COMMAND of the session ``welcome`` opens: the STATE that answers it."""
    session = protocol.Session.derive(protocol.NO_KEY, welcome)
    bridge.sendto(protocol.encode_command(session, protocol.Command(1, 0.005, 1.0)), address)
    return protocol.decode(bridge.recv(2048), protocol.STATE, session.auth, session.number)


@pytest.mark.parametrize("kind", ["python", "c"])
def test_the_first_of_two_reordered_hellos_of_one_bridge_opens_its_session(kind, start_emulator, c_testbed):
    """The bridge tried twice (a HELLO whose WELCOME was slow, then another); the testbed answered
    both, and the first WELCOME to reach the bridge is the first HELLO's: its session is taken up."""
    with _testbed(kind, start_emulator, c_testbed) as address, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bridge:
        first, second = _hello(bridge, address), _hello(bridge, address)
        welcomes = _welcomes(bridge, 2)
        state = _first_step(bridge, address, welcomes[first])
    assert second in welcomes and state.sequence == 1


@pytest.mark.parametrize("kind", ["python", "c"])
def test_replayed_hellos_during_a_handshake_do_not_displace_the_bridges_session(kind, start_emulator, c_testbed):
    """Between the bridge's HELLO and its first COMMAND, an attacker replays three HELLOs recorded
    from an earlier run (nonces this testbed has not seen): each opens a pending session of its
    own, and the bridge's is still there."""
    recorded = [protocol.encode_hello(AUTH, protocol.Hello(os.urandom(protocol.NONCE_SIZE))) for _ in range(3)]
    with _testbed(kind, start_emulator, c_testbed) as address, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bridge, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        honest = _hello(bridge, address)
        welcome = _welcomes(bridge, 1)[honest]
        for datagram in recorded:
            attacker.sendto(datagram, address)
        attacker.settimeout(30.0)
        for _ in recorded:  # answered: the replays were taken as new HELLOs, each with a session of its own
            protocol.decode(attacker.recv(2048), protocol.WELCOME, AUTH)
        state = _first_step(bridge, address, welcome)
    assert state.sequence == 1
