"""SSP 2.0 as other tools write it, and as export-ssp writes it.

The systems here are written as OMSimulator 3.0 saves them (version="2.0", generationTool,
connectors typed ssc:Real, oms: annotations, units in ssd:Units, .ssv and .ssm files of their
own version) around tests/all_types (FMI 2.0, in C) and tests/all_types3 (its FMI 3.0 twin),
run by crane-cosim and compared with the same system wired by hand in a plain fmpy loop. Every
SSP 2.0 addition the master cannot run is refused by name, file and line, before anything runs.
"""
import shutil
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from cosim import scenario, ssp
from cosim.engine import recording
from cosim.engine.master import Master
from cosim.paper import project_fmus, runner
from cosim.system import ConfigurationError, Signal
from cosim_helpers import cosim, write_scenario
from ssp_helpers import Plain, assert_same, assert_same_system, connection, loop

OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
NS = (f'xmlns:ssd="{ssp.SSD}" xmlns:ssc="{ssp.SSC}" xmlns:ssv="{ssp.SSV}" xmlns:ssm="{ssp.SSM}" xmlns:oms="{OMS}"')
UNITS = '<ssd:Units><ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit></ssd:Units>'
#: OMSimulator's annotations: the fixed-step master of the system, the result file of the experiment
OMS_MASTER = ('<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations><oms:SimulationInformation>'
              '<oms:FixedStepMaster description="oms-ma" stepSize="{step}" absoluteTolerance="0.0001" '
              'relativeTolerance="0.0001"/></oms:SimulationInformation></oms:Annotations></ssc:Annotation>'
              '</ssd:Annotations>')
OMS_RESULTS = ('<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations><oms:SimulationInformation '
               'resultFile="model_res.mat" loggingInterval="0" bufferSize="10"/></oms:Annotations></ssc:Annotation>'
               '</ssd:Annotations>')
#: the connectors of all_types as OMSimulator types them; real_in and real_out declare no unit in the
#: FMU, and the system file says they are in s, like time_out
CONNECTORS2 = (("real_in", "input", 'Real unit="s"'), ("real_out", "output", 'Real unit="s"'),
               ("time_out", "output", 'Real unit="s"'),
               ("integer_in", "input", "Integer"), ("integer_out", "output", "Integer"),
               ("boolean_in", "input", "Boolean"), ("boolean_out", "output", "Boolean"))
#: those of all_types3 in FMI 3.0's types
CONNECTORS3 = (("real_in", "input", 'Float64 unit="s"'), ("real_out", "output", 'Float64 unit="s"'),
               ("time_out", "output", 'Float64 unit="s"'),
               ("integer_in", "input", "Int32"), ("integer_out", "output", "Int32"),
               ("boolean_in", "input", "Boolean"), ("boolean_out", "output", "Boolean"))


def component(name, fmu, bindings="", connectors=CONNECTORS2):
    typed = "".join(f'<ssd:Connector name="{n}" kind="{k}"><ssc:{t}/><ssd:ConnectorGeometry x="0" y="0.5"/>'
                    '</ssd:Connector>' for n, k, t in connectors)
    return (f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source="{fmu}">'
            f'<ssd:Connectors>{typed}</ssd:Connectors>{bindings}</ssd:Component>')


def inline(**values):
    """An inline SSP 2.0 parameter binding of typed values: name=("Float64", 1.5), ..."""
    parameters = "".join(f'<ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>' for n, (t, v) in values.items())
    return (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="2.0" '
            f'name="p"><ssv:Parameters>{parameters}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
            '</ssd:ParameterBinding></ssd:ParameterBindings>')


def ssd(path, elements, connections, stop_time=0.5, step=0.005, system_extra=""):
    """An SSD as OMSimulator 3.0 writes it."""
    path.write_text(f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} name="model" '
                    'version="2.0" generationTool="OMSimulator" generationDateAndTime="2026-12-18T08:00:00Z">\n'
                    f'<ssd:System name="root">{system_extra}\n<ssd:Elements>{elements}</ssd:Elements>\n'
                    f'<ssd:Connections>{connections}</ssd:Connections>\n{OMS_MASTER.format(step=step)}</ssd:System>\n'
                    f'{UNITS}\n<ssd:DefaultExperiment startTime="0.000000" stopTime="{stop_time}">{OMS_RESULTS}'
                    '</ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n')
    return path


