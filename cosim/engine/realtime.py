"""Real time: pacing communication points to the wall clock, and what a real-time process asks
of the operating system. docs/real-time.md says why each measure is there and what it gives.

``Pacer`` waits for the deadline of each point (origin + t_k on a monotonic clock) and keeps
the bookkeeping: the lateness of every point (how long after its deadline its exchange starts),
the overruns (points later than half a step) and why each was late (the previous point's work
ran past the deadline, or the process woke late). The clock and the sleep are parameters, so the
logic can be tested with a clock the test controls.

``prepare_process`` applies the measures that belong to a whole process, for the master and for
``crane-testbed`` alike: a real-time scheduling class, a core of its own, locked memory. Each is
asked for and, where the OS refuses it, a warning says why and the run goes on without it.
"""
import ctypes
import ctypes.util
import gc
import math
import os
import sys
import time
from dataclasses import dataclass, field

OVERRUN_ACTIONS = ("warn", "abort")
#: a point is an overrun when its exchange starts more than this share of a step after its
#: deadline: closer to the next deadline than to its own. Smaller lateness is jitter, reported
#: as the 99th percentile and the maximum.
OVERRUN_TOLERANCE = 0.5
SPIN = 0.0005  # [s] of each wait spent spinning rather than sleeping
PRIORITY = 50  # SCHED_FIFO priority (1 to 99): above every normal task, below the kernel's own threads
_MCL_CURRENT, _MCL_FUTURE = 1, 2


class Late(RuntimeError):
    """A point started later than the overrun tolerance, with ``on_overrun = "abort"``."""

    def __init__(self, message, step, time):
        super().__init__(message)
        self.step = step
        self.time = time


@dataclass
class RealTime:
    """How a real-time run is paced and what it asks of the operating system.

    Parameters
    ----------
    on_overrun : str
        "warn" (a line on stderr at the first overrun, then a count) or "abort" (the run stops
        at the first overrun, its rows kept).
    priority : bool
        Run the loop in the real-time scheduling class SCHED_FIFO (priority ``PRIORITY``).
    cpu : int or None
        Pin the process to this core for the run.
    lock_memory : bool
        Lock the process's memory after set-up (mlockall), so that no page fault lands in the loop.
    pause_collector : bool
        Collect, freeze and disable Python's garbage collector for the loop (on by default).
    spin : float
        The last part of each wait [s] spent spinning on the clock instead of sleeping.
    clock, sleep : callables
        The monotonic clock [s] and the sleep [s]; a test passes its own.
    """

    on_overrun: str = "warn"
    priority: bool = False
    cpu: int = None
    lock_memory: bool = False
    pause_collector: bool = True
    spin: float = SPIN
    clock: object = field(default=time.monotonic, repr=False)
    sleep: object = field(default=time.sleep, repr=False)

    def check(self):
        """The problems of these settings (a list of messages, empty when they are valid)."""
        problems = []
        if self.on_overrun not in OVERRUN_ACTIONS:
            problems.append(f"on_overrun {self.on_overrun!r} is not one of {', '.join(OVERRUN_ACTIONS)}")
        if self.cpu is not None:
            problems.extend(cpu_problems(self.cpu))
        if not (isinstance(self.spin, (int, float)) and 0.0 <= self.spin < math.inf):
            problems.append(f"spin {self.spin!r}: expected a time >= 0 s")
        return problems


def cpu_problems(cpu):
    """Why ``cpu`` cannot be a core to pin this process to (a list, empty when it can)."""
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    if allowed is None:
        return [f"--cpu {cpu}: this operating system does not let a process choose its core"]
    if isinstance(cpu, bool) or not isinstance(cpu, int) or cpu not in allowed:
        return [f"--cpu {cpu!r}: this process may run on cores {', '.join(map(str, allowed))}; choose one of them"]
    return []


def prepare_process(priority=False, cpu=None, lock_memory=False):
    """Apply the process measures; returns (what to restore, the warnings of those refused)."""
    restore, warnings = {}, []
    if cpu is not None:
        restore["affinity"] = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {cpu})
    if priority:
        try:
            restore["scheduler"] = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
        except (AttributeError, OSError) as error:
            restore.pop("scheduler", None)
            warnings.append(f"--priority: the real-time scheduling class SCHED_FIFO was refused "
                            f"({getattr(error, 'strerror', None) or error}); it needs root, CAP_SYS_NICE or an "
                            "rtprio limit (ulimit -r, /etc/security/limits.conf); the run goes on at normal priority")
    if lock_memory:
        problem = _mlockall()
        if problem:
            warnings.append(f"--lock-memory: mlockall was refused ({problem}); it needs root, CAP_IPC_LOCK or a "
                            "memlock limit above the process's size (ulimit -l); the run goes on with pageable memory")
        else:
            restore["memory"] = True
    return restore, warnings


