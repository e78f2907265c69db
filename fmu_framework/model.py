"""The base class of the project's models: every call of an importer checked, once for both FMI versions.

A model subclass declares ``VARIABLES`` (see ``variables.Variable``) and implements
``compute_outputs`` and, if it has dynamics, ``start`` and ``step``; a model with continuous
states for model exchange also names them in ``STATES``, keeps them in ``self.state`` and gives
their derivative in ``rates``. This class does the FMI side once for all models and both
versions: it checks each value the importer sets (type, causality, variability in the current
mode, finiteness, the declared range) and refuses a bad one with a log line at status error,
which the native status layer turns into fmi2Error or fmi3Error. A step that cannot be computed
is answered with Discard. The order of the calls themselves is checked by the status layers
(native/layers/status_layer.c, native/layers/status_layer3.c) before they get here.

The model classes subclass this one alone and know no FMI version. The FMU's class is a model
class joined with one version's slave, ``fmi2.Fmi2Slave`` or ``fmi3.Fmi3Slave``, which supply
the version's names (``FMI``, ``FMI_TYPES``, ``SLAVE_SNAPSHOT``: what the slave adds to the FMU
state), ``register``, ``log_status`` and the calls that
pythonfmu or pythonfmu3 makes.
"""

import json
import operator
import sys
import threading
import weakref

#: the value reference through which the status layer reads and writes a model's FMU state (a
#: String: ``Model.snapshot``'s text); no modelDescription declares it, and the layers refuse an
#: importer that uses it
STATE_REFERENCE = 4294967280


def is_state_reference(references):
    """Whether a call's value references are STATE_REFERENCE alone (pythonfmu hands a uint32
    value reference over as a C int, so it arrives negative)."""
    return len(references) == 1 and references[0] % 2**32 == STATE_REFERENCE

#: modes of the FMI state machines in which each variability may be set (FMI 2.0.4 table 3,
#: FMI 3.0 section 2.3.3): "step" is co-simulation's step mode, "event" and "continuous" model
#: exchange's event and continuous-time modes
_SETTABLE = {
    "fixed": ("instantiated", "initialization"),
    "tunable": ("instantiated", "initialization", "step", "event"),
    "continuous": ("instantiated", "initialization", "step", "event", "continuous"),
    "discrete": ("instantiated", "initialization", "step", "event"),
}


class Refused(ValueError):
    """An importer's call or value that the model refuses (answered with fmi2Error)."""


class StepFailed(ArithmeticError):
    """A step that cannot be computed (answered with fmi2Discard)."""


