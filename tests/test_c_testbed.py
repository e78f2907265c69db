"""The C testbed of testbed/c/: its worked example is the doc's and Python's, its lockstep crane is
Python's to the bit, it refuses bad keys and options, drops and counts what the protocol says, its
drive has a watchdog, an emergency stop and travel limits, and its receiver survives fuzzing under
AddressSanitizer and UndefinedBehaviorSanitizer."""
import json
import math
import os
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

from c_testbed import build, environment, running
from crane import integrate, parameters, plant
from fmu_plant.crane_plant import MAX_SUBSTEPS
from testbed import keys, protocol
from testbed.link import Link, LinkError
from testbed.receiver import DROPS
from conftest import no_ipv6_loopback

DOC = Path(__file__).resolve().parent.parent / "docs" / "testbed-protocol.md"
TIMEOUT = 2.0  # [s] per attempt of the bridge: generous, for a machine whose cores are all busy


def link(testbed, key=None, timeout=TIMEOUT, retries=3):
    return Link(*testbed.address, key, timeout, retries)


def doc_example():
    """{name: bytes} of the worked example's hex block in docs/testbed-protocol.md."""
    block = DOC.read_text().split("## Worked example", 1)[1].split("```", 2)[1]
    return {name: bytes.fromhex(value) for name, value in (line.split() for line in block.strip().splitlines())}


def python_example():
    """The worked example as testbed/protocol.py encodes it."""
    key, bridge_nonce, testbed_nonce, number = bytes(range(32)), bytes(range(0xb0, 0xc0)), bytes(range(0x70, 0x80)), 0x12345678
    auth = protocol.Authenticator(key)
    session_key = protocol.session_key(key, bridge_nonce, testbed_nonce, number)
    session = protocol.Session(number, protocol.Authenticator(session_key))
    return {
        "key": key,
        "hello": protocol.encode_hello(auth, protocol.Hello(bridge_nonce, 0.2)),
        "welcome": protocol.encode_welcome(auth, protocol.Welcome(number, bridge_nonce, testbed_nonce, "lab rig 1", 0.4, 0.0)),
        "session_key": session_key,
        "command": protocol.encode_command(session, protocol.Command(1, 0.005, 2.5, 0.01)),
        "state": protocol.encode_state(session, protocol.State(1, 0.005, 0.0001, -0.0017453292519943296, 0.0, 0.0)),
    }


def test_the_worked_example_is_the_docs_and_pythons(c_testbed):
    result = subprocess.run([c_testbed.selftest, "example"], capture_output=True, text=True, timeout=30,
                            env=environment())
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    lines = result.stdout.splitlines()
    printed = {line[:14].strip(): bytes.fromhex(line[14:]) for line in lines}
    assert all(line[:14] == f"{line[:14].strip():<14}" for line in lines)
    assert list(printed) == ["key", "hello", "welcome", "session_key", "command", "state"]
    assert printed == doc_example() == python_example()


def test_the_benchmark_reports_its_costs(c_testbed):
    result = subprocess.run([c_testbed.selftest, "bench", "1000"], capture_output=True, text=True, timeout=30,
                            env=environment())
    assert result.returncode == 0, result.stderr
    costs = json.loads(result.stdout)
    figures = ("command seal+verify", "state seal+verify", "forgery dropped")  # bench/testbed_auth.py's names
    assert list(costs) == ["n", *figures]
    assert costs["n"] == 1000
    assert all(costs[name] > 0 for name in figures)


def bits(*values):
    return struct.pack(f"<{len(values)}d", *values)


def quantised(value, resolution):
    return round(value / resolution) * resolution


