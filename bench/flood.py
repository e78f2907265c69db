"""A flood of forgeries for bench/hil.py: HELLOs with random MACs, which every receiver must check
with an HMAC (a HELLO's session is always 0, so they pass the cheap checks), as fast as one
process sends them, or at ``--rate`` per second.

    python bench/flood.py HOST PORT [--rate N]

On SIGTERM it prints how many it sent and the rate it reached.
"""
import argparse
import json
import os
import signal
import socket
import struct
import time

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from testbed import protocol  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("host")
    parser.add_argument("port", type=int)
    parser.add_argument("--rate", type=float, help="datagrams per second (default: as fast as it can)")
    args = parser.parse_args()
    target = (args.host, args.port)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    header = struct.pack("<IHHIQ", protocol.MAGIC, protocol.VERSION, protocol.HELLO, 0, 0)
    forgeries = [header + os.urandom(16) + os.urandom(16) for _ in range(1024)]
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    sent, started = 0, time.monotonic()
    period = 1.0 / args.rate if args.rate else 0.0
    while not stop:
        try:
            sender.sendto(forgeries[sent % 1024], target)
        except OSError:  # a full send buffer: the flood goes on
            pass
        sent += 1
        if period:
            delay = started + sent * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    elapsed = time.monotonic() - started
    print(json.dumps({"sent": sent, "rate": sent / elapsed}), flush=True)


if __name__ == "__main__":
    main()
