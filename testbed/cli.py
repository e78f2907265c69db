"""``crane-testbed``: serve the testbed protocol from an emulated crane (see testbed/emulator.py);
``crane-testbed keygen FILE``: write a new pre-shared key file for both ends."""
import argparse
import errno
import logging
import math
import signal
import sys

from cosim.engine.realtime import cpu_problems, prepare_process
from crane import contract, parameters

from . import addresses, keys, protocol
from .emulator import Emulator, Faults, PeerError, Settings
from .notes import Notes


#: the plant parameters --set can change, declared (with their valid ranges) as the plant FMU's
DECLARED = {v.name: v for v in (*contract.crane_model("TESTBED"), *contract.friction_model("TESTBED"))}


def _identified(paths):
    """The NAME=VALUE texts of the plant parameters in identified.json files (crane-cosim identify)."""
    from cosim.scenario import assignments
    from cosim.studies.identify import COMPONENT
    from cosim.system import ConfigurationError
    texts = []
    for path in paths or []:
        try:
            found = assignments(path)
        except ConfigurationError as error:
            raise SystemExit(f"crane-testbed: {error}") from None
        for text in found:
            component, _, assignment = text.partition(".")
            if component != COMPONENT:
                raise SystemExit(f"crane-testbed: --set-file {path}: {text.partition('=')[0]} is not a parameter of "
                                 f"the plant; the emulator takes {COMPONENT}.NAME with NAME one of {', '.join(DECLARED)}")
            texts.append(assignment)
    return texts


def _plant(assignments):
    """The emulated plant's parameters: the testbed set changed by [(option, "NAME=VALUE")]."""
    plant = dict(parameters.TESTBED)
    for option, text in assignments:
        name, sep, value = text.partition("=")
        if not sep or name not in DECLARED:
            raise SystemExit(f"crane-testbed: {option} {text!r}: expected NAME=VALUE with NAME one of "
                             f"{', '.join(DECLARED)}")
        try:
            plant[name] = float(value)
        except ValueError:
            raise SystemExit(f"crane-testbed: {option} {text!r}: {value!r} is not a number") from None
        problem = DECLARED[name].problem(plant[name])
        if problem:
            raise SystemExit(f"crane-testbed: {option} {text!r}: {problem}")
    return plant


