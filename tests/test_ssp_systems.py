"""SSP 1.0 as other tools write it: transformations on connections, parameter sets and mappings
in files, nested systems with system connectors, the dependency pattern no component order can
serve, FMUs that cannot run here; every element refused by name and line.

Each system is written here (SSD files, and archives with .ssv and .ssm members) around
tests/all_types (a C FMU), run by crane-cosim, and compared with the same system wired by hand
in a plain fmpy loop: FMU2Slave instances whose values are set and got one by one.
"""
import shutil
import zipfile

import pytest

from cosim.engine import recording
from cosim.paper import runner
from cosim import ssp
from cosim.paper.runner import RunFailed
from cosim.system import ConfigurationError
from cosim_helpers import cosim
from ssp_helpers import H, Plain, assert_same, connection, loop

NS = (f'xmlns:ssd="{ssp.SSD}" xmlns:ssc="{ssp.SSC}" xmlns:ssv="{ssp.SSV}" xmlns:ssm="{ssp.SSM}"')
# real_in and real_out declare no unit in the FMU; the system file says they are in s, like time_out
CONNECTORS = "".join(f'<ssd:Connector name="{name}" kind="{kind}">{typed}</ssd:Connector>' for name, kind, typed in (
    ("real_in", "input", '<ssc:Real unit="s"/>'), ("real_out", "output", '<ssc:Real unit="s"/>'),
    ("time_out", "output", ""), ("integer_in", "input", ""), ("integer_out", "output", ""),
    ("boolean_in", "input", ""), ("boolean_out", "output", ""), ("choice_in", "input", ""), ("choice_out", "output", "")))
UNITS = '<ssd:Units><ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit></ssd:Units>'



def component(name, fmu, bindings=""):
    return (f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source="{fmu}">'
            f'<ssd:Connectors>{CONNECTORS}</ssd:Connectors>{bindings}</ssd:Component>')


def inline(**values):
    """An inline parameter binding of typed values: name=("Real", 1.5), ..."""
    parameters = "".join(f'<ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>' for n, (t, v) in values.items())
    return (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
            f'name="p"><ssv:Parameters>{parameters}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
            '</ssd:ParameterBinding></ssd:ParameterBindings>')


def ssd(path, elements, connections, stop_time=0.5, extra="", system_extra=""):
    path.write_text(f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} version="1.0" '
                    f'name="{path.stem}">\n<ssd:System name="{path.stem}">{system_extra}\n'
                    f'<ssd:Elements>{elements}</ssd:Elements>\n<ssd:Connections>{connections}</ssd:Connections>\n'
                    f'</ssd:System>{extra}\n{UNITS}\n<ssd:DefaultExperiment startTime="0" stopTime="{stop_time}"/>\n'
                    '</ssd:SystemStructureDescription>\n')
    return path


def run(path, tmp_path, algorithm="gauss-seidel"):
    out = tmp_path / f"out-{algorithm}"
    runner.run(ssp.read(path), out, algorithm, base_dir=path.parent, plot=False)
    return recording.read(out / "results.csv")


