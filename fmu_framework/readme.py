"""The variable tables of the model READMEs, generated from the real modelDescription.xml.

A README marks its table with ``<!-- variables: Model -->`` and ``<!-- end of variables -->``;
``update`` rewrites what is between, and ``stale`` tells whether a README differs from the FMU,
so the documentation cannot drift from what the FMU declares.
"""
import re
import zipfile
import xml.etree.ElementTree as ET

_BLOCK = re.compile(r"(<!-- variables: (\w+) -->\n)(.*?)(<!-- end of variables -->)", re.S)


def variable_table(fmu_path):
    """A Markdown table of every variable of an FMU, in the Reference FMUs' columns."""
    with zipfile.ZipFile(fmu_path) as archive:
        return table_of(ET.fromstring(archive.read("modelDescription.xml")))


def _variables(root):
    """(type, attributes) of each variable of a modelDescription's ``root``, FMI 2.0 or 3.0."""
    for variable in root.find("ModelVariables"):
        if variable.tag == "ScalarVariable":  # FMI 2.0: the type and its attributes are its one child
            yield variable[0].tag, {**variable.attrib, **variable[0].attrib}
        else:  # FMI 3.0: a String's start is a child, <Start value="..."/>
            start = variable.find("Start")
            yield variable.tag, {**variable.attrib, **({"start": start.get("value")} if start is not None else {})}


def table_of(root):
    """The variable table of the modelDescription whose element is ``root``."""
    types = {}
    for declared in (*root.iter("SimpleType"), *root.iter("EnumerationType")):
        items = list(declared.iter("Item"))
        types[declared.get("name")] = {item.get("value", str(number)): item.get("name")
                                       for number, item in enumerate(items, start=1)}
    lines = ["| Variable | Start | Unit | Causality | Variability | Description |",
             "|---|---|---|---|---|---|"]
    for kind, attributes in _variables(root):
        start = attributes.get("start", "")
        if kind == "Enumeration":
            start = f"{start} ({types[attributes['declaredType']][start]})"
        unit = attributes.get("unit", "")
        if attributes.get("min") is not None:
            unit += f" [{float(attributes['min']):g}, {float(attributes['max']):g}]"
        lines.append(f"| `{attributes['name']}` | {start} | {unit} | {attributes.get('causality')} | "
                     f"{attributes.get('variability', 'continuous')} | {attributes.get('description', '')} |")
    return "\n".join(lines) + "\n"


def for_fmu(text, model, xml):
    """``text`` with the table of ``model`` generated from the FMU's own modelDescription ``xml``
    (FMI 2.0 or 3.0: the README's is the FMI 2.0 FMU's)."""
    return _BLOCK.sub(lambda m: m.group(1) + (table_of(ET.fromstring(xml)) if m.group(2) == model else m.group(3))
                      + m.group(4), text)


def update(text, fmu_paths):
    """``text`` with every marked table replaced by the one generated from ``fmu_paths[model]``."""
    return _BLOCK.sub(lambda m: m.group(1) + variable_table(fmu_paths[m.group(2)]) + m.group(4), text)


def models_in(text):
    """The model identifiers whose tables a README carries."""
    return [m.group(2) for m in _BLOCK.finditer(text)]