@pytest.mark.parametrize("options, plant_set, x_resolution, theta_resolution, rates, steps", [
    (["--rates", "--x-resolution", "1e-12", "--theta-resolution", "1e-10"], parameters.TESTBED, 1e-12,
     math.radians(1e-10), True, 200),
    (["--set", "m=1.5", "--set", "l=0.8"], parameters.TESTBED_UNCERTAIN_LOAD, 1e-4, math.radians(0.1), False, 60),
], ids=["fine-encoders-with-rates", "default-encoders-other-load"])
def test_a_lockstep_session_is_pythons_crane_to_the_bit(c_testbed, options, plant_set, x_resolution, theta_resolution,
                                                        rates, steps):
    arguments = [plant_set[name] for name in ("M", "m", "l", "g", "F_r0", "epsilon", "k_r")]
    h, y, previous, answers, expected = 0.005, (0.0, 0.0, 0.0, 0.0), 0.0, [], []
    with running(c_testbed, "--clock", "lockstep", *options) as testbed:
        bridge = link(testbed)
        bridge.handshake()
        for k in range(steps):
            t = (k + 1) * h
            F_a = 1500.0 if k == steps // 2 else 30.0 * math.sin(0.07 * k) + (5.0 if k % 17 < 8 else -5.0)
            answers.append(bridge.exchange(t, F_a, f"step {k}"))
            force = math.copysign(min(abs(F_a), 1000.0), F_a)  # the drive's limit
            y, _ = integrate.advance(lambda z: plant.state_derivative(z, force, *arguments), y, t - previous, 1e-10,
                                     1e-10, MAX_SUBSTEPS)
            previous = t
            rate_values = (y[1], y[3]) if rates else (0.0, 0.0)
            expected.append((t, quantised(y[0], x_resolution), quantised(y[2], theta_resolution), *rate_values))
        retry = bridge.exchange(t, F_a, "the retry of the last step")
        bridge.close()
    for k, (answer, values) in enumerate(zip(answers, expected)):
        got = (answer.time, answer.x, answer.theta, answer.x_dot, answer.theta_dot)
        assert bits(*got) == bits(*values), f"step {k}: C {got}, Python {values}"
        assert answer.flags == (protocol.RATES_VALID if rates else 0)
    assert answers[-1].x != 0.0  # the crane moved
    assert retry.sequence == answers[-1].sequence + 1
    assert (retry.time, retry.x, retry.theta, retry.x_dot, retry.theta_dot, retry.flags) == (
        answers[-1].time, answers[-1].x, answers[-1].theta, answers[-1].x_dot, answers[-1].theta_dot, answers[-1].flags)
    assert testbed.returncode == 0
    assert testbed.counters == dict.fromkeys(testbed.counters, 0) | {
        "answered": steps + 1, "repeated": 1, "handshakes": 1, "clipped": 1}
    assert "the drive delivers at most 1000 N" in testbed.stderr


def refused(c_testbed, *arguments):
    """The C testbed's stderr when it refuses to start with ``arguments``: exit status 2, nothing on stdout."""
    result = subprocess.run([c_testbed.testbed, "--port", "0", *map(str, arguments)], capture_output=True, text=True,
                            timeout=30, env=environment())
    assert (result.returncode, result.stdout) == (2, ""), result.stderr
    return result.stderr


KEY_TEXTS = {"malformed": b"not a key\n", "all-zero": b"00" * 32 + b"\n", "text after it": b"ab" * 32 + b"\nand more\n",
             "digits in spaced pairs": b"ab " * 32 + b"\n", "not ASCII": "\u00e9".encode() * 32 + b"\n",
             "a carriage return": b"ab" * 32 + b"\r\n"}


@pytest.mark.parametrize("case", ["world-readable", "missing", "a folder", "another user's", *KEY_TEXTS])
def test_a_bad_key_file_is_refused_with_keys_py_message(c_testbed, tmp_path, case):
    """Each end refuses the same files with the same message (keys.py's is the reference): 64
    hexadecimal digits and a final newline, nothing else, in a file only its owner reads, and
    that owner the process's user or root."""
    path = tmp_path / "testbed.key"
    if case == "another user's" and os.geteuid() != 0:
        pytest.skip("a file of another user's needs root to make (chown)")
    if case == "a folder":
        path.mkdir()
    elif case != "missing":
        path.write_bytes(KEY_TEXTS.get(case, b"ab" * 32 + b"\n"))
        path.chmod(0o644 if case == "world-readable" else 0o600)
        if case == "another user's":
            os.chown(path, 65534, 65534)  # nobody's
    with pytest.raises(keys.KeyFileError) as python:
        keys.load(path)
    message = str(python.value)
    stderr = refused(c_testbed, "--key", path)
    assert f"--key: {message}" in stderr
    if case == "world-readable":  # the program checks the mode bits itself: so as root too
        assert "(mode 0644)" in stderr and f"`chmod 600 {path}`" in stderr