# --- transformations on connections -------------------------------------------------------------
def test_each_transformation_on_a_connection_applies(tmp_path, all_types_fmu):
    """factor 2, offset 3 on a Real; an Integer table; a Boolean table; Enumeration items renamed."""
    linear = '<ssc:LinearTransformation factor="2" offset="3"/>'
    integer = '<ssc:IntegerMappingTransformation><ssc:MapEntry source="4" target="40"/></ssc:IntegerMappingTransformation>'
    boolean = ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
               '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>')
    names = ('<ssc:EnumerationMappingTransformation><ssc:MapEntry source="two" target="three"/>'
             '</ssc:EnumerationMappingTransformation>')
    path = ssd(tmp_path / "transformed.ssd",
               component("a", all_types_fmu, inline(real_in=("Real", 1.5), integer_in=("Integer", 1),
                                                    choice_p=("Integer", 2), boolean_p=("Boolean", "true"))) +
               component("b", all_types_fmu),
               connection("a.real_out", "b.real_in", linear) + connection("a.integer_out", "b.integer_in", integer) +
               connection("a.boolean_out", "b.boolean_in", boolean) + connection("a.choice_out", "b.choice_in", names))
    results = run(path, tmp_path)
    # a: real_out = 1 * 1.5, integer_out = 1 + 0, boolean_out = false xor true, choice_out = one moved on by one
    assert results["a.real_out"][0] == 1.5 and results["b.real_out"][0] == 2 * 1.5 + 3
    assert results["a.integer_out"][0] == 1 and results["b.integer_out"][0] == 1  # 1 is not in the table
    assert results["a.boolean_out"][0] == 1 and results["b.boolean_out"][0] == 0  # true mapped to false
    assert results["a.choice_out"][0] == 2 and results["b.choice_out"][0] == 3   # two renamed three
    plain = Plain(all_types_fmu, ["a", "b"], tmp_path)
    for variable, value in (("real_in", 1.5), ("integer_in", 1), ("choice_p", 2), ("boolean_p", True)):
        plain.set("a", variable, value)

    def exchange(t):
        plain.set("b", "real_in", 2 * plain.get("a", "real_out") + 3)
        plain.set("b", "integer_in", {4: 40}.get(plain.get("a", "integer_out"), plain.get("a", "integer_out")))
        plain.set("b", "boolean_in", not plain.get("a", "boolean_out"))
        plain.set("b", "choice_in", {2: 3}.get(plain.get("a", "choice_out"), plain.get("a", "choice_out")))
    columns = ["a.real_out", "b.real_out", "b.integer_out", "b.boolean_out", "b.choice_out"]
    assert_same(results, loop(plain, 100, exchange, columns), columns)


def test_a_transformation_that_does_not_fit_is_refused_by_name(tmp_path, all_types_fmu):
    linear = '<ssc:LinearTransformation factor="2"/>'
    path = ssd(tmp_path / "wrong.ssd", component("a", all_types_fmu) + component("b", all_types_fmu),
               connection("a.integer_out", "b.integer_in", linear))
    with pytest.raises(ConfigurationError, match="LinearTransformation applies to Real connectors, not Integer to Integer"):
        run(path, tmp_path)


# --- parameter sets and mappings ------------------------------------------------------------------
SSV_FILE = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{ssp.SSV}" xmlns:ssc="{ssp.SSC}" version="1.0" name="plant data">
  <ssv:Parameters>
    <ssv:Parameter name="gain"><ssv:Real value="12.5" unit="percent"/></ssv:Parameter>
    <ssv:Parameter name="level"><ssv:Real value="4"/></ssv:Parameter>
    <ssv:Parameter name="count"><ssv:Integer value="7"/></ssv:Parameter>
    <ssv:Parameter name="unused"><ssv:Real value="1"/></ssv:Parameter>
  </ssv:Parameters>
  <ssv:Units><ssc:Unit name="percent"><ssc:BaseUnit factor="0.01"/></ssc:Unit></ssv:Units>
</ssv:ParameterSet>
'''
SSM_FILE = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssm:ParameterMapping xmlns:ssm="{ssp.SSM}" xmlns:ssc="{ssp.SSC}" version="1.0">
  <ssm:MappingEntry source="gain" target="real_p"><ssc:LinearTransformation factor="10" offset="1"/></ssm:MappingEntry>
  <ssm:MappingEntry source="level" target="real_in"/>
  <ssm:MappingEntry source="count" target="integer_p">
    <ssc:IntegerMappingTransformation><ssc:MapEntry source="7" target="70"/></ssc:IntegerMappingTransformation>
  </ssm:MappingEntry>
</ssm:ParameterMapping>
'''


