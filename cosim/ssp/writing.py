"""Writing a checked system as an SSP 1.0 or 2.0 .ssd file or .ssp archive.

What SSP carries natively is written natively, so that other tools run the system as crane-cosim
does: components with their FMU source, connectors with units, inline parameter bindings, every
connection (also those a scenario leaves to the same-name rule), the default experiment, and the
input signals (``cosim.ssp.carried``): a constant as a parameter binding of the inputs it drives,
a function of time as the FMU that computes it, connected to them. SSP 2.0 types the connectors
of FMI 3.0 FMUs with FMI 3.0's types (``ssc:Float64``, ``ssc:Int32``). Every name is a plain
identifier, as the readers we know require. What SSP has no element for (the communication step,
the output interval, the metric roles, the original names) goes into one annotation of type
``ANNOTATION`` inside the ``ssd:System``, as JSON, so the system reads back whole.
"""
import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from ..engine.loading import fmu_value
from ..system import ConfigurationError
from . import carried
from .document import SSC, SSD, SSV, VERSIONS
from .reading import ANNOTATION, FMU_TYPE, SETTINGS

#: the ssv type of a start value, by FMI version and the master's kind of the variable
_VALUE_TYPES = {"2.0": {bool: "Boolean", int: "Integer", float: "Real", str: "String"},
                "3.0": {bool: "Boolean", int: "Int32", float: "Float64", str: "String"}}
#: the connector type of a variable, by the FMU's FMI version and the master's kind of it: an
#: Enumeration as its underlying integer type (SSP 1.0, 4.5.1), since libcosim aborts on
#: ssc:Enumeration and refuses a connector without a type, and the FMU declares the items
_CONNECTOR_TYPES = {"2.0": {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
                            "String": "String"},
                    "3.0": {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int64", "Boolean": "Boolean",
                            "String": "String"}}
#: FMI 3.0's types (their names as in SSP 2.0) that SSP 1.0 writes as its own
_AS_SSP1 = {"Float64": "Real", "Int32": "Integer", "Int64": "Integer"}
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("cosim", "urn:gantry-crane-fmus:cosim")):
    ET.register_namespace(prefix, uri)


def _q(namespace, tag):
    return f"{{{namespace}}}{tag}"


def _connector_type(description, variable, version):
    # the master's kind of the variable, or for a FMU it does not load (a signal's), fmpy's type
    kind = _CONNECTOR_TYPES[description.fmiVersion].get(variable.type, variable.type)
    return _AS_SSP1.get(kind, kind) if version == "1.0" else kind


def _value_text(value):
    return ("true" if value else "false") if isinstance(value, bool) else value if isinstance(value, str) else repr(value)


