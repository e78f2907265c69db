"""CraneTestbed: the hardware-in-the-loop bridge, an FMU with the plant's ports that talks to a
crane testbed (or crane-testbed, its emulator) over the protocol of docs/testbed-protocol.md."""
import math
import socket
import time

from crane import contract
from fmu_framework import model
from fmu_framework.variables import Variable
from testbed import protocol


class CraneTestbed(model.Model):
    """Bridge to a gantry crane testbed over UDP."""

    description = ("Hardware-in-the-loop bridge to a gantry crane testbed (or its emulator) over UDP: "
                   "the plant's ports, the testbed's encoders")
    VARIABLES = (
        contract.actuator_force("input"),
        *(contract.measurement(name, "output") for name in contract.MEASUREMENT_NAMES),
        Variable("host", "parameter", "address of the testbed", "127.0.0.1", "", kind="String"),
        Variable("port", "parameter", "UDP port of the testbed", 47800, "", 1, 65535, kind="Integer"),
        Variable("timeout", "parameter", "how long one attempt waits for the answer", 0.05, "s", 1e-4, 60.0),
        Variable("retries", "parameter", "attempts after the first before the step fails", 3, "", 0, 100,
                 kind="Integer"),
        Variable("testbed_time", "output", "the testbed's clock at its last answer (diagnostic)", 0.0, "s"),
        Variable("lost_answers", "output", "answers not received in time and asked again (diagnostic)", 0, "",
                 kind="Integer"),
        Variable("discarded", "output", "datagrams discarded: invalid, foreign, late or out of order (diagnostic)",
                 0, "", kind="Integer"),
        Variable("flags", "output", "the testbed's status flags at its last answer (docs/testbed-protocol.md)",
                 0, "", kind="Integer"),
    )

    SNAPSHOT = None  # canGetAndSetFMUstate="false"
    NO_SNAPSHOT = ("the testbed bridge drives a real crane, which cannot be rewound to an earlier state (the FMU "
                   "declares canGetAndSetFMUstate=\"false\")")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.link = None
        self.sequence = 0
        self.answer = protocol.State(0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def start(self):
        try:
            self.peer = (socket.gethostbyname(self.host), self.port)
        except OSError as error:
            raise model.Refused(f"testbed host {self.host!r} cannot be resolved: {error}") from None
        if self.link is not None:  # a retried initialization (the testbed did not answer the first)
            self.link.close()
        self.link = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.link.bind(("127.0.0.1" if self.peer[0].startswith("127.") else "0.0.0.0", 0))
        self.sequence = 0
        self.lost_answers = self.discarded = 0
        self.answer = self._exchange(0.0, 0.0, "initialization")

    def _exchange(self, t, F_a, where):
        """Send the command for time t and return the matching STATE; raise Refused when silent."""
        command = protocol.encode_command(protocol.Command(self.sequence, t, F_a))
        for attempt in range(self.retries + 1):
            self.link.sendto(command, self.peer)
            deadline = time.monotonic() + self.timeout
            while (remaining := deadline - time.monotonic()) > 0:
                self.link.settimeout(remaining)
                try:
                    data, address = self.link.recvfrom(2048)
                except socket.timeout:
                    break
                except OSError:  # e.g. ICMP port unreachable: nobody listens (yet)
                    time.sleep(min(remaining, 0.001))
                    continue
                try:
                    state = protocol.decode(data, protocol.STATE)
                except protocol.ProtocolError:
                    self.discarded += 1
                    continue
                if address != self.peer or state.sequence != self.sequence:
                    self.discarded += 1  # a stranger, or the late answer to an earlier attempt
                    continue
                return state
            self.lost_answers += 1
        self._zero_force()
        raise model.Refused(f"the testbed at {self.peer[0]}:{self.peer[1]} did not answer {where} "
                            f"(sequence {self.sequence}): {self.retries + 1} attempts of {self.timeout:g} s each; "
                            "is crane-testbed (or the testbed) running there?")

    def _zero_force(self):
        if self.link is not None:
            try:
                self.link.sendto(protocol.encode_command(protocol.Command(self.sequence + 1, 0.0, 0.0)), self.peer)
            except OSError:
                pass

    def compute_outputs(self):
        a = self.answer
        self.x, self.theta, self.testbed_time, self.flags = a.x, a.theta, a.time, a.flags
        rated = a.flags & protocol.RATES_VALID
        self.x_dot, self.theta_dot = (a.x_dot, a.theta_dot) if rated else (0.0, 0.0)

    def step(self, current_time, step_size):
        if not math.isfinite(self.F_a):
            raise model.Refused(f"F_a = {self.F_a!r} cannot be commanded")
        self.sequence += 1
        self.answer = self._exchange(current_time + step_size, self.F_a, f"at t = {current_time:.6g} s")

    def terminate(self):
        self._zero_force()  # never leave the drive with a force
        if self.link is not None:
            self.link.close()
            self.link = None
        super().terminate()