def test_a_non_loopback_address_needs_a_key(c_testbed, tmp_path):
    with pytest.raises(keys.KeyFileError) as python:
        keys.require_key_off_loopback(None, "0.0.0.0", "--host: the testbed does not listen on")
    assert str(python.value) in refused(c_testbed, "--host", "0.0.0.0")
    keys.generate(tmp_path / "testbed.key")
    with running(c_testbed, "--host", "0.0.0.0", "--key", tmp_path / "testbed.key", "--clock", "lockstep") as testbed:
        bridge = Link("127.0.0.1", testbed.address[1], keys.load(tmp_path / "testbed.key"), TIMEOUT, 3)
        bridge.handshake()
        assert bridge.exchange(0.005, 1.0, "a step").sequence == 1
        bridge.close()
    assert testbed.counters["answered"] == 1


def test_a_wrong_key_gets_no_session_and_the_testbed_says_why(c_testbed, tmp_path):
    keys.generate(tmp_path / "testbed.key")
    keys.generate(tmp_path / "bridge.key")
    with running(c_testbed, "--clock", "lockstep", "--key", tmp_path / "testbed.key") as testbed:
        bridge = link(testbed, keys.load(tmp_path / "bridge.key"), timeout=0.2, retries=1)
        with pytest.raises(LinkError, match="2 handshakes .* its key is not this bridge's"):
            bridge.handshake()
        bridge.close()
        # the right key: its WELCOME shows that the testbed has handled the HELLOs before it
        right = link(testbed, keys.load(tmp_path / "testbed.key"))
        right.handshake()
        right.close()
    assert testbed.counters["bad_mac"] == 2
    assert testbed.counters["handshakes"] == 1
    assert "(bad_mac): " in testbed.stderr
    assert "the sender's key is not this testbed's key (--key), or it is a forgery" in testbed.stderr


def drop_one_of_each_kind(address):
    """Open a session with the testbed at ``address``, send it one datagram of each kind a testbed
    drops (two stale ones), then take one more step: its answer shows that all were handled."""
    bridge = Link(*address, None, TIMEOUT, 3)
    bridge.handshake()
    session = bridge.session
    bridge.exchange(0.005, 1.0, "the first step")
    acted_on = protocol.encode_command(session, protocol.Command(bridge.sequence, 0.005, 1.0))
    hello = protocol.encode_hello(bridge.auth, protocol.Hello(os.urandom(16)))
    forger = protocol.Session(session.number, protocol.Authenticator(os.urandom(32)))
    for data in [
        struct.pack("<IHHIdd", 0x59525243, 1, 1, 1, 0.005, 2.5),  # a version 1 COMMAND
        b"CRR",  # shorter than a header
        protocol.encode_state(session, protocol.State(1, 0.0, 0.0, 0.0, 0.0, 0.0)),  # a testbed takes no STATE
        bridge.auth.seal(struct.pack("<IHHIQ16sd", protocol.MAGIC, protocol.VERSION, protocol.HELLO, 0, 5, os.urandom(16),
                                     0.2)),  # sequence 5
        protocol.encode_command(protocol.Session(session.number ^ 1, session.auth), protocol.Command(9, 0.01, 1.0)),
        protocol.encode_command(forger, protocol.Command(9, 0.01, 1.0)),
        acted_on,  # again
        hello, hello,  # the second is a replay; the first opens a pending session, the current one goes on
    ]:
        bridge.socket.sendto(data, bridge.peer)
    later = bridge.exchange(0.010, 1.0, "a step after the drops")
    bridge.close()
    assert later.sequence == 2


