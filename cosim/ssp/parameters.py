"""SSP parameter bindings (SSD 5.2.3): parameter sets (.ssv, inline or in a file) and parameter
mappings (.ssm, inline or in a file), with their transformations and units.

A binding gives [(name, ``Value``)]: the names after its prefix and mapping, relative to the
component or system that holds it. ``Value.ours`` turns a value into the start value the master
takes for a variable (a Real in SI where the FMU declares a unit).
"""
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath

from ..engine.transformations import Linear, Mapping
from .document import SSC, SSD, SSM, SSV, VERSIONS, Where, parse, q, schema_violations

PARAMETER_SET = "application/x-ssp-parameter-set"
PARAMETER_MAPPING = "application/x-ssp-parameter-mapping"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: the value types SSP 2.0 adds, as the kind of value they give (a number, an integer)
SSP2_TYPES = {"Float64": "Real", "Float32": "Real", **{t: "Integer" for t in
              ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")}}
_ARRAYS = "arrays are not implemented: the master sets scalar variables only"


@dataclass(frozen=True)
class Value:
    """A parameter's value as its set gives it, with its SSP ``unit`` (a ``SIUnit``, or None: in the
    target variable's unit), and the linear transformation of its mapping, if any."""

    type: str
    value: object
    unit: object = None
    linear: Linear = None
    suppress_unit_conversion: bool = False

    def ours(self, target_unit):
        """The start value for a variable of unit ``target_unit`` (a ``SIUnit`` or None)."""
        if self.type != "Real":
            return self.value
        target = target_unit
        value = self.value
        if self.unit is not None and not self.suppress_unit_conversion:
            # converted to the target's unit first (SI where the target declares none)
            si = self.unit.factor * value + self.unit.offset
            value = (si - target.offset) / target.factor if target else si
        if self.linear is not None:
            value = self.linear.factor * value + self.linear.offset
        return target.factor * value + target.offset if target else value


def transformation(element, where, problems):
    """The ``Linear`` or ``Mapping`` of a transformation element (ssc:LinearTransformation, ...)."""
    kind = element.tag.split("}")[-1]
    if kind == "LinearTransformation":
        try:
            return Linear(float(element.get("factor", 1.0)), float(element.get("offset", 0.0)))
        except ValueError:
            problems.error(where, element, f"factor {element.get('factor')!r} or offset {element.get('offset')!r} "
                           "is not a number")
            return None
    entries = []
    for entry in element:
        if entry.tag != q(SSC, "MapEntry"):
            problems.error(where, entry, f"not an ssc:MapEntry of {kind}")
            continue
        source, target = entry.get("source"), entry.get("target")
        try:
            if kind == "BooleanMappingTransformation":
                entries.append((_boolean(source), _boolean(target)))
            elif kind == "IntegerMappingTransformation":
                entries.append((int(source), int(target)))
            else:
                if not source or not target:
                    raise ValueError
                entries.append((source, target))
        except (TypeError, ValueError):
            problems.error(where, entry, f"source {source!r} and target {target!r} are not values of {kind}")
    if len({s for s, _ in entries}) < len(entries):
        problems.error(where, element, "maps one source value twice; SSP 1.0 requires unambiguous entries")
    return Mapping(kind, tuple(entries))


def _boolean(text):
    if text not in ("true", "false", "1", "0"):
        raise ValueError(text)
    return text in ("true", "1")


def _typed(node, where, problems, units, version):
    """The ``Value`` of an ssv:Parameter's typed child, or None (the problem noted)."""
    kind = node.tag.split("}")[-1]
    text = node.get("value")
    types = TYPES + (tuple(SSP2_TYPES) if version == "2.0" else ())
    if node.tag.split("}")[0][1:] != SSV or kind not in types:
        also = " (it is SSP 2.0's; the parameter set says version=\"1.0\")" if kind in SSP2_TYPES else ""
        problems.error(where, node, f"is not a parameter type of SSP {version} this reader implements "
                       f"({', '.join(types)}; ssv:Binary is not){also}")
        return None
    if version == "2.0" and (len(node) or (text is not None and len(text.split()) > 1)):
        problems.error(where, node, f"a value of more than one element: {_ARRAYS}")
        return None
    kind = SSP2_TYPES.get(kind, kind)
    try:
        if kind == "Real":
            unit = node.get("unit")
            if unit is not None and unit not in units:
                problems.error(where, node, f"unit {unit!r} is not defined in the parameter set's ssv:Units")
                return None
            return Value(kind, float(text), units.get(unit))
        if kind == "Integer":
            return Value(kind, int(text))
        if kind == "Boolean":
            return Value(kind, _boolean(text))
        if kind == "Enumeration":
            if not text:
                raise ValueError(text)
            return Value(kind, text)  # an item name, resolved by the variable's own enumeration
        return Value(kind, text if text is not None else "")
    except (TypeError, ValueError):
        problems.error(where, node, f"value {text!r} is not a valid {kind}")
        return None


def parameter_set(element, where, problems, read_units):
    """{name: Value} of an ssv:ParameterSet."""
    if element.tag != q(SSV, "ParameterSet"):
        problems.error(where, element, "expected ssv:ParameterSet")
        return {}
    version = _version(element, where, problems, "parameter sets")
    _informative(element, where, problems, version, {q(SSV, t) for t in ("Enumerations", "Units", "Parameters")})
    units = read_units(element.find(q(SSV, "Units")), where, problems)
    values = {}
    parameters = element.find(q(SSV, "Parameters"))
    for parameter in (parameters if parameters is not None else []):
        name = parameter.get("name")
        typed = [child for child in parameter if isinstance(child.tag, str) and child.tag != q(SSC, "Annotations")]
        if any(child.tag == q(SSC, "Dimension") for child in typed):
            problems.error(where, parameter, f"{name!r} has an ssc:Dimension: {_ARRAYS}")
        elif not name:
            problems.error(where, parameter, "has no name")
        elif len(typed) != 1:
            problems.error(where, parameter, f"{name!r} needs exactly one typed value")
        elif name in values:
            problems.error(where, parameter, f"{name!r} is given twice in one parameter set")
        else:
            value = _typed(typed[0], where, problems, units, version)
            if value is not None:
                values[name] = value
    return values


def parameter_mapping(element, where, problems):
    """[(source name, target name, transformation or None, suppressUnitConversion)] of an
    ssm:ParameterMapping."""
    if element.tag != q(SSM, "ParameterMapping"):
        problems.error(where, element, "expected ssm:ParameterMapping")
        return []
    version = _version(element, where, problems, "parameter mappings")
    _informative(element, where, problems, version, {q(SSM, "MappingEntry")})
    entries, targets = [], set()
    for entry in element:
        if entry.tag != q(SSM, "MappingEntry"):
            continue
        source, target = entry.get("source"), entry.get("target")
        if not source or not target:
            problems.error(where, entry, "needs both source and target")
            continue
        if target in targets:
            problems.error(where, entry, f"maps a second parameter to {target!r}; SSP 1.0 forbids two on one name")
        targets.add(target)
        chosen = [c for c in entry if isinstance(c.tag, str) and c.tag.startswith(f"{{{SSC}}}") and
                  c.tag.endswith("Transformation")]
        found = transformation(chosen[0], where, problems) if len(chosen) == 1 else None
        if len(chosen) > 1:
            problems.error(where, entry, "has more than one transformation")
        entries.append((source, target, found, entry.get("suppressUnitConversion") == "true"))
    return entries


def _version(element, where, problems, what):
    """The SSP version a parameter file says it is in ("1.0" where it names another)."""
    version = element.get("version")
    if version not in VERSIONS:
        problems.error(where, element, f"version {version!r}: this reader reads SSP {' and '.join(VERSIONS)} {what} "
                       "(version=\"1.0\" or \"2.0\")")
        return "1.0"
    return version


def _informative(element, where, problems, version, children):
    """Refuse a child of a parameter set or mapping other than ``children`` and annotations; SSP
    2.0's metadata and signatures are not read, with a warning."""
    for child in element:
        if not isinstance(child.tag, str) or child.tag in children or child.tag == q(SSC, "Annotations"):
            continue
        if child.tag in (q(SSC, "MetaData"), q(SSC, "Signature")) and version == "2.0":
            problems.warn(where, child, "information with no effect on a simulation, is not read")
        else:
            problems.error(where, child, f"is not a child of {element.tag.split('}')[-1]} in SSP {version} that this "
                           f"reader implements")


def _load(binding_element, source, where, problems, open_file, schema_warnings):
    """The root element of a referenced .ssv or .ssm file, or None."""
    if binding_element.get("sourceBase", "SSD") != "SSD":
        problems.error(where, binding_element, f"sourceBase {binding_element.get('sourceBase')!r}: only files beside "
                       "the SSD (sourceBase SSD) are implemented")
        return None, None
    data, name = open_file(source)
    if data is None:
        problems.error(where, binding_element, f"source {source!r}: {name}")
        return None, None
    file_where = Where(name)
    root = parse(data, file_where)
    schema_warnings.extend(schema_violations(root, file_where))
    return root, file_where


def _content(element, source, holder, expected, where, problems, open_file, schema_warnings):
    """(root, its Where) of what a binding or mapping element refers to: the file ``source``
    names, or the one element inside ``holder``; (None, None) when there is none."""
    if source is not None:
        return _load(element, source, where, problems, open_file, schema_warnings)
    children = [c for c in holder if isinstance(c.tag, str)]
    for child in [c for c in children if c.tag in (q(SSC, "MetaData"), q(SSC, "Signature"))]:
        problems.warn(where, child, "information with no effect on a simulation, is not read")
        children.remove(child)
    if len(children) != 1:
        problems.error(where, holder, f"must hold one {expected}, or name its source")
        return None, None
    return children[0], where


def binding(element, where, problems, read_units, open_file, schema_warnings):
    """[(name, Value)] of one ssd:ParameterBinding: its set's values under its prefix and mapping."""
    kind = element.get("type", PARAMETER_SET)
    if kind != PARAMETER_SET:
        problems.error(where, element, f"type {kind!r}: only SSP parameter sets ({PARAMETER_SET}) are implemented")
        return []
    inline = element.find(q(SSD, "ParameterValues"))
    source = element.get("source")
    if (source is None) == (inline is None):
        problems.error(where, element, "needs either a source or inline ssd:ParameterValues (one of them)")
        return []
    root, set_where = _content(element, source, inline, "ssv:ParameterSet", where, problems, open_file,
                               schema_warnings)
    if root is None:
        return []
    values = parameter_set(root, set_where, problems, read_units)
    prefix = element.get("prefix") or ""
    values = {prefix + name: value for name, value in values.items()}
    mapping_element = element.find(q(SSD, "ParameterMapping"))
    if mapping_element is None:
        return list(values.items())
    if mapping_element.get("type", PARAMETER_MAPPING) != PARAMETER_MAPPING:
        problems.error(where, mapping_element, f"type {mapping_element.get('type')!r}: only SSP parameter mappings "
                       f"({PARAMETER_MAPPING}) are implemented")
        return []
    root, map_where = _content(mapping_element, mapping_element.get("source"), mapping_element,
                               "ssm:ParameterMapping", where, problems, open_file, schema_warnings)
    if root is None:
        return []
    mapped = []
    # only the mapped values apply, under their mapped names (SSP 1.0, 7.1); the prefix applies
    # to the set's names before the mapping does (5.2.3)
    for source_name, target, found, suppress in parameter_mapping(root, map_where, problems):
        value = values.get(source_name)
        if value is None:
            problems.warn(map_where, root, f"maps {source_name!r}, which the parameter set does not give")
            continue
        mapped.append((target, _transformed(value, found, suppress, map_where, root, problems)))
    return mapped


def _transformed(value, found, suppress, where, element, problems):
    if found is None:
        return Value(value.type, value.value, value.unit, None, suppress)
    if isinstance(found, Linear):
        if value.type != "Real":
            problems.error(where, element, f"{found} applies to Real parameters, not {value.type}")
            return value
        return Value(value.type, value.value, value.unit, found, suppress)
    allowed = {"BooleanMappingTransformation": "Boolean", "IntegerMappingTransformation": "Integer",
               "EnumerationMappingTransformation": "Enumeration"}[found.kind]
    if value.type != allowed:
        problems.error(where, element, f"{found.kind} applies to {allowed} parameters, not {value.type}")
        return value
    return Value(value.type, dict(found.entries).get(value.value, value.value))


def inside(folder, source):
    """(the path, None) of the file ``source`` (relative, "file:" allowed) names in ``folder``, the
    archive's or the loose SSD's; (None, why not) for a URL, an absolute path or one that leads out
    of ``folder``, symbolic links resolved: a file from someone else reads only what it brings."""
    if not isinstance(source, str):
        return None, f"{source!r} is not a path"
    if "://" in source and not source.startswith("file:"):
        return None, "only relative paths inside the SSP (or beside the SSD) are implemented, not URLs"
    name = source.removeprefix("file:")
    if PurePosixPath(name).is_absolute() or PureWindowsPath(name).is_absolute() or PureWindowsPath(name).drive:
        return None, "is an absolute path; a file of an SSP is named relative to the SSD, inside the SSP (or beside the SSD)"
    folder = Path(folder).resolve()
    path = (folder / name).resolve()
    if not path.is_relative_to(folder):
        return None, "climbs out of the folder of the SSD (symbolic links followed); a file of an SSP is inside the SSP (or beside the SSD)"
    return path, None


def opener(folder):
    """open_file(source) for files beside the SSD: (bytes, its name) or (None, why not)."""

    def open_file(source):
        path, why = inside(folder, source)
        if path is None:
            return None, why
        if not path.is_file():
            return None, f"no such file {path}"
        return path.read_bytes(), str(path)
    return open_file
