"""A UDP impairment relay for the tests and benchmarks of the testbed link, on loopback only: the
datagrams between a bridge and a testbed lost, delayed, jittered, duplicated and reordered by
seeded random draws, as a lab network can do to them (the kernel here has no netem).

    python -m testbed.relay --to HOST:PORT [--listen HOST:PORT] [--loss P] [--delay S]
        [--jitter S] [--duplicate P] [--reorder P] [--seed N]

The bridge talks to the relay's address as to the testbed; the testbed sees the relay's second
socket as its peer. Each direction draws from a random stream of its own (seeded ``seed`` and
``seed + 1``), five numbers per datagram whatever befalls it, so that a run's fates depend only
on the seed and the order of the datagrams:

- lost with probability ``loss``;
- otherwise sent after ``delay`` plus a uniform draw in [0, ``jitter``) seconds;
- duplicated with probability ``duplicate`` (the copy with a delay of its own);
- held back with probability ``reorder`` until the next datagram of its direction has been
  sent, or at most ``hold`` seconds: the next one overtakes it.
"""
import argparse
import heapq
import json
import random
import select
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass

from . import keys

DIRECTIONS = ("to_testbed", "to_bridge")


@dataclass
class Impairment:
    """What the relay does to each datagram, in both directions: probabilities, and times [s]."""

    loss: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    hold: float = 0.1
    seed: int = 1

    def __post_init__(self):
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} = {value!r}: expected a probability in [0, 1]")
        for name in ("delay", "jitter", "hold"):
            value = getattr(self, name)
            if not 0.0 <= value < 60.0:
                raise ValueError(f"{name} = {value!r}: expected a time in [0, 60) s")


class Relay:
    """Relays datagrams between one bridge and the testbed at ``target`` (host, port); ``serve()``
    runs until ``stop()``. ``address`` is where the bridge sends; ``impairment`` may be replaced
    while it runs (a link that fails in the middle of a run). ``counters[direction]`` counts what
    was received, sent, lost, duplicated and reordered."""

    def __init__(self, target, impairment=None, host="127.0.0.1", port=0):
        for what, address in (("the testbed", target[0]), ("the relay", host)):
            if not keys.is_loopback(address):
                raise ValueError(f"{what}'s address {address} is not a loopback address: the relay impairs a link on "
                                 "this machine only")
        self.impairment = impairment or Impairment()
        self.random = {DIRECTIONS[0]: random.Random(self.impairment.seed),
                       DIRECTIONS[1]: random.Random(self.impairment.seed + 1)}
        self.target = (socket.gethostbyname(target[0]), target[1])
        self.outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the bridge's side
        self.outer.bind((host, port))
        self.inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the testbed's side
        self.inner.bind((host, 0))
        for s in (self.outer, self.inner):
            s.setblocking(False)
        self.address = self.outer.getsockname()
        self.bridge = None  # learned from its first datagram
        self.counters = {d: dict(received=0, sent=0, lost=0, duplicated=0, reordered=0) for d in DIRECTIONS}
        self._due = []     # (time [s, monotonic], order, direction, data)
        self._held = {d: [] for d in DIRECTIONS}  # (until [s], data) held back for reordering
        self._order = 0
        self._stop = threading.Event()

    def stop(self):
        self._stop.set()

    def _schedule(self, direction, data, now):
        self._order += 1
        heapq.heappush(self._due, (now, self._order, direction, data))

    def _arrived(self, direction, data):
        """One datagram received: its fate, drawn from its direction's stream."""
        now = time.monotonic()
        impairment, draw = self.impairment, self.random[direction]
        lose, copy, hold, spread, spread_copy = (draw.random() for _ in range(5))
        counters = self.counters[direction]
        counters["received"] += 1
        if lose < impairment.loss:
            counters["lost"] += 1
            return
        if hold < impairment.reorder:
            counters["reordered"] += 1
            self._held[direction].append((now + impairment.hold, data))
        else:
            self._schedule(direction, data, now + impairment.delay + impairment.jitter * spread)
        if copy < impairment.duplicate:
            counters["duplicated"] += 1
            self._schedule(direction, data, now + impairment.delay + impairment.jitter * spread_copy)

    def _send(self, direction, data):
        try:
            if direction == DIRECTIONS[0]:
                self.inner.sendto(data, self.target)
            elif self.bridge is not None:
                self.outer.sendto(data, self.bridge)
            else:
                return
        except OSError:  # e.g. nobody listens there (yet): a lost datagram, as on a network
            return
        self.counters[direction]["sent"] += 1

    def _release(self, now):
        """Sends what is due; a held datagram follows the next one sent in its direction."""
        while self._due and self._due[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._due)
            self._send(direction, data)
            held, self._held[direction] = self._held[direction], []
            for _, late in held:
                self._send(direction, late)
        for direction, held in self._held.items():
            while held and held[0][0] <= now:
                self._send(direction, held.pop(0)[1])

    def _wake_up(self):
        due = [self._due[0][0]] if self._due else []
        due += [held[0][0] for held in self._held.values() if held]
        return min(0.01, max(0.0, min(due) - time.monotonic())) if due else 0.01

    def serve(self):
        try:
            while not self._stop.is_set():
                ready = select.select([self.outer, self.inner], [], [], self._wake_up())[0]
                for s in ready:
                    try:
                        data, sender = s.recvfrom(65536)
                    except (BlockingIOError, InterruptedError, ConnectionError, OSError):
                        continue
                    if s is self.outer:
                        self.bridge = sender
                        self._arrived(DIRECTIONS[0], data)
                    elif sender == self.target:
                        self._arrived(DIRECTIONS[1], data)
                self._release(time.monotonic())
        finally:
            self._stop.set()
            self.outer.close()
            self.inner.close()


def _address(text):
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: expected HOST:PORT with PORT in [0, 65535]")
    return host, int(port)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m testbed.relay", description=__doc__.split("\n\n")[0])
    parser.add_argument("--to", type=_address, required=True, help="the testbed's HOST:PORT (loopback)")
    parser.add_argument("--listen", type=_address, default=("127.0.0.1", 0),
                        help="where the bridge sends (loopback; default 127.0.0.1:0, printed at start)")
    for name, help_text in (("loss", "probability of losing a datagram"), ("delay", "delay of each [s]"),
                            ("jitter", "a uniform extra delay in [0, S) [s]"),
                            ("duplicate", "probability of sending a datagram twice"),
                            ("reorder", "probability of holding one back until the next has passed"),
                            ("hold", "the longest a datagram is held back [s] (default 0.1)")):
        parser.add_argument(f"--{name}", type=float, default=0.1 if name == "hold" else 0.0, help=help_text)
    parser.add_argument("--seed", type=int, default=1, help="the random streams' seed (default 1)")
    options = parser.parse_args(argv)
    try:
        relay = Relay(options.to, Impairment(options.loss, options.delay, options.jitter, options.duplicate,
                                             options.reorder, options.hold, options.seed), *options.listen)
    except (ValueError, OSError) as error:
        parser.exit(2, f"{parser.prog}: {error}\n")
    signal.signal(signal.SIGTERM, lambda *_: relay.stop())
    print(f"relay listening on {relay.address[0]}:{relay.address[1]}, to {relay.target[0]}:{relay.target[1]}",
          flush=True)
    try:
        relay.serve()
    except KeyboardInterrupt:
        pass
    print(f"relay stopped; {json.dumps(relay.counters)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
