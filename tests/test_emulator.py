"""The testbed emulator on loopback: lockstep answers, retries, the watchdog, injected faults,
and malformed datagrams that never crash it."""
import math
import re
import socket
import struct
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crane import parameters
from crane.integrate import advance
from crane.plant import state_derivative
from fmu_plant.crane_plant import MAX_SUBSTEPS
from testbed import cli, keys, protocol
from testbed.link import Link, LinkError
from testbed.receiver import DROPS
from testbed.emulator import Emulator, Faults, Settings
from conftest import no_ipv6_loopback


@pytest.fixture
def serve(start_emulator):
    """An emulator, and a bridge's link to it in a session (protocol version 3, no key: loopback)."""
    links = []

    def start(**kwargs):
        emulator = start_emulator(**kwargs)
        link = Link(*emulator.address, timeout=1.0, retries=0)
        link.handshake()
        links.append(link)
        return emulator, link
    yield start
    for link in links:
        link.close()


def _ask(link, t, force):
    return link.exchange(t, force, f"at t = {t}")


def _receive(link):
    return protocol.decode(link.socket.recv(2048), protocol.STATE, link.session.auth, link.session.number)


def test_lockstep_is_the_plants_sampled_data_loop(serve):
    emulator, link = serve(settings=Settings(x_resolution=1e-12, theta_resolution=1e-12, rates=True))
    p = parameters.TESTBED
    y = (0.0, 0.0, 0.0, 0.0)
    for k in range(200):
        force = 5.0 * math.cos(0.7 * k * 0.005)
        state = _ask(link, (k + 1) * 0.005, force)
        args = (force, p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
        y = advance(lambda z: state_derivative(z, *args), y, 0.005, 1e-10, 1e-10, MAX_SUBSTEPS)[0]
        assert state.sequence == k + 1 and state.time == pytest.approx((k + 1) * 0.005)
    assert (state.x, state.x_dot, state.theta, state.theta_dot) == pytest.approx(y, abs=1e-11)
    assert state.flags & protocol.RATES_VALID


def test_encoders_quantise_and_an_encoder_only_testbed_sends_no_rates(serve):
    emulator, link = serve()
    for k in range(100):
        state = _ask(link, (k + 1) * 0.005, 8.0)
    assert state.x == pytest.approx(round(state.x / 1e-4) * 1e-4, abs=1e-15)
    assert state.x > 0 and state.x_dot == 0.0 and not state.flags & protocol.RATES_VALID


def test_a_retried_command_gets_the_same_answer_without_advancing(serve):
    emulator, link = serve()
    first = _ask(link, 0.5, 10.0)
    again = _ask(link, 0.5, 10.0)  # the next sequence number, the same time: the bridge's retry
    assert again.sequence == first.sequence + 1
    assert again == first._replace(sequence=again.sequence) and emulator.counters["repeated"] == 1


def test_a_force_beyond_the_drive_is_clipped_not_a_crash(serve):
    """A valid command of 1e300 N once stopped the emulator (its integration failed)."""
    emulator, link = serve(settings=Settings(x_resolution=1e-12, theta_resolution=1e-12, force_limit=50.0))
    clipped = _ask(link, 0.005, 1e300)
    assert emulator.counters["clipped"] == 1
    other, reference = serve(settings=Settings(x_resolution=1e-12, theta_resolution=1e-12))
    assert _ask(reference, 0.005, 50.0).x == pytest.approx(clipped.x, rel=1e-9)  # the limit acted
    assert math.isfinite(_ask(link, 0.01, -1e300).x)  # and it still answers


def test_malformed_stale_and_unauthentic_datagrams_are_dropped_and_counted(serve):
    emulator, link = serve()
    session = link.session
    command = protocol.encode_command(session, protocol.Command(1, 0.005, 1.0))
    forged = protocol.encode_command(protocol.Session(session.number, protocol.Authenticator(b"k" * 32)),
                                     protocol.Command(9, 0.005, 1.0))
    version_1 = struct.pack("<IHHIdd", protocol.MAGIC, 1, 1, 1, 0.005, 1.0)
    for junk in (b"", b"x" * 52, command[:-1], protocol.encode_state(session, protocol.State(1, 0, 0, 0, 0, 0, 0)),
                 version_1, forged, command[:8] + b"\0\0\0\0" + command[12:]):
        link.socket.sendto(junk, emulator.address)
    assert _ask(link, 0.005, 0.0).sequence == 1  # still serving; then command 1 again is a replay
    link.socket.sendto(command, emulator.address)
    assert _ask(link, 0.01, 0.0).sequence == 2
    counts = {kind: emulator.counters[kind] for kind in DROPS}
    assert counts == {"malformed": 4, "old_version": 1, "foreign": 0, "other_session": 1, "bad_mac": 1, "stale": 1,
                      "late": 0}
    assert emulator.force == 0.0  # no forged force acted


def test_a_replayed_hello_opens_no_session_and_a_new_one_takes_over(serve):
    emulator, link = serve()
    _ask(link, 0.005, 3.0)
    hello = protocol.encode_hello(protocol.Authenticator(protocol.NO_KEY), protocol.Hello(b"n" * 16))
    for _ in range(2):
        link.socket.sendto(hello, emulator.address)
    link.handshake()  # a second session: its first command makes it current
    assert _ask(link, 0.01, 4.0).sequence == 1
    assert emulator.counters["stale"] == 1 and emulator.counters["handshakes"] == 3 and emulator.force == 4.0


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=100))
def test_random_bytes_never_crash_the_emulator(data):
    emulator = Emulator()
    emulator._handle(data, ("127.0.0.1", 9))  # the handler every datagram goes through
    assert emulator.counters["answered"] == 0 and sum(emulator.counters[kind] for kind in DROPS) == 1
    emulator.socket.close()


