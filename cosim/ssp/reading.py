"""Reading an SSP 1.0 or 2.0 system (.ssd file or .ssp archive) into a ``System``.

Every element and attribute of SSP 1.0 and 2.0 the reader meets is implemented or refused by
name, with its file and line; each file is read in the version it says it is (an SSP 2.0 .ssd may
use SSP 1.0 .ssv files, and the other way round), and an SSP 2.0 element in a file that says 1.0
is refused as such. Nested systems are flattened into one connection graph: a component of a
sub-system ``sub`` is the component ``sub.name``, its columns ``sub.name.variable``; a connection
through system connectors becomes one connection from an output to an input, carrying every SSP
connection on its way (their transformations and connector units). Parameter bindings apply with
the standard's precedence: within a level the later binding wins, and a system's bindings win
over those of the systems and components inside it. The presentation-only elements (geometry,
graphical elements) have no effect on a simulation and are accepted as such.
"""
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path


from .. import limits
from ..engine import archive, scratch
from ..engine.loading import fmi_unit, read_description, unit_of
from ..engine.transformations import Hop, SIUnit
from ..system import Component, ConfigurationError, Connection, Signal, System
from ..text import shown as shown_text
from . import carried
from . import parameters as bindings
from .document import SSC, SSD, SSV, VERSIONS, Problems, Where, parse, q, schema_violations, shown

ANNOTATION = "org.gantry-crane-fmus.cosim"
#: OMSimulator's annotation, whose fixed-step master gives the communication step
OMS_ANNOTATION = "org.openmodelica"
SETTINGS = "{urn:gantry-crane-fmus:cosim}Settings"  # the annotation's element, its text JSON
FMU_TYPE = "application/x-fmu-sharedlibrary"
TRUSTED_FUNCTIONS = "crane.signals:"  # the function signals a system file may call
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_COMMON = {"id", "description"}
_TOP = _COMMON | {"author", "fileversion", "copyright", "license", "generationTool", "generationDateAndTime"}
#: elements with no effect on a simulation: accepted, not read
PRESENTATION = {q(SSD, t) for t in ("ElementGeometry", "ConnectorGeometry", "ConnectionGeometry", "SystemGeometry",
                                    "GraphicalElements")}
_TRANSFORMATIONS = {q(SSC, t) for t in ("LinearTransformation", "BooleanMappingTransformation",
                                        "IntegerMappingTransformation", "EnumerationMappingTransformation")}
#: the connector types (ssc:Real, ...) the reader implements: SSP 1.0's, and those SSP 2.0 adds
_SSP2_TYPES = ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
_CONNECTOR_TYPES = {q(SSC, t): t for t in ("Real", "Integer", "Boolean", "String", "Enumeration", *_SSP2_TYPES)}
#: the types with a unit attribute
_WITH_UNIT = ("Real", "Float64", "Float32")
#: SSP's names of one type: an IEEE 754 double, a 32-bit signed integer (SSP 2.0, 4.5.1)
_SAME_TYPE = {"Real": "Float64", "Integer": "Int32"}
#: the kinds of connectors, by SSP version
_KINDS = {"1.0": ("input", "output", "parameter", "calculatedParameter", "inout")}
_KINDS["2.0"] = (*_KINDS["1.0"], "structuralParameter", "constant", "local", "unspecified")
#: the kinds a connection of a component's connector is not implemented for
_UNCONNECTED_KINDS = ("inout", "calculatedParameter", "constant", "local", "unspecified")
_ARRAYS = "arrays are not implemented: the master exchanges scalar variables only"
#: parts of SSP this reader does not implement, and what to do instead
_REFUSED = {
    q(SSD, "SignalDictionaries"): "signal dictionaries are not implemented; connect the connectors directly",
    q(SSD, "SignalDictionaryReference"): "signal dictionaries are not implemented; connect the connectors directly",
    q(SSC, "Binary"): "Binary connectors are not implemented (the master exchanges no Binary variables)",
    q(SSC, "Clock"): "clock connectors are not implemented: the master has no event mode for clocked FMI 3.0 FMUs",
    q(SSD, "Clock"): "clocked connectors are not implemented: the master has no event mode for clocked FMI 3.0 FMUs",
    q(SSC, "Dimension"): _ARRAYS,
}
#: SSP 2.0's information about an element, which has no effect on a simulation: not read, with a warning
_INFORMATIVE = {q(SSC, "MetaData"): "metadata", q(SSC, "Signature"): "a signature"}
#: what SSP 2.0 adds, refused in a file that says it is SSP 1.0
_SSP2_ONLY = {*(q(SSC, t) for t in _SSP2_TYPES), q(SSC, "Clock"), q(SSD, "Clock"), q(SSC, "Dimension"), *_INFORMATIVE}


