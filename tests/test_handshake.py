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
#: [s] the patience of the hand-made HELLOs: their sessions outlive any wait of a busy machine
PATIENCE = 30.0


@contextmanager
def _testbed(kind, start_emulator, c_testbed, rig="", watchdog=None):
    """The address of a testbed of ``kind`` ("python" or "c") whose rig is ``rig``, lockstep, or in
    real time with a ``watchdog`` [s]; and its counters after it stopped (a dict filled in then)."""
    counters = {}
    if kind == "python":
        from testbed.emulator import Settings
        settings = Settings(clock="lockstep") if watchdog is None else Settings(clock="realtime", watchdog=watchdog)
        emulator = start_emulator(settings=settings, rig=rig)
        yield emulator.address, counters
        counters.update(emulator.counters)
        return
    from c_testbed import running
    clock = ("--clock", "lockstep") if watchdog is None else ("--watchdog", repr(watchdog))
    with running(c_testbed, *clock, "--rig", rig) as testbed:
        yield testbed.address, counters
    counters.update(testbed.counters)


def _hello(bridge, address):
    """A HELLO with a new nonce sent from ``bridge``: its nonce."""
    nonce = os.urandom(protocol.NONCE_SIZE)
    bridge.sendto(protocol.encode_hello(AUTH, protocol.Hello(nonce, PATIENCE)), address)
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
    with _testbed(kind, start_emulator, c_testbed) as (address, _), \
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
    recorded = [protocol.encode_hello(AUTH, protocol.Hello(os.urandom(protocol.NONCE_SIZE), PATIENCE)) for _ in range(3)]
    with _testbed(kind, start_emulator, c_testbed) as (address, _), \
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


# --- version 3: the rig's name, and the idle limit ----------------------------------------------
@pytest.mark.parametrize("kind", ["python", "c"])
def test_a_bridge_that_expects_another_rig_is_refused_naming_both(kind, start_emulator, c_testbed):
    """A key copied to two rigs: the bridge told to expect "rig A" refuses "rig B" by name; told
    nothing, it takes any rig and says which one answered."""
    from testbed.link import Link, LinkError
    with _testbed(kind, start_emulator, c_testbed, rig="rig B") as (address, _):
        wrong = Link(*address, timeout=2.0, retries=1, rig="rig A")
        with pytest.raises(LinkError, match="is the rig 'rig B', not 'rig A' as the bridge's rig parameter says"):
            wrong.handshake()
        wrong.close()
        for expected in ("rig B", ""):
            right = Link(*address, timeout=2.0, retries=1, rig=expected)
            right.handshake()
            assert right.rig == "rig B" and right.exchange(0.005, 1.0, "a step").sequence == 1
            right.close()


PATIENCE_TIMEOUT, PATIENCE_RETRIES = 0.5, 1  # the bridge's patience: 2 attempts of 0.5 s, 1 s; its idle limit 2 s


@pytest.mark.parametrize("kind", ["python", "c"])
def test_commands_withheld_past_the_idle_limit_find_their_session_ended(kind, start_emulator, c_testbed):
    """Finding 2 of issue 38: an attacker keeps a step's commands (900 N) from the testbed and
    releases them after the bridge has given up. The testbed ended the session after twice the
    bridge's patience without a command, so they are dropped as other_session, never acted on."""
    import time

    from testbed.link import Link
    with _testbed(kind, start_emulator, c_testbed) as (address, counters):
        bridge = Link(*address, timeout=PATIENCE_TIMEOUT, retries=PATIENCE_RETRIES)
        bridge.handshake()
        assert bridge.idle == 2 * (PATIENCE_RETRIES + 1) * PATIENCE_TIMEOUT
        bridge.exchange(0.005, 1.0, "the first step")
        withheld = [protocol.encode_command(bridge.session, protocol.Command(bridge.sequence + k, 0.01, 900.0))
                    for k in (1, 2)]
        time.sleep(bridge.idle + 0.2)  # at least this long: a busy machine only waits longer
        for datagram in withheld:
            bridge.socket.sendto(datagram, bridge.peer)
        bridge.handshake()  # a new session's WELCOME: the testbed has handled the datagrams before it
        bridge.close()
    assert counters["ended"] == 1 and counters["other_session"] == 2
    assert counters["answered"] == 1  # the first step only


