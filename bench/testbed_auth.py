"""What the authentication of the testbed protocol costs per datagram (not a test), in Python
(testbed/protocol.py, testbed/receiver.py) and in C (testbed/c, ``testbed-selftest bench``),
side by side in one run:

    python bench/testbed_auth.py [--count 200000]

- seal + verify: MAC a COMMAND (or a STATE), then check it, as the two ends do for each step;
- a forgery dropped: a COMMAND of the session with a wrong MAC through the testbed's receiver
  (header checks, the session's HMAC, the counter), what a flood costs per datagram;
- for Python also the MAC alone (the two HMACs of seal + verify) and a COMMAND's fields packed
  and unpacked with no MAC and no checks: where the rest of its time goes.
"""
import argparse
import json
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import host  # noqa: E402
from c_testbed import build  # noqa: E402
from testbed import protocol  # noqa: E402
from testbed.receiver import Receiver  # noqa: E402

SENDER = ("127.0.0.1", 40000)


def _per_call(function, count):
    """[ns] per call of ``function(k)``, the best of three runs of ``count`` calls."""
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        for k in range(count):
            function(k)
        best = min(best, time.perf_counter() - started)
    return best / count * 1e9


def python_figures(count):
    key = bytes(range(32))
    receiver = Receiver(key)
    bridge = protocol.Authenticator(key)
    welcome = protocol.decode(receiver.handle(protocol.encode_hello(bridge, protocol.Hello(b"n" * 16)), SENDER)[1],
                              protocol.WELCOME, bridge)
    session = protocol.Session.derive(key, welcome)
    number, auth = session.number, session.auth

    def command(k):
        data = protocol.encode_command(session, protocol.Command(k + 1, 0.005 * k, 2.5))
        protocol.decode(data, protocol.COMMAND, auth, number)

    def state(k):
        data = protocol.encode_state(session, protocol.State(k + 1, 0.005 * k, 0.1, 0.01, 0.0, 0.0, 0))
        protocol.decode(data, protocol.STATE, auth, number)

    body = protocol.encode_command(session, protocol.Command(1, 0.005, 2.5))[:-protocol.MAC_SIZE]

    def mac_alone(k):
        auth.verifies(auth.seal(body))

    plain = struct.Struct("<IHHIQddd")

    def unauthenticated(k):
        plain.unpack(plain.pack(protocol.MAGIC, protocol.VERSION, 1, number, k + 1, 0.005 * k, 2.5, 0.0))

    forged = bytearray(protocol.encode_command(session, protocol.Command(1, 0.005, 2.5)))
    forged[-1] ^= 1
    forged = bytes(forged)
    return {"command seal+verify": _per_call(command, count), "state seal+verify": _per_call(state, count),
            "forgery dropped": _per_call(lambda k: receiver.handle(forged, SENDER), count),
            "the MAC of a COMMAND alone (seal + verify)": _per_call(mac_alone, count),
            "a COMMAND packed and unpacked alone (no checks, no MAC)": _per_call(unauthenticated, count)}


def c_figures(count):
    with tempfile.TemporaryDirectory() as folder:
        programs = build(Path(folder))
        out = subprocess.run([str(programs.selftest), "bench", str(count)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=200_000, help="datagrams per figure (default %(default)s)")
    args = parser.parse_args()
    if args.count < 1:
        parser.error(f"--count must be >= 1, got {args.count}")
    print(f"machine: {host.describe()}")
    python = python_figures(args.count)
    c = c_figures(args.count)
    print(f"\nauthentication per datagram, {args.count} datagrams, best of three (Python), one run (C):\n")
    print("| what | Python [ns] | C [ns] | Python / C |\n|---|---|---|---|")
    for name, figure in python.items():
        c_figure = c.get(name)
        ratio = f"{figure / c_figure:.0f}" if c_figure else ""
        print(f"| {name} | {figure:,.0f} | {'' if c_figure is None else f'{c_figure:,.0f}'} | {ratio} |")


if __name__ == "__main__":
    main()