def test_each_kind_of_drop_is_counted_as_the_python_receiver_counts_it(c_testbed, start_emulator):
    from testbed.emulator import Settings
    emulator = start_emulator(settings=Settings(clock="lockstep"))
    drop_one_of_each_kind(emulator.address)
    with running(c_testbed, "--clock", "lockstep") as testbed:
        drop_one_of_each_kind(testbed.address)
    counted = {"malformed": 3, "old_version": 1, "foreign": 0, "other_session": 1, "bad_mac": 1, "stale": 2,
               "late": 0, "handshakes": 2}
    assert {name: testbed.counters[name] for name in counted} == counted
    assert {name: emulator.counters[name] for name in counted} == counted
    assert "this end speaks only version 3" in testbed.stderr
    for name in DROPS[:2] + DROPS[3:-1]:  # no foreign sender here, and no late command in lockstep
        assert testbed.stderr.count(f"({name}): ") == 1  # the first of each kind, only


def test_a_datagram_from_another_than_the_peer_is_foreign(c_testbed):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.bind(("127.0.0.1", 0))
        peer.settimeout(TIMEOUT)
        with running(c_testbed, "--clock", "lockstep", "--peer", f"127.0.0.1:{peer.getsockname()[1]}") as testbed:
            stranger = link(testbed, timeout=0.2, retries=0)
            with pytest.raises(LinkError):
                stranger.handshake()
            stranger.close()
            auth = protocol.Authenticator(protocol.NO_KEY)
            peer.sendto(protocol.encode_hello(auth, protocol.Hello(os.urandom(16))), testbed.address)
            welcome = protocol.decode(peer.recv(2048), protocol.WELCOME, auth)
    assert welcome.session != 0
    assert (testbed.counters["foreign"], testbed.counters["handshakes"]) == (1, 1)
    assert "not the peer 127.0.0.1:" in testbed.stderr


def test_the_watchdog_trips_after_silence_and_the_next_answer_says_so_once(c_testbed):
    with running(c_testbed, "--clock", "realtime", "--watchdog", "0.3") as testbed:
        bridge = link(testbed)
        bridge.handshake()
        first = bridge.exchange(0.005, 1.0, "before the silence")
        time.sleep(1.2)  # four watchdog times: it trips however busy the machine
        tripped = bridge.exchange(1.205, 1.0, "after the silence")
        cleared = bridge.exchange(1.210, 1.0, "the step after")
        bridge.close()
    assert not first.flags & protocol.WATCHDOG
    assert tripped.flags & protocol.WATCHDOG
    assert not cleared.flags & protocol.WATCHDOG
    assert tripped.time > first.time
    assert testbed.counters["watchdog_trips"] >= 1
    assert "watchdog: no valid command for" in testbed.stderr


def test_the_stop_switch_zeroes_the_force_while_pressed(c_testbed, tmp_path):
    stop = tmp_path / "stop"
    with running(c_testbed, "--clock", "lockstep", "--stop-file", stop) as testbed:
        bridge = link(testbed)
        bridge.handshake()
        stop.touch()
        pressed = [bridge.exchange(0.005 * (k + 1), 50.0, "pressed") for k in range(20)]
        stop.unlink()
        released = [bridge.exchange(0.005 * (k + 21), 50.0, "released") for k in range(20)]
        stop.touch()
        again = bridge.exchange(0.205, 50.0, "pressed again")
        bridge.close()
    assert all(s.flags & protocol.EMERGENCY_STOP and s.x == 0.0 and s.theta == 0.0 for s in pressed)
    assert not any(s.flags & protocol.EMERGENCY_STOP for s in released)
    assert released[-1].x > 0.0
    assert again.flags & protocol.EMERGENCY_STOP
    assert testbed.counters["emergency_stops"] == 2  # each press once, not each command
    assert "emergency stop pressed" in testbed.stderr