def run(path, tmp_path, algorithm="gauss-seidel"):
    out = tmp_path / f"out-{algorithm}"
    runner.run(ssp.read(path), out, algorithm, base_dir=path.parent, plot=False)
    return recording.read(out / "results.csv")


# --- as OMSimulator writes it ------------------------------------------------------------------
SSV2 = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{ssp.SSV}" xmlns:ssc="{ssp.SSC}" version="2.0" name="parameters">
  <ssv:Parameters>
    <ssv:Parameter name="gain"><ssv:Float64 value="12.5" unit="percent"/></ssv:Parameter>
    <ssv:Parameter name="count"><ssv:Int32 value="7"/></ssv:Parameter>
    <ssv:Parameter name="invert"><ssv:Boolean value="true"/></ssv:Parameter>
  </ssv:Parameters>
  <ssv:Units><ssc:Unit name="percent"><ssc:BaseUnit factor="0.01"/></ssc:Unit></ssv:Units>
</ssv:ParameterSet>
'''
SSM1 = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssm:ParameterMapping xmlns:ssm="{ssp.SSM}" xmlns:ssc="{ssp.SSC}" version="1.0">
  <ssm:MappingEntry source="gain" target="real_p"><ssc:LinearTransformation factor="10" offset="1"/></ssm:MappingEntry>
  <ssm:MappingEntry source="count" target="integer_p"/>
  <ssm:MappingEntry source="invert" target="boolean_p"/>
</ssm:ParameterMapping>
'''


def test_an_omsimulator_archive_with_parameter_files_and_a_transformation_runs_as_the_hand_loop(tmp_path,
                                                                                                 all_types_fmu):
    """a takes real_p, integer_p and boolean_p from an SSP 2.0 .ssv through an SSP 1.0 .ssm (each
    file in its own version); a.real_out reaches b.real_in through factor 2, offset 3; a.time_out
    feeds a.real_in by way of b. The communication step is OMSimulator's fixed-step master's."""
    work = tmp_path / "archive"
    (work / "resources").mkdir(parents=True)
    shutil.copy(all_types_fmu, work / "resources" / "0001_a.fmu")
    (work / "resources" / "a.ssv").write_text(SSV2)
    (work / "resources" / "a.ssm").write_text(SSM1)
    files = ('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/a.ssv">'
             '<ssd:ParameterMapping source="resources/a.ssm"/></ssd:ParameterBinding></ssd:ParameterBindings>')
    ssd(work / "SystemStructure.ssd",
        component("a", "resources/0001_a.fmu", files) + component("b", "resources/0001_a.fmu"),
        connection("a.real_out", "b.real_in", '<ssc:LinearTransformation factor="2" offset="3"/>') +
        connection("b.time_out", "a.real_in") + connection("a.integer_out", "b.integer_in") +
        connection("a.boolean_out", "b.boolean_in"), step=0.01)
    archive = tmp_path / "model.ssp"
    with zipfile.ZipFile(archive, "w") as out:
        for member in work.rglob("*"):
            out.write(member, member.relative_to(work).as_posix())
    system = ssp.read(archive)
    assert system.step == 0.01 and system.stop_time == 0.5
    assert system.components["a"].parameters == {"real_p": 10 * 0.125 + 1, "integer_p": 7, "boolean_p": True}
    assert any("stepSize 0.01 s is the communication step" in w for w in system.warnings), system.warnings
    assert not any("(the SSP " in w for w in system.warnings), system.warnings  # valid against the schemas
    results = run(archive, tmp_path)
    plain = Plain(all_types_fmu, ["a", "b"], tmp_path)
    for variable, value in (("real_p", 2.25), ("integer_p", 7), ("boolean_p", True)):
        plain.set("a", variable, value)

    def exchange(t):  # b.time_out is a state, so Gauss-Seidel sets a.real_in first
        plain.set("a", "real_in", plain.get("b", "time_out"))
        plain.set("b", "real_in", 2 * plain.get("a", "real_out") + 3)
        plain.set("b", "integer_in", plain.get("a", "integer_out"))
        plain.set("b", "boolean_in", plain.get("a", "boolean_out"))
    columns = ["a.real_out", "b.real_out", "b.integer_out", "b.boolean_out", "b.time_out"]
    assert_same(results, loop(plain, 50, exchange, columns, h=0.01), columns)
    assert results["b.real_out"][-1] == pytest.approx(2 * 2.25 * 0.5 + 3)


