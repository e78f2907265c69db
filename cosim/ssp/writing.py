"""Writing a checked system as an SSP 1.0 .ssd file or .ssp archive.

What SSP 1.0 carries natively is written natively: components with their FMU source, connectors
with units and enumerations, inline parameter bindings, every connection (also those a scenario
leaves to the same-name rule) and the default experiment. What it has no element for (the
communication step, input signals no FMU produces, metric roles) goes into one annotation of
type ``ANNOTATION``, as JSON, so the system reads back whole; other tools ignore it.
"""
import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from ..engine.loading import fmu_value
from ..system import ConfigurationError
from .document import SSC, SSD, SSV
from .reading import ANNOTATION, FMU_TYPE, SETTINGS

_TYPES = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}

for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("cosim", "urn:gantry-crane-fmus:cosim")):
    ET.register_namespace(prefix, uri)


def _q(namespace, tag):
    return f"{{{namespace}}}{tag}"


# --- writing ---------------------------------------------------------------------------------
def write(master, path):
    """Write the system of a checked ``Master`` as an .ssp archive (FMUs inside) or an .ssd file.

    An .ssd refers to the FMUs where they are; an .ssp carries them under ``resources/``.
    """
    path = Path(path)
    archive = path.suffix == ".ssp"
    if path.suffix not in (".ssp", ".ssd"):
        raise ConfigurationError([f"{path}: the file must end in .ssp (an archive) or .ssd"])
    system = master.system
    sources = {}
    for name, component in system.components.items():
        fmu = Path(component.source)
        sources[name] = f"resources/{fmu.name}" if archive else str(fmu.resolve())
    root = ET.Element(_q(SSD, "SystemStructureDescription"), version="1.0", name=system.name)
    if system.description:
        root.set("description", system.description)
    element = ET.SubElement(root, _q(SSD, "System"), name=system.name)
    elements = ET.SubElement(element, _q(SSD, "Elements"))
    used_units = {}
    for name, component in system.components.items():
        unit = master.units[name]
        node = ET.SubElement(elements, _q(SSD, "Component"), name=name, type=FMU_TYPE, source=sources[name])
        connectors = ET.SubElement(node, _q(SSD, "Connectors"))
        for variable in unit.description.modelVariables:
            if variable.causality not in ("input", "output", "parameter"):
                continue
            connector = ET.SubElement(connectors, _q(SSD, "Connector"), name=variable.name, kind=variable.causality)
            # an Enumeration as ssc:Integer, its underlying type (SSP 1.0, 4.5.1): libcosim aborts on
            # ssc:Enumeration and refuses a connector without a type; the FMU declares the items
            typed = ET.SubElement(connector, _q(SSC, "Integer" if variable.type == "Enumeration" else variable.type))
            if variable.type == "Real" and variable.unit:
                typed.set("unit", variable.unit)
                used_units[variable.unit] = next((u for u in unit.description.unitDefinitions if u.name == variable.unit), None)
        if component.parameters:
            bindings = ET.SubElement(node, _q(SSD, "ParameterBindings"))
            values = ET.SubElement(ET.SubElement(bindings, _q(SSD, "ParameterBinding")), _q(SSD, "ParameterValues"))
            parameter_set = ET.SubElement(values, _q(SSV, "ParameterSet"), version="1.0", name=name)
            parameters = ET.SubElement(parameter_set, _q(SSV, "Parameters"))
            for variable_name, value in component.parameters.items():
                port = unit.ports.get(variable_name)
                if port is None:  # ignored by the component's map
                    continue
                value = fmu_value(port, float(value) if port.variable.type == "Real" else value)
                parameter = ET.SubElement(parameters, _q(SSV, "Parameter"), name=port.variable.name)
                text = ("true" if value else "false") if isinstance(value, bool) else value if isinstance(value, str) else repr(value)
                ET.SubElement(parameter, _q(SSV, _TYPES[type(value)]), value=text)
    connections = ET.SubElement(element, _q(SSD, "Connections"))
    for c in master.connections:
        start = master.units[c.start_component].ports[c.start_variable]
        end = master.units[c.end_component].ports[c.end_variable]
        if start.transformed or end.transformed:
            raise ConfigurationError([f"{c}: the map file scales this port; an SSP connection cannot say so here, "
                                      "so run the system with crane-cosim instead of exporting it"])
        ET.SubElement(connections, _q(SSD, "Connection"), startElement=c.start_component,
                      startConnector=start.variable.name, endElement=c.end_component, endConnector=end.variable.name)
    if used_units:
        units = ET.SubElement(root, _q(SSD, "Units"))
        for name, definition in used_units.items():
            unit = ET.SubElement(units, _q(SSC, "Unit"), name=name)
            base = getattr(definition, "baseUnit", None)
            attributes = {k: str(getattr(base, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                          if base is not None and getattr(base, k, 0)}
            for k, neutral in (("factor", 1.0), ("offset", 0.0)):
                value = float(getattr(base, k, neutral) or neutral) if base is not None else neutral
                if value != neutral:
                    attributes[k] = repr(value)
            ET.SubElement(unit, _q(SSC, "BaseUnit"), attributes)
    ET.SubElement(root, _q(SSD, "DefaultExperiment"), startTime="0.0", stopTime=repr(float(system.stop_time)))
    def their_name(target):
        component, _, variable = target.partition(".")
        return f"{component}.{master.units[component].ports[variable].variable.name}"
    extra = {"step": system.step, "output_interval": system.output_interval,
             "signals": {s.name: {"kind": s.kind, **s.spec, "targets": [their_name(t) for t in s.targets]}
                         for s in system.signals},
             **system.annotations}
    if "metrics" in extra:
        extra["metrics"] = _metric_roles(master, extra["metrics"], their_name)
    annotations = ET.SubElement(root, _q(SSD, "Annotations"))
    annotation = ET.SubElement(annotations, _q(SSC, "Annotation"), type=ANNOTATION)
    ET.SubElement(annotation, SETTINGS).text = json.dumps(extra)  # in order: the signals are columns in this order
    ET.indent(root)
    text = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not archive:
        path.write_bytes(text)
        return path
    partial = path.with_suffix(".ssp.part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as ssp:
        ssp.writestr("SystemStructure.ssd", text)
        for name, component in system.components.items():
            ssp.write(component.source, sources[name])
    partial.replace(path)
    return path


def _metric_roles(master, roles, their_name):
    """The metric roles in the FMUs' own names (the master records every port in SI, converted by
    its declared unit); dropped (None) where a map file scales a column, which the SSP loses."""
    translated = {}
    for role, column in roles.items():
        component, dot, variable = column.partition(".")
        if dot and component in master.units:
            port = master.units[component].ports[variable]
            if port.transformed:
                return None
            column = their_name(column)
        translated[role] = column
    return translated
