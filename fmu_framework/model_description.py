"""modelDescription.xml: pythonfmu's XML completed from the model's declarations.

pythonfmu 0.7 writes the variables and the outputs, but no units, no ranges, no enumeration
types, no output dependencies and no InitialUnknowns; importing tools need all of them. The
declarations of ``Model.VARIABLES`` supply what is missing, so the XML cannot disagree with what
the runtime enforces.
"""
import math
import uuid
import xml.etree.ElementTree as ET

from .fmi2 import Fmi2Slave
from .model import fmu_class
from .units import PREFERRED_DISPLAY, UNITS

# the order of the children of fmiModelDescription in the FMI 2.0 schema
_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
          "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure")


def enumeration_type(model_class, variable):
    """The name of the SimpleType declared for an Enumeration variable."""
    return f"{model_class.__name__}.{variable.name}"


def model_description(model_class, guid_seed, version, needs_execution_tool=True):
    """The complete modelDescription.xml of a model class, as bytes.

    Parameters
    ----------
    model_class : type
        A ``fmu_framework.model.Model`` subclass.
    guid_seed : str
        Text the GUID is derived from (the packed sources' hash), so a rebuild of the same
        sources gives the same GUID.
    version : str
        The model version written into the XML.
    needs_execution_tool : bool
        False for a self-contained FMU, which carries the Python it runs in.
    """
    instance = fmu_class(model_class, Fmi2Slave)(instance_name="modelDescription", resources=None)
    instance.guid = uuid.uuid5(uuid.NAMESPACE_URL, f"gantry-crane-fmus/{model_class.__name__}/{guid_seed}")
    instance.version = version
    root = instance.to_xml()
    cosimulation = root.find("CoSimulation")
    cosimulation.set("needsExecutionTool", "true" if needs_execution_tool else "false")
    for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate"):
        cosimulation.set(flag, "false" if model_class.SNAPSHOT is None else "true")
    declared = {variable.name: variable for variable in model_class.VARIABLES}
    scalars = root.find("ModelVariables").findall("ScalarVariable")
    index = {scalar.get("name"): position + 1 for position, scalar in enumerate(scalars)}

    used_units = []
    for scalar in scalars:
        variable = declared[scalar.get("name")]
        if variable.kind == "Real":
            element = scalar.find("Real")
            element.set("unit", variable.unit)
            if variable.unit in PREFERRED_DISPLAY:
                element.set("displayUnit", PREFERRED_DISPLAY[variable.unit])
            if not math.isinf(variable.min):
                element.set("min", repr(float(variable.min)))
            if not math.isinf(variable.max):
                element.set("max", repr(float(variable.max)))
            if element.get("start") is not None:
                element.set("start", repr(float(variable.start)))
            if variable.unit not in used_units:
                used_units.append(variable.unit)
        elif variable.kind == "Integer":
            element = scalar.find("Integer")
            for attribute in ("min", "max"):
                bound = getattr(variable, attribute)
                if not math.isinf(bound):
                    element.set(attribute, str(int(bound)))
        elif variable.kind == "Enumeration":
            old = scalar.find("Integer")
            scalar.remove(old)
            ET.SubElement(scalar, "Enumeration", declaredType=enumeration_type(model_class, variable),
                          start=str(variable.items.index(variable.start) + 1))

    units = ET.Element("UnitDefinitions")
    for name in used_units:
        base, displays = UNITS[name]
        unit = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {key: str(value) for key, value in base.items()})
        for display, factor in displays:
            ET.SubElement(unit, "DisplayUnit", name=display, factor=repr(factor))
    root.append(units)

    enumerations = [v for v in model_class.VARIABLES if v.kind == "Enumeration"]
    if enumerations:
        types = ET.Element("TypeDefinitions")
        for variable in enumerations:
            simple = ET.SubElement(types, "SimpleType", name=enumeration_type(model_class, variable),
                                   description=variable.description)
            enumeration = ET.SubElement(simple, "Enumeration")
            for value, item in enumerate(variable.items, start=1):
                ET.SubElement(enumeration, "Item", name=item, value=str(value))
        root.append(types)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in model_class.VARIABLES if v.causality == "output"]
    if outputs:
        listed = ET.SubElement(structure, "Outputs")
        for variable in outputs:
            dependencies = " ".join(str(index[name]) for name in variable.depends_on
                                    if declared[name].causality == "input")
            ET.SubElement(listed, "Unknown", index=str(index[variable.name]), dependencies=dependencies)
        # outputs are initial="calculated" (pythonfmu's default), so they are initial unknowns;
        # no dependencies attribute: each may depend on every known at initialization
        initial = ET.SubElement(structure, "InitialUnknowns")
        for variable in outputs:
            ET.SubElement(initial, "Unknown", index=str(index[variable.name]))

    root[:] = sorted(root, key=lambda child: _ORDER.index(child.tag))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