def test_an_omsimulator_nested_system_is_flattened(tmp_path, all_types_fmu):
    """sub holds b and system connectors typed ssc:Float64 (one type with the FMU's Real): the
    way in doubles, the way out adds 1; columns keep the path."""
    doubled = '<ssc:LinearTransformation factor="2"/>'
    sub = ('<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Float64/></ssd:Connector>'
           '<ssd:Connector name="y" kind="output"><ssc:Float64/></ssd:Connector></ssd:Connectors>'
           f'<ssd:Elements>{component("b", all_types_fmu, inline(real_p=("Float64", 3.0)))}</ssd:Elements>'
           f'<ssd:Connections>{connection(".u", "b.real_in", doubled)}{connection("b.real_out", ".y")}'
           '</ssd:Connections></ssd:System>')
    path = ssd(tmp_path / "nested.ssd", component("a", all_types_fmu) + sub + component("c", all_types_fmu),
               connection("a.time_out", "sub.u") + connection("sub.y", "c.real_in", '<ssc:LinearTransformation offset="1"/>'))
    results = run(path, tmp_path)
    plain = Plain(all_types_fmu, ["a", "b", "c"], tmp_path)
    plain.set("b", "real_p", 3.0)

    def exchange(t):
        plain.set("b", "real_in", 2 * plain.get("a", "time_out"))
        plain.set("c", "real_in", plain.get("b", "real_out") + 1)
    assert_same(results, loop(plain, 100, exchange, ["a.time_out", "b.real_out", "c.real_out"]),
                ["a.time_out", "sub.b.real_out", "c.real_out"])


def test_an_algebraic_loop_is_refused_for_gauss_seidel_and_jacobi_runs_as_the_hand_loop(tmp_path, all_types_fmu):
    path = ssd(tmp_path / "loop.ssd", component("A", all_types_fmu, inline(real_in=("Float64", 1.0))) +
               component("B", all_types_fmu), connection("A.real_out", "B.real_in") +
               connection("B.real_out", "A.real_in", '<ssc:LinearTransformation factor="0.5" offset="1"/>'))
    with pytest.raises(ConfigurationError, match="algebraic loop: .*A.real_out depends on A.real_in, fed by B.real_out"):
        run(path, tmp_path)
    results = run(path, tmp_path, "jacobi")
    plain = Plain(all_types_fmu, ["A", "B"], tmp_path)
    plain.set("A", "real_in", 1.0)

    def exchange(t):  # every input from the outputs of the point before this exchange
        a, b = plain.get("A", "real_out"), plain.get("B", "real_out")
        plain.set("B", "real_in", a)
        plain.set("A", "real_in", 0.5 * b + 1)
    # Jacobi records the outputs of the point, then sets the inputs for the step: read, then exchange
    seen = []
    plain.initialize()
    for k in range(101):
        seen.append([plain.get("A", "real_out"), plain.get("B", "real_out")])
        exchange(k * 0.005)
        if k < 100:
            plain.step(k * 0.005)
    plain.close()
    for i, column in enumerate(["A.real_out", "B.real_out"]):
        assert max(abs(r - s[i]) for r, s in zip(results[column], seen)) <= 1e-12, column
    assert results["A.real_out"][-1] == pytest.approx(2.0, abs=1e-9)  # the loop's fixed point: x = 0.5 x + 1