class _Document:
    """The elements of one SSD as they are written."""

    def __init__(self, system, version, names):
        self.version, self.names = version, names
        self.root = ET.Element(_q(SSD, "SystemStructureDescription"), version=version, name=names.system)
        if system.description:
            self.root.set("description", system.description)
        self.system = ET.SubElement(self.root, _q(SSD, "System"), name=names.system)
        self.elements = ET.SubElement(self.system, _q(SSD, "Elements"))
        self.connections = ET.SubElement(self.system, _q(SSD, "Connections"))
        self.units = {}
        self.components = {}

    def component(self, name, source, description, connected):
        """An ssd:Component of the FMU ``description``, with a connector for each output and each
        input in ``connected``. Inputs a connection does not drive have none: fmpy's SSP runner
        sets every input connector at every step, to 0 where nothing feeds it, which would undo
        a parameter binding of it."""
        node = ET.SubElement(self.elements, _q(SSD, "Component"), name=name, type=FMU_TYPE, source=source)
        connectors = ET.SubElement(node, _q(SSD, "Connectors"))
        for variable in description.modelVariables:
            if variable.causality != "output" and variable.name not in connected:
                continue
            connector = ET.SubElement(connectors, _q(SSD, "Connector"), name=variable.name, kind=variable.causality)
            typed = ET.SubElement(connector, _q(SSC, _connector_type(description, variable, self.version)))
            if variable.type in ("Real", "Float64") and variable.unit:
                typed.set("unit", variable.unit)
                self.units[variable.unit] = next((u for u in description.unitDefinitions if u.name == variable.unit),
                                                 None)
        self.components[name] = (node, description)
        return node

    def bind(self, name, values):
        """A parameter binding of {variable: FMU value} on component ``name``."""
        if not values:
            return
        node, description = self.components[name]
        types = _VALUE_TYPES[description.fmiVersion]
        bindings = ET.SubElement(node, _q(SSD, "ParameterBindings"))
        holder = ET.SubElement(ET.SubElement(bindings, _q(SSD, "ParameterBinding")), _q(SSD, "ParameterValues"))
        parameter_set = ET.SubElement(holder, _q(SSV, "ParameterSet"), version=self.version, name=name)
        parameters = ET.SubElement(parameter_set, _q(SSV, "Parameters"))
        for variable_name, value in values.items():
            parameter = ET.SubElement(parameters, _q(SSV, "Parameter"), name=variable_name)
            kind = types[type(value)]
            ET.SubElement(parameter, _q(SSV, _AS_SSP1.get(kind, kind) if self.version == "1.0" else kind),
                          value=_value_text(value))

    def connect(self, start, start_connector, end, end_connector):
        ET.SubElement(self.connections, _q(SSD, "Connection"), startElement=start, startConnector=start_connector,
                      endElement=end, endConnector=end_connector)

    def finish(self, stop_time, settings):
        if self.units:
            units = ET.SubElement(self.root, _q(SSD, "Units"))
            for name, definition in self.units.items():
                unit = ET.SubElement(units, _q(SSC, "Unit"), name=name)
                base = getattr(definition, "baseUnit", None)
                attributes = {k: str(getattr(base, k)) for k in _BASE if base is not None and getattr(base, k, 0)}
                for k, neutral in (("factor", 1.0), ("offset", 0.0)):
                    value = float(getattr(base, k, neutral) or neutral) if base is not None else neutral
                    if value != neutral:
                        attributes[k] = repr(value)
                ET.SubElement(unit, _q(SSC, "BaseUnit"), attributes)
        ET.SubElement(self.root, _q(SSD, "DefaultExperiment"), startTime="0.0", stopTime=repr(float(stop_time)))
        # inside the system: OMSimulator refuses an ssd:Annotations of the root element
        annotation = ET.SubElement(ET.SubElement(self.system, _q(SSD, "Annotations")), _q(SSC, "Annotation"),
                                   type=ANNOTATION)
        ET.SubElement(annotation, SETTINGS).text = json.dumps(settings)  # in order: the signals are columns in order
        ET.indent(self.root)
        return ET.tostring(self.root, encoding="UTF-8", xml_declaration=True)


def _tables(plan, base_dir, path, archive, log):
    """{archive member: file} of the CSV signals, which an SSP must bring: run --system reads
    no file outside the archive (or the .ssd's folder). In an archive each is resources/NAME.csv,
    the annotation naming it so; an .ssd names it relative to its folder where it lies there,
    and else as it is, with a line to ``log`` saying that run --system will refuse it."""
    tables = {}
    for name, entry in plan.signals.items():
        if entry.get("kind") != "csv":
            continue
        table = (Path(base_dir) / entry.get("file", "")).resolve()
        if archive:
            member = f"resources/{table.name}"
            if tables.get(member, table) != table:
                raise ConfigurationError([f"{path}: two different CSV files named {table.name}; the archive holds "
                                          "resources/NAME.csv once"])
            tables[member], entry["file"] = table, member
        elif table.is_relative_to(path.parent.resolve()):
            entry["file"] = table.relative_to(path.parent.resolve()).as_posix()
        else:
            entry["file"] = str(table)
            log(f"signal {name!r}: its CSV file {table} is outside the folder of {path}; run --system reads only "
                "files in that folder: copy it there, or export an .ssp, which holds it")
    return tables


