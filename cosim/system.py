"""The description of a co-simulation system: plain data, read from a scenario or an SSP file."""
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field



class ConfigurationError(ValueError):
    """A system that cannot run; ``problems`` lists every reason, each naming where it is."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("\n".join(f"  - {p}" for p in self.problems) if len(self.problems) > 1 else self.problems[0])


@dataclass
class Component:
    """One FMU of a system.

    ``source`` is a path to an .fmu file; ``parameters`` maps variable names to start values
    (parameters, or the start values of inputs; a Real in SI where the FMU declares a unit);
    ``mapping`` (a ``cosim.swap.Mapping``) translates our names and conventions to those of an
    FMU that speaks its own. ``connectors`` are what a system file declares of the variables:
    {name: (FMI type or None, ``cosim.engine.transformations.SIUnit`` or None)}, checked against the FMU.
    """

    name: str
    source: str
    parameters: dict = field(default_factory=dict)
    mapping: object = None
    connectors: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """An output of one component wired to an input of another; ``hops`` are the SSP connections
    on its way (``cosim.engine.transformations.Hop``), with their transformations and units."""

    start_component: str
    start_variable: str
    end_component: str
    end_variable: str
    hops: tuple = ()

    def __str__(self):
        return f"{self.start_component}.{self.start_variable} -> {self.end_component}.{self.end_variable}"


@dataclass
class Signal:
    """An input signal that no FMU produces, declared as data (see ``cosim.engine.signals``).

    ``kind`` is "constant" (``value``), "csv" (``file``, ``column``, ``interpolation``) or
    "function" (``function`` as "module:name", keyword ``arguments``); ``targets`` are
    "component.variable" inputs.
    """

    name: str
    kind: str
    spec: dict
    targets: list


@dataclass
class System:
    """Components, connections, signals and the experiment.

    ``connections`` empty means: every output is wired to the inputs of the same name of the
    other components (except inputs a signal drives). ``annotations`` carries what the master
    does not use itself (metric roles, report groups), kept through SSP export.
    """

    name: str
    components: dict
    connections: list = field(default_factory=list)
    signals: list = field(default_factory=list)
    stop_time: float = 20.0
    step: float = 0.005
    description: str = ""
    annotations: dict = field(default_factory=dict)
    output_interval: float = None  # [s] between recorded rows, a multiple of step; None: every step
    warnings: list = field(default_factory=list)  # what the reader of its file accepted with a remark

    def set(self, assignment):
        """Apply a "component.variable=value" override (value parsed as a number or a bool)."""
        target, sep, text = assignment.partition("=")
        component, dot, variable = target.strip().partition(".")
        if not sep or not dot or not variable:
            raise ConfigurationError([f"--set {assignment!r}: expected COMPONENT.PARAMETER=VALUE"])
        if component not in self.components:
            raise ConfigurationError([f"--set {assignment!r}: no component {component!r}; "
                                      f"the components are {', '.join(self.components)}"])
        self.components[component].parameters[variable] = parse_value(text.strip())


def parse_value(text):
    """A value from text: true/false, an integer, a float, or else the text itself."""
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_document(path, what, parse, parse_error, format_name):
    """Parse the text of a data file, turning a missing or malformed file into a ConfigurationError.

    ``what`` names the file for the message ("scenario file"), ``parse`` turns text into data
    and raises ``parse_error`` on malformed text, ``format_name`` is "TOML", "JSON", ...
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigurationError([f"{what} {path} does not exist"]) from None
    except UnicodeDecodeError as error:
        raise ConfigurationError([f"{path}: not UTF-8 text: {error}"]) from None
    except OSError as error:  # a folder, no permission
        raise ConfigurationError([f"{what} {path} cannot be read: {error.strerror or error}"]) from None
    try:
        return parse(text)
    except RecursionError:
        raise ConfigurationError([f"{path}: not valid {format_name}: nested too deeply"]) from None
    except (parse_error, ValueError) as error:  # ValueError: e.g. an integer beyond Python's 4300 digits
        raise ConfigurationError([f"{path}: not valid {format_name}: {error}"]) from None



class _Declared(Exception):
    """A document type declaration met while parsing."""


class _TreeWithoutDeclarations(ET.TreeBuilder):
    def doctype(self, name, pubid, system):
        raise _Declared()


def parse_xml(data, where):
    """The root element of an XML document (bytes), or a ConfigurationError naming ``where``.

    A document type declaration is refused, in whatever encoding the document is written (the
    parser reports it before any content): with it come entities, and an external one reads
    files or URLs into the document, nested ones expand without bound.
    """
    parser = ET.XMLParser(target=_TreeWithoutDeclarations())
    try:
        parser.feed(data)
        return parser.close()
    except _Declared:
        raise ConfigurationError([f"{where}: document type declarations and entities are refused"]) from None
    except (ET.ParseError, LookupError, ValueError) as error:  # LookupError: an unknown encoding name
        raise ConfigurationError([f"{where}: not well-formed XML: {error}"]) from None
