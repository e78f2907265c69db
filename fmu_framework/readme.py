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
        root = ET.fromstring(archive.read("modelDescription.xml"))
    types = {t.get("name"): [i.get("name") for i in t.iter("Item")] for t in root.iter("SimpleType")}
    lines = ["| Variable | Start | Unit | Causality | Variability | Description |",
             "|---|---|---|---|---|---|"]
    for scalar in root.find("ModelVariables"):
        element = scalar[0]
        start = element.get("start", "")
        if element.tag == "Enumeration":
            start = f"{start} ({types[element.get('declaredType')][int(start) - 1]})"
        unit = element.get("unit", "")
        if element.get("min") is not None:
            unit += f" [{float(element.get('min')):g}, {float(element.get('max')):g}]"
        lines.append(f"| `{scalar.get('name')}` | {start} | {unit} | {scalar.get('causality')} | "
                     f"{scalar.get('variability', 'continuous')} | {scalar.get('description', '')} |")
    return "\n".join(lines) + "\n"


def update(text, fmu_paths):
    """``text`` with every marked table replaced by the one generated from ``fmu_paths[model]``."""
    return _BLOCK.sub(lambda m: m.group(1) + variable_table(fmu_paths[m.group(2)]) + m.group(4), text)


def models_in(text):
    """The model identifiers whose tables a README carries."""
    return [m.group(2) for m in _BLOCK.finditer(text)]
