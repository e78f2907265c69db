"""modelDescription.xml of FMI 3.0, written from the model's declarations.

pythonfmu3 0.3.4 writes no ranges, no display units, no output dependencies and one interface
flag per option, so the XML is written here whole, from the same ``Model.VARIABLES`` that
model_description.py completes pythonfmu's FMI 2.0 XML from: the two versions cannot disagree
with each other or with what the runtime enforces. The value references are those of
``fmi3.Fmi3Slave``: 0 is ``time``, then the variables in order, then the derivatives.
"""
import math
import uuid
import xml.etree.ElementTree as ET

from .model_description import enumeration_type
from .units import DERIVATIVE_UNIT, PREFERRED_DISPLAY, UNITS

#: the element of each kind of variable
_ELEMENT = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Enumeration",
            "String": "String"}
#: pythonfmu3's log categories: a message's category is logStatus<Status>, or logAll
LOG_CATEGORIES = (("logStatusWarning", "Log messages with fmi3Warning status."),
                  ("logStatusDiscard", "Log messages with fmi3Discard status."),
                  ("logStatusError", "Log messages with fmi3Error status."),
                  ("logStatusFatal", "Log messages with fmi3Fatal status."),
                  ("logAll", "Log all messages."))
_NO_DERIVATIVES = {"providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false"}


def _number(value):
    return repr(float(value))


def model_description(model_class, guid_seed, version, generation_tool, needs_execution_tool=True):
    """The modelDescription.xml of the FMI 3.0 FMU of a model class, as bytes.

    Parameters
    ----------
    model_class : type
        A ``fmu_framework.model.Model`` subclass. With ``STATES`` the FMU offers model exchange
        besides co-simulation.
    guid_seed : str
        Text the instantiation token is derived from (the packed sources' hash).
    version : str
        The model version written into the XML.
    generation_tool : str
        The generationTool attribute.
    needs_execution_tool : bool
        False for a self-contained FMU, which carries the Python it runs in (FMI 3.0's default is
        false, so the other FMUs say true).
    """
    token = uuid.uuid5(uuid.NAMESPACE_URL, f"gantry-crane-fmus/fmi3/{model_class.__name__}/{guid_seed}")
    name = model_class.__name__
    root = ET.Element("fmiModelDescription", fmiVersion="3.0", modelName=name,
                      description=getattr(model_class, "description", None) or model_class.__doc__ or name,
                      instantiationToken=f"{{{token}}}", generationTool=generation_tool, version=version,
                      variableNamingConvention="flat")
    state = "false" if model_class.SNAPSHOT is None else "true"
    tool = {"needsExecutionTool": "true" if needs_execution_tool else "false", "canGetAndSetFMUState": state,
            "canSerializeFMUState": state}
    if model_class.STATES:
        ET.SubElement(root, "ModelExchange", modelIdentifier=name, **tool, needsCompletedIntegratorStep="false",
                      **_NO_DERIVATIVES)
    ET.SubElement(root, "CoSimulation", modelIdentifier=name, **tool, canHandleVariableCommunicationStepSize="true",
                  hasEventMode="false", **_NO_DERIVATIVES)

    variables = model_class.VARIABLES
    reference = {variable.name: number for number, variable in enumerate(variables, start=1)}
    derivatives = {state: len(variables) + 1 + index for index, state in enumerate(model_class.STATES)}
    declared = {variable.name: variable for variable in variables}

    used = [v.unit for v in variables if v.kind == "Real"] + ["s"]
    used += [DERIVATIVE_UNIT[declared[state].unit] for state in model_class.STATES]
    units = ET.SubElement(root, "UnitDefinitions")
    for unit_name in dict.fromkeys(used):
        base, displays = UNITS[unit_name]
        unit = ET.SubElement(units, "Unit", name=unit_name)
        ET.SubElement(unit, "BaseUnit", {key: str(value) for key, value in base.items()})
        for display, factor in displays:
            ET.SubElement(unit, "DisplayUnit", name=display, factor=repr(factor))

    enumerations = [v for v in variables if v.kind == "Enumeration"]
    if enumerations:
        types = ET.SubElement(root, "TypeDefinitions")
        for variable in enumerations:
            declared_type = ET.SubElement(types, "EnumerationType", name=enumeration_type(model_class, variable),
                                          description=variable.description)
            for value, item in enumerate(variable.items, start=1):
                ET.SubElement(declared_type, "Item", name=item, value=str(value))

    categories = ET.SubElement(root, "LogCategories")
    for category, text in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", name=category, description=text)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=_number(model_class.STOP_TIME),
                  stepSize=_number(model_class.STEP_SIZE))

    listed = ET.SubElement(root, "ModelVariables")
    ET.SubElement(listed, "Float64", name="time", valueReference="0", causality="independent",
                  variability="continuous", description="simulation time", unit="s")
    for variable in variables:
        listed.append(_variable(model_class, variable, reference[variable.name]))
    for state, number in derivatives.items():
        ET.SubElement(listed, "Float64", name=f"der({state})", valueReference=str(number), causality="local",
                      variability="continuous", description=f"time derivative of {state}",
                      unit=DERIVATIVE_UNIT[declared[state].unit], derivative=str(reference[state]))

    structure = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    for variable in outputs:
        # in model exchange an output that is a state depends on that state
        knowns = [*variable.depends_on, *([variable.name] if variable.name in derivatives else [])]
        ET.SubElement(structure, "Output", valueReference=str(reference[variable.name]),
                      dependencies=" ".join(str(reference[known]) for known in knowns))
    for number in derivatives.values():
        ET.SubElement(structure, "ContinuousStateDerivative", valueReference=str(number))
    # outputs and derivatives are initial="calculated": initial unknowns, each depending on
    # every known at initialization (no dependencies attribute)
    for number in [reference[v.name] for v in outputs] + list(derivatives.values()):
        ET.SubElement(structure, "InitialUnknown", valueReference=str(number))

    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _variable(model_class, variable, reference):
    """The element of one declared variable."""
    attributes = {"name": variable.name, "valueReference": str(reference), "description": variable.description,
                  "causality": variable.causality, "variability": variable.variability}
    if variable.kind == "Enumeration":
        attributes["declaredType"] = enumeration_type(model_class, variable)
    start = None
    if variable.causality != "output":
        start = {"Real": _number, "Integer": str, "Boolean": lambda v: "true" if v else "false",
                 "Enumeration": lambda v: str(variable.items.index(v) + 1), "String": None}[variable.kind]
        start = start(variable.start) if start else None
    if variable.kind == "Real":
        attributes["unit"] = variable.unit
        if variable.unit in PREFERRED_DISPLAY:
            attributes["displayUnit"] = PREFERRED_DISPLAY[variable.unit]
    if variable.kind in ("Real", "Integer"):
        convert = _number if variable.kind == "Real" else lambda bound: str(int(bound))
        for bound in ("min", "max"):
            if not math.isinf(getattr(variable, bound)):
                attributes[bound] = convert(getattr(variable, bound))
    if start is not None:
        attributes["start"] = start
    element = ET.Element(_ELEMENT[variable.kind], attributes)
    if variable.kind == "String" and variable.causality != "output":
        ET.SubElement(element, "Start", value=variable.start)
    return element