class Model:
    """A model driven by a ``VARIABLES`` declaration, for either FMI version's slave."""

    VARIABLES = ()
    STATES = ()        # names of the continuous states, in order, for model exchange
    #: what besides the variables and the mode determines the model's future (FMU state): the
    #: names of its attributes (numbers, strings, None and tuples of them); None for a model
    #: whose state cannot be saved, which says why in NO_SNAPSHOT
    SNAPSHOT = ()
    NO_SNAPSHOT = ""
    STEP_SIZE = 0.005  # the paper's control period [s], the DefaultExperiment's step
    STOP_TIME = 20.0   # the paper's run length [s]
    #: each instance, as it is made, for the status layer, which calls its getter, setter and
    #: do_step itself (native/layers/model_calls.c): the thread's identity -> a weak reference,
    #: taken by the layer once pythonfmu's instantiation (or reset) on that thread returns
    _made = {}

    def __init_subclass__(cls, **kwargs):
        """A variable is an attribute of the instance: its name must not hide a method."""
        super().__init_subclass__(**kwargs)
        for variable in cls.VARIABLES:
            if callable(getattr(cls, variable.name, None)):
                raise TypeError(f"{cls.__name__}: variable {variable.name!r} would hide the method "
                                f"{cls.__name__}.{variable.name}; name it otherwise")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = "instantiated"
        self._by_reference = {}
        self._stale = True
        self._plans = {}  # see _read and _write
        for variable in self.VARIABLES:
            if variable.causality != "output":
                setattr(self, variable.name, variable.start)
            else:
                setattr(self, variable.name, {"Real": 0.0, "Integer": 0}.get(variable.kind, variable.start))
            self._by_reference[self.register(variable)] = variable
        Model._made[threading.get_ident()] = weakref.ref(self)

    # --- what a model implements -------------------------------------------------------------
    def compute_outputs(self):
        """Set every output attribute from the current inputs, parameters and state."""
        raise NotImplementedError

    def start(self):
        """Called when initialization ends: take the initial state from the parameters."""

    def step(self, current_time, step_size):
        """Advance the model over [current_time, current_time + step_size] [s] (raise StepFailed)."""

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        """The experiment's start time [s], before initialization (a model of time overrides it)."""

    def rates(self, state):
        """The time derivative of the continuous states ``STATES`` (model exchange), a tuple."""
        raise NotImplementedError

    def event_update(self):
        """At an event of model exchange: apply what waits for one; True if the states jumped."""
        return False

    # --- the FMU state ------------------------------------------------------------------------
    def snapshot(self):
        """The model's FMU state as JSON text: every variable's value, the ``SNAPSHOT``
        attributes, the mode and whether the outputs are to be computed. Floats are written as
        repr, so a restored model continues bit for bit."""
        if self.SNAPSHOT is None:
            raise Refused(self.NO_SNAPSHOT)
        return self.text_of(self._capture())

    def _kept(self):
        """The names of what an FMU state holds, the variables first, and a getter of their values
        from the instance's __dict__, where each is an attribute of its own."""
        kept = type(self).__dict__.get("_KEPT")
        if kept is None:
            names = (*(v.name for v in self.VARIABLES), *self.SNAPSHOT, *self.SLAVE_SNAPSHOT)
            # a state is put back into the instance's __dict__ (``_put``): no name may be a property
            managed = [name for name in names for cls in type(self).__mro__ if hasattr(cls.__dict__.get(name), "__set__")]
            if managed:
                raise TypeError(f"{type(self).__name__}: {', '.join(managed)} of its FMU state is managed by its class "
                                "(a property or another descriptor); an FMU state keeps plain attributes")
            kept = type(self)._KEPT = (names, operator.itemgetter(*names))
        return kept

    def _put(self, values):
        """Put the values of what an FMU state holds (``_kept``'s order) back into the instance."""
        self.__dict__.update(zip(self._kept()[0], values))

    def _capture(self):
        try:
            values = self._kept()[1](self.__dict__)
        except KeyError as missing:
            raise Refused(f"{missing.args[0]} of its FMU state is not set") from None
        if not _immutable(values[len(self.VARIABLES):]):
            raise Refused(f"an attribute of {', '.join(self.SNAPSHOT)} holds a value that can change in place; "
                          "an FMU state keeps only numbers, texts, None and tuples of them")
        return self.mode, self._stale, values

    def text_of(self, captured):
        """``snapshot``'s text of a state ``captured`` (``captured``)."""
        mode, stale, values = captured
        names, count = self._kept()[0], len(self.VARIABLES)
        return json.dumps({"model": type(self).__name__, "mode": mode, "stale": stale,
                           "variables": dict(zip(names[:count], values[:count])),
                           "attributes": {name: _encoded(value) for name, value in zip(names[count:], values[count:])}},
                          separators=(",", ":"))

    def captured(self, function):
        """The FMU state in memory, for the status layer's ``function`` (fmi2GetFMUstate ...) to
        hold (native/layers/model_calls.c): the values ``snapshot`` writes, as they are. They are
        numbers, texts, None and tuples, which nothing changes in place, so the layer keeps them
        without a copy and ``applied`` takes them back without parsing or checking them again:
        the same values a restore of the snapshot's text gives, to the bit. None, and a refusal
        logged, where the model cannot save its state."""
        try:
            if self.SNAPSHOT is None:
                raise Refused(self.NO_SNAPSHOT)
            return self._capture()
        except Refused as refusal:
            self.refuse(f"{function}: {refusal}")
            return None

    def native_state(self):
        """What an FMU state in memory holds, for the status layer to take and give back itself
        (native/layers/model_calls.c) as ``captured`` and ``applied`` do: (the names in
        ``captured``'s order, the index of the first that is not a variable), the values being the
        instance's own attributes in its __dict__. None where the model cannot save its state."""
        if self.SNAPSHOT is None:
            return None
        return tuple(sys.intern(name) for name in self._kept()[0]), len(self.VARIABLES)

    def applied(self, captured):
        """Take back a state ``captured`` (by an instance of this FMU)."""
        mode, stale, values = captured
        self._put(values)
        self.mode, self._stale = mode, stale

    def restore(self, text):
        """Take the FMU state of ``snapshot``'s text. The status layer has checked that the bytes
        are this model's and build's, unchanged (CRC-32); the text is still checked whole before
        anything is applied, since a state from someone else can be made with a right CRC: every
        variable of its kind (a Real a float, an Integer an int, a Boolean a bool, a String a
        str, an Enumeration one of its items), a parameter or input as a set would take it, the
        attributes of ``SNAPSHOT``'s kinds, a mode of the state machine."""
        if self.SNAPSHOT is None:
            raise Refused(self.NO_SNAPSHOT)
        try:
            state = json.loads(text)
        except ValueError as error:
            raise Refused(f"the FMU state's model text is not JSON ({error})") from None
        if not isinstance(state, dict) or set(state) != set(_SNAPSHOT_KEYS):
            raise Refused(f"the FMU state's model text is not a snapshot of a model: expected an object of "
                          f"{', '.join(_SNAPSHOT_KEYS)}, got {_excerpt(state)}")
        if state["model"] != type(self).__name__:
            raise Refused(f"the FMU state is {_excerpt(state['model'])}'s, not {type(self).__name__}'s")
        variables, attributes = state["variables"], state["attributes"]
        names = [v.name for v in self.VARIABLES]
        if not isinstance(variables, dict) or set(variables) != set(names):
            raise Refused(f"the FMU state's variables are not {type(self).__name__}'s: expected an object of "
                          f"{', '.join(names)}, got {_excerpt(variables)}")
        for variable in self.VARIABLES:
            problem = _restored_problem(variable, variables[variable.name])
            if problem:
                raise Refused(f"the FMU state gives {problem}")
        kept = (*self.SNAPSHOT, *self.SLAVE_SNAPSHOT)
        if not isinstance(attributes, dict) or set(attributes) != set(kept):
            raise Refused(f"the FMU state's attributes are not {type(self).__name__}'s: expected an object of "
                          f"{', '.join(kept) or 'none'}, got {_excerpt(attributes)}")
        for name in kept:
            if not _restorable(attributes[name]):
                raise Refused(f"the FMU state gives the attribute {name} the value {_excerpt(attributes[name])}; "
                              "expected a number, a text, null or {\"tuple\": [...]} of them")
        if state["mode"] not in MODES or not isinstance(state["stale"], bool):
            raise Refused(f"the FMU state gives the mode {_excerpt(state['mode'])} and stale "
                          f"{_excerpt(state['stale'])}; expected one of {', '.join(MODES)} and true or false")
        self._put((*(variables[v.name] for v in self.VARIABLES), *(_decoded(attributes[name]) for name in kept)))
        self.mode, self._stale = state["mode"], state["stale"]

    def offered_state(self, function):
        """``snapshot`` for the status layer's ``function`` (fmi2GetFMUstate ...); "" and a
        refusal where the model cannot save its state."""
        try:
            return self.snapshot()
        except Refused as refusal:
            self.refuse(f"{function}: {refusal}")
            return ""

    def taken_state(self, function, text):
        """``restore`` for the status layer's ``function``, a refusal logged where it cannot."""
        try:
            self.restore(text)
        except Refused as refusal:
            self.refuse(f"{function}: {refusal}")

    # --- the FMI side -------------------------------------------------------------------------
    def refuse(self, message):
        """Log a refusal; the status layer answers the current call with Error."""
        self.log_status(f"{self.modelName} '{self.instance_name}': {message}", "error")

    def enter_initialization_mode(self):
        self.mode = "initialization"

    def exit_initialization_mode(self):
        try:
            self.start()
        except Refused as refusal:  # the instance stays in initialization mode, as the status layer does
            self.refuse(str(refusal))
            return
        self.mode = "step"
        self._stale = True

    def terminate(self):
        self.mode = "terminated"

    def advance(self, current_time, step_size):
        """One communication step [s]; False if it cannot be computed (logged at discard)."""
        # the status layer forwards a step only in step mode, starting where the last one ended,
        # with a finite step size > 0
        try:
            self.step(current_time, step_size)
        except StepFailed as failure:
            self.log_status(f"{self.modelName} '{self.instance_name}': step from t = {current_time:.6g} s "
                            f"over {step_size:g} s cannot be computed: {failure}", "discard")
            return False
        except Refused as refusal:
            self.refuse(str(refusal))
        self._stale = True
        return True

    def _variable(self, reference, fmi_type):
        variable = self._by_reference.get(reference)
        if variable is None:
            raise Refused(f"value reference {reference} is unknown; this model's value references are "
                          f"{min(self._by_reference)} to {max(self._by_reference)}")
        if self.FMI_TYPES[variable.kind] != fmi_type:
            raise Refused(f"{variable.name} (value reference {reference}) is of type "
                          f"{self.FMI_TYPES[variable.kind]}, not {fmi_type}")
        return variable

    # An importer asks for the same value references at every step. The checks that depend on
    # the references alone (known, of the right type, settable in this mode) are therefore done
    # once per list of references and the answer kept as a plan: for a get, a getter of the
    # attributes; for a set, the attribute names and each value's bounds. A call with a plan only
    # converts and compares its values; a refused value takes the checked path, which logs it.
    # Enumerations and Strings, whose checks are not a range, always take the checked path. The
    # status layer carries out the plans of Reals itself, without calling into these methods
    # (``native_plan``): the same attributes read and written, the same comparisons.
    def _read(self, references, fmi_type, convert):
        if self._stale:
            self.compute_outputs()
            self._stale = False
        plan = self._plans.get((fmi_type, *references))
        if plan is None:
            return self._read_checked(references, fmi_type, convert)
        return list(map(convert, plan[0](self)))

    def _read_checked(self, references, fmi_type, convert):
        values, plan = [], []
        for reference in references:
            try:
                variable = self._variable(reference, fmi_type)
            except Refused as refusal:
                self.refuse(f"{self.FMI}Get{fmi_type}: {refusal}")
                values.append(convert(0))
                plan = None
                continue
            values.append(convert(self._fetch(variable)))
            if plan is not None and variable.kind != "Enumeration":
                plan.append(variable.name)
            else:
                plan = None
        if plan:
            # attrgetter of one name gives the value itself, of several a tuple
            single = operator.attrgetter(*plan)
            getter = single if len(plan) > 1 else lambda model: (single(model),)
            self._plans[(fmi_type, *references)] = (getter, tuple(plan))
        return values

    def _write(self, references, values, fmi_type, convert):
        plan = self._plans.get((fmi_type, self.mode, *references))
        if plan is None:
            return self._write_checked(references, values, fmi_type, convert)
        names, lows, highs = plan
        converted = list(map(convert, values))
        for low, value, high in zip(lows, converted, highs):
            if not low <= value <= high:
                return self._write_checked(references, values, fmi_type, convert)
        for name, value in zip(names, converted):
            setattr(self, name, value)
        self._stale = True

    def _write_checked(self, references, values, fmi_type, convert):
        plan = []
        for reference, value in zip(references, values):
            try:
                variable = self._settable(reference, fmi_type)
            except Refused as refusal:
                self.refuse(f"{self.FMI}Set{fmi_type}: {refusal}")
                plan = None
                continue
            if plan is not None and variable.kind not in ("Enumeration", "String"):
                plan.append(variable)
            else:
                plan = None
            value = convert(value)
            problem = variable.problem(value)
            if problem:
                self.refuse(f"{self.FMI}Set{fmi_type}: {problem}")
                continue
            self._store(variable, value)
            self._stale = True
        if plan:
            self._plans[(fmi_type, self.mode, *references)] = ([v.name for v in plan], *zip(*map(_bounds, plan)))

    def native_plan(self, access, references):
        """The plan of a get (``access`` "get") or a set ("set") of Reals (Float64s) with
        ``references`` in the current mode, once this instance has made one, for the status layer
        to carry out itself (native/layers/model_calls.c): a get's attribute names; a set's (mode,
        names, lows, highs), its bounds floats. None where the call has no plan (it takes the
        checked path every time) or a bound is an integer that a float does not hold exactly."""
        fmi_type = self.FMI_TYPES["Real"]
        if access == "get":
            plan = self._plans.get((fmi_type, *references))
            return None if plan is None else plan[1]
        plan = self._plans.get((fmi_type, self.mode, *references))
        if plan is None:
            return None
        names, lows, highs = plan
        if not all(type(bound) is float or abs(bound) <= 2**53 for bound in (*lows, *highs)):
            return None
        return self.mode, tuple(names), tuple(map(float, lows)), tuple(map(float, highs))

    def _settable(self, reference, fmi_type):
        variable = self._variable(reference, fmi_type)
        if variable.causality == "output":
            raise Refused(f"{variable.name} is an output; it cannot be set")
        if self.mode not in _SETTABLE[variable.variability]:
            raise Refused(f"{variable.name} is a {variable.variability} {variable.causality}; "
                          f"it can be set in {' or '.join(_SETTABLE[variable.variability])} "
                          f"mode, not in {self.mode} mode")
        return variable

    def _fetch(self, variable):
        value = getattr(self, variable.name)
        return variable.items.index(value) + 1 if variable.kind == "Enumeration" else value

    def _store(self, variable, value):
        setattr(self, variable.name, variable.items[value - 1] if variable.kind == "Enumeration" else value)


