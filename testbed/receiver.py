"""The testbed's end of protocol version 3, apart from any socket: which datagram to act on, which
to answer with a WELCOME, and which to drop and count (docs/testbed-protocol.md, "What a receiver
drops and counts"). The emulator serves it on a UDP socket; the fuzzing tests feed it directly.
testbed/c/receiver.c is its C twin.
"""
import collections
import logging
import math
import secrets
import time
from dataclasses import dataclass

from . import addresses, protocol

log = logging.getLogger("crane-testbed")
#: how many HELLO nonces a receiver remembers to refuse a replayed HELLO
NONCES_REMEMBERED = 4096
#: how many sessions may be pending at once (docs/testbed-protocol.md, "The handshake"): a HELLO
#: that comes, replayed or reordered, between an honest bridge's HELLO and its first COMMAND
#: takes a slot of its own, the oldest when all are taken, rather than the bridge's
PENDING = 4
#: a session ends when no COMMAND was acted on for this many times the bridge's patience (its
#: HELLO's): the bridge gives up first, whatever the link's delay, and a command withheld from the
#: testbed and released later finds its session ended
IDLE_FACTOR = 2.0
#: the counters of what a receiver drops, in the order of its checks
DROPS = ("malformed", protocol.OLD_VERSION, "foreign", protocol.OTHER_SESSION, protocol.BAD_MAC, "stale", "late")


@dataclass
class _Session:
    session: protocol.Session
    idle: float    # [s] the idle limit of the session
    active: float  # [s] on the receiver's clock: the WELCOME, then the last COMMAND acted on
    last: int = 0  # the sequence of the last COMMAND acted on
    delay: float = math.inf  # [s] the least of the session's commands' delays: the path's, and the clocks' offset


class Receiver:
    """Protocol state of the testbed: the pre-shared key, the rig's name, the current session and
    up to PENDING pending ones (oldest first), the HELLO nonces seen, and ``counters`` (``DROPS``,
    ``handshakes`` and ``ended``: sessions ended by their idle limit). ``clock`` [s] is monotonic.
    ``late_after`` [s]: a real-time testbed's watchdog period, beyond which a command that took
    longer than the session's quickest is dropped as late; None (lockstep) for no such check."""

    def __init__(self, key=None, peer=None, rig="", clock=time.monotonic, late_after=None):
        self.auth = protocol.Authenticator(key or protocol.NO_KEY)
        self.peer = peer  # only datagrams from this address are served, when given
        protocol.rig_bytes(rig)  # a name that does not fit is refused here, not at the first HELLO
        self.rig, self.clock, self.late_after = rig, clock, late_after
        self.current = None
        self.pending = []
        self._nonces = collections.deque(maxlen=NONCES_REMEMBERED)
        self._nonce_set = set()
        self.counters = dict.fromkeys((*DROPS, "handshakes", "ended"), 0)

    def _drop(self, kind, address, reason):
        self.counters[kind] += 1
        if self.counters[kind] == 1:  # the first of each kind only: a flood must not flood the log
            log.warning("dropped a datagram from %s (%s): %s; further ones are counted, not logged",
                        addresses.text(address), kind, reason)

    def handle(self, data, address):
        """What to do with one datagram: ("welcome", datagram) to send back, ("command", Command)
        to act on (answer with ``encode_state``), or None when it was dropped and counted."""
        now = self.clock()
        self._end_idle(now)
        try:
            kind, number = protocol.header(data)
            if self.peer is not None and not addresses.same(address, self.peer):
                return self._drop("foreign", address, f"not from the peer {addresses.text(self.peer)}")
            if kind == protocol.HELLO:
                return self._hello(protocol.decode(data, kind, self.auth, parsed=(kind, number)), address, now)
            if kind != protocol.COMMAND:
                raise protocol.ProtocolError(f"a {protocol.NAMES[kind]}, which a testbed does not take")
            session = next((s for s in (self.current, *self.pending) if s and s.session.number == number), None)
            if session is None:
                raise protocol.ProtocolError(f"session {number}, which is not this testbed's", protocol.OTHER_SESSION)
            command = protocol.decode(data, kind, session.session.auth, number, parsed=(kind, number))
        except protocol.ProtocolError as error:
            reason = str(error)
            if error.kind == protocol.BAD_MAC and kind == protocol.HELLO:
                reason += " (its key is not this testbed's key, or it is a forgery)"
            return self._drop(error.kind, address, reason)
        if command.sequence <= session.last:
            return self._drop("stale", address, f"command {command.sequence}, not after {session.last}")
        if self.late_after is not None:
            delay = now - command.sent
            session.delay = min(session.delay, delay)
            if delay - session.delay > self.late_after:
                session.last = command.sequence  # never to be acted on, not even once more
                return self._drop("late", address, f"command {command.sequence} took {delay - session.delay:.3g} s "
                                  f"longer than the session's quickest, more than the watchdog's "
                                  f"{self.late_after:g} s: withheld, or a network that slow")
        if session is not self.current:  # a pending one's first COMMAND: the others are given up
            log.info("session %d with %s", number, addresses.text(address))
            self.current, self.pending = session, []
        session.last, session.active = command.sequence, now
        return "command", command

    def _end_idle(self, now):
        """End the current session and give up the pending ones that have been idle too long."""
        if self.current is not None and now - self.current.active > self.current.idle:
            log.info("session %d ended: no command for %.3g s, its idle limit", self.current.session.number,
                     self.current.idle)
            self.current = None
            self.counters["ended"] += 1
        self.pending = [s for s in self.pending if now - s.active <= s.idle]

    def _hello(self, hello, address, now):
        if hello.nonce in self._nonce_set:
            return self._drop("stale", address, "a HELLO whose nonce was seen before (a replay)")
        if len(self._nonces) == self._nonces.maxlen:
            self._nonce_set.discard(self._nonces[0])
        self._nonces.append(hello.nonce)
        self._nonce_set.add(hello.nonce)
        taken = {0, *(s.session.number for s in (self.current, *self.pending) if s)}
        number = 0
        while number in taken:
            number = secrets.randbits(32)
        idle = min(IDLE_FACTOR * hello.patience, protocol.MAX_PATIENCE)
        welcome = protocol.Welcome(number, hello.nonce, secrets.token_bytes(protocol.NONCE_SIZE), self.rig, idle, now)
        self.pending = [*self.pending[-(PENDING - 1):],
                        _Session(protocol.Session.derive(self.auth.key, welcome), idle, now)]
        self.counters["handshakes"] += 1
        return "welcome", protocol.encode_welcome(self.auth, welcome)

    def encode_state(self, state):
        """The STATE answering a command acted on, in the current session."""
        return protocol.encode_state(self.current.session, state)