def test_a_parameter_file_with_a_mapping_in_an_archive_and_the_precedence_of_levels(tmp_path, all_types_fmu):
    """a takes its parameters from resources/plant.ssv through resources/plant.ssm: real_p =
    10 * 0.125 + 1 (12.5 % in the set's unit, converted, then transformed), real_in = 4,
    integer_p = 70. b takes the same file by a system-level binding with the prefix "b.", and a
    later system-level binding sets b.real_in = 2, which wins over the file."""
    file_binding = ('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/plant.ssv">'
                    '<ssd:ParameterMapping source="resources/plant.ssm"/></ssd:ParameterBinding></ssd:ParameterBindings>')
    system_bindings = ('<ssd:ParameterBindings>'
                       '<ssd:ParameterBinding source="resources/plant.ssv" prefix="b."/>'
                       '<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="late">'
                       '<ssv:Parameters><ssv:Parameter name="b.real_in"><ssv:Real value="2"/></ssv:Parameter>'
                       '<ssv:Parameter name="b.level"><ssv:Real value="9"/></ssv:Parameter>'
                       '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
                       '</ssd:ParameterBindings>')
    work = tmp_path / "archive"
    (work / "resources").mkdir(parents=True)
    shutil.copy(all_types_fmu, work / "resources" / "AllTypes.fmu")
    (work / "resources" / "plant.ssv").write_text(SSV_FILE)
    (work / "resources" / "plant.ssm").write_text(SSM_FILE)
    ssd(work / "SystemStructure.ssd", component("a", "resources/AllTypes.fmu", file_binding) +
        component("b", "resources/AllTypes.fmu"), "", system_extra=system_bindings)
    archive = tmp_path / "bound.ssp"
    with zipfile.ZipFile(archive, "w") as out:
        for member in work.rglob("*"):
            out.write(member, member.relative_to(work).as_posix())
    system = ssp.read(archive)
    assert system.components["a"].parameters == {"real_p": 10 * 0.125 + 1, "real_in": 4.0, "integer_p": 70}
    # without a mapping every value of the set applies by its name; b.real_in = 2 comes later, and wins
    assert system.components["b"].parameters == {"real_in": 2.0}
    assert any("parameter 'b.gain' matches no variable" in w for w in system.warnings)
    results = run(archive, tmp_path)
    assert results["a.real_out"][0] == (10 * 0.125 + 1) * 4.0 and results["b.real_out"][0] == 2.0
    assert results["a.integer_out"][0] == 70
    done = cosim("run", "--no-plot", "--system", archive, "--out", tmp_path / "cli")
    assert done.returncode == 0 and "warning: " in done.stderr and "matches no variable" in done.stderr


# --- nested systems -------------------------------------------------------------------------------------
def test_a_nested_system_with_its_own_connectors_is_flattened(tmp_path, all_types_fmu):
    """sub holds b; a.real_out enters sub through its input u (factor 2 on the way in), b's output
    leaves through y to c (offset 1 on the way out). Columns keep the path: sub.b.real_out."""
    doubled = '<ssc:LinearTransformation factor="2"/>'
    sub = ('<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>'
           '<ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>'
           f'<ssd:Elements>{component("b", all_types_fmu, inline(real_p=("Real", 3.0)))}</ssd:Elements>'
           f'<ssd:Connections>{connection(".u", "b.real_in", doubled)}'
           f'{connection("b.real_out", ".y")}</ssd:Connections></ssd:System>')
    path = ssd(tmp_path / "nested.ssd", component("a", all_types_fmu) + sub + component("c", all_types_fmu),
               connection("a.time_out", "sub.u") +
               connection("sub.y", "c.real_in", '<ssc:LinearTransformation offset="1"/>'))
    results = run(path, tmp_path)
    assert "sub.b.real_out" in results
    plain = Plain(all_types_fmu, ["a", "b", "c"], tmp_path)
    plain.set("b", "real_p", 3.0)

    def exchange(t):
        plain.set("b", "real_in", 2 * plain.get("a", "time_out"))
        plain.set("c", "real_in", plain.get("b", "real_out") + 1)
    columns = ["a.time_out", "sub.b.real_out", "c.real_out"]
    rows = loop(plain, 100, exchange, ["a.time_out", "b.real_out", "c.real_out"])
    assert_same(results, rows, columns)
    assert results["c.real_out"][-1] == pytest.approx(3.0 * 2 * 0.5 + 1)