def restore_process(restore):
    """Undo what ``prepare_process`` did (its first result)."""
    if "memory" in restore:
        _libc().munlockall()
    if "scheduler" in restore:
        policy, param = restore["scheduler"]
        os.sched_setscheduler(0, policy, param)
    if "affinity" in restore:
        os.sched_setaffinity(0, restore["affinity"])


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def _mlockall():
    """Lock the current and future pages of the process; None, or why it was refused."""
    try:
        libc = _libc()
    except OSError as error:
        return str(error)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        return os.strerror(ctypes.get_errno())
    return None


def _usage():
    """(page faults, involuntary context switches) of the process so far; (0, 0) where the OS
    does not count them (Windows has no ``resource``)."""
    try:
        import resource
    except ImportError:
        return 0, 0
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_minflt + usage.ru_majflt, usage.ru_nivcsw


def _warn(text):
    print(f"crane-cosim: {text}", file=sys.stderr)


class Pacer:
    """Paces the communication points of a run of step ``step`` [s] (see the module docstring).

    Use: ``begin()`` after set-up, ``wait(k, t)`` at every point (it returns the point's
    lateness [s]), ``end()`` after the loop, ``figures()`` for metrics.json.
    """

    def __init__(self, step, settings=None, warn=_warn):
        self.step = step
        self.settings = settings or RealTime()
        self.warn = warn
        self.lateness = []  # [s] per point
        self.work = []      # [s] from the end of each wait to the start of the next: the point's work
        self.from_work = 0  # overruns whose previous point's work ended after the deadline
        self._woke = None
        self.origin = None
        self.usage = None  # (page faults, involuntary context switches) of the loop, after end()
        self._restore = {}
        self._start = None

    def begin(self):
        """After set-up, before the first point: the process measures, the collector, the clock."""
        s = self.settings
        self._restore, warnings = prepare_process(s.priority, s.cpu, s.lock_memory)
        for text in warnings:
            self.warn(text)
        if s.pause_collector:
            # what set-up left is collected now, the rest frozen out of later collections, and
            # the collector paused: no collection can land inside the loop
            gc.collect()
            gc.freeze()
            gc.disable()
        self._start = _usage()
        self.origin = s.clock()

    def end(self):
        """After the loop, also when it failed: the collector and the process as they were."""
        if self._start is not None:
            self.usage = tuple(now - then for now, then in zip(_usage(), self._start))
        if self.settings.pause_collector:
            gc.unfreeze()
            gc.enable()
        restore_process(self._restore)
        self._restore = {}

    def wait(self, k, t):
        """Wait for the deadline of point k at time t [s]; returns how late the point starts [s].

        It sleeps until ``spin`` before the deadline and spins for the rest: a plain sleep
        overshoots by up to a millisecond on a loaded machine, a fifth of a 5 ms step.
        """
        clock, spin = self.settings.clock, self.settings.spin
        deadline = self.origin + t
        ready = clock()
        if self._woke is not None:
            self.work.append(ready - self._woke)
        if ready - deadline > OVERRUN_TOLERANCE * self.step:
            self.from_work += 1
        pause = deadline - ready
        if pause > spin:
            self.settings.sleep(pause - spin)
        now = clock()
        while now < deadline:
            now = clock()
        lateness = now - deadline if now > deadline else 0.0
        self._woke = now
        self.lateness.append(lateness)
        if lateness > OVERRUN_TOLERANCE * self.step:
            self._overrun(k, t, lateness)
        return lateness

    def _overrun(self, k, t, lateness):
        text = f"point {k} (t = {t:.6g} s) started {lateness * 1000:.2f} ms after its deadline"
        if self.settings.on_overrun == "abort":
            raise Late(f"real time: {text}, more than {OVERRUN_TOLERANCE:.0%} of the {self.step * 1000:g} ms step", k, t)
        limit = OVERRUN_TOLERANCE * self.step
        if sum(1 for late in self.lateness if late > limit) == 1:
            self.warn(f"real time: {text}; further overruns are counted in metrics.json")

    def figures(self):
        """The real-time figures of metrics.json [s]: the overruns, the 99th percentile and the
        maximum of the lateness; how many overruns came from work that ran past the deadline,
        and the 99th percentile and maximum of the work of a point (the FMUs' calls, the
        testbed's answer); the page faults and involuntary context switches of the loop."""
        if not self.lateness:
            return None
        limit = OVERRUN_TOLERANCE * self.step
        faults, switches = self.usage or (None, None)
        late = sorted(self.lateness)
        work = sorted(self.work) or [0.0]
        return {"overruns": sum(1 for x in late if x > limit), "lateness_p99": _p99(late), "lateness_max": late[-1],
                "overrun_tolerance": limit, "overruns_from_work": self.from_work, "work_p99": _p99(work),
                "work_max": work[-1], "page_faults": faults, "involuntary_switches": switches}


def _p99(ordered):
    """The 99th percentile of sorted values (nearest rank)."""
    return ordered[min(len(ordered) - 1, int(math.ceil(0.99 * len(ordered))) - 1)]
