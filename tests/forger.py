"""An attacker on the testbed's network, for tests/test_forgeries.py: it captures the bridge's
datagrams to the testbed on the loopback interface (an AF_PACKET socket) and answers each with
forgeries sent from a raw socket with the bridge's source address spoofed. Needs root (CAP_NET_RAW).

    python tests/forger.py TESTBED_HOST TESTBED_PORT

prints "ready" once it captures, and on SIGTERM, once it has answered every datagram it captured,
a JSON object of what it sent, by kind:

- spoofed:   a COMMAND of the bridge's session and a later sequence number, 500 N, a random MAC
- wrong_key: the same, MACed with a key of its own
- replayed:  an earlier COMMAND of the bridge's, captured
- truncated: the bridge's COMMAND cut by 5 bytes
- reordered: the two COMMANDs before it, the later one first
- duplicated: the bridge's COMMAND again, at once
- replayed_hello: the bridge's HELLO again

It knows the layout of docs/testbed-protocol.md and nothing of the key.
"""
import hashlib
import hmac
import json
import os
import random
import select
import signal
import socket
import struct
import sys

ETH_P_IP = 0x0800
COMMAND, HELLO = 1, 3


def udp_packet(source, destination, payload):
    """An IPv4 packet of one UDP datagram (checksum 0: none, which IPv4 allows); the kernel fills
    in the IP checksum and identification."""
    udp = struct.pack("!HHHH", source[1], destination[1], 8 + len(payload), 0) + payload
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, socket.IPPROTO_UDP, 0,
                     socket.inet_aton(source[0]), socket.inet_aton(destination[0]))
    return ip + udp


def captured(packet, testbed):
    """(payload, source address) of a UDP datagram to ``testbed`` in an IPv4 packet, else None."""
    if len(packet) < 28 or packet[0] >> 4 != 4 or packet[9] != socket.IPPROTO_UDP:
        return None
    header = (packet[0] & 0x0F) * 4
    source, destination = socket.inet_ntoa(packet[12:16]), socket.inet_ntoa(packet[16:20])
    source_port, destination_port, length = struct.unpack_from("!HHH", packet, header)
    if (destination, destination_port) != testbed:
        return None
    return packet[header + 8:header + length], (source, source_port)


def main(host, port):
    testbed = (host, int(port))
    sniffer = socket.socket(socket.AF_PACKET, socket.SOCK_DGRAM, socket.htons(ETH_P_IP))
    # room for every packet of a run however late this process is scheduled (root may force it)
    sniffer.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), 64 * 2 ** 20)
    sniffer.bind(("lo", 0))
    raw = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
    rng = random.Random(7)
    own_key = rng.randbytes(32)
    sent = {kind: 0 for kind in ("spoofed", "wrong_key", "replayed", "truncated", "reordered", "duplicated",
                                 "replayed_hello")}
    forged = set()  # what this forger sent or saw: captured again, it is not the bridge's next datagram
    commands = []   # the bridge's COMMANDs captured, in order
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    print("ready", flush=True)

    def send(kind, payload, bridge):
        forged.add(payload)
        raw.sendto(udp_packet(bridge, testbed, payload), testbed)
        sent[kind] += 1

    # after SIGTERM, what was captured is still answered: until nothing came for 0.2 s
    while select.select([sniffer], [], [], 0.2)[0] or not stop:
        if not select.select([sniffer], [], [], 0.0)[0]:
            continue
        found = captured(sniffer.recv(65536), testbed)
        if found is None or found[0] in forged:
            continue
        payload, bridge = found
        forged.add(payload)  # seen: some kernels show a packet on loopback twice, going out and coming in
        if len(payload) < 20:
            continue
        kind, session, sequence = struct.unpack_from("<HIQ", payload, 6)
        if kind == HELLO:
            send("replayed_hello", payload, bridge)
            continue
        if kind != COMMAND:
            continue
        header = payload[:8] + struct.pack("<IQ", session, sequence + 10 ** 6)
        body = header + struct.pack("<ddd", 0.0, 500.0, 0.0)  # time, F_a, sent
        send("spoofed", body + rng.randbytes(16), bridge)
        send("wrong_key", body + hmac.new(own_key, body, hashlib.sha256).digest()[:16], bridge)
        if len(commands) >= 2:
            send("replayed", rng.choice(commands[:-1]), bridge)
            send("reordered", commands[-1], bridge)
            send("reordered", commands[-2], bridge)
        send("truncated", payload[:-5], bridge)
        send("duplicated", payload, bridge)
        commands.append(payload)
    print(json.dumps(sent), flush=True)
    os._exit(0)


if __name__ == "__main__":
    main(*sys.argv[1:3])