# --- ordering by variables ----------------------------------------------------------------------------------
def _pattern(tmp_path, fmu, *links):
    return ssd(tmp_path / "pattern.ssd", component("A", fmu) + component("B", fmu),
               "".join(connection(a, b) for a, b in links), stop_time=1.0)


def test_outputs_ordered_by_their_dependencies_not_by_components(tmp_path, all_types_fmu):
    """A.time_out depends on no input (a state), B.real_out on B.real_in, A.real_out on A.real_in:
    A feeds B and B feeds A, with no loop of variables. Gauss-Seidel reads A.time_out, sets
    B.real_in, reads B.real_out, sets A.real_in, reads A.real_out, as the hand-written loop."""
    path = _pattern(tmp_path, all_types_fmu, ("A.time_out", "B.real_in"), ("B.real_out", "A.real_in"))
    results = run(path, tmp_path)
    plain = Plain(all_types_fmu, ["A", "B"], tmp_path)

    def exchange(t):
        plain.set("B", "real_in", plain.get("A", "time_out"))
        plain.set("A", "real_in", plain.get("B", "real_out"))
    columns = ["A.time_out", "B.real_out", "A.real_out"]
    assert_same(results, loop(plain, 200, exchange, columns), columns)
    assert results["A.real_out"][-1] == 1.0  # at t = 1 s, every value of this point
    jacobi = run(path, tmp_path, "jacobi")  # the same system, each input from the point before
    assert jacobi["A.real_out"][-1] == pytest.approx(1.0 - 2 * H)


def test_an_algebraic_loop_is_named_variable_by_variable_and_jacobi_runs_it(tmp_path, all_types_fmu):
    path = _pattern(tmp_path, all_types_fmu, ("A.real_out", "B.real_in"), ("B.real_out", "A.real_in"))
    with pytest.raises(ConfigurationError) as refused:
        run(path, tmp_path)
    message = str(refused.value)
    assert "algebraic loop: " in message
    assert "A.real_out depends on A.real_in, fed by B.real_out" in message
    assert "B.real_out depends on B.real_in, fed by A.real_out" in message
    run(path, tmp_path, "jacobi")


# --- FMUs that cannot run here ---------------------------------------------------------------------------------
def _rebuilt(fmu, path, members=None, description=None):
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(path, "w") as out:
        for name in source.namelist():
            data = source.read(name)
            if name == "modelDescription.xml" and description:
                data = description(data.decode()).encode()
            out.writestr((members or {}).get(name, name), data)
    return path


