"""Forgeries on the testbed's network: an attacker (tests/forger.py, a process of its own with a
raw socket) captures the bridge's datagrams and sends forgeries with the bridge's source address
spoofed, to the Python emulator and to the C testbed. The bridge is on 127.0.0.1, the testbed
on 127.0.0.2. Every forgery is counted under the kind the protocol gives it, and the run's
results equal those of an undisturbed run, so none of them moved the crane.

A raw socket needs root (CAP_NET_RAW): the suite runs as root in CI; elsewhere these tests are
skipped with a message."""
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cosim import scenario
from cosim.paper import project_fmus, runner
from cosim_helpers import results
from testbed.emulator import Emulator

HERE = Path(__file__).resolve().parent
TESTBED_HOST = "127.0.0.2"


def _why_not():
    """Why this machine cannot forge on loopback (None when it can): a raw socket and a capture
    on ``lo`` need root (CAP_NET_RAW), and the testbed's address must be one of this machine's."""
    if os.geteuid() != 0:
        return "forging source addresses needs a raw socket, i.e. root (CAP_NET_RAW): run the suite as root, as CI does"
    try:
        socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW).close()
        capture = socket.socket(socket.AF_PACKET, socket.SOCK_DGRAM, socket.htons(0x0800))
        capture.bind(("lo", 0))
        capture.close()
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind((TESTBED_HOST, 0))
        probe.close()
    except (OSError, AttributeError) as error:  # AttributeError: no AF_PACKET (not Linux)
        return f"this machine cannot forge datagrams on loopback ({error}): a raw socket, a capture on lo and " \
               f"{TESTBED_HOST} are needed"
    return None


pytestmark = pytest.mark.skipif(_why_not() is not None, reason=str(_why_not()))


def _run(port, folder):
    system = scenario.load("hil-e1-proposed", project_fmus.resolve)
    plant = system.components["plant"].parameters
    plant.update(host=TESTBED_HOST, port=port, timeout=2.0)  # no answer is late on a busy machine
    system.stop_time = 5.0
    runner.run(system, folder, plot=False)
    return results(folder / "results.csv")


class _Forger:
    """tests/forger.py against the testbed at ``address``, for the duration of a with block."""

    def __init__(self, address):
        self.process = subprocess.Popen([sys.executable, str(HERE / "forger.py"), *map(str, address)],
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.process.stdout.readline().strip() == "ready", self.process.stderr.read()

    def stop(self):
        self.process.terminate()
        out, err = self.process.communicate(timeout=60)
        assert self.process.returncode == 0, err
        return json.loads(out)


def _expected(sent):
    """The testbed's counters the forgeries must add up to (docs/testbed-protocol.md)."""
    return {"bad_mac": sent["spoofed"] + sent["wrong_key"], "malformed": sent["truncated"],
            "stale": sent["replayed"] + sent["reordered"] + sent["duplicated"] + sent["replayed_hello"]}


def _assert_undisturbed(attacked, undisturbed, sent, counters, kernel_drops):
    # the forger answers each COMMAND it captures (1002: initialization, 1000 steps, the last zero
    # force); that it captures them all is the kernel's business, so only a floor is asserted
    assert sent["spoofed"] >= 100 and sent["replayed"] >= 100 and sent["replayed_hello"] == 1, sent
    for name in undisturbed.dtype.names:
        assert np.array_equal(attacked[name], undisturbed[name]), name
    counted = {kind: counters[kind] for kind in ("bad_mac", "malformed", "stale")}
    expected = _expected(sent)
    if kernel_drops == 0:
        assert counted == expected
    else:
        # on a busy machine the testbed's receive buffer can fill while it waits for a core: the
        # kernel drops those datagrams (forged or the bridge's, which it then asks again) before
        # the testbed sees them, and counts them itself
        assert all(counted[kind] <= expected[kind] for kind in expected), (counted, expected)
        assert sum(expected.values()) - sum(counted.values()) <= kernel_drops, (counted, expected, kernel_drops)
    assert counters["handshakes"] == 1 and counters["other_session"] == 0


def _emulator():
    server = Emulator(host=TESTBED_HOST)
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    return server, thread


def _socket(port):
    """(receive queue [bytes], datagrams the kernel dropped) of the UDP socket on ``port``, from
    /proc/net/udp."""
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        row = line.split()
        if int(row[1].split(":")[1], 16) == port:
            return int(row[4].split(":")[1], 16), int(row[-1])
    return 0, 0


def _drained(port, timeout=60.0):
    """The kernel's drops at the testbed's socket once its receive queue is empty, and a moment
    for the datagram taken last; at most ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while _socket(port)[0] and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)
    return _socket(port)[1]


def test_forgeries_at_the_python_emulator_are_counted_and_move_nothing(fmus, tmp_path):
    server, thread = _emulator()
    undisturbed = _run(server.address[1], tmp_path / "undisturbed")
    server.stop()
    thread.join(5.0)
    server, thread = _emulator()
    forger = _Forger(server.address)
    try:
        attacked = _run(server.address[1], tmp_path / "attacked")
    finally:
        sent = forger.stop()
    kernel_drops = _drained(server.address[1])
    counters = dict(server.counters)
    server.stop()
    thread.join(5.0)
    _assert_undisturbed(attacked, undisturbed, sent, counters, kernel_drops)
    assert server.force == 0.0  # the bridge's last command, at fmi2Terminate


def test_forgeries_at_the_c_testbed_are_counted_and_move_nothing(fmus, c_testbed, tmp_path):
    from c_testbed import running
    arguments = ("--host", TESTBED_HOST, "--port", "0", "--clock", "lockstep")
    with running(c_testbed, *arguments) as testbed:
        undisturbed = _run(testbed.address[1], tmp_path / "undisturbed")
    with running(c_testbed, *arguments) as testbed:
        forger = _Forger(testbed.address)
        try:
            attacked = _run(testbed.address[1], tmp_path / "attacked")
        finally:
            sent = forger.stop()
        kernel_drops = _drained(testbed.address[1])  # the last forgeries handled before it stops and counts
    _assert_undisturbed(attacked, undisturbed, sent, testbed.counters, kernel_drops)
