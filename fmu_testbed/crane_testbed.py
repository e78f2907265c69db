"""CraneTestbed: the hardware-in-the-loop bridge, an FMU with the plant's ports that talks to a
crane testbed (or crane-testbed, its emulator) over the protocol of docs/testbed-protocol.md."""
import math

from crane import contract
from fmu_framework import model
from fmu_framework.variables import Variable
from testbed import keys, link, protocol


class CraneTestbed(model.Model):
    """Bridge to a gantry crane testbed over UDP."""

    description = ("Hardware-in-the-loop bridge to a gantry crane testbed (or its emulator) over UDP: "
                   "the plant's ports, the testbed's encoders")
    VARIABLES = (
        contract.actuator_force("input"),
        *(contract.measurement(name, "output") for name in contract.MEASUREMENT_NAMES),
        Variable("host", "parameter", "address of the testbed", "127.0.0.1", "", kind="String"),
        Variable("port", "parameter", "UDP port of the testbed", 47800, "", 1, 65535, kind="Integer"),
        Variable("key_file", "parameter", "the pre-shared key file (crane-testbed keygen); empty: the file that "
                 "GANTRY_CRANE_TESTBED_KEY names, or no key (loopback only)", "", "", kind="String"),
        Variable("rig", "parameter", "the name of the rig the bridge expects (crane-testbed --rig, the C testbed's "
                 "--rig); a testbed of another name is refused; empty: any rig", "", "", kind="String"),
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
        self.answer = protocol.State(0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def start(self):
        if self.link is not None:  # a retried initialization (the testbed did not answer the first)
            self.link.close()
            self.link = None
        try:
            key, source = link.load_key(self.key_file)
            self.link = link.Link(self.host, self.port, key, self.timeout, self.retries, source, self.rig)
            self.link.handshake()
            self.answer = self.link.exchange(0.0, 0.0, "initialization")
        except (link.LinkError, keys.KeyFileError) as error:
            raise model.Refused(str(error)) from None
        finally:
            self._count()

    def _count(self):
        if self.link is not None:
            self.lost_answers, self.discarded = self.link.lost_answers, self.link.discarded

    def compute_outputs(self):
        a = self.answer
        self.x, self.theta, self.testbed_time, self.flags = a.x, a.theta, a.time, a.flags
        rated = a.flags & protocol.RATES_VALID
        self.x_dot, self.theta_dot = (a.x_dot, a.theta_dot) if rated else (0.0, 0.0)

    def step(self, current_time, step_size):
        if not math.isfinite(self.F_a):
            raise model.Refused(f"F_a = {self.F_a!r} cannot be commanded")
        try:
            self.answer = self.link.exchange(current_time + step_size, self.F_a, f"at t = {current_time:.6g} s")
        except link.LinkError as error:
            self.link.zero_force()
            raise model.Refused(str(error)) from None
        finally:
            self._count()

    def terminate(self):
        if self.link is not None:
            self.link.zero_force()  # never leave the drive with a force
            self.link.close()
            self.link = None
        super().terminate()