def keygen(argv):
    parser = argparse.ArgumentParser(prog="crane-testbed keygen",
                                     description="write a new pre-shared key file (32 random bytes, mode 0600) for the "
                                                 "bridge and the testbed; an existing file is never overwritten")
    parser.add_argument("file", help="the key file to write")
    args = parser.parse_args(argv)
    try:
        keys.generate(args.file)
    except keys.KeyFileError as error:
        raise SystemExit(f"crane-testbed keygen: {error}") from None
    print(f"crane-testbed keygen: wrote {args.file} (mode 0600); copy it to the other end, privately, and name it "
          f"there: the bridge's key_file parameter or {keys.KEY_FILE_VARIABLE}, the testbed's --key")
    return 0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["keygen"]:
        return keygen(argv[1:])
    parser = argparse.ArgumentParser(prog="crane-testbed", description=__doc__.splitlines()[0],
                                     epilog="crane-testbed keygen FILE: write a new key file")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default %(default)s)")
    parser.add_argument("--port", type=int, default=47800, help="UDP port (default %(default)s; 0: any)")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="realtime")
    parser.add_argument("--key", metavar="FILE",
                        help="the pre-shared key file (crane-testbed keygen); needed off loopback")
    parser.add_argument("--peer", metavar="HOST:PORT", help="serve only datagrams from this address, a name resolved "
                        "as --host is ([::1]:PORT for IPv6; default: any)")
    parser.add_argument("--rig", default="", metavar="NAME",
                        help="the rig's name, which every WELCOME carries and a bridge may require (at most 32 bytes "
                             "of UTF-8; default none)")
    parser.add_argument("--set", action="append", metavar="NAME=VALUE", help="a plant parameter (M, m, l, g, F_r0, epsilon, k_r)")
    parser.add_argument("--set-file", action="append", metavar="identified.json",
                        help="the plant parameters crane-cosim identify found (before any --set)")
    parser.add_argument("--x-resolution", type=float, default=1e-4, help="cart encoder resolution [m]")
    parser.add_argument("--theta-resolution", type=float, default=0.1, help="swing encoder resolution [deg]")
    parser.add_argument("--noise-x", type=float, default=0.0, help="cart sensor noise, standard deviation [m]")
    parser.add_argument("--noise-theta", type=float, default=0.0, help="swing sensor noise, standard deviation [deg]")
    parser.add_argument("--rates", action="store_true", help="also measure and send the rates")
    parser.add_argument("--watchdog", type=float, default=0.05, help="drive watchdog [s]")
    parser.add_argument("--force-limit", type=float, default=1000.0, help="the most force the drive delivers [N]")
    parser.add_argument("--drop", type=float, default=0.0, help="fault: fraction of answers to drop")
    parser.add_argument("--delay", type=float, default=0.0, help="fault: delay of each answer [s]")
    parser.add_argument("--silent-after", type=int, help="fault: stop answering after this many commands")
    parser.add_argument("--seed", type=int, default=1, help="seed of noise and dropped answers")
    parser.add_argument("--priority", action="store_true",
                        help="serve in the real-time scheduling class SCHED_FIFO (docs/real-time.md)")
    parser.add_argument("--cpu", type=int, metavar="N", help="pin the emulator to core N (docs/real-time.md)")
    parser.add_argument("--lock-memory", action="store_true", help="lock the emulator's memory (docs/real-time.md)")
    args = parser.parse_args(argv)
    if args.cpu is not None and cpu_problems(args.cpu):
        parser.error(cpu_problems(args.cpu)[0])
    for name in ("x_resolution", "theta_resolution", "watchdog", "force_limit"):
        if not getattr(args, name) > 0:
            parser.error(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    for name in ("noise_x", "noise_theta", "delay", "silent_after"):
        value = getattr(args, name)
        if value is not None and not value >= 0:
            parser.error(f"--{name.replace('_', '-')} must be >= 0, got {value}")
    if not 0.0 <= args.drop < 1.0:
        parser.error(f"--drop must be in [0, 1), got {args.drop}")
    if not 0 <= args.port <= 65535:
        parser.error(f"--port must be in [0, 65535], got {args.port}")
    try:
        protocol.rig_bytes(args.rig)
    except ValueError as error:
        parser.error(f"--rig: {error}")
    peer = None
    if args.peer:
        host, _, port = args.peer.rpartition(":")
        if host.startswith("[") and host.endswith("]"):  # [::1]:PORT
            host = host[1:-1]
        if not host or not port.isdigit() or int(port) > 65535:
            parser.error(f"--peer {args.peer!r}: expected HOST:PORT with PORT in [0, 65535]")
        peer = (host, int(port))
    # the log goes through a bounded queue to stderr: a stderr nobody reads never stops the loop
    notes = Notes(sys.stderr, format="crane-testbed: %(message)s")
    logging.getLogger().addHandler(notes)
    logging.getLogger().setLevel(logging.INFO)
    plant = _plant([*(("--set-file", text) for text in _identified(args.set_file)),
                    *(("--set", text) for text in args.set or [])])
    changed = {name: value for name, value in plant.items() if value != parameters.TESTBED[name]}
    if changed:
        logging.info("plant parameters changed from the testbed set: "
                     + ", ".join(f"{name} = {value:.6g} {DECLARED[name].unit}" for name, value in changed.items()))
    settings = Settings(plant, args.x_resolution, math.radians(args.theta_resolution), args.noise_x,
                        math.radians(args.noise_theta), args.rates, args.clock, args.watchdog, args.force_limit)
    try:
        key = keys.load(args.key) if args.key else None
        emulator = Emulator(settings, Faults(args.drop, args.delay, args.silent_after, args.seed), args.host, args.port,
                            peer, key, args.rig)
    except keys.KeyFileError as error:
        raise SystemExit(f"crane-testbed: {error}") from None
    except PeerError as error:
        raise SystemExit(f"crane-testbed: --peer {args.peer!r}: {error}") from None
    except OSError as error:
        advice = ("is another crane-testbed running there? Stop it, or choose another --port"
                  if error.errno == errno.EADDRINUSE else "--host must be an address of this machine")
        raise SystemExit(f"crane-testbed: cannot listen on {args.host}:{args.port}: {error.strerror or error}; "
                         f"{advice}") from None
    signal.signal(signal.SIGTERM, lambda *_: emulator.stop())
    # before serve() starts the 1 kHz thread, which inherits the scheduling class and the core
    for warning in prepare_process(args.priority, args.cpu, args.lock_memory)[1]:
        logging.warning("%s", warning)
    print(f"crane-testbed: {args.clock} emulator listening on {addresses.text(emulator.address)}", flush=True)
    logging.info("%s", f"key file {args.key}" if args.key else "no key (loopback only)")
    try:
        emulator.serve()
    except KeyboardInterrupt:
        pass
    print(f"crane-testbed: stopped; {emulator.counters | {'notes_dropped': notes.dropped}}", flush=True)
    notes.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