def test_the_drive_pushes_no_further_than_the_travel_limits(c_testbed):
    with running(c_testbed, "--clock", "lockstep", "--travel", "0:0.01") as testbed:
        bridge = link(testbed)
        bridge.handshake()
        outwards = bridge.exchange(0.005, -20.0, "pushing beyond MIN")
        answers = [bridge.exchange(0.005 * (k + 2), 20.0, "towards MAX") for k in range(60)]
        bridge.close()
    assert outwards.flags & protocol.TRAVEL_LIMIT and outwards.x == 0.0
    limited = [s for s in answers if s.flags & protocol.TRAVEL_LIMIT]
    assert not answers[0].flags & protocol.TRAVEL_LIMIT and limited  # it moved, then reached MAX
    assert testbed.counters["travel_limit"] == 1 + len(limited)


def test_the_real_time_options_run_or_say_which_right_is_missing(c_testbed):
    core = min(os.sched_getaffinity(0))
    with running(c_testbed, "--clock", "realtime", "--priority", "--cpu", core, "--lock-memory") as testbed:
        bridge = link(testbed)
        bridge.handshake()
        bridge.exchange(0.005, 1.0, "a step")
        bridge.close()
    assert testbed.counters["answered"] == 1
    for line in testbed.stderr.splitlines():
        if "was refused" in line:
            assert any(right in line for right in ("CAP_SYS_NICE", "CAP_IPC_LOCK", "cpuset")), line


def test_the_receiver_survives_fuzzing_under_the_sanitizers(tmp_path):
    sanitized = build(tmp_path / "sanitized", sanitize=True)
    result = subprocess.run([sanitized.selftest, "fuzz", "100000", "1"], capture_output=True, text=True,
                            timeout=600, env=environment())
    assert result.returncode == 0, result.stderr
    counts = json.loads(result.stdout)
    assert (counts["acted_on"], counts["total"], counts["valid_acted_on"]) == (0, 200000, 1000)
    assert sum(counts[name] for name in DROPS) == 200000
    # sessions one after another: each replaced session key's context freed (LeakSanitizer), none used after
    handed_over = subprocess.run([sanitized.selftest, "sessions", "300"], capture_output=True, text=True,
                                 timeout=600, env=environment())
    assert handed_over.returncode == 0, handed_over.stderr
    assert json.loads(handed_over.stdout) == {"handshakes": 300, "taken_up": 100, "refused": 99, "went_on": 100}
    # and the sanitized program with its threads, signals and sockets
    with running(sanitized, "--clock", "realtime") as testbed:
        bridge = link(testbed)
        bridge.handshake()
        bridge.exchange(0.005, 1.0, "a step")
        bridge.close()
    assert testbed.returncode == 0 and testbed.counters["answered"] == 1
    for stderr in (result.stderr, handed_over.stderr, testbed.stderr):
        assert "Sanitizer" not in stderr and "runtime error" not in stderr, stderr


def test_the_readmes_rig_file_builds_and_refuses_the_lockstep_clock(tmp_path):
    text = (Path(__file__).resolve().parent.parent / "testbed" / "c" / "README.md").read_text()
    rig = tmp_path / "my_rig.c"
    rig.write_text(text.split("```c\n", 1)[1].split("```", 1)[0])
    with_rig = build(tmp_path / "rig", hardware=rig)
    assert "--clock lockstep: only the simulated crane" in refused(with_rig, "--clock", "lockstep")
    assert "--rates: unknown option" in refused(with_rig, "--rates")
    with running(with_rig, "--clock", "realtime") as testbed:
        bridge = link(testbed)
        bridge.handshake()
        answer = bridge.exchange(0.005, 1.0, "a step")
        bridge.close()
    assert (answer.x, answer.theta, answer.flags) == (0.0, 0.0, 0)  # encoders only, nothing pressed
    assert testbed.returncode == 0 and testbed.counters["answered"] == 1


