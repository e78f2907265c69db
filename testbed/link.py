"""The bridge's end of the testbed protocol: a handshake, then one COMMAND per step answered by one
STATE, with retries (docs/testbed-protocol.md). The bridge FMU (fmu_testbed/crane_testbed.py) is
a thin adapter around ``Link``; tests and benchmarks use it to talk to a testbed directly.
"""
import os
import socket
import time

from . import addresses, keys, protocol


class LinkError(ConnectionError):
    """The testbed could not be reached, or did not answer; the text says what was tried."""


class Link:
    """A session with the testbed at ``host``:``port``.

    Parameters
    ----------
    host, port : str, int
        The testbed's address: IPv4 or IPv6, or a name, resolved once.
    key : bytes or None
        The pre-shared key (32 bytes), None for none: allowed on loopback only.
    timeout : float
        How long one attempt waits for its answer [s].
    retries : int
        Attempts after the first before a handshake or a step fails.
    key_source : str
        Where the key came from, for messages ("key file k.key", "no key").
    rig : str
        The name of the rig the bridge expects (a WELCOME names its rig): a testbed of another
        name is refused by name; "" takes any rig.
    """

    def __init__(self, host, port, key=None, timeout=0.05, retries=3, key_source="no key", rig=""):
        try:
            family, self.peer = addresses.resolve(host, port)
        except (OSError, UnicodeError) as error:
            raise LinkError(f"testbed host {host!r} cannot be resolved: {error}") from None
        keys.require_key_off_loopback(key, self.peer[0], "the bridge does not talk to")
        try:
            protocol.rig_bytes(rig)
        except ValueError as error:
            raise LinkError(f"rig: {error}") from None
        self.auth = protocol.Authenticator(key or protocol.NO_KEY)
        self.key_source = key_source
        self.timeout, self.retries = timeout, retries
        self.expected_rig = rig
        self.rig = None         # the name of the rig that answered the handshake
        self.idle = 0.0         # [s] the session's idle limit, from its WELCOME
        self.active = 0.0       # [monotonic s] the WELCOME, then the last answer
        self.offset = 0.0       # [s] the testbed's clock less this process's monotonic clock, estimated
        self.socket = socket.socket(family, socket.SOCK_DGRAM)
        loopback = keys.is_loopback(self.peer[0])
        v6 = family == socket.AF_INET6
        self.socket.bind((("::1" if v6 else "127.0.0.1") if loopback else ("::" if v6 else "0.0.0.0"), 0))
        self.session = None
        self.sequence = 0       # of the last COMMAND sent
        self.time = 0.0         # [s] of the last COMMAND sent
        self.lost_answers = 0   # attempts that timed out
        self.discarded = 0      # datagrams received and dropped: invalid, foreign, stale, unauthentic

    def close(self):
        self.socket.close()

    def zero_force(self):
        """Command zero force at the last commanded time, unanswered: never leave a drive with a
        force (a no-op before a session)."""
        if self.session is not None:
            try:
                self.send(self.time, 0.0)
            except OSError:
                pass

    def _receive(self, deadline, accept):
        """The first datagram before ``deadline`` [monotonic s] that ``accept`` takes (it returns
        the message, or raises ProtocolError to discard the datagram); None at the deadline."""
        while (remaining := deadline - time.monotonic()) > 0:
            self.socket.settimeout(remaining)
            try:
                data, address = self.socket.recvfrom(2048)
            except socket.timeout:
                return None
            except OSError:  # e.g. ICMP port unreachable: nobody listens (yet)
                self.refused = True
                time.sleep(min(remaining, 0.001))
                continue
            try:
                if not addresses.same(address, self.peer):
                    raise protocol.ProtocolError(f"from {address}, not the testbed")
                return accept(data)
            except protocol.ProtocolError:
                self.discarded += 1
        return None

    def handshake(self):
        """Open a session: HELLO and WELCOME, each attempt with a new nonce; LinkError if none is
        answered by a valid WELCOME."""
        self.refused = False
        nonces = {}  # of this handshake's HELLOs, and when each was sent: a WELCOME to any opens the session

        def welcome(data):
            answer = protocol.decode(data, protocol.WELCOME, self.auth)
            if answer.bridge_nonce not in nonces:
                raise protocol.ProtocolError("a WELCOME to another HELLO")
            return answer
        patience = (self.retries + 1) * self.timeout
        for _ in range(self.retries + 1):
            nonce = os.urandom(protocol.NONCE_SIZE)
            nonces[nonce] = time.monotonic()
            self.socket.sendto(protocol.encode_hello(self.auth, protocol.Hello(nonce, patience)), self.peer)
            answer = self._receive(nonces[nonce] + self.timeout, welcome)
            if answer is not None:
                received = time.monotonic()
                if self.expected_rig and answer.rig != self.expected_rig:
                    raise LinkError(f"the testbed at {addresses.text(self.peer)} is the rig {answer.rig!r}, not "
                                    f"{self.expected_rig!r} as the bridge's rig parameter says: refused (its key "
                                    "is the same; is the address right?)")
                self.session = protocol.Session.derive(self.auth.key, answer)
                self.rig, self.idle, self.active = answer.rig, answer.idle, received
                # the WELCOME left the testbed between its HELLO's sending and its own arrival: the
                # midpoint is off by at most half the round trip, which the testbed's rule absorbs
                self.offset = answer.clock - (nonces[answer.bridge_nonce] + received) / 2
                self.sequence = 0
                return
            self.lost_answers += 1
        cause = ("nothing listens there (the port is closed)" if self.refused else
                 f"no testbed runs there, or its key is not this bridge's ({self.key_source}): a testbed drops a "
                 "HELLO it cannot authenticate, and logs why")
        raise LinkError(f"no session with the testbed at {addresses.text(self.peer)}: {self.retries + 1} "
                        f"handshakes of {self.timeout:g} s each were not answered; {cause}")

    def exchange(self, t, F_a, where):
        """Command F_a [N] for the step that ends at t [s] and return the STATE that answers it;
        each attempt is a new COMMAND, the next sequence number. LinkError when all go unanswered.
        A session idle for so long that the testbed could end it before the step's attempts are
        over (its idle limit less the bridge's patience) is opened anew first."""
        if time.monotonic() - self.active > self.idle - (self.retries + 1) * self.timeout:
            self.handshake()
        first = self.sequence + 1
        for _ in range(self.retries + 1):
            self.send(t, F_a)
            answer = self._receive(time.monotonic() + self.timeout, lambda data: self.answer(data, first))
            if answer is not None:
                self.active = time.monotonic()
                return answer
            self.lost_answers += 1
        raise LinkError(f"the testbed at {addresses.text(self.peer)} did not answer {where} "
                        f"(commands {first} to {self.sequence}): {self.retries + 1} attempts of {self.timeout:g} s "
                        "each; is crane-testbed (or the testbed) running there?")

    def answer(self, data, first):
        """The STATE in ``data`` if it answers one of the commands ``first`` .. the last sent, in
        this session; ProtocolError otherwise."""
        answer = protocol.decode(data, protocol.STATE, self.session.auth, self.session.number)
        if not first <= answer.sequence <= self.sequence:
            raise protocol.ProtocolError(f"the answer to command {answer.sequence}, not to this step's")
        return answer

    def send(self, t, F_a):
        """Send one COMMAND (the next sequence number), answered or not."""
        self.time = t
        self.sequence += 1
        command = protocol.Command(self.sequence, t, F_a, time.monotonic() + self.offset)
        self.socket.sendto(protocol.encode_command(self.session, command), self.peer)


def load_key(key_file):
    """(key or None, a description of where it came from): ``key_file`` if not empty, else the
    file that GANTRY_CRANE_TESTBED_KEY names, else no key. keys.KeyFileError for a bad file."""
    path = key_file or os.environ.get(keys.KEY_FILE_VARIABLE, "")
    if not path:
        return None, "no key"
    source = f"key file {path}" + ("" if key_file else f" (from {keys.KEY_FILE_VARIABLE})")
    try:
        return keys.load(path), source
    except keys.KeyFileError as error:
        raise keys.KeyFileError(f"{error}{'' if key_file else f' (named by {keys.KEY_FILE_VARIABLE})'}") from None
