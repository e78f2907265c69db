"""No host crashes at exit: under valgrind (memcheck), a Python process that simulates each of our
FMUs with fmpy and exits, and the C importer through its exit, make no invalid read, write or free
in our libraries or in pythonfmu's (pythonfmu3's) export library.

Before the exit guard (fmu_framework/native/runtime/exit_guard.c), every such exit read freed memory in
pythonfmu's finalizePythonInterpreter (the block freed by the library's own static destructor,
allocated in pythonfmu::createInstance): the cause of the rare "corrupted double-linked list"
abort of `fmpy simulate`. PYTHONMALLOC=malloc makes CPython use malloc, so that valgrind sees its
blocks instead of reporting its own allocator's reads."""
import os
import re
import shutil
import subprocess
import sys
import textwrap

import pytest
from fmpy import extract, read_model_description

from conftest import c_host_environment
from host_torture import VALGRIND_OPTIONS

VALGRIND = shutil.which("valgrind")
pytestmark = pytest.mark.skipif(VALGRIND is None, reason="valgrind is not installed (Debian: apt-get install valgrind)")

#: an error block of memcheck's report starts with one of these
ERRORS = re.compile(r"^==\d+== (Invalid (read|write|free\(\) / delete / delete\[\] / realloc\(\))|"
                    r"Mismatched free\(\) / delete / delete \[\])")
#: the libraries this project ships in an FMU: the status layers (one per model) and pythonfmu's
OURS = re.compile(r"\(in [^)]*/binaries/[^/)]+/[^/)]+\.so\)")
#: fmpy's simulation of every FMU, one after another in one process; the bridge talks to an
#: emulator in a thread of the same process, with timeouts long enough for valgrind's pace
DRIVER = textwrap.dedent("""
    import sys, threading
    from fmpy import simulate_fmu
    from testbed.emulator import Emulator
    for path in sys.argv[1:]:
        start = {}
        if path.endswith("CraneTestbed.fmu"):
            server = Emulator()
            threading.Thread(target=server.serve, daemon=True).start()
            start = {"port": server.address[1], "timeout": 60.0, "retries": 3}
        simulate_fmu(path, stop_time=0.02, step_size=0.005, start_values=start)
        print("simulated", path, flush=True)
""")


def _valgrind(arguments, env):
    """Runs ``arguments`` under memcheck; returns (the process, its report)."""
    command = [VALGRIND, *VALGRIND_OPTIONS, *arguments]
    # a guard against a hang only: valgrind runs the process 20 to 50 times slower
    done = subprocess.run(command, capture_output=True, text=True, env={**env, "PYTHONMALLOC": "malloc"},
                          timeout=3600)
    return done, done.stderr


def _own_lines(report):
    """What the process itself wrote to stderr (a traceback, a log), without valgrind's lines."""
    return "\n".join(line for line in report.splitlines() if not re.match(r"^==\d+==", line))[-3000:]


def _our_errors(report):
    """The memcheck error blocks with a frame (of the access, or of the block's allocation or
    release) in a library of ours or pythonfmu's."""
    found, block = [], None
    for line in report.splitlines() + [""]:
        if ERRORS.match(line):
            block = [line]
        elif block is not None and re.match(r"^==\d+== +(at|by|Address|Block) ", line):
            block.append(line)
        elif block is not None:
            if any(OURS.search(frame) for frame in block[1:]):
                found.append("\n".join(block))
            block = None
    return found


def test_a_python_host_that_simulates_every_fmu_exits_cleanly(fmus, fmus3):
    """Every FMU of both FMI versions in one process (valgrind's start of Python and fmpy, a
    quarter of the test's time, once)."""
    paths = [str(models[name]) for models in (fmus, fmus3) for name in sorted(models)]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "LD_PRELOAD")}
    done, report = _valgrind([sys.executable, "-c", DRIVER, *paths], env)
    assert done.returncode == 0, _own_lines(report)
    assert done.stdout.count("simulated ") == len(paths), done.stdout
    assert "ERROR SUMMARY" in report, report[-2000:]
    problems = _our_errors(report)
    assert not problems, "\n\n".join(problems)[:6000]


def test_the_c_host_exits_cleanly(fmus, c_host):
    folders = {model: extract(fmus[model]) for model in ("CranePlant", "CraneController")}
    names = ("x", "x_dot", "theta", "theta_dot")
    plant, controller = ({v.name: v.valueReference for v in read_model_description(fmus[m]).modelVariables}
                         for m in folders)
    guid = {model: read_model_description(fmus[model]).guid for model in folders}
    arguments = [str(c_host), "loop", "20", "0.005", folders["CranePlant"], "CranePlant", guid["CranePlant"],
                 folders["CraneController"], "CraneController", guid["CraneController"],
                 *(str(plant[n]) for n in names), *(str(controller[n]) for n in names), str(controller["F_a"]),
                 str(plant["F_a"])]
    done, report = _valgrind(arguments, c_host_environment(GANTRY_CRANE_FMUS_PYTHON=None))
    assert done.returncode == 0, _own_lines(report)
    assert len(done.stdout.splitlines()) == 22, done.stdout[-2000:]  # the header, t_0 ... t_20
    problems = _our_errors(report)
    assert not problems, "\n\n".join(problems)[:6000]


def test_the_error_filter_finds_the_use_after_free_it_was_written_for():
    """The report of the bug as valgrind gave it before the guard: the filter must flag it, and
    pass over the loader's own word-sized reads (strncmp in ld.so), which are not ours."""
    report = textwrap.dedent("""\
        ==1== Invalid read of size 8
        ==1==    at 0x4023C6C: strncmp (strcmp-sse2.S:160)
        ==1==    by 0x4004BEE: is_dst (dl-load.c:216)
        ==1==  Address 0x5c2f091 is 1 bytes inside a block of size 8 alloc'd
        ==1==    at 0x48417B4: malloc (in /usr/libexec/valgrind/vgpreload_memcheck-amd64-linux.so)
        ==1==    by 0x4023A5A: strdup (strdup.c:42)
        ==1==
        ==1== Invalid read of size 4
        ==1==    at 0x9F87865: finalizePythonInterpreter (in /tmp/tmpy_01kyk7/binaries/linux64/pythonfmu-export.so)
        ==1==    by 0x4001129: _dl_call_fini (dl-call_fini.c:43)
        ==1==  Address 0x6778048 is 8 bytes inside a block of size 128 free'd
        ==1==    at 0x484499B: operator delete(void*, unsigned long) (in /usr/libexec/valgrind/vgpreload_memcheck-amd64-linux.so)
        ==1==    by 0x4E5355C: __run_exit_handlers (exit.c:116)
        ==1==  Block was alloc'd at
        ==1==    at 0x4841F2F: operator new(unsigned long) (in /usr/libexec/valgrind/vgpreload_memcheck-amd64-linux.so)
        ==1==    by 0x9F87B79: pythonfmu::createInstance(pythonfmu::fmu_data) (in /tmp/tmpy_01kyk7/binaries/linux64/pythonfmu-export.so)
        ==1==
        """)
    found = _our_errors(report)
    assert len(found) == 1 and "finalizePythonInterpreter" in found[0]