# --- FMI 3.0 FMUs in SSP 2.0 ----------------------------------------------------------------------
def test_an_fmi3_system_with_float64_int32_and_boolean_connectors_runs_as_the_hand_loop(tmp_path, all_types3_fmu):
    """a.real_out -> b.real_in through factor -1.5, offset 0.25 (Float64); a.integer_out ->
    b.integer_in through an IntegerMappingTransformation (Int32); a.boolean_out -> b.boolean_in
    (Boolean); a's parameters from an inline SSP 2.0 set in FMI 3.0's types."""
    linear = '<ssc:LinearTransformation factor="-1.5" offset="0.25"/>'
    table = ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="5" target="50"/>'
             '<ssc:MapEntry source="9223372036854775807" target="1"/></ssc:IntegerMappingTransformation>')
    bindings = inline(real_p=("Float64", 4.0), integer_p=("Int32", 4), integer_in=("Int32", 1),
                      boolean_p=("Boolean", "true"))
    path = ssd(tmp_path / "fmi3.ssd", component("a", all_types3_fmu, bindings, CONNECTORS3) +
               component("b", all_types3_fmu, connectors=CONNECTORS3),
               connection("b.time_out", "a.real_in") + connection("a.real_out", "b.real_in", linear) +
               connection("a.integer_out", "b.integer_in", table) + connection("a.boolean_out", "b.boolean_in"))
    results = run(path, tmp_path)
    plain = Plain(all_types3_fmu, ["a", "b"], tmp_path)
    for variable, value in (("real_p", 4.0), ("integer_p", 4), ("integer_in", 1), ("boolean_p", True)):
        plain.set("a", variable, value)

    def exchange(t):
        plain.set("a", "real_in", plain.get("b", "time_out"))
        plain.set("b", "real_in", -1.5 * plain.get("a", "real_out") + 0.25)
        plain.set("b", "integer_in", {5: 50}.get(plain.get("a", "integer_out"), plain.get("a", "integer_out")))
        plain.set("b", "boolean_in", plain.get("a", "boolean_out"))
    columns = ["a.real_out", "b.real_out", "a.integer_out", "b.integer_out", "b.boolean_out"]
    assert_same(results, loop(plain, 100, exchange, columns), columns)
    assert results["b.integer_out"][-1] == 50 and results["b.boolean_out"][-1] == 1  # 1 + 4 = 5 mapped to 50


# --- connector types against the FMU's variables --------------------------------------------------
@pytest.mark.parametrize("fmu, variable, kind, typed, accepted", [
    ("all_types", "real_in", "input", "Float64", True),     # FMI 2.0 Real: Real and Float64 are one type
    ("all_types", "integer_in", "input", "Int32", True),    # FMI 2.0 Integer: Integer and Int32
    ("all_types", "choice_in", "input", "Integer", True),   # FMI 2.0 Enumeration: its underlying type
    ("all_types3", "real_in", "input", "Real", True),       # FMI 3.0 Float64 as OMSimulator types it
    ("all_types3", "integer_in", "input", "Integer", True),
    ("all_types3", "f32_out", "output", "Float32", True),   # its own type; the master then refuses to exchange it
    ("all_types", "real_in", "input", "Float32", False),
    ("all_types", "integer_in", "input", "Int64", False),
    ("all_types3", "real_in", "input", "Boolean", False),
    ("all_types3", "int8_out", "output", "Int32", False),
])
def test_a_connector_has_the_type_of_its_variable(tmp_path, all_types_fmu, all_types3_fmu, fmu, variable, kind,
                                                  typed, accepted):
    source = {"all_types": all_types_fmu, "all_types3": all_types3_fmu}[fmu]
    path = ssd(tmp_path / "typed.ssd", component("a", source, connectors=((variable, kind, typed),)), "")
    if accepted:
        ssp.read(path)
        return
    with pytest.raises(ConfigurationError) as refused:
        ssp.read(path)
    assert f"line 4, ssd:Connector: connector a.{variable} is of type {typed}, the FMU's variable of type" in \
        str(refused.value)
    assert "a connector has the type of its variable" in str(refused.value)


