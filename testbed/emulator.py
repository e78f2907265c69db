"""A testbed emulator that speaks the testbed protocol: the crane dynamics with friction (the
plant's own functions), encoder quantisation, optional noise, a drive watchdog, and injected
faults, so that the hardware-in-the-loop path is tested without hardware.

Two clocks:
- **lockstep**: a COMMAND's time is the end of the step its force is for; each valid command
  advances the crane to that time with its force held, and the STATE at that time answers it. A
  retry (a new command with the same time) gets the same measurement again without advancing.
  Fast and deterministic, for tests; it is the sampled-data loop of the simulated plant.
- **realtime**: the crane is integrated at 1 kHz on the wall clock with the latest force, as
  hardware is; a COMMAND is answered at once with the latest state (so the bridge's outputs
  after a step are the state at the step's start plus the round trip). From the first valid
  command on, a silence of ``watchdog`` seconds sets the force to zero and raises WATCHDOG until
  the next valid command.

One thread does everything: it waits (select) for a datagram until the next tick of the 1 kHz
clock or the next delayed answer is due, and handles each in turn. With the integration in a
thread of its own, an answer had to wait for that thread to hand over Python's lock: up to 14 ms
on an idle machine and 100 ms with the real-time scheduling class (bench/hil.py measured it;
docs/real-time.md).

What to act on, answer or drop is the receiver's (testbed/receiver.py): the handshake, the
session's keys and sequence numbers.

The drive, as a real one, delivers at most ``force_limit`` newtons: a command beyond it is
clipped (and counted), so that no command can make the crane's integration fail.
"""
import gc
import heapq
import logging
import math
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field

from crane import integrate, parameters, plant
from fmu_plant.crane_plant import MAX_SUBSTEPS

from . import addresses, keys, protocol
from .receiver import Receiver

log = logging.getLogger("crane-testbed")
REALTIME_RATE = 1000.0  # [Hz], the real-time integration rate


class PeerError(ValueError):
    """A peer that cannot be resolved in the family of the address the testbed binds."""


@dataclass
class Faults:
    """Injected faults: ``drop`` a fraction of answers (STATEs), ``delay`` each answer [s], stop answering
    after ``silent_after`` answers (None: never; the commands still act, as when the return
    path of the link fails)."""

    drop: float = 0.0
    delay: float = 0.0
    silent_after: int = None
    seed: int = 1


@dataclass
class Settings:
    """The emulated testbed: its plant parameters, encoders and clock."""

    plant: dict = field(default_factory=lambda: dict(parameters.TESTBED))
    x_resolution: float = 1e-4               # [m], a 0.1 mm encoder
    theta_resolution: float = math.radians(0.1)  # [rad], a 0.1 deg encoder
    noise_x: float = 0.0                     # [m], standard deviation of sensor noise
    noise_theta: float = 0.0                 # [rad]
    rates: bool = False                      # whether it measures (and sends) the rates
    clock: str = "lockstep"
    watchdog: float = 0.05                   # [s]
    force_limit: float = 1000.0              # [N], the most the drive delivers
    rel_tol: float = 1e-10