def test_an_fmu_without_a_binary_for_this_platform_is_refused_before_anything_runs(tmp_path, all_types_fmu):
    windows = _rebuilt(all_types_fmu, tmp_path / "win.fmu",
                       {"binaries/linux64/AllTypes.so": "binaries/win64/AllTypes.dll"})
    path = ssd(tmp_path / "win.ssd", component("a", windows), "")
    done = cosim("run", "--no-plot", "--system", path, "--out", tmp_path / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "has binaries for win64 only, none for linux64 (binaries/linux64/AllTypes.so)" in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_model_description_fmpy_rejects_runs_with_lenient_and_a_warning(tmp_path, all_types_fmu):
    broken = _rebuilt(all_types_fmu, tmp_path / "broken.fmu", description=lambda xml: xml.replace(
        'name="choice_in" valueReference="3" causality="input" variability="discrete"',
        'name="choice_in" valueReference="3" causality="input" variability="continuous"'))
    path = ssd(tmp_path / "broken.ssd", component("a", broken), "")
    refused = cosim("run", "--no-plot", "--system", path, "--out", tmp_path / "strict")
    assert refused.returncode == 2
    assert 'is of type Enumeration and must have variability != "continuous"' in refused.stderr
    assert "--lenient loads it without fmpy's validation" in refused.stderr
    done = cosim("run", "--no-plot", "--system", path, "--lenient", "--out", tmp_path / "lenient")
    assert done.returncode == 0, done.stderr
    assert "warning: component 'a'" in done.stderr and "loaded without validation (--lenient)" in done.stderr


# --- what the reader refuses, and what it warns of ---------------------------------------------------------------
@pytest.mark.parametrize("change, message", [
    (('<ssd:Elements>', '<ssd:SignalDictionaries/><ssd:Elements>'),
     "line 4, ssd:SignalDictionaries: signal dictionaries are not implemented"),
    (('<ssd:Elements>', '<ssd:Elements><ssd:Bogus/>'), "ssd:Bogus: is not a child of ssd:Elements in SSP 1.0"),
    (('version="1.0" name', 'version="3.0" name'), "version '3.0': this reader reads SSP 1.0 and 2.0"),
    (('startTime="0"', 'startTime="1"'), "startTime 1: the master starts every run at 0 s"),
    (('<ssd:Connections>', '<ssd:Connections><ssd:Connection startElement="a" startConnector="real_out" '
                           'endElement="z" endConnector="real_in"/>'), "element 'z' is not in this system"),
    (('endConnector="real_in"', 'endConnector="real_in" colour="red"'), "attribute 'colour' is not one this reader "
                                                                         "implements"),
    (('<ssd:Connections>', '<ssd:Connections><ssd:Connection startElement="a" startConnector="real_in" '
                           'endElement="b" endConnector="integer_in"/>'),
     "SSP 1.0 allows no connection between these kinds"),
])
def test_an_element_the_reader_does_not_implement_is_refused_with_file_and_line(tmp_path, all_types_fmu, change,
                                                                                 message):
    path = ssd(tmp_path / "s.ssd", component("a", all_types_fmu) + component("b", all_types_fmu),
               connection("a.real_out", "b.real_in"))
    text = path.read_text()
    assert change[0] in text
    path.write_text(text.replace(change[0], change[1], 1))
    with pytest.raises(ConfigurationError) as refused:
        ssp.read(path)
    assert message in str(refused.value) and f"{path}, line " in str(refused.value)


def test_a_system_without_components_is_refused(tmp_path):
    path = ssd(tmp_path / "empty.ssd", "", "")
    with pytest.raises(ConfigurationError, match="the system has no components"):
        ssp.read(path)


def test_a_schema_violation_that_changes_no_meaning_is_a_warning(tmp_path, all_types_fmu):
    """ssd:DefaultExperiment written before ssd:System (the schema's order is System first)."""
    path = ssd(tmp_path / "order.ssd", component("a", all_types_fmu), "")
    text = path.read_text()
    experiment = '<ssd:DefaultExperiment startTime="0" stopTime="0.5"/>\n'
    path.write_text(text.replace(experiment, "").replace('<ssd:System name', experiment + '<ssd:System name', 1))
    system = ssp.read(path)
    assert any("(the SSP 1.0 schema)" in w and "DefaultExperiment" in w for w in system.warnings), system.warnings


def test_a_discarding_fmu_in_an_ssp_fails_as_in_a_scenario(tmp_path, all_types_fmu):
    path = ssd(tmp_path / "discard.ssd", component("a", all_types_fmu, inline(discard_at=("Real", 0.1))), "")
    with pytest.raises(RunFailed, match="without ending the simulation"):
        run(path, tmp_path)


def test_a_value_bound_to_a_system_connector_reaches_the_parameter_it_feeds(tmp_path, all_types_fmu):
    """sub's parameter connector gain feeds b.real_p; the top system binds sub.gain = 5."""
    b = component("b", all_types_fmu).replace("</ssd:Connectors>",
                                              '<ssd:Connector name="real_p" kind="parameter"/></ssd:Connectors>')
    sub = ('<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="gain" kind="parameter"><ssc:Real/>'
           f'</ssd:Connector></ssd:Connectors><ssd:Elements>{b}</ssd:Elements>'
           f'<ssd:Connections>{connection(".gain", "b.real_p")}</ssd:Connections></ssd:System>')
    binding = inline(**{"sub.gain": ("Real", 5.0), "sub.b.real_in": ("Real", 0.5)})
    path = ssd(tmp_path / "bound.ssd", sub, "", system_extra=binding)
    system = ssp.read(path)
    assert system.components["sub.b"].parameters == {"real_p": 5.0, "real_in": 0.5}
    assert run(path, tmp_path)["sub.b.real_out"][0] == 2.5