def test_dropped_answers_and_a_silent_testbed(serve):
    emulator, link = serve(faults=Faults(drop=0.5, seed=3, silent_after=40))
    for k in range(60):
        link.send((k + 1) * 0.005, 0.0)
    # each of the first 40 commands is answered or dropped, however long the machine takes; every
    # answer sent arrives on loopback, so they are read until the two make 40. The emulator counts
    # an answer before it decides to drop it, so the count is looked at again between short waits.
    received = []
    link.socket.settimeout(0.05)
    deadline = time.monotonic() + 60.0  # only against a hang
    while len(received) + emulator.counters["dropped_by_fault"] < 40:
        assert time.monotonic() < deadline, (emulator.counters, received)
        try:
            received.append(_receive(link).sequence)
        except socket.timeout:
            continue
    # and none after the 40th: the emulator, silent from then on, sent nothing more
    link.socket.settimeout(0.2)
    with pytest.raises(socket.timeout):
        link.socket.recv(2048)
    assert 10 < len(received) < 30  # about half of the first 40; none after
    assert emulator.counters["dropped_by_fault"] + len(received) == 40
    assert max(received) <= 40 and len(set(received)) == len(received)


def test_realtime_watchdog_zeroes_the_force_after_a_silence(serve, caplog):
    """How soon after 50 ms the force is zero is a matter of the machine (bench/hil.py); that it is
    zeroed, after at least 50 ms of silence and only once armed, is the emulator's logic."""
    started = time.monotonic()
    emulator, link = serve(settings=Settings(clock="realtime", rates=True))
    time.sleep(0.1)
    assert emulator.counters["watchdog_trips"] == 0  # armed by the first command only
    _ask(link, 0.005, 15.0)
    deadline = time.monotonic() + 60.0
    while emulator.counters["watchdog_trips"] == 0:  # no command from now on
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert emulator.counters["watchdog_trips"] == 1 and emulator.force == 0.0
    silence = float(re.search(r"no valid command for ([\d.]+) ms", caplog.text).group(1))
    assert silence >= 50.0  # printed to 0.1 ms
    state = _ask(link, 0.01, 0.0)
    assert state.flags & protocol.WATCHDOG  # raised until this command
    assert not emulator.watchdog_tripped
    assert 0.0 < emulator.time <= time.monotonic() - started  # the crane moved on the wall clock, never ahead of it