@pytest.mark.parametrize("arguments, named", [
    (["--port", "70000"], "--port '70000'"),
    (["--port"], "--port needs a value"),
    (["--clock", "fast"], "--clock 'fast'"),
    (["--watchdog", "-1"], "--watchdog '-1'"),
    (["--force-limit", "nan"], "--force-limit 'nan'"),
    (["--travel", "1:0"], "--travel '1:0'"),
    (["--peer", "no-port"], "--peer 'no-port'"),
    (["--cpu", "100000"], "--cpu '100000'"),
    (["--x-resolution", "0"], "--x-resolution '0'"),
    (["--theta-resolution", "x"], "--theta-resolution 'x'"),
    (["--set", "M=-1"], "--set 'M=-1'"),
    (["--set", "mass=1"], "--set 'mass=1'"),
    (["--noise-x", "0.1"], "--noise-x: unknown option"),
    (["--host", "no.such.host.invalid"], "--host 'no.such.host.invalid'"),
])
def test_a_bad_option_is_refused_by_name(c_testbed, arguments, named):
    assert named in refused(c_testbed, *arguments)


def test_help_lists_the_options_of_the_program_and_of_the_crane(c_testbed):
    result = subprocess.run([c_testbed.testbed, "--help"], capture_output=True, text=True, timeout=30,
                            env=environment())
    assert result.returncode == 0
    for option in ("--host", "--port", "--clock", "--key", "--peer", "--watchdog", "--force-limit", "--travel",
                   "--priority", "--cpu", "--lock-memory", "--x-resolution", "--theta-resolution", "--rates", "--set",
                   "--stop-file"):
        assert f"  {option} " in result.stdout


def test_the_simulated_drive_zeroes_a_force_that_is_not_written_again(c_testbed):
    """hardware.h asks a real drive for a watchdog of its own; the simulated one has it: a force
    written once drives the cart for the tick after it and 10 ms more, then the cart slows down,
    while a force written at every tick drives it all along."""
    done = subprocess.run([c_testbed.selftest, "drive"], capture_output=True, text=True, timeout=30, env=environment())
    assert done.returncode == 0, done.stdout + done.stderr
    assert "watchdog advances 29" in done.stdout


def test_releasing_the_emergency_stop_does_not_resume_the_last_force(c_testbed, tmp_path):
    """In real time, 50 N is commanded while the stop is pressed; after the release, with no new
    command, the drive stays at zero (a reset): the cart has not moved when the next command asks."""
    stop = tmp_path / "stop"
    stop.touch()
    with running(c_testbed, "--clock", "realtime", "--watchdog", "30", "--stop-file", stop) as testbed:
        bridge = link(testbed)
        bridge.handshake()
        deadline, k = time.monotonic() + 60.0, 0  # a guard against a hang only
        while True:  # until the control thread has read the switch: a tick after the start
            k += 1
            pressed = bridge.exchange(0.005 * k, 50.0, "pressed")
            if pressed.flags & protocol.EMERGENCY_STOP or time.monotonic() > deadline:
                break
            time.sleep(0.01)
        stop.unlink()
        time.sleep(0.5)  # hundreds of ticks after the release, however busy the machine
        after = bridge.exchange(0.005 * k + 0.6, 0.0, "after the release")
        bridge.close()
    assert pressed.flags & protocol.EMERGENCY_STOP
    assert not after.flags & protocol.EMERGENCY_STOP
    assert after.x == 0.0 and after.theta == 0.0