def _extract(path):
    """Extract an .ssp archive to a folder removed at exit (refused as ``archive.extract`` refuses it)."""
    try:
        with zipfile.ZipFile(path) as opened:
            names = opened.namelist()
    except archive.DAMAGED as error:
        raise ConfigurationError([f"{path}: not a readable SSP archive: {shown_text(error)}"]) from None
    if "SystemStructure.ssd" not in names:
        raise ConfigurationError([f"{path}: an SSP archive must hold SystemStructure.ssd at its root"])
    folder = archive.extract(path, scratch.folder("ssp_"), "SSP archive")
    if not (Path(folder) / "SystemStructure.ssd").is_file():
        raise ConfigurationError([f"{path}: SystemStructure.ssd in the archive is not a file"])
    return Path(folder) / "SystemStructure.ssd"


def _settings(text, where, element, problems, folder):
    """The annotation's JSON object, its signals checked; {} (and a problem) if it is malformed.
    A CSV signal's file is one the SSP brings, in ``folder`` (the archive's, or the loose SSD's):
    its path is made absolute there, and any other is refused before it is read."""
    try:
        extra = json.loads(text or "{}")
    except RecursionError:
        extra = "nested too deeply"
    except ValueError as error:  # also an integer beyond Python's 4300 digits
        extra = str(error)
    if not isinstance(extra, dict):
        problems.error(where, element, f"the {ANNOTATION} annotation must be a JSON object; got {extra!r:.80}")
        return {}
    names = extra.get("names", {})
    if not isinstance(names, dict) or not all(isinstance(v, str) and v for v in names.values()):
        problems.error(where, element, f"the {ANNOTATION} annotation: 'names' must be an object of written name -> "
                       "original name")
        extra["names"] = {}
    signals = extra.get("signals", {})
    if not isinstance(signals, dict):
        problems.error(where, element, f"the {ANNOTATION} annotation: 'signals' must be an object of signal name -> "
                       "settings")
        extra["signals"] = {}
        return extra
    for name, spec in list(signals.items()):
        targets = spec.get("targets", []) if isinstance(spec, dict) else None
        if not isinstance(targets, list) or not all(isinstance(t, str) for t in targets):
            problems.error(where, element, f"the {ANNOTATION} annotation: signal {name!r} must be an object with "
                           "'targets', a list of 'component.input' names")
            del signals[name]
        elif not carried.well_formed(spec.get("carried")):
            problems.error(where, element, f"the {ANNOTATION} annotation: signal {name!r}: 'carried' must be "
                           f"{carried.BINDING!r} or an object with the 'component' and the 'output' that compute it")
            del signals[name]
        elif spec.get("kind") == "function" and not str(spec.get("function", "")).startswith(TRUSTED_FUNCTIONS):
            # a function signal imports and calls the code it names: from a file made elsewhere,
            # only the project's own trajectories
            problems.error(where, element, f"the {ANNOTATION} annotation: signal {name!r} calls "
                           f"{spec.get('function')!r}; a system file may only call functions of "
                           f"{TRUSTED_FUNCTIONS.rstrip(':')} (a scenario file may also call the functions "
                           "installed packages register: docs/security.md)")
            del signals[name]
        elif spec.get("kind") == "function" and not isinstance(spec.get("arguments", {}), dict):
            problems.error(where, element, f"the {ANNOTATION} annotation: signal {name!r}: 'arguments' must be an "
                           f"object of the function's keyword arguments; got {shown_text(repr(spec['arguments']))[:80]}")
            del signals[name]
        elif spec.get("kind") == "csv":
            path, why = bindings.inside(folder, spec.get("file"))
            if path is None:
                problems.error(where, element, f"the {ANNOTATION} annotation: signal {name!r}: its CSV file "
                               f"'{shown_text(spec.get('file'))}' {why}")
                del signals[name]
            else:
                spec["file"] = str(path)  # absolute: relative, it would be looked for beside the .ssp
    return extra


