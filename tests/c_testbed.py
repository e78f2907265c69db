"""The C testbed of testbed/c/, built with its Makefile and run as a process: for conftest.py's
``c_testbed`` fixture and tests/test_c_testbed.py."""
import json
import os
import select
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parent.parent / "testbed" / "c"
STOPPED = "crane-testbed-c: stopped; "


@dataclass(frozen=True)
class Build:
    """The programs of one build: the testbed (simulated crane) and its self-test."""

    testbed: Path
    selftest: Path


def compiler():
    """The system C compiler, or Zig's where there is none (a command line)."""
    return "cc" if shutil.which("cc") else f"{shlex.quote(sys.executable)} -m ziglang cc"


def environment():
    """The programs' environment: nothing preloaded (AddressSanitizer must come first), and
    UndefinedBehaviorSanitizer stopping at its first finding."""
    variables = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    variables["UBSAN_OPTIONS"] = "halt_on_error=1:print_stacktrace=1"
    return variables


def _runs(command, source, *flags):
    """Whether ``command`` compiles and links ``source`` with ``flags``, and the program runs."""
    with tempfile.TemporaryDirectory() as folder:
        (Path(folder) / "probe.c").write_text(source)
        program = Path(folder) / "probe"
        built = subprocess.run([*shlex.split(command), "-o", program, Path(folder) / "probe.c", *flags],
                               capture_output=True, env=environment())
        return built.returncode == 0 and subprocess.run([program], capture_output=True, env=environment()).returncode == 0


def build(folder, sanitize=False, hardware=None, source=SOURCE):
    """``make -C testbed/c BUILD=folder`` (with SANITIZE=1 if ``sanitize``, HARDWARE=``hardware``, a
    rig's C file; from another copy of testbed/c with ``source``): a Build. Skips the test without OpenSSL 3's headers, or, for ``sanitize``, without a
    compiler that links the sanitizers."""
    command = compiler()
    if not _runs(command, "#include <openssl/evp.h>\n"
                 "int main(void) { EVP_MAC *hmac = EVP_MAC_fetch(NULL, \"HMAC\", NULL);\n"
                 "    EVP_MAC_free(hmac); return hmac == NULL; }\n", "-lcrypto"):
        pytest.skip("the C testbed needs OpenSSL 3's libcrypto and its headers (EVP_MAC): apt-get install libssl-dev")
    if sanitize and not _runs(command, "int main(void) { return 0; }\n", "-fsanitize=address,undefined"):
        pytest.skip(f"{command} cannot link AddressSanitizer and UndefinedBehaviorSanitizer "
                    "(-fsanitize=address,undefined)")
    made = subprocess.run(["make", f"-j{os.cpu_count() or 1}", "-C", str(source), f"BUILD={folder}", f"CC={command}",
                           *(["SANITIZE=1"] if sanitize else []), *([f"HARDWARE={hardware}"] if hardware else [])],
                          capture_output=True, text=True)
    assert made.returncode == 0, f"make failed:\n{made.stdout}{made.stderr}"
    return Build(Path(folder) / "crane-testbed", Path(folder) / "testbed-selftest")


@dataclass
class Running:
    """A running C testbed: its ``address`` (host, port); after it stopped, its ``counters``,
    ``stderr`` and ``returncode``."""

    process: subprocess.Popen
    address: tuple
    counters: dict = None
    stderr: str = ""
    returncode: int = None
    stdout: list = field(default_factory=list)


def _first_line(process, timeout):
    """The first line of the process's stdout, or "" at its end or after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while (remaining := deadline - time.monotonic()) > 0:
        if select.select([process.stdout], [], [], remaining)[0]:
            return process.stdout.readline()
    return ""


@contextmanager
def running(build, *args, timeout=60.0):
    """Run ``build``'s testbed with ``--port 0`` and ``args`` (a later --port wins); yields a Running,
    and stops the program with SIGTERM on leaving."""
    process = subprocess.Popen([build.testbed, "--port", "0", *map(str, args)], stdin=subprocess.DEVNULL,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=environment())
    line = _first_line(process, timeout)
    if " listening on " not in line:
        process.kill()
        _, stderr = process.communicate()
        raise AssertionError(f"the C testbed did not start ({line!r} on stdout, status {process.returncode}): {stderr}")
    host, _, port = line.split(" listening on ")[1].strip().rpartition(":")
    run = Running(process, (host, int(port)))
    try:
        yield run
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            stdout, run.stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            stdout, run.stderr = process.communicate()
        run.returncode = process.returncode
        run.stdout = [line, *stdout.splitlines()]
        for text in run.stdout:
            if text.startswith(STOPPED):
                run.counters = json.loads(text[len(STOPPED):])