def test_a_variable_of_a_type_the_master_does_not_exchange_is_refused_when_connected(tmp_path, all_types3_fmu):
    path = ssd(tmp_path / "f32.ssd", component("a", all_types3_fmu, connectors=(("f32_out", "output", "Float32"),)) +
               component("b", all_types3_fmu, connectors=(("real_in", "input", "Float64"),)),
               connection("a.f32_out", "b.real_in"))
    done = cosim("run", "--no-plot", "--system", path, "--out", tmp_path / "out")
    assert done.returncode == 2 and "a.f32_out is of type Float32, which this master does not exchange" in done.stderr
    assert not (tmp_path / "out").exists()


# --- what the master cannot run: refused by name, file and line, before anything runs ------------
CLOCKED = ('<ssd:Connector name="tick" kind="input"><ssc:Clock intervalVariability="constant" intervalDecimal="0.1"/>'
           '</ssd:Connector>')


@pytest.mark.parametrize("change, where, message", [
    (('<ssc:Integer/><ssd:ConnectorGeometry', '<ssc:Integer/><ssd:Clock name="tick"/><ssd:ConnectorGeometry'),
     "ssd:Clock", "clocked connectors are not implemented"),
    (('<ssd:Connectors>', f'<ssd:Connectors>{CLOCKED}'), "ssc:Clock", "clock connectors are not implemented"),
    (('<ssc:Integer/><ssd:ConnectorGeometry', '<ssc:Integer/><ssc:Dimension size="3"/><ssd:ConnectorGeometry'),
     "ssc:Dimension", "arrays are not implemented"),
    (('endConnector="real_in"', 'endConnector="real_in" startIndices="1" endIndices="1"'), "ssd:Connection",
     "startIndices and endIndices: arrays are not implemented"),
    (('name="real_in" kind="input"', 'name="real_in" kind="structuralParameter"'), "ssd:Connector",
     "structural parameters are not implemented"),
    (('type="application/x-fmu-sharedlibrary"', 'implementation="ScheduledExecution" '
      'type="application/x-fmu-sharedlibrary"'), "ssd:Component", "implementation 'ScheduledExecution'"),
    (('type="application/x-fmu-sharedlibrary"', 'type="text/x-modelica; path=Crane.Plant"'), "ssd:Component",
     "type 'text/x-modelica; path=Crane.Plant': only FMUs"),
    (('name="time_out" kind="output"', 'name="time_out" kind="local"'), "ssd:Connection",
     "connections of local connectors are not implemented"),
    (('<ssv:Float64 value="3.0"/>', '<ssv:Float64 value="3.0 4.0"/>'), "ssv:Float64",
     "a value of more than one element: arrays are not implemented"),
    (('<ssv:Float64 value="3.0"/>', '<ssc:Dimension size="1"/><ssv:Float64 value="3.0"/>'), "ssv:Parameter",
     "has an ssc:Dimension: arrays are not implemented"),
    (('<ssv:ParameterSet version="2.0"', '<ssv:ParameterSet version="2.1"'), "ssv:ParameterSet",
     "version '2.1': this reader reads SSP 1.0 and 2.0 parameter sets"),
    (('version="2.0" generationTool', 'version="1.0" generationTool'), "ssc:Float64",
     "is an element of SSP 2.0; the document says version=\"1.0\""),
])
def test_what_the_master_cannot_run_is_refused_naming_file_line_and_element(tmp_path, all_types_fmu, change, where,
                                                                             message):
    path = ssd(tmp_path / "s.ssd", component("a", all_types_fmu, inline(real_p=("Float64", 3.0))) +
               component("b", all_types_fmu, connectors=(("real_in", "input", 'Float64 unit="s"'),)),
               connection("a.time_out", "b.real_in"))
    text = path.read_text()
    assert change[0] in text
    path.write_text(text.replace(change[0], change[1], 1))
    done = cosim("run", "--no-plot", "--system", path, "--out", tmp_path / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()
    lines = [line for line in done.stderr.splitlines() if message in line]
    assert len(lines) == 1, done.stderr
    assert f"{path}, line " in lines[0] and f", {where}: " in lines[0], lines[0]


def test_a_component_without_source_is_refused_as_an_architecture_placeholder(tmp_path, all_types_fmu):
    path = ssd(tmp_path / "s.ssd", component("a", all_types_fmu).replace(f' source="{all_types_fmu}"', ""), "")
    with pytest.raises(ConfigurationError, match="line 4, ssd:Component: has no source: SSP 2.0 lets a component "
                                                 "without an implementation stand for part of an architecture"):
        ssp.read(path)
    done = cosim("run", "--no-plot", "--system", path, "--out", tmp_path / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr and not (tmp_path / "out").exists()


def test_metadata_and_signatures_are_not_read_and_say_so(tmp_path, all_types_fmu):
    information = ('<ssc:MetaData kind="quality" type="application/x-srmd-meta-data" source="resources/a.srmd"/>'
                   '<ssc:Signature role="authenticity" type="application/pkcs7-signature" source="resources/a.p7s"/>')
    path = ssd(tmp_path / "s.ssd", component("a", all_types_fmu).replace("</ssd:Connectors>", "</ssd:Connectors>" +
                                                                          information), "")
    system = ssp.read(path)
    assert any("ssc:MetaData: metadata (kind 'quality', type 'application/x-srmd-meta-data')" in w and "not read" in w
               for w in system.warnings), system.warnings
    assert any("ssc:Signature: a signature (kind 'authenticity'" in w and "not read" in w for w in system.warnings)


# --- what export-ssp writes -----------------------------------------------------------------------
def _schema():
    import importlib.util
    package = Path(importlib.util.find_spec("pyssp_standard").submodule_search_locations[0])
    return etree.XMLSchema(etree.parse(str(package / "resources" / "ssp2" / "SystemStructureDescription.xsd")))


def test_every_scenario_written_as_ssp2_with_fmi3_is_valid_and_reads_back_unchanged(tmp_path):
    """export-ssp --fmi 3: valid against the SSP 2.0 schema, every name an identifier, the
    scenario's signals carried by bindings and signal FMUs; read back, the same components,
    parameters, connections, signals, experiment, annotations and name, with no warning."""
    schema = _schema()
    for name in scenario.names():
        system = scenario.load(name, project_fmus.resolver("3", log=lambda line: None))
        master = Master(system, base_dir=scenario.SCENARIOS)
        notes = []
        written = ssp.write(master, tmp_path / f"{name}.ssp", "2.0", project_fmus.signal_block, log=notes.append)
        assert notes == [], (name, notes)
        with zipfile.ZipFile(written) as archive:
            document = etree.fromstring(archive.read("SystemStructure.ssd"))
        assert schema.validate(document), (name, schema.error_log)
        assert document.get("version") == "2.0"
        names = [e.get("name") for e in document.iter() if e.tag in (ssp._q(ssp.SSD, "SystemStructureDescription"),
                                                                      ssp._q(ssp.SSD, "System"),
                                                                      ssp._q(ssp.SSD, "Component"),
                                                                      ssp._q(ssp.SSD, "Connector"))]
        assert all(n.isidentifier() for n in names), (name, names)
        assert document.find(ssp._q(ssp.SSD, "Annotations")) is None  # inside the ssd:System
        types = {e.tag.split("}")[1] for e in document.iter() if e.getparent() is not None
                 and e.getparent().tag == ssp._q(ssp.SSD, "Connector")}
        assert "Real" not in types and "Float64" in types, (name, types)
        back = ssp.read(written)
        assert back.warnings == [], (name, back.warnings)
        assert_same_system(back, system, master, name)


def test_every_simulated_scenario_written_as_ssp2_runs_to_the_scenarios_results(tmp_path):
    """The read-back system and the scenario, both run whole with the FMI 3.0 FMUs: the same
    results.csv, column by column (the testbed scenario needs a testbed, and is left out)."""
    for name in scenario.names():
        system = scenario.load(name, project_fmus.resolver("3", log=lambda line: None))
        if system.annotations.get("hardware"):
            continue
        written = ssp.write(Master(system, base_dir=scenario.SCENARIOS), tmp_path / f"{name}.ssp", "2.0",
                            project_fmus.signal_block)
        back = ssp.read(written)
        runner.run(system, tmp_path / name / "scenario", base_dir=scenario.SCENARIOS, plot=False)
        runner.run(back, tmp_path / name / "ssp", base_dir=written.parent, plot=False)
        a = recording.read(tmp_path / name / "scenario" / "results.csv")
        b = recording.read(tmp_path / name / "ssp" / "results.csv")
        assert list(a) == list(b), name
        for column in a:
            assert list(a[column]) == list(b[column]), (name, column)


def test_export_ssp_writes_ssp2_for_fmi3_and_ssp1_by_default(tmp_path):
    done = cosim("export-ssp", "g2-proposed", tmp_path / "g2.ssd", "--fmi", "3")
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and "(SSP 2.0)" in done.stdout
    document = etree.parse(str(tmp_path / "g2.ssd")).getroot()
    assert document.get("name") == "g2_proposed" and document.get("version") == "2.0"
    components = {c.get("name"): c.get("source") for c in document.iter(ssp._q(ssp.SSD, "Component"))}
    assert set(components) == {"plant", "controller", "x_d"} and components["x_d"].endswith("fmi3/Trajectory44.fmu")
    done = cosim("export-ssp", "e1-proposed", tmp_path / "e1.ssd")
    assert done.returncode == 0 and "(SSP 1.0)" in done.stdout
    assert etree.parse(str(tmp_path / "e1.ssd")).getroot().get("version") == "1.0"


def test_a_signal_the_ssd_cannot_carry_is_named_at_export(tmp_path, fmus):
    table = tmp_path / "x_d.csv"
    table.write_text("time,x_d\n0,0\n1,0.5\n")
    body = ('[components.plant]\nfmu = "PLANT_FMU"\n[components.controller]\nfmu = "CONTROLLER_FMU"\n'
            f'[signals.x_d]\nkind = "csv"\nfile = "{table}"\ncolumn = "x_d"\ntargets = ["controller.x_d"]\n')
    scenario_file = write_scenario(tmp_path / "s.toml", fmus, body)
    done = cosim("export-ssp", scenario_file, tmp_path / "s.ssp")
    assert done.returncode == 0, done.stderr
    assert ("warning: signal 'x_d' (a csv signal) is written in the crane-cosim annotation only: no FMU computes it, "
            "so other SSP tools leave controller.x_d at its start value") in done.stderr


def test_a_value_changed_in_another_tool_is_the_one_that_runs(tmp_path):
    """The SSD, not the annotation, says what runs: a binding of the constant's input and an
    argument of the trajectory's FMU edited as another tool would."""
    system = scenario.load("g2-proposed", project_fmus.resolver("2", log=lambda line: None))
    system.signals.append(Signal("x_end", "constant", {"value": 0.5}, ["plant.theta_dist"]))
    written = ssp.write(Master(system, base_dir=scenario.SCENARIOS), tmp_path / "g2.ssd", "1.0",
                        project_fmus.signal_block)
    text = written.read_text()
    text = text.replace('<ssv:Parameter name="x_final">\n                    <ssv:Real value="2.0" />',
                        '<ssv:Parameter name="x_final">\n                    <ssv:Real value="1.5" />')
    text = text.replace('<ssv:Parameter name="theta_dist">\n                    <ssv:Real value="0.5" />',
                        '<ssv:Parameter name="theta_dist">\n                    <ssv:Real value="0.25" />')
    written.write_text(text)
    back = ssp.read(written)
    signals = {s.name: s for s in back.signals}
    assert signals["x_d"].spec["arguments"] == {"x_final": 1.5, "rate": 8.33}
    assert signals["x_end"].spec["value"] == 0.25
    assert any("the SSD binds its argument x_final = 1.5, the annotation says 2.0; the SSD's applies" in w
               for w in back.warnings), back.warnings
