"""The compiled stepping core (native/core.c): the FMI calls and rows of blocks of points.

The Python loop of ``Master.run`` pays for every FMI call through ctypes and for the values
table it keeps in a dict: about 15 us a step of its own, more than the C++ masters' 2 to 3 us.
This module hands the same calls, in the same order, with the same arithmetic, to a small C
library (compiled with Zig's C compiler from the ``ziglang`` package on first use, and cached by
its source's digest), which runs a block of points between the places where Python must act:
the input signals are evaluated for the block before it, progress and Ctrl-C are taken between
blocks, and the rows of a block are formatted at once. What the core does not do, the Python
loop does, for the whole run (``reason_not``): real-time pacing, FMU state saved or restored,
String variables, table transformations, input signals of other types than Real.

The rows are the Python loop's to the bit (tests/test_core.py runs every scenario both ways).
"""
import ctypes
import hashlib
import os
import subprocess
import sys
import sysconfig
import tempfile
from ctypes import Structure, byref, c_double, c_int32, c_int64, c_void_p
from pathlib import Path

from .exchange import DISCARD
from .transformations import Affine

SOURCE = Path(__file__).resolve().parent / "native" / "core.c"
#: the flags: no fused multiply-add, so that every rounding is the one Python's arithmetic makes
FLAGS = ["-O2", "-shared", "-fPIC", "-ffp-contract=off", "-fno-fast-math"]
BLOCK = 200  # points per call of the core: the Python loop's progress interval
OP_SET, OP_GET, OP_STEP = range(3)
KIND_REAL, KIND_INTEGER, KIND_BOOLEAN, KIND_INTEGER64 = range(4)
_KINDS = {"Real": KIND_REAL, "Integer": KIND_INTEGER, "Boolean": KIND_BOOLEAN}


class _Op(Structure):
    _fields_ = [("code", c_int32), ("kind", c_int32), ("version", c_int32), ("n", c_int32),
                ("function", c_void_p), ("component", c_void_p), ("refs", c_void_p), ("slots", c_void_p),
                ("scale", c_void_p), ("shift", c_void_p), ("a", c_void_p), ("b", c_void_p), ("buffer", c_void_p),
                ("status_function", c_void_p), ("asks_status", c_void_p), ("terminate", c_void_p),
                ("event", c_void_p), ("early", c_void_p), ("reached", c_void_p)]


class _Stop(Structure):
    _fields_ = [("op", c_int32), ("status", c_int32), ("ended", c_int32), ("k", c_int64)]


_library = None
_unavailable = None


def _cache_folder():
    """Where the compiled core is kept: beside the FMU cache a user named, else the user's cache."""
    named = os.environ.get("GANTRY_CRANE_FMUS_CACHE")
    if named:
        return Path(named) / "native"
    import platformdirs
    return Path(platformdirs.user_cache_dir("gantry-crane-fmus", appauthor=False)) / "native"


def library():
    """The compiled core (a ctypes.CDLL), built on first use; None when it cannot be built
    (``unavailable()`` says why): the Python loop then runs everything."""
    global _library, _unavailable
    if _library is not None or _unavailable is not None:
        return _library
    source = SOURCE.read_bytes()
    digest = hashlib.sha256(source + " ".join(FLAGS).encode()).hexdigest()[:16]
    suffix = ".dll" if sys.platform == "win32" else ".dylib" if sys.platform == "darwin" else ".so"
    path = _cache_folder() / f"core-{sysconfig.get_platform()}-{digest}{suffix}"
    try:
        if not path.exists():
            _compile(path)
        _library = ctypes.CDLL(str(path))
    except (OSError, subprocess.CalledProcessError) as error:
        try:  # a cache that cannot be written: a copy of this process's own
            path = Path(tempfile.mkdtemp(prefix="cosim-core-")) / path.name
            _compile(path)
            _library = ctypes.CDLL(str(path))
        except (OSError, subprocess.CalledProcessError) as again:
            _unavailable = f"the stepping core could not be compiled ({error}; {again})"
            return None
    _library.core_run.restype = c_int32
    return _library


def _compile(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.name}.{os.getpid()}.part")
    subprocess.run([sys.executable, "-m", "ziglang", "cc", *FLAGS, "-o", str(partial), str(SOURCE)], check=True,
                   capture_output=True)
    os.replace(partial, path)  # two processes may compile at once: either copy is the same


def unavailable():
    """Why the core cannot be used on this machine, or None."""
    library()
    return _unavailable


def _address(function):
    return ctypes.cast(function, c_void_p).value