def test_datagrams_from_another_address_are_dropped(serve):
    emulator, link = serve()
    emulator.receiver.peer = link.socket.getsockname()
    stranger = Link(*emulator.address, timeout=0.2, retries=0)
    with pytest.raises(LinkError, match="no session"):
        stranger.handshake()
    assert _ask(link, 0.005, 0.0).sequence == 1
    assert emulator.counters["foreign"] == 1
    stranger.close()


@pytest.mark.parametrize("arguments, message", [
    (["--port", "70000"], "--port must be in [0, 65535], got 70000"),
    (["--set", "M=-1"], "--set 'M=-1': M = -1.0 refused: cart mass must be a finite number in [0.01, 1e+06] kg"),
    (["--set", "k_r=0.5"], "k_r = 0.5 refused"),
    (["--set", "mass=1"], "--set 'mass=1': expected NAME=VALUE with NAME one of M, m, l, g, F_r0, epsilon, k_r"),
    (["--noise-theta", "-0.1"], "--noise-theta must be >= 0, got -0.1"),
    (["--peer", "127.0.0.1:99999"], "expected HOST:PORT with PORT in [0, 65535]"),
    (["--host", "10.255.255.254"], "crane-testbed does not listen on 10.255.255.254 without a key: it is not a "
                                   "loopback address"),
    (["--host", "10.255.255.254", "--key", "{key}"], "cannot listen on 10.255.255.254:0: Cannot assign requested "
                                                     "address; --host must be an address of this machine"),
    (["--key", "{missing}"], "missing.key does not exist; make one with `crane-testbed keygen"),
    (["--key", "{readable}"], "readable.key can be read or written by others than its owner (mode 0644): a key "
                              "others can read authenticates nothing; `chmod 600"),
    (["--key", "{short}"], "short.key does not hold 64 hexadecimal digits"),
    (["--key", "{binary}"], "binary.key does not hold 64 hexadecimal digits and a newline, nothing else (it holds 65 "
                            "bytes)"),
    (["--key", "{appended}"], "appended.key does not hold 64 hexadecimal digits and a newline, nothing else (it "
                              "holds 71 bytes)"),
])
def test_crane_testbed_refuses_bad_arguments_by_name(capsys, tmp_path, arguments, message):
    """Refused by name with exit status 2, never a traceback: a key file of bytes that are not
    text, or with anything after the key, included."""
    files = {name: tmp_path / f"{name}.key" for name in ("key", "missing", "readable", "short", "binary", "appended")}
    for name in ("key", "readable", "short", "binary", "appended"):
        keys.generate(files[name])
    files["readable"].chmod(0o644)
    files["short"].write_text("00ff\n")
    files["binary"].write_bytes(b"\xff\xfe" * 32 + b"\n")
    files["appended"].write_bytes(files["key"].read_bytes() + b"extra\n")
    with pytest.raises(SystemExit) as refused:
        cli.main(["--port", "0", *(argument.format(**files) for argument in arguments)])
    assert message in f"{refused.value.code}{capsys.readouterr().err}"


def test_crane_testbed_on_a_port_in_use_says_what_to_do():
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    with pytest.raises(SystemExit) as refused:
        cli.main(["--port", str(port)])
    taken.close()
    assert refused.value.code == (f"crane-testbed: cannot listen on 127.0.0.1:{port}: Address already in use; is "
                                  "another crane-testbed running there? Stop it, or choose another --port")


def test_keygen_writes_a_key_only_its_owner_reads_and_never_overwrites_one(tmp_path, capsys):
    path = tmp_path / "rig.key"
    assert cli.main(["keygen", str(path)]) == 0
    assert "copy it to the other end" in capsys.readouterr().out
    assert path.stat().st_mode & 0o777 == 0o600
    key = keys.load(path)
    assert len(key) == 32 and key != protocol.NO_KEY and path.read_text() == key.hex() + "\n"
    with pytest.raises(SystemExit) as refused:
        cli.main(["keygen", str(path)])
    assert "exists already; it is not overwritten" in str(refused.value.code)
    assert keys.load(path) == key
    other = tmp_path / "other.key"
    cli.main(["keygen", str(other)])
    assert keys.load(other) != key  # random, not derived from anything


