"""The link through testbed/relay.py's impairment relay, in lockstep, so that nothing depends on
the machine's speed: lost, duplicated and reordered datagrams change nothing of E1's results
(the sequence numbers and the lockstep clock's answer to a retry), and a link that loses
everything makes the bridge fail after its attempts, naming the link, while the testbed's
watchdog zeroes the force."""
import socket
import threading
import time

import numpy as np
import pytest

from cosim import scenario
from cosim.paper import project_fmus, runner
from cosim_helpers import results
from testbed.emulator import Settings
from testbed.link import Link, LinkError
from testbed.relay import Impairment, Relay


def _echo():
    """A UDP echo on loopback, in a thread: (its address, the thread)."""
    echo = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    echo.bind(("127.0.0.1", 0))
    echo.settimeout(0.2)

    def serve():
        while True:
            try:
                data, sender = echo.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError:
                return
            if data == b"end":
                echo.close()
                return
            echo.sendto(data, sender)
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return echo.getsockname(), thread


def _through(start_relay, impairment, count):
    """``count`` numbered datagrams sent through a relay to an echo and back: what came back, in order."""
    address, echo = _echo()
    server = start_relay(address, impairment)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bridge:
        bridge.settimeout(0.5)
        for k in range(count):
            bridge.sendto(b"%d" % k, server.address)
        back = []
        try:
            while True:
                back.append(int(bridge.recvfrom(2048)[0]))
        except socket.timeout:
            pass
        bridge.sendto(b"end", address)
    echo.join(2.0)
    return back, server.counters


def test_the_relays_fates_follow_its_seed_and_its_probabilities(start_relay):
    clean, counters = _through(start_relay, Impairment(), 200)
    assert clean == list(range(200)) and counters["to_bridge"]["sent"] == 200
    lossy, counters = _through(start_relay, Impairment(loss=0.3, seed=5), 200)
    again, _ = _through(start_relay, Impairment(loss=0.3, seed=5), 200)
    assert lossy == again  # the same seed, the same fates
    lost = counters["to_testbed"]["lost"] + counters["to_bridge"]["lost"]
    assert len(lossy) == 200 - lost and 60 < lost < 170  # about 1 - 0.7^2 of 200
    doubled, counters = _through(start_relay, Impairment(duplicate=1.0, seed=2), 50)
    assert sorted(doubled) == sorted(list(range(50)) * 4)  # twice each way
    mixed, counters = _through(start_relay, Impairment(reorder=0.3, hold=0.05, seed=3), 200)
    assert sorted(mixed) == list(range(200)) and mixed != list(range(200))
    assert counters["to_testbed"]["reordered"] > 0


def test_the_relay_impairs_loopback_only():
    with pytest.raises(ValueError, match="10.255.255.254 is not a loopback address"):
        Relay(("10.255.255.254", 47800))
    with pytest.raises(ValueError, match="loss = 1.5: expected a probability"):
        Impairment(loss=1.5)


def _hil(port, stop_time=5.0, timeout=0.02, retries=50):
    """hil-e1-proposed for its first 5 s (1000 steps) against the testbed at ``port``. Each lost
    datagram costs a wait of ``timeout``; in lockstep an answer later than that (a busy machine)
    is only one more retry, and 50 of them, a second per step, are never all used up."""
    system = scenario.load("hil-e1-proposed", project_fmus.resolve)
    system.components["plant"].parameters.update(port=port, timeout=timeout, retries=retries)
    system.stop_time = stop_time
    return system


def test_e1_through_five_percent_loss_duplicates_and_reordering_equals_the_undisturbed_run(start_emulator, start_relay,
                                                                                          tmp_path):
    """Lockstep, E1's first 5 s: a lost COMMAND is retried (the next sequence number, the same time and force), a
    lost STATE is answered again with the same measurement, a duplicate or a held-back datagram
    that comes after a newer one is stale: E1 through the impaired link is the undisturbed run,
    to the bit."""
    direct = start_emulator()
    runner.run(_hil(direct.address[1], timeout=2.0), tmp_path / "direct", plot=False)
    server = start_emulator()
    link = start_relay(server.address, Impairment(loss=0.05, duplicate=0.02, reorder=0.02, hold=0.02, jitter=0.001,
                                            seed=11))
    runner.run(_hil(link.address[1]), tmp_path / "impaired", plot=False)
    undisturbed, impaired = results(tmp_path / "direct" / "results.csv"), results(tmp_path / "impaired" / "results.csv")
    assert len(impaired) == len(undisturbed) == 1001
    for name in ("plant.x", "plant.theta", "plant.x_dot", "controller.F_a"):
        assert np.array_equal(impaired[name], undisturbed[name]), name
    lost = link.counters["to_testbed"]["lost"] + link.counters["to_bridge"]["lost"]
    assert lost > 25 and link.counters["to_testbed"]["duplicated"] > 0 and link.counters["to_bridge"]["reordered"] > 0
    assert impaired["plant.lost_answers"][-1] >= lost
    assert server.counters["stale"] > 0  # the duplicates and the overtaken datagrams


def test_a_link_that_loses_everything_fails_the_bridge_and_the_watchdog_zeroes_the_force(start_emulator, start_relay):
    """In real time, ten steps at 50 N through a clean link, then it loses every datagram: the
    bridge's next step fails after its retries + 1 attempts, naming the testbed's address and
    what was tried, and the testbed's watchdog sets the force to zero."""
    server = start_emulator(settings=Settings(clock="realtime", watchdog=0.05))
    link = start_relay(server.address)
    bridge = Link(*link.address, None, 0.2, 2)
    bridge.handshake()
    for k in range(10):
        bridge.exchange(0.005 * (k + 1), 50.0, f"step {k}")
    assert server.force == 50.0
    link.impairment = Impairment(loss=1.0)
    started = time.monotonic()
    with pytest.raises(LinkError) as failed:
        bridge.exchange(0.055, 50.0, "in step 11")
    waited = time.monotonic() - started
    bridge.close()
    assert waited >= 3 * 0.2  # three attempts of 0.2 s, none answered
    assert f"the testbed at {link.address[0]}:{link.address[1]} did not answer in step 11" in str(failed.value)
    assert "3 attempts of 0.2 s each" in str(failed.value)
    deadline = time.monotonic() + 60.0  # a guard against a hang only
    while server.force != 0.0 and time.monotonic() < deadline:
        time.sleep(0.001)
    assert server.force == 0.0 and server.counters["watchdog_trips"] >= 1