@dataclass
class _Connector:
    """A connector of a component or a system, under its flattened owner's name."""

    owner: str          # the component's flattened name, or the system's path ("" for the top)
    name: str
    kind: str
    type: str = None
    unit: SIUnit = None
    of_system: bool = False
    element: object = None  # where the file declares it

    @property
    def key(self):
        return (self.of_system, self.owner, self.name)

    def __str__(self):
        return f"{self.owner}.{self.name}" if self.owner else self.name


@dataclass
class _Flat:
    """What the walk through the systems collects."""

    components: dict = field(default_factory=dict)
    connectors: dict = field(default_factory=dict)   # key -> _Connector
    feeds: dict = field(default_factory=dict)        # key of a destination -> (key of its source, Hop)
    variables: dict = field(default_factory=dict)    # component -> {variable name: FMI variable}, if readable
    fmi_versions: dict = field(default_factory=dict)  # component -> "2.0" or "3.0", if readable
    units_of: dict = field(default_factory=dict)     # component -> {variable name: SIUnit or None}
    start: dict = field(default_factory=dict)        # component -> {variable: Value}, by precedence


class _Reader:
    def __init__(self, path):
        self.path = Path(path)
        self.problems = Problems()
        self.flat = _Flat()
        self.schema = []
        self.version = "1.0"
        self._fed_by_count = self._fed_by_index = None

    # --- shapes ---------------------------------------------------------------------------------
    def check(self, element, attributes, children=(), required=()):
        """Refuse the attributes and child elements SSP does not give ``element`` (or that this
        reader does not implement) and note missing required attributes; returns the children
        to read (presentation-only ones, annotations and SSP 2.0's information left out)."""
        for name in element.attrib:
            if name not in attributes:
                self.problems.error(self.where, element, f"attribute {name!r} is not one this reader implements "
                                    f"(it reads {shown(element.tag)} {', '.join(sorted(attributes)) or 'none'})")
        for name in required:
            if not element.get(name):
                self.problems.error(self.where, element, f"needs the attribute {name!r}")
        read = []
        for child in element:
            if not isinstance(child.tag, str):  # comments, processing instructions
                continue
            if child.tag in PRESENTATION:
                continue
            if child.tag == q(SSD, "Annotations"):
                self.annotations(child)
            elif child.tag in _SSP2_ONLY and self.version == "1.0":
                self.problems.error(self.where, child, "is an element of SSP 2.0; the document says version=\"1.0\"")
            elif child.tag in _INFORMATIVE:
                self.problems.warn(self.where, child, f"{_INFORMATIVE[child.tag]} (kind {child.get('kind') or child.get('role')!r}, "
                                   f"type {child.get('type')!r}), information with no effect on a simulation, is not read")
            elif child.tag in _REFUSED:
                self.problems.error(self.where, child, _REFUSED[child.tag])
            elif child.tag not in children:
                self.problems.error(self.where, child, f"is not a child of {shown(element.tag)} in SSP {self.version} (expected "
                                    f"{', '.join(sorted(shown(c) for c in children)) or 'none'})")
            else:
                read.append(child)
        return read

    def annotations(self, element):
        for annotation in element:
            if not isinstance(annotation.tag, str):
                continue
            if annotation.tag != q(SSC, "Annotation"):
                self.problems.error(self.where, annotation, "expected ssc:Annotation")
            elif annotation.get("type") == ANNOTATION and annotation.find(SETTINGS) is not None:
                # in the ssd:System (as export-ssp writes it since SSP 2.0) or the root (before)
                self.settings = _settings(annotation.find(SETTINGS).text, self.where, annotation, self.problems,
                                          self.folder)
                self.settings_element = annotation
            elif annotation.get("type") == OMS_ANNOTATION and self.oms_step is None and self._oms_step(annotation):
                continue
            elif annotation.get("type") == OMS_ANNOTATION:
                self.problems.warn(self.where, annotation, f"an annotation of type {OMS_ANNOTATION!r} is not read "
                                   "(of OMSimulator's, this reader takes only the step of its FixedStepMaster)")
            else:
                self.problems.warn(self.where, annotation, f"an annotation of type {annotation.get('type')!r}, which "
                                   "this reader does not know, is not read")

    def _oms_step(self, annotation):
        """Take the stepSize of OMSimulator's FixedStepMaster as the communication step; True if
        there is one (what else the annotation holds is named in a warning)."""
        masters = [e for e in annotation.iter() if isinstance(e.tag, str) and e.tag.endswith("}FixedStepMaster")]
        try:
            step = float(masters[0].get("stepSize")) if masters else None
        except (TypeError, ValueError):
            step = None
        if step is None or not 0 < step < float("inf"):
            return False
        self.oms_step = step
        self.problems.warn(self.where, masters[0], f"OMSimulator's fixed-step master: its stepSize {step:g} s is the "
                           "communication step; its tolerances are not read (the master steps at a fixed step)")
        return True

    # --- the document ---------------------------------------------------------------------------
    def read(self):
        path = self.path
        if not path.is_file():
            raise ConfigurationError([f"system file {path} does not exist"])
        ssd = _extract(path) if path.suffix == ".ssp" else path
        self.folder = ssd.parent
        self.archived = ssd is not path
        self.where = Where(str(path) if ssd is path else f"{path} (SystemStructure.ssd)")
        self.open_file = bindings.opener(self.folder)
        root = parse(ssd.read_bytes(), self.where)
        if root.tag != q(SSD, "SystemStructureDescription"):
            raise ConfigurationError([f"{self.where.at(root)}: the root element is not ssd:SystemStructureDescription"])
        # the system's size before any work on it: what the SSD declares, nested systems included,
        # its inline parameter values counted with its connections (each binds one value)
        limits.check_system(sum(1 for _ in root.iter(q(SSD, "Component"))),
                   sum(1 for _ in root.iter(q(SSD, "Connection"), q(SSV, "Parameter"))), str(self.where.name))
        self.schema = schema_violations(root, self.where)
        self.settings, self.settings_element, self.oms_step = {}, root, None
        if root.get("version") in VERSIONS:
            self.version = root.get("version")
        elif root.get("version") is not None:
            self.problems.error(self.where, root, f"version {root.get('version')!r}: this reader reads SSP "
                                f"{' and '.join(VERSIONS)} (version=\"1.0\" or \"2.0\")")
        children = self.check(root, _TOP | {"version", "name"},
                              {q(SSD, t) for t in ("System", "Enumerations", "Units", "DefaultExperiment")},
                              ("version", "name"))
        self.units = self.read_units(root.find(q(SSD, "Units")), self.where, self.problems)
        self.enumerations = self.read_enumerations(root.find(q(SSD, "Enumerations")))
        systems = [c for c in children if c.tag == q(SSD, "System")]
        if len(systems) != 1:
            self.problems.error(self.where, root, f"needs exactly one ssd:System, has {len(systems)}")
            self.problems.raise_if_any(self.schema)
        self.system(systems[0], "")
        stop_time = self.experiment(root.find(q(SSD, "DefaultExperiment")))
        if not self.flat.components:
            self.problems.error(self.where, systems[0], "the system has no components")
        connections = self.connections()
        self.problems.raise_if_any(self.schema)
        components = self.flat.components
        for name, values in self.flat.start.items():
            components[name].parameters.update(values)
        extra = dict(self.settings)
        warn = lambda text: self.problems.warn(self.where, self.settings_element, text)
        folded = carried.fold(components, connections, extra.pop("signals", {}), warn)
        signals = [Signal(signal_name, spec.pop("kind", "constant"), spec, spec.pop("targets", []))
                   for signal_name, spec in folded.items()]
        step = extra.pop("step", self.oms_step or 0.005)
        output_interval = extra.pop("output_interval", None)
        if extra.get("metrics") is None:
            extra.pop("metrics", None)
        name = root.get("name") or path.stem
        original = extra.pop("names", {})
        name = original.get(name, name)
        restored = [original.get(n, n) for n in components]
        if len(set(restored)) < len(restored):
            self.problems.error(self.where, self.settings_element, f"the {ANNOTATION} annotation: 'names' gives two "
                                f"components one name ({', '.join(restored)})")
            self.problems.raise_if_any(self.schema)
        components, connections, signals, extra = carried.renamed(original, components, connections, signals, extra)
        return System(name, components, connections, signals, stop_time, step, root.get("description", ""), extra,
                      output_interval, self.problems.warnings + self.schema)

    def read_units(self, element, where, problems):
        """{name: SIUnit} of an ssd:Units or ssv:Units element."""
        units = {}
        if element is None:
            return units
        for unit in element:
            if not isinstance(unit.tag, str):
                continue
            base = unit.find(q(SSC, "BaseUnit"))
            if unit.tag != q(SSC, "Unit") or not unit.get("name") or base is None:
                problems.error(where, unit, "expected ssc:Unit with a name and an ssc:BaseUnit")
                continue
            unknown = set(base.attrib) - set(_BASE) - {"factor", "offset"}
            if unknown:
                problems.error(where, base, f"attributes {', '.join(sorted(unknown))} are not those of an SI base unit")
            try:
                units[unit.get("name")] = SIUnit(unit.get("name"), float(base.get("factor", 1.0)),
                                                 float(base.get("offset", 0.0)),
                                                 tuple(int(base.get(k, 0)) for k in _BASE))
            except ValueError:
                problems.error(where, base, "its exponents must be integers and its factor and offset numbers")
        return units

    def read_enumerations(self, element):
        names = set()
        for enumeration in (element if element is not None else []):
            if isinstance(enumeration.tag, str) and enumeration.tag == q(SSC, "Enumeration") and enumeration.get("name"):
                names.add(enumeration.get("name"))
            elif isinstance(enumeration.tag, str):
                self.problems.error(self.where, enumeration, "expected ssc:Enumeration with a name")
        return names

    def experiment(self, element):
        if element is None:
            return 20.0
        self.check(element, _COMMON | {"startTime", "stopTime"})
        try:
            start = float(element.get("startTime", 0.0))
            stop = float(element.get("stopTime", 20.0))
        except ValueError:
            self.problems.error(self.where, element, f"startTime {element.get('startTime')!r} or stopTime "
                                f"{element.get('stopTime')!r} is not a number")
            return 20.0
        if start != 0.0:
            self.problems.error(self.where, element, f"startTime {start:g}: the master starts every run at 0 s; "
                                "a later start is not implemented")
        return stop

    # --- systems, components, connectors ------------------------------------------------------------
    def system(self, element, path):
        prefix = f"{path}." if path else ""
        children = self.check(element, _COMMON | {"name"},
                              {q(SSD, t) for t in ("Connectors", "ParameterBindings", "Elements", "Connections")},
                              ("name",))
        for child in children:
            if child.tag == q(SSD, "Connectors"):
                self.connectors(child, path, of_system=True)
        elements = {}
        for child in children:
            if child.tag != q(SSD, "Elements"):
                continue
            for node in self.check(child, set(), {q(SSD, "Component"), q(SSD, "System")}):
                name = node.get("name")
                if not name:
                    self.problems.error(self.where, node, "needs the attribute 'name'")
                    continue
                if name in elements:
                    self.problems.error(self.where, node, f"a second element named {name!r} in one system")
                    continue
                elements[name] = node
                if node.tag == q(SSD, "Component"):
                    self.component(node, prefix + name)
                else:
                    self.system(node, prefix + name)
        for child in children:
            if child.tag == q(SSD, "Connections"):
                for node in self.check(child, set(), {q(SSD, "Connection")}):
                    self.connection(node, path, elements)
        # a system's bindings come after those inside it: they win (SSP 1.0, 5.2.3)
        for child in children:
            if child.tag == q(SSD, "ParameterBindings"):
                self.parameter_bindings(child, path, None)

    def component(self, element, name):
        children = self.check(element, _COMMON | {"name", "type", "source", "implementation"},
                              {q(SSD, "Connectors"), q(SSD, "ParameterBindings")}, ("name",))
        if element.get("source") is None:
            self.problems.error(self.where, element, "has no source: SSP 2.0 lets a component without an implementation "
                                "stand for part of an architecture, which has nothing to run" if self.version == "2.0"
                                else "needs the attribute 'source'")
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            self.problems.error(self.where, element, f"type {kind!r}: only FMUs ({FMU_TYPE}) are implemented; a "
                                "component that references another SSD or SSP is not (put its ssd:System inline)")
            return
        if element.get("implementation", "any") not in ("any", "CoSimulation"):
            self.problems.error(self.where, element, f"implementation {element.get('implementation')!r}: the master "
                                "runs FMUs as co-simulation only")
        source = element.get("source")
        if not source:
            return
        if "://" in source and not source.startswith("file:"):
            self.problems.error(self.where, element, f"source {source!r}: only relative or absolute file paths are "
                                "implemented, not URLs")
            return
        readable = True
        if self.archived:  # what an archive runs is what it brings
            found, why = bindings.inside(self.folder, source)
            if found is None:  # declared as written, its connectors too, and never read
                self.problems.error(self.where, element, f"source '{shown_text(source)}': {why}")
            readable, path = found is not None, str(found or source)
        else:  # a loose SSD names FMUs where they are (export-ssp writes their absolute paths)
            source = source.removeprefix("file:")
            path = str((self.folder / source).resolve()) if not Path(source).is_absolute() else source
        component = Component(name, path, {})
        self.flat.components[name] = component
        if readable:
            self.describe(component)
        for child in children:
            if child.tag == q(SSD, "Connectors"):
                for connector in self.connectors(child, name, of_system=False):
                    self.check_type(connector)
                    component.connectors[connector.name] = (connector.type, connector.unit)
        for child in children:
            if child.tag == q(SSD, "ParameterBindings"):
                self.parameter_bindings(child, name, component)

    def describe(self, component):
        """The FMU's variables and units, where its model description can be read (else the master
        reports why it cannot)."""
        try:
            description = read_description(component.source, validate=False)
        except Exception:  # the master says what is wrong with the FMU
            return
        definitions = {u.name: u for u in description.unitDefinitions}
        self.flat.variables[component.name] = {v.name: v for v in description.modelVariables}
        self.flat.fmi_versions[component.name] = description.fmiVersion
        self.flat.units_of[component.name] = {v.name: fmi_unit(definitions.get(unit_of(v)), unit_of(v))
                                              for v in description.modelVariables}

    def connectors(self, element, owner, of_system):
        found = []
        for node in self.check(element, set(), {q(SSD, "Connector")}):
            children = self.check(node, _COMMON | {"name", "kind"}, set(_CONNECTOR_TYPES), ("name", "kind"))
            name, kind = node.get("name"), node.get("kind")
            if not name or not kind:
                continue
            allowed = _KINDS[self.version]
            if kind not in allowed:
                also = " (it is SSP 2.0's; the document says version=\"1.0\")" if kind in _KINDS["2.0"] else ""
                self.problems.error(self.where, node, f"kind {kind!r} is not one of SSP {self.version}'s "
                                    f"({', '.join(allowed)}){also}")
                continue
            if kind == "structuralParameter":
                self.problems.error(self.where, node, "structural parameters are not implemented: the master has no "
                                    "configuration mode to set them in (SSP 2.0, 5.2.3)")
                continue
            connector = _Connector(owner, name, kind, of_system=of_system, element=node)
            for typed in children[:1]:
                connector.type = _CONNECTOR_TYPES[typed.tag]
                self.check(typed, {"unit"} if connector.type in _WITH_UNIT else
                           {"name"} if connector.type == "Enumeration" else set())
                unit = typed.get("unit")
                if unit is not None:
                    if unit not in self.units:
                        self.problems.warn(self.where, typed, f"unit {unit!r} is not defined in the SSD's ssd:Units; "
                                           "the variable's own unit applies")
                    connector.unit = self.units.get(unit)
                if connector.type == "Enumeration" and typed.get("name") not in self.enumerations:
                    self.problems.error(self.where, typed, f"enumeration {typed.get('name')!r} is not defined in the "
                                        "SSD's ssd:Enumerations")
            if len(children) > 1:
                self.problems.error(self.where, node, "has more than one type")
            if connector.key in self.flat.connectors:
                self.problems.error(self.where, node, f"a second connector named {name!r}")
                continue
            self.flat.connectors[connector.key] = connector
            found.append(connector)
        return found

    def check_type(self, connector):
        """Refuse a connector whose type is not that of the FMU's variable (the standard's schema
        note on connector types): one of SSP's names of the variable's type, or for an
        Enumeration its underlying integer type."""
        variable = self.flat.variables.get(connector.owner, {}).get(connector.name)
        if connector.type is None or variable is None:
            return  # untyped, or the master names what the FMU lacks
        same = lambda kind: _SAME_TYPE.get(kind, kind)
        fmi = self.flat.fmi_versions[connector.owner]
        underlying = ("Integer", "Int32") if fmi == "2.0" else ("Int64",)
        if same(connector.type) == same(variable.type) or (variable.type == "Enumeration" and connector.type in underlying):
            return
        self.problems.error(self.where, connector.element, f"connector {connector} is of type {connector.type}, the FMU's "
                            f"variable of type {variable.type} (FMI {fmi}): a connector has the type of its variable "
                            "(SSP's schema; Real and Float64 are one type, Integer and Int32 another, an Enumeration "
                            f"also takes {' or '.join(underlying)})")

    def _end(self, node, element_name, connector_name, path, elements):
        """The connector one end of a connection names, and whether it is the system's own."""
        prefix = f"{path}." if path else ""
        if element_name is None:
            key, own = (True, path, connector_name), True
        elif element_name not in elements:
            self.problems.error(self.where, node, f"element {element_name!r} is not in this system; its elements "
                                f"are {', '.join(elements) or 'none'}")
            return None, False
        else:
            is_system = elements[element_name].tag == q(SSD, "System")
            key, own = (is_system, prefix + element_name, connector_name), False
        connector = self.flat.connectors.get(key)
        if connector is None:
            owner = "the system" if own else f"element {element_name!r}"
            self.problems.error(self.where, node, f"{owner} declares no connector {connector_name!r}")
        return connector, own

    def connection(self, node, path, elements):
        indices = {"startIndices", "endIndices"} if self.version == "2.0" else set()
        children = self.check(node, _COMMON | indices | {"startElement", "startConnector", "endElement", "endConnector",
                                                         "suppressUnitConversion"}, _TRANSFORMATIONS,
                              ("startConnector", "endConnector"))
        if any(node.get(name) is not None for name in indices):
            self.problems.error(self.where, node, f"startIndices and endIndices: {_ARRAYS}")
            return
        ends = [self._end(node, node.get(f"{side}Element"), node.get(f"{side}Connector"), path, elements)
                for side in ("start", "end") if node.get(f"{side}Connector")]
        if len(ends) != 2 or None in (ends[0][0], ends[1][0]):
            return
        # the data flows out of a component's output, a sub-system's output or this system's own
        # input or parameter (SSP 1.0's table of allowed connections)
        flows_out = [(c.kind in ("output", "calculatedParameter")) != own for c, own in ends]
        for connector, _ in ends:
            if connector.kind in _UNCONNECTED_KINDS and not (connector.kind == "calculatedParameter" and connector.of_system):
                self.problems.error(self.where, node, f"connector {connector} is of kind {connector.kind}; connections "
                                    f"of {connector.kind} connectors are not implemented")
                return
        if flows_out[0] == flows_out[1]:
            self.problems.error(self.where, node, f"{ends[0][0]} ({ends[0][0].kind}) and {ends[1][0]} "
                                f"({ends[1][0].kind}): SSP {self.version} allows no connection between these kinds")
            return
        source, target = (ends[0][0], ends[1][0]) if flows_out[0] else (ends[1][0], ends[0][0])
        found = [bindings.transformation(c, self.where, self.problems) for c in children]
        if len(found) > 1:
            self.problems.error(self.where, node, "has more than one transformation")
        if target.key in self.flat.feeds:
            self.problems.error(self.where, node, f"{target} is already fed by a connection; SSP allows one")
            return
        suppress = node.get("suppressUnitConversion")
        if suppress not in (None, "true", "false"):
            self.problems.error(self.where, node, f"suppressUnitConversion {suppress!r} is not true or false")
        self.flat.feeds[target.key] = (source.key, Hop(found[0] if found else None, source.unit, target.unit,
                                                       suppress == "true"), node)

    # --- the flattened graph -------------------------------------------------------------------------
    def _way(self, key):
        """(the connector the data comes from, the hops from there to ``key``, the elements)."""
        hops, nodes, seen = [], [], set()
        while key in self.flat.feeds and key not in seen:
            seen.add(key)
            key, hop, node = self.flat.feeds[key]
            hops.insert(0, hop)
            nodes.insert(0, node)
        return self.flat.connectors[key], tuple(hops), nodes

    def connections(self):
        connections = []
        for key, (_, _, node) in self.flat.feeds.items():
            target = self.flat.connectors[key]
            source, hops, nodes = self._way(key)
            if target.of_system:
                if target.owner == "" and target.kind == "output" and any(h.transformation for h in hops):
                    self.problems.error(self.where, nodes[-1], f"the system's output {target} is recorded as the "
                                        f"column of {source}; a transformation on its way is not implemented")
                continue
            if source.of_system:
                if source.key not in self.flat.feeds:
                    self.problems.warn(self.where, nodes[0], f"{target} is fed by the system connector {source}, which "
                                       "nothing feeds; it keeps its start value (or the one a parameter binding gives)")
                continue
            if target.kind == "parameter":
                self.problems.error(self.where, node, f"{source} -> {target}: a component's parameter fed by another "
                                    "component's output is not implemented")
                continue
            connections.append(Connection(source.owner, source.name, target.owner, target.name, hops))
        return connections

    # --- parameters -------------------------------------------------------------------------------------
    def parameter_bindings(self, element, owner, component):
        """Apply the bindings of a component (``component``) or of the system at path ``owner``."""
        for node in self.check(element, set(), {q(SSD, "ParameterBinding")}):
            self.check(node, _COMMON | {"type", "source", "sourceBase", "prefix"},
                       {q(SSD, "ParameterValues"), q(SSD, "ParameterMapping")})
            for name, value in bindings.binding(node, self.where, self.problems, self.read_units, self.open_file,
                                                self.schema):
                targets = [(component.name, name)] if component else self._resolve(owner, name)
                if not targets:
                    self.problems.warn(self.where, node, f"parameter {name!r} matches no variable of "
                                       f"{owner or 'the system'}; not applied (SSP 1.0, 5.2.3)")
                for target, variable in targets:
                    self._apply(target, variable, value, node)

    def _resolve(self, path, name):
        """The (component, variable) pairs a hierarchical ``name`` of the system at ``path`` names:
        a variable of a component within, or a system connector (then every input or parameter it
        feeds)."""
        full = f"{path}.{name}" if path else name
        # every component whose name and a variable's make up the name (punning included); a
        # component whose FMU cannot be read takes the name (the master then reports the FMU).
        # The components are looked up at each dot, not searched: a binding costs its name's length
        dots = [i for i, character in enumerate(full) if character == "."]
        found = [(full[:i], full[i + 1:]) for i in dots if full[:i] in self.flat.components and
                 (full[:i] not in self.flat.variables or full[i + 1:] in self.flat.variables[full[:i]])]
        owner, _, connector = full.rpartition(".")
        for key, hops, nodes in self._fed_by().get((True, owner, connector), []):
            if any(hop.transformation for hop in hops):
                self.problems.error(self.where, nodes[-1], f"the value bound to the system connector {full} "
                                    f"reaches {key[1]}.{key[2]} through a transformation, which is not "
                                    "implemented for parameter values")
            found.append((key[1], key[2]))
        return found

    def _fed_by(self):
        """{key of a system connector: [(key of a component's connector, hops, elements)] it feeds},
        the way of every connection followed once, again only when connections were added since
        (a system's bindings are read after its connections, and a nested system's before those
        around it): looked up per binding, an SSD's bindings take linear time, not quadratic."""
        if self._fed_by_count != len(self.flat.feeds):
            index = {}
            for key in self.flat.feeds:
                source, hops, nodes = self._way(key)
                if not key[0] and source.of_system:
                    index.setdefault(source.key, []).append((key, hops, nodes))
            self._fed_by_index, self._fed_by_count = index, len(self.flat.feeds)
        return self._fed_by_index

    def _apply(self, component, variable, value, node):
        variables = self.flat.variables.get(component)
        if variables is not None and variable not in variables:
            self.problems.warn(self.where, node, f"parameter {variable!r} is not a variable of {component}; not "
                               "applied (SSP 1.0, 5.2.3)")
            return
        # the variable's unit: the FMU's, or where it declares none, the one its connector gives
        unit = self.flat.units_of.get(component, {}).get(variable) or \
            self.flat.components[component].connectors.get(variable, (None, None))[1]
        self.flat.start.setdefault(component, {})[variable] = value.ours(unit)


def read(path):
    """A ``System`` from an .ssd file or an .ssp archive; ``System.warnings`` lists what was
    accepted with a remark (schema violations that do not change the meaning, annotations of
    other tools, bindings that match no variable)."""
    return _Reader(path).read()