class Emulator:
    """Serves the protocol on a UDP socket; ``serve()`` runs until ``stop()``.

    ``key`` is the pre-shared key (32 bytes), None for none: allowed on loopback only.
    ``counters`` tells how many commands were answered (and of them, how many were retries), how
    many handshakes were made, how many datagrams were dropped and why (receiver.DROPS), and what
    the drive, the watchdog and fault injection did.
    """

    def __init__(self, settings=None, faults=None, host="127.0.0.1", port=0, peer=None, key=None, rig=""):
        keys.require_key_off_loopback(key, host, "crane-testbed does not listen on")
        self.settings = settings or Settings()
        self.faults = faults or Faults()
        self.random = random.Random(self.faults.seed)
        family, bound = addresses.resolve(host, port, passive=True)
        try:  # the peer as the bound address is resolved: a name too, in the family of the socket
            peer_address = addresses.resolve(*peer, family)[1] if peer else None
        except (OSError, UnicodeError) as error:
            raise PeerError(f"{peer[0]} is not an address of the family of {host}: {error}") from None
        # in real time a command older than the drive's watchdog period is not acted on
        self.receiver = Receiver(key, peer_address, rig, late_after=(self.settings.watchdog
                                                                     if self.settings.clock == "realtime" else None))
        self.socket = socket.socket(family, socket.SOCK_DGRAM)
        self.socket.bind(bound)
        self.socket.setblocking(False)
        self.address = self.socket.getsockname()
        self.state = (0.0, 0.0, 0.0, 0.0)
        self.time = 0.0
        self.force = 0.0
        self.last_command = time.monotonic()
        self.watchdog_tripped = False
        self.armed = False  # the watchdog watches from the first valid command on
        self.measured = None  # lockstep: the last measurement, for a retry at its time
        self.counters = self.receiver.counters
        self.counters.update(answered=0, repeated=0, dropped_by_fault=0, watchdog_trips=0, clipped=0)
        self.delayed = []  # (due [s, monotonic], order, data, address) of answers held back by Faults.delay
        self._next_tick = None  # [s, monotonic] of the real-time clock's next tick
        self._stop = threading.Event()

    def stop(self):
        self._stop.set()

    def _advance(self, duration, force):
        p = self.settings.plant
        args = (force, p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
        self.state, _ = integrate.advance(lambda y: plant.state_derivative(y, *args), self.state, duration,
                                          self.settings.rel_tol, self.settings.rel_tol, MAX_SUBSTEPS)
        self.time += duration

    def _measure(self, sequence):
        s = self.settings
        x, x_dot, theta, theta_dot = self.state
        x += self.random.gauss(0.0, s.noise_x) if s.noise_x else 0.0
        theta += self.random.gauss(0.0, s.noise_theta) if s.noise_theta else 0.0
        x = round(x / s.x_resolution) * s.x_resolution
        theta = round(theta / s.theta_resolution) * s.theta_resolution
        flags = (protocol.RATES_VALID if s.rates else 0) | (protocol.WATCHDOG if self.watchdog_tripped else 0)
        rates = (x_dot, theta_dot) if s.rates else (0.0, 0.0)
        return protocol.State(sequence, self.time, x, theta, *rates, flags)

    def _send(self, state, address):
        if self.faults.drop and self.random.random() < self.faults.drop:
            self.counters["dropped_by_fault"] += 1
            return
        data = self.receiver.encode_state(state)
        if self.faults.delay:
            heapq.heappush(self.delayed, (time.monotonic() + self.faults.delay, len(self.delayed), data, address))
            return
        self._transmit(data, address)

    def _transmit(self, data, address):
        try:
            self.socket.sendto(data, address)
        except OSError as error:
            log.warning("cannot answer %s: %s", address, error)

    def _drive(self, command):
        """The force the drive delivers for a command [N]."""
        limit = self.settings.force_limit
        if abs(command.F_a) <= limit:
            return command.F_a
        self.counters["clipped"] += 1
        if self.counters["clipped"] == 1:
            log.warning("command %d asks for F_a = %g N; the drive delivers at most %g N (counted as clipped)",
                        command.sequence, command.F_a, limit)
        return math.copysign(limit, command.F_a)

    def _handle(self, data, address):
        action = self.receiver.handle(data, address)
        if action is None:
            return
        if action[0] == "welcome":
            self._transmit(action[1], address)
            return
        command = action[1]
        self.last_command = time.monotonic()
        self.armed = True
        tripped = self.watchdog_tripped
        self.force = self._drive(command)
        if self.settings.clock == "lockstep" and command.time <= self.time and self.measured is not None:
            self.counters["repeated"] += 1  # a retry: the same measurement, the bridge's new sequence
            answer = self.measured._replace(sequence=command.sequence)
        else:
            if self.settings.clock == "lockstep" and command.time > self.time:
                self._advance(command.time - self.time, self.force)
            answer = self._measure(command.sequence)  # in real time, still flags the trip, once
            self.measured = answer
        if tripped:
            log.info("command %d after the watchdog trip: drive enabled again", command.sequence)
            self.watchdog_tripped = False
        if self.faults.silent_after is not None and self.counters["answered"] >= self.faults.silent_after:
            return  # silent: commands still act, answers never leave
        self.counters["answered"] += 1
        self._send(answer, address)

    def _tick(self):
        """The real-time clock: integrate one period at each tick that is due, watch the drive."""
        period = 1.0 / REALTIME_RATE
        now = time.monotonic()
        if now < self._next_tick:
            return
        silence = now - self.last_command
        if self.armed and not self.watchdog_tripped and silence > self.settings.watchdog:
            self.watchdog_tripped = True
            self.force = 0.0
            log.warning("watchdog: no valid command for %.1f ms (limit %.0f ms), drive force set to zero",
                        1000 * silence, 1000 * self.settings.watchdog)
            # counted last: a reader that sees the count sees the force zeroed and the line logged
            self.counters["watchdog_trips"] += 1
        self._advance(period, self.force)
        self._next_tick += period
        if self._next_tick <= now:
            self._next_tick = now + period  # fell behind: do not try to catch up in a burst

    def _wake_up(self):
        """[s] until the next thing that is due: a tick, a delayed answer, or a look at stop()."""
        due = [self._next_tick] if self._next_tick is not None else []
        due += [self.delayed[0][0]] if self.delayed else []
        return min(0.01, max(0.0, min(due) - time.monotonic())) if due else 0.01

    def serve(self):
        """Answer commands until ``stop()``; in real time the crane moves meanwhile."""
        realtime = self.settings.clock == "realtime"
        if realtime:
            gc.disable()  # no collector pauses in the 1 kHz loop or before an answer
            self.last_command = time.monotonic()
            self._next_tick = self.last_command + 1.0 / REALTIME_RATE
        try:
            while not self._stop.is_set():
                if select.select([self.socket], [], [], self._wake_up())[0]:
                    try:
                        data, address = self.socket.recvfrom(2048)
                    except (BlockingIOError, InterruptedError):
                        continue
                    except OSError as error:  # e.g. an ICMP error for an earlier answer: keep serving
                        log.debug("receive failed: %s", error)
                        continue
                    self._handle(data, address)
                if realtime:
                    self._tick()
                while self.delayed and self.delayed[0][0] <= time.monotonic():
                    _, _, data, address = heapq.heappop(self.delayed)
                    self._transmit(data, address)
        finally:
            self._stop.set()
            if realtime:
                gc.enable()
            self.socket.close()