class Plan:
    """A master's run as the core's operations over one table of values."""

    def __init__(self, master):
        self.master = master
        self.slots = {}       # key -> (is an integer, index)
        self.keep = []        # every ctypes object the operations point into
        self.reals, self.integers = [], []
        units = master.units
        version = {name: 3 if unit.description.fmiVersion == "3.0" else 2 for name, unit in units.items()}
        for name, unit in units.items():
            for key, port in unit.exchange.outputs:
                self._slot(key, port.variable.type != "Real")
        for signal in master.system.signals:
            self._slot(signal.name, False)
        exchange_ops, step_ops, read_ops = [], [], []
        if master.algorithm == "gauss-seidel":
            for unit, action, bound in master._exchange:
                exchange_ops += self._ops(bound, OP_SET if action == master._write else OP_GET, version[unit.name])
        else:
            for name, unit in units.items():
                exchange_ops += self._ops(unit.exchange.write, OP_SET, version[name])
                read_ops += self._ops(unit.exchange.read, OP_GET, version[name])
        self.asks = {}
        for name, unit in units.items():
            step_ops.append(self._step_op(unit, version[name]))
        self.step_units = list(units.values())
        ops = exchange_ops + step_ops + read_ops
        self.ops = (_Op * len(ops))(*(op for op, _ in ops))
        self.op_names = [what for _, what in ops]
        self.split = len(exchange_ops)
        self.table_reals = (c_double * max(1, len(self.reals)))()
        self.table_integers = (c_int64 * max(1, len(self.integers)))()
        columns = master.columns()
        self.columns = (c_int32 * max(1, len(columns)))(*(self.slots[c][1] for c in columns))
        self.column_is_integer = (c_int32 * max(1, len(columns)))(*(self.slots[c][0] for c in columns))
        self.column_kinds = tuple(master.column_types()[c] for c in columns)
        self.width = 1 + len(columns)
        self.rows = (c_double * (self.width * (BLOCK + 1)))()
        signals = [s.name for s in master.system.signals]
        self.signals = signals
        self.signal_slots = (c_int32 * max(1, len(signals)))(*(self.slots[s][1] for s in signals))
        self.signal_values = (c_double * max(1, len(signals) * (BLOCK + 1)))()

    def _slot(self, key, integer):
        table = self.integers if integer else self.reals
        self.slots[key] = (int(integer), len(table))
        table.append(key)

    def _ops(self, bound, code, version):
        """The operations of a bound writer or reader (cosim.engine.exchange): one per group."""
        found = []
        for group in bound.groups:
            kind = KIND_INTEGER64 if group.kind == "Enumeration" and version == 3 else _KINDS.get(group.kind, KIND_INTEGER)
            slots = (c_int32 * len(group.keys))(*(self.slots[key][1] for key in group.keys))
            scale = (c_double * len(group.ports))(*(p.scale for p in group.ports))
            shift = (c_double * len(group.ports))(*(p.shift for p in group.ports))
            transforms = group.transforms or [None] * len(group.ports)
            a = b = None
            if group.kind == "Real" and any(t is not None for t in transforms):
                a = (c_double * len(transforms))(*(1.0 if t is None else t.a for t in transforms))
                b = (c_double * len(transforms))(*(0.0 if t is None else t.b for t in transforms))
            self.keep += [slots, scale, shift, a, b]
            op = _Op(code=code, kind=kind, version=version, n=len(group.keys), function=_address(group.call),
                     component=bound.component, refs=ctypes.addressof(group.refs), slots=ctypes.addressof(slots),
                     scale=ctypes.addressof(scale), shift=ctypes.addressof(shift),
                     a=ctypes.addressof(a) if a is not None else None, b=ctypes.addressof(b) if b is not None else None,
                     buffer=ctypes.addressof(group.values))
            found.append((op, group.name))
        return found

    def _step_op(self, unit, version):
        exchange = unit.exchange
        asks = c_int32(1 if exchange.says_when_it_ends else 0)
        self.asks[unit.name] = asks
        self.keep.append(asks)
        op = _Op(code=OP_STEP, version=version, function=_address(exchange._do_step), component=exchange.component,
                 asks_status=ctypes.addressof(asks))
        if version == 3:
            op.terminate, op.event = ctypes.addressof(exchange._terminate), ctypes.addressof(exchange._event)
            op.early, op.reached = ctypes.addressof(exchange._early), ctypes.addressof(exchange._reached)
        else:
            op.status_function = _address(exchange._boolean_status)
        return op, f"fmi{version}DoStep"

    # --- values between the core's table and the master's dict ---------------------------------
    def load(self, values):
        for key, (integer, index) in self.slots.items():
            if key in values:
                if integer:
                    self.table_integers[index] = int(values[key])
                else:
                    self.table_reals[index] = values[key]

    def values(self):
        kinds = self.master.column_types()
        found = {}
        for key, (integer, index) in self.slots.items():
            if integer:
                value = self.table_integers[index]
                found[key] = bool(value) if kinds.get(key) == "Boolean" else value
            else:
                found[key] = self.table_reals[index]
        return found

    def sync(self):
        """What the core learnt of the FMUs, back into their exchanges."""
        for unit in self.step_units:
            unit.exchange.says_when_it_ends = bool(self.asks[unit.name].value)


