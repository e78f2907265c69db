"""A flood on the testbed's own core keeps neither testbed's watchdog from running: the C
testbed's control thread outranks its network thread (--priority), and the Python emulator's one
loop looks at its clock between any two datagrams. Counted over a fixed number of datagrams,
not timed."""
import ast
import os
import re
import shlex
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest

from c_testbed import compiler, environment, running
from testbed import protocol
from testbed.link import Link

FLOOD = Path(__file__).resolve().parent / "c_flood" / "flood.c"
COUNT = 300000
#: the options of both testbeds: real time, SCHED_FIFO, one core, a 10 ms watchdog
OPTIONS = ("--clock", "realtime", "--priority", "--watchdog", "0.01")


@contextmanager
def _python_testbed(core):
    """crane-testbed (the emulator) in a process of its own: yields an object with ``address``,
    and after it stopped ``stderr`` and ``counters``."""
    process = subprocess.Popen([sys.executable, "-m", "testbed.cli", "--port", "0", *OPTIONS, "--cpu", str(core)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = process.stdout.readline()
    host, _, port = line.split(" listening on ")[1].strip().rpartition(":")

    class Testbed:
        address = (host, int(port))
    testbed = Testbed()
    try:
        yield testbed
    finally:
        process.terminate()
        stdout, testbed.stderr = process.communicate(timeout=60)
        counters = re.search(r"stopped; (\{.*\})", stdout)
        testbed.counters = ast.literal_eval(counters.group(1)) if counters else {}  # the emulator prints its dict


@pytest.mark.parametrize("kind", ["c", "python"])
def test_a_flood_on_the_testbeds_core_does_not_keep_the_watchdog_from_running(kind, c_testbed, tmp_path):
    """900 N is commanded, and then 300,000 valid HELLOs from another core keep the testbed's
    socket full (each costs the testbed a session key and a WELCOME, more than it costs the
    sender). The watchdog trips during the flood (10 ms of silence): the command sent right after
    the flood's last datagram is answered with WATCHDOG. (Before the C control thread outranked
    its network thread, with one priority for both, it ran only once the socket was empty, after
    that answer: in 2 runs of 3, no trip at all.)"""
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        pytest.skip("the flood needs a core of its own beside the testbed's: this process may use one")
    flood = tmp_path / "flood"
    subprocess.run([*shlex.split(compiler()), "-O2", "-o", flood, FLOOD, "-lcrypto"], check=True, capture_output=True)
    started = (running(c_testbed, *OPTIONS, "--cpu", cores[0]) if kind == "c" else _python_testbed(cores[0]))
    with started as testbed:
        bridge = Link(*testbed.address, None, 2.0, 3)
        bridge.handshake()
        before = bridge.exchange(0.005, 900.0, "before the flood")
        sender = subprocess.run(["taskset", "-c", str(cores[1]), flood, testbed.address[0], str(testbed.address[1]),
                                 str(COUNT)], capture_output=True, text=True, timeout=300, env=environment())
        after = bridge.exchange(0.010, 900.0, "right after the flood")
        bridge.close()
    if "SCHED_FIFO was refused" in testbed.stderr:
        pytest.skip("the real-time scheduling class was refused here (it needs root or CAP_SYS_NICE)")
    assert sender.returncode == 0 and f"sent {COUNT}" in sender.stdout, sender.stderr
    assert not before.flags & protocol.WATCHDOG
    assert after.flags & protocol.WATCHDOG
    assert testbed.counters["handshakes"] > 1 and testbed.counters["watchdog_trips"] >= 1