def test_a_peer_given_by_name_is_resolved_as_the_bound_address(start_emulator):
    """--peer localhost:PORT serves the bridge on 127.0.0.1:PORT (the name resolved as the bound
    address is, not compared as a text), and drops another sender as foreign."""
    auth = protocol.Authenticator(protocol.NO_KEY)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
        peer.bind(("127.0.0.1", 0))
        stranger.bind(("127.0.0.1", 0))
        emulator = start_emulator(peer=("localhost", peer.getsockname()[1]))
        stranger.sendto(protocol.encode_hello(auth, protocol.Hello(bytes(16))), emulator.address)
        peer.sendto(protocol.encode_hello(auth, protocol.Hello(bytes(range(16)))), emulator.address)
        peer.settimeout(30.0)  # a guard against a hang only
        welcome = protocol.decode(peer.recv(2048), protocol.WELCOME, auth)
    assert welcome.bridge_nonce == bytes(range(16))
    assert emulator.counters["foreign"] == 1 and emulator.counters["handshakes"] == 1


@pytest.mark.skipif(no_ipv6_loopback() is not None, reason=str(no_ipv6_loopback()))
def test_the_bridge_and_the_emulator_speak_ipv6(start_emulator):
    emulator = start_emulator(host="::1")
    assert emulator.address[0] == "::1"
    bridge = Link("::1", emulator.address[1], None, 2.0, 3)
    bridge.handshake()
    answers = [bridge.exchange(0.005 * (k + 1), 10.0, "over IPv6") for k in range(3)]
    bridge.close()
    assert [a.sequence for a in answers] == [1, 2, 3] and answers[-1].x > 0.0
    assert emulator.counters["answered"] == 3


def test_a_peer_that_is_not_of_the_bound_family_is_refused_by_name(capsys):
    with pytest.raises(SystemExit) as refused:
        cli.main(["--port", "0", "--host", "::1", "--peer", "127.0.0.1:5000"])
    assert "--peer '127.0.0.1:5000': 127.0.0.1 is not an address of the family of ::1" in str(refused.value.code)


def test_a_stderr_nobody_reads_never_stops_the_emulators_loop():
    """Finding 5 of issue 38, at the Python emulator: its log lines go through a bounded queue
    (testbed/notes.py) that a thread of its own writes to stderr. With stderr a pipe nobody reads,
    that thread stops on the full pipe and the loop goes on: 5000 lines logged return at once, all
    but what the queue and the pipe hold are dropped and counted, and once the pipe is read the
    writer says how many it lost."""
    import logging
    import os
    import threading

    from testbed.notes import CAPACITY, Notes
    read, write = os.pipe()
    stream = os.fdopen(write, "w")
    notes = Notes(stream)
    logger = logging.getLogger("crane-testbed.notes-test")
    logger.propagate, logger.level = False, logging.INFO
    logger.addHandler(notes)
    line = "a watchdog trip, as the emulator logs it: " + "x" * 60
    logging_done = threading.Thread(target=lambda: [logger.warning(line) for _ in range(5000)])
    logging_done.start()
    logging_done.join(60.0)  # a guard against a hang only
    assert not logging_done.is_alive(), "logging blocked on the unread stderr"
    held = CAPACITY + 65536 // (len(line) + 1) + 2  # the queue, the pipe's buffer, the line being written
    assert notes.dropped >= 5000 - held
    dropped = notes.dropped
    with os.fdopen(read, "r") as reader:
        drained = threading.Thread(target=lambda: setattr(drained, "text", reader.read()))
        drained.start()
        for _ in range(6000):  # the queue empties into the pipe, now read (a guard of 60 s against a hang)
            if notes.lines.empty():
                break
            time.sleep(0.01)
        logger.warning("the last line")
        notes.close(wait=60.0)
        stream.close()
        drained.join(60.0)
    logger.removeHandler(notes)
    said = [int(n) for n in re.findall(rf"(\d+) log lines were dropped: their queue of {CAPACITY} was full", drained.text)]
    assert said and sum(said) == dropped  # every lost line counted, and said
    assert drained.text.rstrip().endswith("the last line")
