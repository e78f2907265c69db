"""Units in a modelDescription.xml that another tool wrote: the container of ``export-fmu``.

fmu-manipulation-toolbox's builder declares the container's variables without units, display
units or ranges. An importing tool shows units and checks a parameter's range before a run, so
``complete`` writes them in, from the FMU each variable of the container comes from (or as SI
where the value was converted to SI inside).
"""
import xml.etree.ElementTree as ET
import zipfile

from fmu_framework.units import UNITS

from ..engine.transformations import BASE

_FORMER_SIBLINGS = ("ModelExchange", "CoSimulation", "ScheduledExecution")  # what precedes UnitDefinitions


def si_name(dimension):
    """A name for the SI unit of base-unit exponents: this project's name for it, else one
    composed of the exponents ("kg.m.s-2")."""
    for name, (exponents, _) in UNITS.items():
        if tuple(exponents.get(base, 0) for base in BASE) == tuple(dimension):
            return name
    parts = [base if power == 1 else f"{base}{power}" for base, power in zip(BASE, dimension) if power]
    return ".".join(parts) or "1"


def _definition(name, unit):
    """A <Unit> element: from an fmpy Unit, or for SI exponents (a tuple) with factor 1."""
    element = ET.Element("Unit", name=name)
    if isinstance(unit, tuple):
        ET.SubElement(element, "BaseUnit", {base: str(power) for base, power in zip(BASE, unit) if power})
        return element
    base = unit.baseUnit
    if base is not None:
        attributes = {key: str(getattr(base, key)) for key in BASE if getattr(base, key)}
        if base.factor != 1.0:
            attributes["factor"] = repr(base.factor)
        if base.offset:
            attributes["offset"] = repr(base.offset)
        ET.SubElement(element, "BaseUnit", attributes)
    for display in unit.displayUnits:
        attributes = {"name": display.name, "factor": repr(display.factor)}
        if display.offset:
            attributes["offset"] = repr(display.offset)
        ET.SubElement(element, "DisplayUnit", attributes)
    return element


def complete(path, declared):
    """Write units, display units and ranges into the modelDescription.xml of the FMU at ``path``.

    ``declared`` maps a variable's name to (modelDescription, variable, None), the FMU variable
    it is, or (None, variable, SI exponents) for that FMU variable's value converted to SI (its
    description then says so; the container has taken the conversion's).
    """
    with zipfile.ZipFile(path) as archive:
        members = [(info, archive.read(info)) for info in archive.infolist()]
    index = next(i for i, (info, _) in enumerate(members) if info.filename == "modelDescription.xml")
    root = ET.fromstring(members[index][1])
    definitions = {}
    for scalar in root.find("ModelVariables"):
        real = scalar if scalar.tag == "Float64" else scalar.find("Real")  # FMI 3.0, FMI 2.0
        source = declared.get(scalar.get("name"))
        if real is None or source is None:
            continue
        description, variable, dimension = source
        if dimension is not None:
            name = si_name(dimension)
            definitions.setdefault(name, _definition(name, tuple(dimension)))
            real.set("unit", name)
            described = f"{variable.description}, " if variable.description else ""
            scalar.set("description", f"{described}{variable.name} in {variable.unit or '?'} converted to {name}")
            continue
        name = variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None)
        if name:
            real.set("unit", name)
            known = {unit.name: unit for unit in description.unitDefinitions}
            if name in known:
                definitions.setdefault(name, _definition(name, known[name]))
        if variable.displayUnit:
            real.set("displayUnit", variable.displayUnit)
        for bound in ("min", "max"):
            if getattr(variable, bound) is not None:
                real.set(bound, str(getattr(variable, bound)))
    if definitions:
        units = ET.Element("UnitDefinitions")
        units.extend(definitions[name] for name in sorted(definitions))
        position = max((i + 1 for i, child in enumerate(root) if child.tag in _FORMER_SIBLINGS), default=0)
        root.insert(position, units)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for i, (info, data) in enumerate(members):
            archive.writestr(info, xml if i == index else data)
