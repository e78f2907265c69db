"""What a model declares about each of its variables, once, for the runtime and the XML alike."""
import math

from .units import UNITS

CAUSALITIES = ("parameter", "input", "output")
KINDS = ("Real", "Integer", "Boolean", "Enumeration", "String")


class Variable:
    """One FMI variable of a model, immutable once made.

    Parameters
    ----------
    name : str
        The name in the paper's terms (``k_p``, ``F_a``).
    causality : str
        "parameter", "input" or "output".
    description : str
        One line for importing tools; a refusal message quotes it.
    start : float, bool or str
        Start value; for an Enumeration the item name. A String may be set empty only when its
        start value is empty (it means "none", as the bridge's key_file).
    unit : str
        A key of ``units.UNITS``; "" for Boolean and Enumeration variables.
    min, max : float
        The valid range (inclusive), declared in the XML and enforced at every set.
    variability : str
        "fixed" (settable before fmi2ExitInitializationMode only), "tunable" or "continuous";
        by default "fixed" for parameters and "continuous" for inputs and outputs.
    kind : str
        "Real", "Integer", "Boolean", "Enumeration" or "String".
    items : tuple of str
        The item names of an Enumeration, valued 1, 2, ...
    depends_on : tuple of str
        For an output: the inputs it depends on directly (its feed-through) and, for a model with
        continuous states, the states it is computed from (model exchange's knowns; FMI 2.0
        co-simulation lists the inputs alone).
    """

    # A plain class rather than a dataclass: the FMU imports this module at every start, and
    # dataclasses (with inspect and ast) would be a sixth of a plain FMU's start in a C host.
    __slots__ = ("name", "causality", "description", "start", "unit", "min", "max", "variability", "kind", "items",
                 "depends_on")

    def __init__(self, name, causality, description, start=0.0, unit="1", min=-math.inf, max=math.inf,
                 variability="", kind="Real", items=(), depends_on=()):
        for field, value in zip(self.__slots__, (name, causality, description, start, unit, min, max, variability,
                                                 kind, items, depends_on)):
            object.__setattr__(self, field, value)
        self._check()

    def __setattr__(self, name, value):
        raise AttributeError(f"a Variable is immutable: {self.name}.{name} cannot be set")

    def _fields(self):
        return tuple(getattr(self, field) for field in self.__slots__)

    def __eq__(self, other):
        return type(other) is Variable and self._fields() == other._fields()

    def __hash__(self):
        return hash(self._fields())

    def __repr__(self):
        return "Variable(" + ", ".join(f"{field}={getattr(self, field)!r}" for field in self.__slots__) + ")"

    def _check(self):
        if self.causality not in CAUSALITIES:
            raise ValueError(f"{self.name}: causality {self.causality!r} is not one of {CAUSALITIES}")
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: kind {self.kind!r} is not one of {KINDS}")
        if self.kind == "Real" and self.unit not in UNITS:
            raise ValueError(f"{self.name}: unit {self.unit!r} is not declared in units.UNITS")
        if self.kind == "Enumeration" and self.start not in self.items:
            raise ValueError(f"{self.name}: start {self.start!r} is not one of {self.items}")
        if not self.variability:
            default = "fixed" if self.causality == "parameter" else "continuous"
            object.__setattr__(self, "variability", default)
        if self.kind != "Real" and self.variability == "continuous":
            object.__setattr__(self, "variability", "discrete")

    def allowed(self):
        """The allowed values in words, for refusal messages."""
        if self.kind == "Enumeration":
            return "one of " + ", ".join(f"{i + 1} ({name})" for i, name in enumerate(self.items))
        if self.kind == "Boolean":
            return "true or false"
        if self.kind == "String":
            return "a non-empty text" if self.start != "" else "a text"
        if self.kind == "Integer":
            return f"an integer in [{self.min:g}, {self.max:g}]"
        unit = "" if self.unit == "1" else f" {self.unit}"
        if math.isinf(self.min) and math.isinf(self.max):
            return "a finite number" + (f" in {self.unit}" if unit else "")
        return f"a finite number in [{self.min:g}, {self.max:g}]{unit}"

    def problem(self, value):
        """Why ``value`` is not valid for this variable, or None when it is."""
        if self.kind == "Real":
            if not (math.isfinite(value) and self.min <= value <= self.max):
                return f"{self.name} = {value!r} refused: {self.description} must be {self.allowed()}"
        elif self.kind == "Enumeration":
            if not 1 <= value <= len(self.items):
                return f"{self.name} = {value!r} refused: {self.description} must be {self.allowed()}"
        elif self.kind == "Integer":
            if not self.min <= value <= self.max:
                return f"{self.name} = {value!r} refused: {self.description} must be {self.allowed()}"
        elif self.kind == "String":
            if not value and self.start != "":  # a String whose start is empty may be empty
                return f"{self.name} = {value!r} refused: {self.description} must be {self.allowed()}"
        return None