def test_a_bridge_idle_for_longer_than_its_session_allows_opens_a_new_one_and_steps_on(start_emulator):
    """A host that pauses between steps (a debugger, a paused simulation): before the next step the
    bridge sees that the testbed could end the session during its attempts, and opens a new one."""
    import time

    from testbed.link import Link
    emulator = start_emulator()
    bridge = Link(*emulator.address, timeout=PATIENCE_TIMEOUT, retries=PATIENCE_RETRIES)
    bridge.handshake()
    bridge.exchange(0.005, 1.0, "the first step")
    time.sleep(bridge.idle - (PATIENCE_RETRIES + 1) * PATIENCE_TIMEOUT + 0.1)
    assert bridge.exchange(0.010, 2.0, "the step after the pause").sequence == 1  # the new session's first
    bridge.close()
    assert emulator.counters["handshakes"] == 2 and emulator.force == 2.0


def test_the_receivers_sessions_end_at_their_idle_limit_on_its_clock():
    """testbed/receiver.py with a clock of its own: the current session ends, and a pending one is
    given up, once no command was acted on for twice the HELLO's patience; not a moment before."""
    from testbed.receiver import Receiver
    now = [0.0]
    receiver = Receiver(protocol.NO_KEY, clock=lambda: now[0])
    sender = ("127.0.0.1", 9)

    def session(patience):
        welcome = protocol.decode(receiver.handle(protocol.encode_hello(AUTH, protocol.Hello(os.urandom(16), patience)),
                                                  sender)[1], protocol.WELCOME, AUTH)
        assert welcome.idle == 2 * patience
        return protocol.Session.derive(protocol.NO_KEY, welcome)

    def command(session, number, at):
        now[0] = at
        return receiver.handle(protocol.encode_command(session, protocol.Command(number, at, 1.0)), sender)

    first = session(0.25)
    assert command(first, 1, 0.5)[0] == "command"      # the pending session taken up, 0.5 s after its WELCOME
    assert command(first, 2, 1.0)[0] == "command"      # 0.5 s after the last: at the limit, not past it
    assert command(first, 3, 1.5 + 1e-9) is None       # past it: the session ended
    assert receiver.counters["ended"] == 1 and receiver.counters["other_session"] == 1
    pending = session(0.25)
    assert command(pending, 1, 2.0 + 1e-6) is None     # pending from 1.5 s on, given up after 0.5 s
    assert receiver.counters["other_session"] == 2 and receiver.counters["ended"] == 1


# --- version 3: late commands in real time ------------------------------------------------------
@pytest.mark.parametrize("kind", ["python", "c"])
def test_a_command_sent_long_before_it_arrives_is_dropped_as_late_in_real_time(kind, start_emulator, c_testbed):
    """A real-time testbed (a watchdog of 1 s, generous for a busy machine): a COMMAND of 900 N
    that says it was sent 5 s ago, as one withheld and released would, is dropped as late, never
    acted on nor answered; the bridge's next step is answered as ever."""
    import time

    from testbed.link import Link
    with _testbed(kind, start_emulator, c_testbed, watchdog=1.0) as (address, counters):
        bridge = Link(*address, timeout=2.0, retries=1)
        bridge.handshake()
        bridge.exchange(0.005, 1.0, "the first step")
        late = protocol.Command(bridge.sequence + 1, 0.01, 900.0, time.monotonic() + bridge.offset - 5.0)
        bridge.socket.sendto(protocol.encode_command(bridge.session, late), bridge.peer)
        bridge.sequence += 1  # the next step's commands come after it
        assert bridge.exchange(0.015, 2.0, "the next step").sequence == late.sequence + 1
        assert bridge.discarded == 0  # no answer to the late command came before the next step's
        bridge.close()
    assert counters["late"] == 1


def test_the_receiver_takes_a_commands_delay_against_its_sessions_least():
    """testbed/receiver.py on a clock of its own: the least delay of a session's commands is the
    path's (and the clocks' offset, here 3 s); one delayed by more than the watchdog period above
    it is late. A lockstep receiver does not check."""
    from testbed.receiver import Receiver
    now, sender = [0.0], ("127.0.0.1", 9)
    for late_after, counted in ((0.05, 1), (None, 0)):
        receiver = Receiver(protocol.NO_KEY, clock=lambda: now[0], late_after=late_after)
        welcome = protocol.decode(receiver.handle(protocol.encode_hello(AUTH, protocol.Hello(os.urandom(16), PATIENCE)),
                                                  sender)[1], protocol.WELCOME, AUTH)
        session = protocol.Session.derive(protocol.NO_KEY, welcome)
        acted = []
        for number, (arrival, sent) in enumerate([(1.0, -2.0), (1.1, -1.85), (1.2, -1.799), (1.3, -1.75)], start=1):
            now[0] = arrival  # delays 3.0, 2.95 (the least), 2.999 (0.049 above it), 3.05 (0.1 above it)
            answer = receiver.handle(protocol.encode_command(session, protocol.Command(number, 0.0, 1.0, sent)), sender)
            acted.append(answer is not None)
        assert acted == [True, True, True, not counted] and receiver.counters["late"] == counted