def reason_not(master, save_state, from_state):
    """Why the core cannot run this run (the Python loop then does), or None."""
    if master.real_time:
        return "real-time pacing"
    if save_state is not None or from_state is not None:
        return "FMU state saved or restored"
    for unit in master.units.values():
        for port, _, transform in unit.inputs:
            if port.variable.type == "String":
                return "String variables"
            if transform is not None and not isinstance(transform, Affine):
                return "table transformations"
        if any(port.variable.type == "String" for _, port in unit.outputs):
            return "String variables"
    families = master.column_types()
    if any(families.get(signal.name) != "Real" for signal in master.system.signals):
        return "input signals of other types than Real"
    return unavailable()


def run(master, recorder, steps, progress, interrupted, values):
    """The loop of ``Master.run`` from point 0 (initialized, ``values`` read), in blocks: returns
    when the run is done, an FMU ended it (``master.ended`` is set and the last row recorded,
    as the Python loop does) or raises the master's StepFailure."""
    plan = Plan(master)
    core = library()
    plan.load(values)
    h = master.system.step
    recorded, stop = c_int64(0), _Stop()
    columns = master.columns()
    write_rows = getattr(recorder, "write_rows", None)
    first = 0
    while first <= steps:
        last = min(steps, first + BLOCK - 1)
        if interrupted:
            raise KeyboardInterrupt
        for j, signal in enumerate(plan.signals):
            source = master.sources[signal]
            for k in range(first, last + 1):
                plan.signal_values[(k - first) * len(plan.signals) + j] = source(k * h)
        recorded.value = 0
        code = core.core_run(plan.ops, len(plan.ops), plan.split, c_int64(first), c_int64(last), c_int64(steps),
                             c_double(h), c_int64(master.output_every), plan.table_reals, plan.table_integers,
                             plan.signal_values, plan.signal_slots, len(plan.signals), plan.columns,
                             plan.column_is_integer, len(columns), plan.rows, byref(recorded), byref(stop))
        if recorder is not None and recorded.value:
            _emit(plan, recorder, write_rows, recorded.value)
        plan.sync()
        if code:
            values.clear()
            values.update(plan.values())
            _stopped(master, plan, stop, values, columns, recorder, h)
            return
        if progress is not None and last < steps:
            progress((last + 1) / steps)  # the Python loop reports at every 200th point
        first = last + 1


def _emit(plan, recorder, write_rows, count):
    rows = memoryview(plan.rows).cast("B").cast("d")[:count * plan.width]
    if write_rows is not None:
        write_rows(rows, plan.width, plan.column_kinds)
        return
    kinds, width = plan.column_kinds, plan.width
    if all(kind == "Real" for kind in kinds):  # the common case: the row's floats as they are
        for start in range(0, count * width, width):
            recorder(rows[start], rows[start + 1:start + width].tolist())
        return
    for r in range(count):
        row = rows[r * width:(r + 1) * width]
        recorder(row[0], [bool(v) if kind == "Boolean" else int(v) if kind != "Real" else v
                          for v, kind in zip(row[1:], kinds)])


def _stopped(master, plan, stop, values, columns, recorder, h):
    """An FMU ended the run, or a call failed: what the Python loop does then."""
    k, t = stop.k, stop.k * h
    index = stop.op
    if index >= plan.split and index < plan.split + len(plan.step_units):
        unit = plan.step_units[index - plan.split]
        if stop.ended:
            master.ended = (unit.name, t + h)
        elif stop.status == DISCARD:
            master.ended = master._discarded(unit, k, t)
        else:
            raise master._failure(unit, plan.op_names[index], stop.status, k, t)
        master._end_early(values, columns, recorder, k)
        return
    unit = _unit_of(master, plan, index)
    point = k + 1 if index >= plan.split else k  # a Jacobi read after the step belongs to the next point
    raise master._failure(unit, plan.op_names[index], stop.status, point, point * h)


def _unit_of(master, plan, index):
    op = plan.ops[index]
    return next(unit for unit in master.units.values() if unit.exchange.component == op.component)