#: the keys of ``Model.snapshot``'s text, and the modes a model can be in (fmi3.MODES among them)
_SNAPSHOT_KEYS = ("model", "mode", "stale", "variables", "attributes")
MODES = ("instantiated", "initialization", "step", "event", "continuous", "terminated")
#: the Python type of each kind's value in a snapshot (an Enumeration is held by its item name)
_TYPES = {"Real": float, "Integer": int, "Boolean": bool, "String": str, "Enumeration": str}


def _bounds(variable):
    """(low, high) such that ``low <= value <= high`` exactly when ``variable.problem(value)`` is
    None, for a converted value of a Real, an Integer or a Boolean: a Real's bounds are clipped
    to the finite floats, so that the comparisons refuse NaN and the infinities as
    ``math.isfinite`` does."""
    if variable.kind == "Real":
        return max(variable.min, -sys.float_info.max), min(variable.max, sys.float_info.max)
    if variable.kind == "Integer":
        return variable.min, variable.max
    return False, True  # a Boolean: any bool


def _excerpt(value, width=80):
    """``value`` as JSON, cut to ``width`` characters, for a refusal's message."""
    text = json.dumps(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _restored_problem(variable, value):
    """Why a snapshot's ``value`` cannot be ``variable``'s, or None: of its kind's type (bool is no
    Integer and no Real, an int no Real: a snapshot writes a Real as a float), and for a parameter
    or an input one that a set would take (an output is whatever the model computed)."""
    expected = _TYPES[variable.kind]
    if type(value) is not expected:
        article = "an" if variable.kind[0] in "AEIOU" else "a"
        return (f"{variable.name} ({article} {variable.kind}) the value {_excerpt(value)}, which is not a "
                f"{expected.__name__}")
    if variable.kind == "Enumeration":
        if value not in variable.items:
            return f"{variable.name} the item {_excerpt(value)}; it must be {variable.allowed()}"
        return None
    if variable.causality != "output":
        return variable.problem(value)
    return None


def _restorable(value):
    """Whether ``value`` is what ``_encoded`` writes: a number, a text, None or a tuple of them."""
    if isinstance(value, dict):
        return set(value) == {"tuple"} and isinstance(value["tuple"], list) and all(map(_restorable, value["tuple"]))
    return value is None or isinstance(value, (int, float, str))


_ATOMS = frozenset((int, float, str, bool, type(None)))


def _immutable(value):
    """Whether ``value`` is a number, a text, None or a tuple of them: what an FMU state keeps."""
    if type(value) is not tuple:
        return type(value) in _ATOMS
    for item in value:  # a call only for an item that is no number, text or None
        if type(item) not in _ATOMS and not _immutable(item):
            return False
    return True


def _encoded(value):
    """A ``SNAPSHOT`` attribute as JSON keeps it: a tuple as {"tuple": [...]}."""
    if isinstance(value, tuple):
        return {"tuple": [_encoded(item) for item in value]}
    return value


def _decoded(value):
    if isinstance(value, dict):
        return tuple(_decoded(item) for item in value["tuple"])
    return value


_JOINED = {}


def fmu_class(model_class, slave):
    """The FMU class of a model class for one FMI version's slave class (``fmi2.Fmi2Slave`` or
    ``fmi3.Fmi3Slave``): the two joined, the model first; one class per pair."""
    if (model_class, slave) not in _JOINED:
        _JOINED[model_class, slave] = type(model_class.__name__, (model_class, slave),
                                           {"__doc__": model_class.__doc__, "__module__": model_class.__module__})
    return _JOINED[model_class, slave]