def test_a_blocked_stderr_blocks_no_thread_that_serves_the_bridge(c_testbed):
    """The testbed's stderr is a pipe that is full and that nobody reads: the network thread's
    first drop, and every other message, wait in the main thread's queue, and the session goes on.
    Once the pipe is read, every message is there."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    try:
        while True:
            os.write(write_end, b"x" * 4096)
    except BlockingIOError:
        pass
    os.set_blocking(write_end, True)
    process = subprocess.Popen([c_testbed.testbed, "--port", "0", "--clock", "lockstep"], stdin=subprocess.DEVNULL,
                               stdout=subprocess.PIPE, stderr=write_end, text=True, env=environment())
    os.close(write_end)
    drained = b""
    try:
        host, _, port = process.stdout.readline().split(" listening on ")[1].strip().rpartition(":")
        bridge = Link(host, int(port), None, TIMEOUT, 3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
            stranger.sendto(b"not a datagram of the protocol", (host, int(port)))  # a malformed drop, said
        bridge.handshake()
        answers = [bridge.exchange(0.005 * (k + 1), 2000.0, "with stderr blocked") for k in range(20)]  # clipped
        bridge.close()
    finally:
        process.terminate()
        while chunk := os.read(read_end, 65536):
            drained += chunk
        os.close(read_end)
        stdout, _ = process.communicate(timeout=60)
    assert len(answers) == 20 and answers[-1].x > 0.0
    said = drained.decode(errors="replace")
    assert "dropped a datagram from" in said and "(malformed)" in said
    assert "asks for F_a = 2000 N" in said
    assert "stopped;" in stdout



#: a rig (hardware.h) that remembers which thread wrote which force, and writes its record into
#: --record's file at hardware_close, when no other thread runs
RECORDING_RIG = r"""
#include "hardware.h"
#include <pthread.h>
#include <stdio.h>
#include <string.h>
const int hardware_is_simulated = 0;
const struct hardware_option hardware_options[] = {{"--record", "PATH", "where the writes go"}, {NULL, NULL, NULL}};
static const char *record;
static pthread_t ticking;
static int ticked;
static double last_by_control = -1.0;
static unsigned long writes_by_control;
int hardware_set_option(const char *name, const char *value, char *error, size_t size) {
    (void)name; (void)error; (void)size; record = value; return 0;
}
int hardware_open(char *error, size_t size) { (void)error; (void)size; return 0; }
void hardware_close(void) {
    FILE *file = fopen(record, "w");
    if (file) { fprintf(file, "%lu %.17g\n", writes_by_control, last_by_control); fclose(file); }
}
int hardware_read_encoders(double *x, double *theta, double *x_dot, double *theta_dot) {
    *x = *theta = *x_dot = *theta_dot = 0.0; return 0;
}
void hardware_write_force(double F_a) {
    if (ticked && pthread_equal(pthread_self(), ticking)) { last_by_control = F_a; writes_by_control++; }
}
int hardware_read_stop_switch(void) { return 0; }
void hardware_advance(double seconds) { (void)seconds; ticking = pthread_self(); ticked = 1; }
"""


def test_the_control_thread_writes_zero_force_before_the_program_stops(tmp_path):
    """At SIGTERM the force is zeroed before any thread is stopped: the control thread's last write
    to the drive is 0 N (before, it left the last command's force on until main wrote 0 N after
    both threads were joined)."""
    rig = tmp_path / "recording_rig.c"
    rig.write_text(RECORDING_RIG)
    with_rig = build(tmp_path / "rig", hardware=rig)
    record = tmp_path / "record"
    with running(with_rig, "--clock", "realtime", "--watchdog", "30", "--record", record) as testbed:
        bridge = link(testbed)
        bridge.handshake()
        for k in range(5):
            bridge.exchange(0.005 * (k + 1), 50.0, "a step")
        time.sleep(0.05)  # ticks at 50 N
        bridge.close()
    assert testbed.returncode == 0
    writes, last = record.read_text().split()
    assert int(writes) > 0 and float(last) == 0.0


@pytest.mark.skipif(no_ipv6_loopback() is not None, reason=str(no_ipv6_loopback()))
def test_the_bridge_and_the_c_testbed_speak_ipv6(c_testbed):
    with running(c_testbed, "--clock", "lockstep", "--host", "::1") as testbed:
        assert testbed.address[0] == "::1"
        bridge = link(testbed)
        bridge.handshake()
        answers = [bridge.exchange(0.005 * (k + 1), 10.0, "over IPv6") for k in range(3)]
        bridge.close()
    assert [a.sequence for a in answers] == [1, 2, 3] and answers[-1].x > 0.0
    assert testbed.counters["answered"] == 3