def write(master, path, version="1.0", signal_block=None, log=print):
    """Write the system of a checked ``Master`` as an .ssp archive (FMUs inside) or an .ssd file.

    Parameters
    ----------
    master : cosim.engine.master.Master
        The checked system.
    path : path
        OUT.ssp (the FMUs under ``resources/``) or OUT.ssd (referring to the FMUs where they are).
    version : str
        "1.0" or "2.0" (SSP 2.0 types the connectors and values of FMI 3.0 FMUs as FMI 3.0 does).
    signal_block : callable or None
        ``signal_block(function, fmi)`` -> (path of an FMU, its output) that computes the function
        signal ``function`` ("module:name", its keyword arguments the FMU's parameters) as an
        FMU of FMI version ``fmi`` ("2" or "3"), or None. A signal no FMU computes lives only in
        the annotation, which only crane-cosim reads: ``log`` is told so.
    log : callable
        Receives one line for each thing other tools will not see.
    """
    path = Path(path)
    archive = path.suffix == ".ssp"
    if path.suffix not in (".ssp", ".ssd"):
        raise ConfigurationError([f"{path}: the file must end in .ssp (an archive) or .ssd"])
    if version not in VERSIONS:
        raise ConfigurationError([f"SSP version {version!r}: export-ssp writes {' or '.join(VERSIONS)}"])
    system = master.system
    for c in master.connections:
        start = master.units[c.start_component].ports[c.start_variable]
        end = master.units[c.end_component].ports[c.end_variable]
        if start.transformed or end.transformed:
            raise ConfigurationError([f"{c}: the map file scales this port; an SSP connection cannot say so here, "
                                      "so run the system with crane-cosim instead of exporting it"])
    names = carried.Names(system.name, list(system.components))
    plan = carried.plan(master, signal_block, names, log)
    document = _Document(system, version, names)
    files = {}  # the FMUs, by the element name that uses them
    for name, component in system.components.items():
        files[names.of(name)] = component.source
    for block in plan.blocks:
        files[block.element] = block.source

    def source(element):
        fmu = Path(files[element])
        return f"resources/{fmu.name}" if archive else str(fmu.resolve())

    for name in system.components:
        unit = master.units[name]
        document.component(names.of(name), source(names.of(name)), unit.description, plan.connected[name])
    for block in plan.blocks:
        document.component(block.element, source(block.element), block.description, set())
    for name, component in system.components.items():
        values = {}
        for variable_name, value in component.parameters.items():
            port = master.units[name].ports.get(variable_name)
            if port is None:  # ignored by the component's map
                continue
            values[port.variable.name] = fmu_value(port, float(value) if port.variable.type == "Real" else value)
        values.update(plan.bound.get(name, {}))
        document.bind(names.of(name), values)
    for block in plan.blocks:
        document.bind(block.element, block.arguments)
    for c in master.connections:
        document.connect(names.of(c.start_component), master.units[c.start_component].ports[c.start_variable].variable.name,
                         names.of(c.end_component), master.units[c.end_component].ports[c.end_variable].variable.name)
    for block in plan.blocks:
        for component, variable in block.targets:
            document.connect(block.element, block.output, names.of(component), variable)
    tables = _tables(plan, master.base_dir, path, archive, log)
    text = document.finish(system.stop_time, plan.settings(master))
    path.parent.mkdir(parents=True, exist_ok=True)
    if not archive:
        path.write_bytes(text)
        return path
    sources = {source(element): fmu for element, fmu in files.items()}
    if len(sources) < len(set(files.values())):
        raise ConfigurationError([f"{path}: two different FMUs of one file name; the archive holds resources/NAME.fmu "
                                  "once"])
    partial = path.with_suffix(".ssp.part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as ssp:
        ssp.writestr("SystemStructure.ssd", text)
        for member, fmu in {**sources, **tables}.items():
            ssp.write(fmu, member)
    partial.replace(path)
    return path
