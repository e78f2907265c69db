"""Fuzzing (hypothesis) of the parsers that read outside input: map files
(``cosim.swap.from_data`` and ``load``), state files (``cosim.engine.states.read``), report
configs (``cosim.report.config_from_data`` and ``read_config``), SSP files (``cosim.ssp.read``:
the .ssd XML and the .ssp archive), testbed datagrams (``testbed.protocol.decode``), and the two receivers of the
testbed protocol, fed random and mutated datagrams by the hundred thousand.

Each must return a valid result or refuse with its own exception, whose message says where the
problem is (``ConfigurationError`` naming the file, ``ProtocolError`` naming the field), whatever
the input: never another exception, never a hang (each call is limited to a minute), never a
file written outside the folder an archive is extracted to. The inputs are shaped like the real
ones (JSON biased to the map keys, mutations of a valid SSD, of a valid archive and of valid
datagrams), so that they reach the checks deep inside, which random bytes rarely do.
``test_inputs_found_by_fuzzing_are_refused`` keeps the smallest failing inputs found so far.
The example counts keep the whole file within about 20 s on two cores, shrinking included.
"""
import base64
import contextlib
import copy
import hashlib
import hmac
import io
import json
import math
import os
import random
import shutil
import signal
import struct
import tempfile
import warnings
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import astuple
from pathlib import Path

import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from cosim import report, scenario, ssp, swap
from cosim.system import Component, ConfigurationError, Connection, Signal, System
from cosim.engine.transformations import Hop
from testbed import protocol
from testbed.link import Link
from testbed.protocol import (COMMAND, HELLO, STATE, WELCOME, Authenticator, Command, ProtocolError, Session,
                              State)
from testbed.receiver import DROPS, Receiver

CALL_LIMIT = 60.0  # [s] that one parse may take before it counts as a hang: a guard, not a speed
# No time limit per example (files are written), no explain phase (it reruns a failure many
# times over, for seconds); the database stays on, so that a failure found is tried first next time.
FUZZ = settings(deadline=None, phases=[phase for phase in Phase if phase is not Phase.explain])


class Hang(AssertionError):
    pass


@contextlib.contextmanager
def time_limit(seconds=CALL_LIMIT):
    """Fail with Hang when the block runs longer than ``seconds`` (main thread only)."""
    def hang(signum, frame):
        raise Hang(f"no answer within {seconds} s")
    previous = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def outcome(call, refusal):
    """(result, None) or (None, the refusal); any other exception fails the test."""
    with time_limit():
        try:
            return call(), None
        except refusal as error:
            return None, error


def assert_names_where(error, where):
    assert error.problems and str(error)
    for problem in error.problems:
        assert isinstance(problem, str) and where in problem, problem


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzzing")


text = st.text(st.characters(exclude_categories=("Cs",)), max_size=12)  # encodable: no lone surrogates
#: a rig's name a WELCOME can carry: UTF-8 without NUL, at most 32 bytes (8 characters of at most 4)
RIG_NAMES = st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=8)


@st.composite
def mutated_bytes(draw, data, max_edits=4):
    """``data`` with a few random bit flips, byte overwrites, deletions, insertions or a truncation."""
    data = bytearray(data)
    for _ in range(draw(st.integers(0, max_edits))):
        edit = draw(st.sampled_from(["flip", "overwrite", "delete", "insert", "truncate"]))
        at = draw(st.integers(0, len(data)))
        if edit == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif edit == "truncate":
            del data[at:]
        elif at < len(data):
            if edit == "flip":
                data[at] ^= 1 << draw(st.integers(0, 7))
            elif edit == "overwrite":
                data[at] = draw(st.integers(0, 255))
            else:
                del data[at:at + draw(st.integers(1, 8))]
    return bytes(data)


# --- map files -------------------------------------------------------------------------------
MAP_KEYS = ("ports", "parameters", "ignore", "name", "factor", "offset")
OUR_NAMES = ("x", "x_dot", "theta", "theta_dot", "F_a", "M", "k_r", "x_dot0")
EDGE_NUMBERS = (0, -0.0, 1, -1, 5e-324, -2.5e-320, 1e308, -1e308, 2 ** 53 + 1, 2 ** 63, 10 ** 308, 10 ** 309,
                -(10 ** 400), math.nan, math.inf, -math.inf, True, False)
edge_numbers = st.sampled_from(EDGE_NUMBERS)
numbers = edge_numbers | st.integers() | st.floats()
keys = st.sampled_from(MAP_KEYS + OUR_NAMES) | text
scalars = st.none() | st.booleans() | numbers | text | st.sampled_from(MAP_KEYS + OUR_NAMES)
json_values = st.recursive(scalars,
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
                           max_leaves=20)
names = st.sampled_from(["trolley.position", "a"]) | text
beyond_float = st.sampled_from([10 ** 309, -(10 ** 400)])  # integers JSON has and a float has not
target_numbers = beyond_float | st.sampled_from([0, -0.0, 5e-324, 1e308, math.nan, -math.inf, True]) | numbers
target_objects = (st.fixed_dictionaries({"name": names}, optional={"factor": target_numbers, "offset": target_numbers})
                  | st.fixed_dictionaries({"name": names | json_values},
                                          optional={"factor": json_values, "offset": json_values, "unit": json_values}))
targets = target_objects | names | json_values
our_names = st.sampled_from(OUR_NAMES) | text
ignores = st.lists(our_names, max_size=3) | json_values
tables = st.dictionaries(our_names, targets, max_size=3)
maps = (st.fixed_dictionaries({"ports": tables, "parameters": tables}, optional={"ignore": ignores})  # perhaps valid
        | st.fixed_dictionaries({}, optional={"ports": json_values, "parameters": json_values, "ignore": ignores,
                                              "name": json_values})
        | st.dictionaries(keys, json_values, max_size=4)
        | json_values)


def assert_valid_mapping(result, data):
    assert isinstance(result, swap.Mapping)
    for key in ("ports", "parameters"):
        table = getattr(result, key)
        assert isinstance(table, dict) and set(table) == set(data.get(key, {}))
        for ours, target in table.items():
            assert isinstance(ours, str) and isinstance(target, swap.Target)
            assert isinstance(target.name, str) and target.name
            assert isinstance(target.factor, float) and math.isfinite(target.factor) and target.factor != 0
            assert isinstance(target.offset, float) and math.isfinite(target.offset)
            theirs = data[key][ours]
            assert target.name == (theirs if isinstance(theirs, str) else theirs["name"])
    assert isinstance(result.ignore, frozenset) and all(isinstance(n, str) for n in result.ignore)


@settings(FUZZ, max_examples=800)
@given(maps)
def test_any_json_map_is_read_or_refused_naming_the_map(data):
    result, error = outcome(lambda: swap.from_data(data, "fuzz-map.json"), ConfigurationError)
    if error is None:
        assert_valid_mapping(result, data)
    else:
        assert_names_where(error, "fuzz-map.json")


map_text = (json_values | maps).map(json.dumps)  # json.dumps writes NaN, Infinity and big integers
map_files = st.one_of(
    st.binary(max_size=64),
    text.map(str.encode),
    map_text.map(str.encode),
    map_text.flatmap(lambda t: mutated_bytes(t.encode())),
    st.integers(1, 3000).map(lambda depth: ("[" * depth + "]" * depth).encode()),              # deep nesting
    st.integers(1, 6000).map(lambda digits: b'{"ports": {"x": {"name": "a", "factor": %s}}}' % (b"9" * digits)),
)


@settings(FUZZ, max_examples=300)
@given(map_files)
def test_any_map_file_is_read_or_refused_naming_the_file(work, content):
    path = work / "map.json"
    path.write_bytes(content)
    result, error = outcome(lambda: swap.load(path), ConfigurationError)
    if error is None:
        assert_valid_mapping(result, json.loads(content.decode("utf-8")))
    else:
        assert_names_where(error, str(path))


# --- scenario documents ----------------------------------------------------------------------
# What tomllib gives for a valid TOML file: tables, lists, texts, integers, floats, booleans and
# dates, in any shape; biased to the keys a scenario has, so that the checks deep inside are met.
SCENARIO_KEYS = ("components", "connections", "signals", "description", "stop_time", "step", "output_interval",
                 "metrics", "hardware", "fmu", "parameters", "kind", "targets", "value", "file", "column",
                 "interpolation", "function", "arguments", "plant", "x_d")
toml_scalars = (st.booleans() | st.integers() | st.floats(allow_nan=False) | text | st.datetimes()
                | st.sampled_from(["CranePlant", "plant.x -> controller.x", "constant", "csv", "function", "a.b",
                                   "crane.signals:trajectory_44"]))
toml_keys = st.sampled_from(SCENARIO_KEYS) | text
toml_values = st.recursive(toml_scalars,
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(toml_keys, inner, max_size=4),
                           max_leaves=25)
signal_tables = st.fixed_dictionaries({}, optional={"kind": st.sampled_from(["constant", "csv", "function"]) | toml_values,
                                                    "targets": st.lists(text | toml_values, max_size=2) | toml_values,
                                                    "value": toml_values, "function": toml_values,
                                                    "arguments": toml_values, "file": toml_values})
component_tables = st.fixed_dictionaries({}, optional={"fmu": st.sampled_from(["CranePlant", "x.fmu"]) | toml_values,
                                                       "parameters": st.dictionaries(text, toml_values, max_size=3)
                                                       | toml_values})
scenario_documents = st.fixed_dictionaries({}, optional={
    "components": st.dictionaries(text, component_tables | toml_values, max_size=3) | toml_values,
    "connections": st.lists(text | toml_values, max_size=3) | toml_values,
    "signals": st.dictionaries(text, signal_tables | toml_values, max_size=3) | toml_values,
    "description": toml_values, "stop_time": toml_values, "step": toml_values, "metrics": toml_values,
    "hardware": toml_values, "bogus": toml_values}) | st.dictionaries(toml_keys, toml_values, max_size=5)


@settings(FUZZ, max_examples=600)
@given(scenario_documents)
def test_any_scenario_document_is_read_or_refused_naming_the_file(work, data):
    """Whatever shape the entries of a scenario file have, it is a System or a ConfigurationError
    whose every problem names the file, never another exception."""
    result, error = outcome(lambda: scenario.from_data("fuzz", data, str, work, "fuzz.toml"), ConfigurationError)
    if error is not None:
        assert_names_where(error, "fuzz.toml")
    else:
        assert result.components and all(isinstance(c.source, str) for c in result.components.values())


# --- state files and report configs -----------------------------------------------------------
@st.composite
def mutated_documents(draw, document, values, max_edits=3):
    """``document`` (JSON or TOML data) with a few values deep inside replaced by ``values`` or
    deleted: shaped like the real one, so that the checks past the first are met."""
    document = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, max_edits))):
        node = document
        while isinstance(node, (dict, list)) and node:
            key = draw(st.sampled_from(list(node) if isinstance(node, dict) else range(len(node))))
            if isinstance(node[key], (dict, list)) and node[key] and draw(st.booleans()):
                node = node[key]  # deeper
                continue
            if draw(st.integers(0, 4)) == 0:
                del node[key]
            else:
                node[key] = draw(values)
            break
    return document


def _state_master(work):
    """What ``cosim.engine.states.read`` asks of a master, for E1 without FMUs: the system, the
    units (their files, for the SHA-256, and FMI versions) and the connections."""
    from types import SimpleNamespace as Plain
    fmu = work / "unit.fmu"
    fmu.write_bytes(b"an FMU's bytes")
    components = {"plant": Component("plant", "CranePlant", {"M": 6.5}),
                  "controller": Component("controller", "CraneController", {"k_p": 3.0})}
    system = System("e1", components, signals=[Signal("x_d", "constant", {"value": 0.6}, ["controller.x_d"])],
                    stop_time=20.0, step=0.005)
    units = {name: Plain(path=fmu, description=Plain(fmiVersion="2.0")) for name in components}
    return Plain(system=system, units=units, connections=[Connection("plant", "x", "controller", "x")])


state_values = json_values | st.sampled_from(["AAAA", "!!", "2.0", "e1", 200, -1, 10 ** 9, 1.0])


@settings(FUZZ, max_examples=300)
@given(data=st.data())
def test_any_state_file_is_read_or_refused_naming_the_file(work, data):
    """A state file of any shape (keys of the real one replaced or deleted, or its bytes damaged)
    is (step, {component: bytes}) for the master, or a ConfigurationError whose every problem names
    the file, never another exception."""
    from cosim.engine import states
    master = _state_master(work)
    valid = {"format": states.FORMAT, "saved from": states.describe(master), "step": 200, "time": 1.0,
             "states": {name: base64.b64encode(b"a state").decode() for name in master.units}}
    path = work / "fuzz.state"
    if data.draw(st.booleans()):
        path.write_text(json.dumps(data.draw(mutated_documents(valid, state_values))))
    else:
        path.write_bytes(data.draw(mutated_bytes(json.dumps(valid).encode(), max_edits=6)))
    result, error = outcome(lambda: states.read(path, master), ConfigurationError)
    if error is not None:
        assert_names_where(error, f"--from-state {path}")
    else:
        k, serialized = result
        assert type(k) is int and 0 <= k <= 4000 and set(serialized) == set(master.units)
        assert all(isinstance(value, bytes) for value in serialized.values())


REPORT_CONFIG = {
    "scenarios": ["e1-proposed", "e1-energy"],
    "figures": [{"file": "e1.png", "title": "E1", "scenarios": ["e1-proposed", "e1-energy"]}],
    "animations": [{"file": "e1.gif", "title": "E1", "scenarios": ["e1-proposed"]}],
    "table_1": {"e1-proposed": {"x_f": 0.597, "theta_max_deg": 2.91}},
    "claims": [{"text": "less swing", "scenario": "e1-proposed", "metric": "theta_max_deg",
                "below_scenario": "e1-energy"},
               {"text": "on target", "scenario": "*", "metric": "x_f_error", "below": 0.01},
               {"text": "dies out", "scenario": "e1-proposed", "swing_after": [19.0, 20.0],
                "swing_during": [0.0, 18.0], "ratio_below": 0.25}],
    "studies": {"montecarlo": {"scenario": "e1-proposed", "controllers": ["e1-proposed"], "samples": 4,
                               "uncertain": {"plant.m": 0.2}, "seed": 1, "swing_bound": 5.0},
                "tune": {"scenarios": ["e1-proposed"], "params": ["controller.k_p"], "constraints": ["F_a_max<=20"],
                         "max_evaluations": 3}},
}
#: files a report config from someone else may name: outside --out, through its link, or inside
report_files = st.sampled_from(["../e1.png", "/tmp/e1.png", "a/../../e1.png", "link/e1.png", "~/e1.png", "sub/e1.png",
                                "e1.svg", "e1.mp4", "e1", "."])
report_values = toml_values | report_files | st.sampled_from(["e1-proposed", "*", "x_f", "settling_time"])


@settings(FUZZ, max_examples=150)
@given(data=st.data())
def test_any_report_config_is_read_or_refused_naming_the_file(work, data):
    """A report config of any shape is the config, its every figure and animation inside --out, or
    a ConfigurationError whose every problem names the file, never another exception."""
    from cosim import report
    out = work / "report-out"
    if not out.exists():
        out.mkdir()
        (out / "link").symlink_to(work)  # a link inside --out that leads out of it
    config = data.draw(mutated_documents(REPORT_CONFIG, report_values) | st.dictionaries(toml_keys, toml_values,
                                                                                         max_size=4))
    result, error = outcome(lambda: report.config_from_data(config, "fuzz-report.toml", out), ConfigurationError)
    if error is not None:
        assert_names_where(error, "fuzz-report.toml")
        return
    for entry in result["figures"] + result["animations"]:
        assert (out / entry["file"]).resolve().is_relative_to(out.resolve()), entry
    for claim in result["claims"]:
        assert claim.get("metric") in report.METRICS or "swing_after" in claim, claim


@settings(FUZZ, max_examples=100)
@given(mutated_bytes(report.REPORT_DATA.read_bytes(), max_edits=6))
def test_any_report_file_is_read_or_refused_naming_the_file(work, content):
    path = work / "fuzz-report.toml"
    path.write_bytes(content)
    result, error = outcome(lambda: report.read_config(path, work / "report-out"), ConfigurationError)
    if error is not None:
        assert_names_where(error, str(path))


# --- SSP -------------------------------------------------------------------------------------
# A system as `crane-cosim export-ssp` writes it (cosim.ssp.write), by hand so that no FMU is
# needed: every element the reader looks at, a parameter of each typed kind, the annotation.
SSD_TEXT = f"""<?xml version='1.0' encoding='UTF-8'?>
<ssd:SystemStructureDescription xmlns:cosim="urn:gantry-crane-fmus:cosim" xmlns:ssc="{ssp.SSC}" xmlns:ssd="{ssp.SSD}" xmlns:ssv="{ssp.SSV}" version="1.0" name="e1" description="E1 by hand">
  <ssd:System name="e1">
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/CranePlant.fmu">
        <ssd:Connectors>
          <ssd:Connector name="F_a" kind="input"><ssc:Real unit="N" /></ssd:Connector>
          <ssd:Connector name="x" kind="output"><ssc:Real unit="m" /></ssd:Connector>
          <ssd:Connector name="theta" kind="output"><ssc:Real unit="rad" /></ssd:Connector>
          <ssd:Connector name="M" kind="parameter"><ssc:Real unit="kg" /></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="plant">
                <ssv:Parameters>
                  <ssv:Parameter name="M"><ssv:Real value="6.5" /></ssv:Parameter>
                  <ssv:Parameter name="theta0"><ssv:Real value="0.1" /></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="resources/CraneController.fmu">
        <ssd:Connectors>
          <ssd:Connector name="x" kind="input"><ssc:Real unit="m" /></ssd:Connector>
          <ssd:Connector name="theta" kind="input"><ssc:Real unit="rad" /></ssd:Connector>
          <ssd:Connector name="x_d" kind="input"><ssc:Real unit="m" /></ssd:Connector>
          <ssd:Connector name="F_a" kind="output"><ssc:Real unit="N" /></ssd:Connector>
          <ssd:Connector name="saturation" kind="parameter"><ssc:Integer /></ssd:Connector>
          <ssd:Connector name="friction_compensation" kind="parameter"><ssc:Boolean /></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="controller">
                <ssv:Parameters>
                  <ssv:Parameter name="k_p"><ssv:Real value="2.0" /></ssv:Parameter>
                  <ssv:Parameter name="saturation"><ssv:Integer value="1" /></ssv:Parameter>
                  <ssv:Parameter name="friction_compensation"><ssv:Boolean value="true" /></ssv:Parameter>
                  <ssv:Parameter name="host"><ssv:String value="127.0.0.1" /></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="plant" startConnector="x" endElement="controller" endConnector="x" />
      <ssd:Connection startElement="plant" startConnector="theta" endElement="controller" endConnector="theta" />
      <ssd:Connection startElement="controller" startConnector="F_a" endElement="plant" endConnector="F_a" />
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="N"><ssc:BaseUnit kg="1" m="1" s="-2" /></ssc:Unit>
    <ssc:Unit name="m"><ssc:BaseUnit m="1" /></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="2.0" />
  <ssd:Annotations>
    <ssc:Annotation type="{ssp.ANNOTATION}">
      <cosim:Settings>{{"metrics": {{"angle": "plant.theta", "force": "controller.F_a", "position": "plant.x", "target": "x_d"}}, "signals": {{"x_d": {{"kind": "constant", "targets": ["controller.x_d"], "value": 0.6}}}}, "step": 0.005}}</cosim:Settings>
    </ssc:Annotation>
  </ssd:Annotations>
</ssd:SystemStructureDescription>
"""
SSD_BYTES = SSD_TEXT.encode()
# The same as SSP 2.0 with FMI 3.0 FMUs (export-ssp --fmi 3): FMI 3.0's types, metadata, the
# annotation in the system with the original name, x_d carried by a binding and a disturbance by
# the FMU that computes it
SSD2_TEXT = f"""<?xml version='1.0' encoding='UTF-8'?>
<ssd:SystemStructureDescription xmlns:cosim="urn:gantry-crane-fmus:cosim" xmlns:ssc="{ssp.SSC}" xmlns:ssd="{ssp.SSD}" xmlns:ssv="{ssp.SSV}" version="2.0" name="e1_2" description="E1 by hand, SSP 2.0">
  <ssd:System name="e1_2">
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/CranePlant.fmu">
        <ssd:Connectors>
          <ssd:Connector name="F_a" kind="input"><ssc:Float64 unit="N" /></ssd:Connector>
          <ssd:Connector name="theta_dist" kind="input"><ssc:Float64 /></ssd:Connector>
          <ssd:Connector name="x" kind="output"><ssc:Float64 unit="m" /></ssd:Connector>
          <ssd:Connector name="status" kind="output"><ssc:Int32 /></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="2.0" name="plant">
                <ssv:Parameters>
                  <ssv:Parameter name="M"><ssv:Float64 value="6.5" /></ssv:Parameter>
                  <ssv:Parameter name="mode"><ssv:Int32 value="2" /></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
        <ssc:MetaData kind="general" type="text/plain" source="resources/plant.txt" />
      </ssd:Component>
      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="resources/CraneController.fmu">
        <ssd:Connectors>
          <ssd:Connector name="x" kind="input"><ssc:Float64 unit="m" /></ssd:Connector>
          <ssd:Connector name="F_a" kind="output"><ssc:Float64 unit="N" /></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="2.0" name="controller">
                <ssv:Parameters>
                  <ssv:Parameter name="k_p"><ssv:Float64 value="2.0" /></ssv:Parameter>
                  <ssv:Parameter name="friction_compensation"><ssv:Boolean value="true" /></ssv:Parameter>
                  <ssv:Parameter name="x_d"><ssv:Float64 value="0.6" /></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="theta_dist" type="application/x-fmu-sharedlibrary" source="resources/SwingDisturbance.fmu">
        <ssd:Connectors>
          <ssd:Connector name="theta_dist" kind="output"><ssc:Float64 /></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="2.0" name="theta_dist">
                <ssv:Parameters>
                  <ssv:Parameter name="amplitude"><ssv:Float64 value="0.03" /></ssv:Parameter>
                  <ssv:Parameter name="period"><ssv:Float64 value="0.5" /></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="plant" startConnector="x" endElement="controller" endConnector="x" />
      <ssd:Connection startElement="controller" startConnector="F_a" endElement="plant" endConnector="F_a" />
      <ssd:Connection startElement="theta_dist" startConnector="theta_dist" endElement="plant" endConnector="theta_dist" />
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="{ssp.ANNOTATION}">
        <cosim:Settings>{{"step": 0.005, "signals": {{"x_d": {{"kind": "constant", "value": 0.6, "targets": ["controller.x_d"], "carried": "parameter binding"}}, "theta_dist": {{"kind": "function", "function": "crane.signals:swing_disturbance", "arguments": {{"amplitude": 0.03, "period": 0.5}}, "targets": ["plant.theta_dist"], "carried": {{"component": "theta_dist", "output": "theta_dist"}}}}}}, "names": {{"e1_2": "e1 (2)"}}}}</cosim:Settings>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="N"><ssc:BaseUnit kg="1" m="1" s="-2" /></ssc:Unit>
    <ssc:Unit name="m"><ssc:BaseUnit m="1" /></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="2.0" />
</ssd:SystemStructureDescription>
"""
SSD2_BYTES = SSD2_TEXT.encode()
MINI_SSD = (f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.SSD}" version="1.0" name="mini">'
            '<ssd:System name="mini"/></ssd:SystemStructureDescription>').encode()  # for archives
TAGS = [ssp._q(ssp.SSD, t) for t in ("SystemStructureDescription", "System", "Component", "Connection",
                                      "DefaultExperiment", "ParameterBindings", "Annotations")] \
    + [ssp._q(ssp.SSV, t) for t in ("Parameter", "Real", "Integer", "Enumeration", "Boolean", "String", "Float64")] \
    + [ssp._q(ssp.SSC, t) for t in ("Annotation", "Float64", "Int8", "Clock", "Dimension", "MetaData", "Signature")] \
    + [ssp.SETTINGS, "Component", "{urn:other}Real"]
READ_TAGS = {"SystemStructureDescription", "System", "Component", "Parameter", "Real", "Integer", "Boolean", "String",
             "Connection", "DefaultExperiment", "Annotation", "Settings", "Float64", "Int32", "Connector"}
ATTRIBUTES = ("name", "source", "type", "kind", "value", "stopTime", "startElement", "startConnector",
              "endElement", "endConnector", "description", "version", "startIndices")
attribute_values = st.sampled_from(["", "nan", "inf", "-0", "1e999", "9" * 5000, "1_0", " 2 ", "abc", "true", "1",
                                    "../x", "/abs/path.fmu", "application/x-other", ssp.ANNOTATION, "2.0", "1.0",
                                    "structuralParameter", "local", "1 2 3"]) | text
settings_text = (json_values | st.fixed_dictionaries(
    {}, optional={"signals": st.dictionaries(text, json_values | st.fixed_dictionaries(
        {}, optional={"kind": json_values, "targets": json_values, "value": json_values}), max_size=2) | json_values,
        "step": json_values, "metrics": json_values, "names": json_values | st.dictionaries(text, text, max_size=2),
        "carried": json_values})).map(json.dumps) | text


@st.composite
def mutated_ssd(draw):
    """One of the SSDs above (SSP 1.0 or 2.0) with a few elements or attributes removed,
    replaced or duplicated, its JSON annotation replaced, written in some encoding, then perhaps
    damaged byte by byte."""
    root = ET.fromstring(draw(st.sampled_from([SSD_BYTES, SSD2_BYTES])))
    for _ in range(draw(st.integers(1, 4))):
        elements = list(root.iter())
        parents = {child: parent for parent in elements for child in parent}
        read = [e for e in elements if e.tag.split("}")[-1] in READ_TAGS]  # the elements ssp.read looks at
        element = draw(st.sampled_from(read) | st.sampled_from(elements))
        edit = draw(st.sampled_from(["remove", "drop attribute", "set attribute", "text", "retag", "duplicate",
                                     "settings"]))
        if edit == "remove" and element in parents:
            parents[element].remove(element)
        elif edit == "drop attribute" and element.attrib:
            del element.attrib[draw(st.sampled_from(sorted(element.attrib)))]
        elif edit == "set attribute":
            key = draw(st.sampled_from(sorted(element.attrib) or ["name"]) | st.sampled_from(ATTRIBUTES))
            element.set(key, draw(attribute_values))
        elif edit == "text":
            element.text = draw(text | settings_text)
        elif edit == "retag":
            element.tag = draw(st.sampled_from(TAGS))
        elif edit == "duplicate" and element in parents:
            draw(st.sampled_from(elements)).append(copy.deepcopy(element))
        elif edit == "settings":
            for node in root.iter(ssp.SETTINGS):
                node.text = draw(settings_text)
    data = ET.tostring(root, encoding=draw(st.sampled_from(["UTF-8", "UTF-16", "ISO-8859-1", "US-ASCII"])),
                       xml_declaration=True)
    return draw(mutated_bytes(data)) if draw(st.integers(0, 3)) == 0 else data  # mostly well-formed


def assert_valid_system(system):
    """What ``ssp.read`` promises the master: the types of cosim.system, names where they are needed."""
    assert isinstance(system, System) and isinstance(system.name, str) and system.name
    assert isinstance(system.components, dict)
    for name, component in system.components.items():
        assert isinstance(component, Component) and isinstance(name, str) and name and component.name == name
        assert isinstance(component.source, str) and component.source
        for parameter, value in component.parameters.items():
            assert isinstance(parameter, str) and parameter, f"component {name}: a parameter named {parameter!r}"
            assert isinstance(value, (bool, int, float, str)), (parameter, value)
    for connection in system.connections:
        assert isinstance(connection, Connection) and all(isinstance(e, str) and e for e in astuple(connection)[:4])
        assert all(isinstance(hop, Hop) for hop in connection.hops)
    for s in system.signals:
        assert isinstance(s, Signal) and isinstance(s.name, str) and isinstance(s.spec, dict)
        assert isinstance(s.targets, list) and all(isinstance(t, str) for t in s.targets), \
            f"signal {s.name!r}: targets {s.targets!r}"
    assert isinstance(system.stop_time, float)
    assert isinstance(system.description, str) and isinstance(system.annotations, dict)


def test_the_hand_written_ssd_reads_back_whole(work):
    path = work / "e1.ssd"
    path.write_bytes(SSD_BYTES)
    system = ssp.read(path)
    assert_valid_system(system)
    assert system.components["plant"].parameters == {"M": 6.5, "theta0": 0.1}
    assert system.components["controller"].parameters == {"k_p": 2.0, "saturation": 1, "friction_compensation": True,
                                                           "host": "127.0.0.1"}
    assert system.components["plant"].source == str((work / "resources" / "CranePlant.fmu").resolve())
    assert [str(c) for c in system.connections] == ["plant.x -> controller.x", "plant.theta -> controller.theta",
                                                    "controller.F_a -> plant.F_a"]
    assert system.signals == [Signal("x_d", "constant", {"value": 0.6}, ["controller.x_d"])]
    assert (system.stop_time, system.step, system.description) == (2.0, 0.005, "E1 by hand")
    assert system.annotations["metrics"]["angle"] == "plant.theta"


def test_the_hand_written_ssp2_ssd_reads_back_whole(work):
    """Its signals fold back from the binding and the disturbance's FMU; its name is the original."""
    path = work / "e1_2.ssd"
    path.write_bytes(SSD2_BYTES)
    system = ssp.read(path)
    assert_valid_system(system)
    assert system.name == "e1 (2)" and list(system.components) == ["plant", "controller"]
    assert system.components["plant"].parameters == {"M": 6.5, "mode": 2}
    assert system.components["controller"].parameters == {"k_p": 2.0, "friction_compensation": True}
    assert [str(c) for c in system.connections] == ["plant.x -> controller.x", "controller.F_a -> plant.F_a"]
    assert system.signals == [Signal("x_d", "constant", {"value": 0.6}, ["controller.x_d"]),
                              Signal("theta_dist", "function", {"function": "crane.signals:swing_disturbance",
                                                                "arguments": {"amplitude": 0.03, "period": 0.5}},
                                     ["plant.theta_dist"])]
    assert any("ssc:MetaData: metadata (kind 'general'" in w for w in system.warnings), system.warnings


@settings(FUZZ, max_examples=600)
@given(mutated_ssd())
def test_a_damaged_ssd_is_read_or_refused_naming_the_file(work, content):
    path = work / "fuzz.ssd"
    path.write_bytes(content)
    system, error = outcome(lambda: ssp.read(path), ConfigurationError)
    if error is None:
        assert_valid_system(system)
    else:
        assert_names_where(error, str(path))


DOCTYPES = ('<!DOCTYPE ssd:SystemStructureDescription>',
            '<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY e "expanded">]>',
            '<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY e SYSTEM "file:///etc/hostname">]>',
            '<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]>')


ENCODINGS = {"UTF-8": "utf-8", "UTF-16": "utf-16", "UTF-16 little-endian, no BOM": "utf-16-le",
             "UTF-16 big-endian, no BOM": "utf-16-be", "UTF-32": "utf-32", "ISO-8859-1": "latin-1"}


@settings(FUZZ, max_examples=60)
@given(st.sampled_from(DOCTYPES), st.sampled_from(sorted(ENCODINGS)), st.booleans(), st.booleans())
def test_a_document_type_declaration_is_refused_in_any_encoding(work, doctype, encoding, declared, use_entity):
    body = SSD_TEXT.split("?>", 1)[1]
    if use_entity and "ENTITY" in doctype:
        entity = doctype.rsplit("<!ENTITY ", 1)[1].split()[0]
        body = body.replace('description="E1 by hand"', f'description="&{entity};"', 1)
    declaration = f"<?xml version='1.0' encoding='{encoding.split()[0].rstrip(',')}'?>" if declared else ""
    path = work / "doctype.ssd"
    path.write_bytes((declaration + doctype + body).encode(ENCODINGS[encoding]))
    system, error = outcome(lambda: ssp.read(path), ConfigurationError)
    assert error is not None, f"read a {encoding} document with {doctype}: description {system.description!r}"
    assert_names_where(error, str(path))


@contextlib.contextmanager
def extraction_sandbox(work):
    """Archives extract under sandbox/d1/.../d8/scratch; yields a function that asserts that
    nothing was written in the sandbox outside scratch/ssp_* folders and empties them."""
    sandbox = work / "sandbox"
    scratch_dir = sandbox.joinpath(*(f"d{k}" for k in range(1, 9)), "scratch")
    scratch_dir.mkdir(parents=True, exist_ok=True)
    inputs = sandbox / "inputs"
    inputs.mkdir(exist_ok=True)

    def check():
        for folder, dirs, files in os.walk(sandbox):
            here = Path(folder)
            if here == inputs:
                assert not dirs and set(files) <= {"fuzz.ssp", "damaged.ssp"}, (dirs, files)
                continue
            if here == scratch_dir:
                assert not files and all(d.startswith("ssp_") for d in dirs), (files, dirs)
                dirs[:] = []
                continue
            assert not files, f"written outside the extraction folder: {[str(here / f) for f in files]}"
            assert all(here / d in scratch_dir.parents or here / d in (scratch_dir, inputs) for d in dirs), \
                f"created outside the extraction folder: {dirs} in {here}"
        for child in scratch_dir.iterdir():
            shutil.rmtree(child)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tempfile, "tempdir", str(scratch_dir))  # where cosim.engine.scratch.folder makes its folders
        yield inputs, check


def write_archive(path, members, compression=zipfile.ZIP_DEFLATED):
    with warnings.catch_warnings(), zipfile.ZipFile(path, "w", compression) as archive:
        warnings.simplefilter("ignore")  # duplicate names are part of the fuzzing
        for name, data in members:
            archive.writestr(name, data)


MEMBER_NAMES = ("SystemStructure.ssd", "resources/CranePlant.fmu", "../x", "../../../../escaped", "a/../../x",
                "/abs/escaped", "\\escaped", "..\\..\\escaped", "C:escaped", "C:/escaped", ".", "./", "a/", "a",
                "a/b", "a/b/", "SystemStructure.ssd/", "SystemStructure.ssd/x", "./SystemStructure.ssd",
                "SystemStructure.SSD", "resources/", "résumé/ünïcødé.txt", "日本/語", "x" * 300, "y/" * 200)
part_names = st.sampled_from(["..", ".", "a", "resources", "SystemStructure.ssd", "b\\c", "C:", "é"])
member_names = (st.sampled_from(MEMBER_NAMES)
                | st.lists(part_names, min_size=1, max_size=7).map("/".join)
                | st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"),
                          min_size=1, max_size=20))


@settings(FUZZ, max_examples=400)
@given(data=st.data())
def test_an_archive_with_any_members_is_read_or_refused_and_writes_only_its_folder(work, data):
    with extraction_sandbox(work) as (inputs, check):
        absolute = st.sampled_from([str(inputs.parent / "escaped"), str(inputs.parent / "d1" / "escaped")])
        members = data.draw(st.lists(st.tuples(member_names | absolute, st.binary(max_size=16) | st.just(MINI_SSD)),
                                     max_size=5), label="members")
        if data.draw(st.booleans(), label="with SystemStructure.ssd"):
            members.insert(data.draw(st.integers(0, len(members))), ("SystemStructure.ssd", MINI_SSD))
        path = inputs / "fuzz.ssp"
        write_archive(path, members, data.draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])))
        system, error = outcome(lambda: ssp.read(path), ConfigurationError)
        check()
    if error is None:
        assert_valid_system(system)
    else:
        assert_names_where(error, str(path))


def _archive_bytes(compression):
    buffer = io.BytesIO()
    write_archive(buffer, [("SystemStructure.ssd", MINI_SSD), ("resources/CranePlant.fmu", b"plant " * 8),
                           ("resources/CraneController.fmu", b"controller " * 8)], compression)
    return buffer.getvalue()


ARCHIVES = [_archive_bytes(zipfile.ZIP_STORED), _archive_bytes(zipfile.ZIP_DEFLATED)]


@st.composite
def damaged_archives(draw):
    data = bytearray(draw(st.sampled_from(ARCHIVES)))
    if draw(st.booleans()):  # flags of a central directory entry: UTF-8 names (bit 11), encryption (bit 0)
        entry = draw(st.sampled_from([i for i in range(len(data)) if data[i:i + 4] == b"PK\x01\x02"]))
        data[entry + 8:entry + 10] = struct.pack("<H", draw(st.sampled_from([0x800, 0x1, 0x801, 0x8, 0xffff])))
    return draw(mutated_bytes(bytes(data), max_edits=3))


@settings(FUZZ, max_examples=400)
@given(damaged_archives())
def test_a_damaged_archive_is_read_or_refused_and_writes_only_its_folder(work, content):
    with extraction_sandbox(work) as (inputs, check):
        path = inputs / "damaged.ssp"
        path.write_bytes(content)
        system, error = outcome(lambda: ssp.read(path), ConfigurationError)
        check()
    if error is None:
        assert_valid_system(system)
    else:
        assert_names_where(error, str(path))


# --- what fuzzing found ----------------------------------------------------------------------
# The smallest inputs of each kind of failure found by the tests above, kept so that each stays
# visible (and checked) whatever hypothesis draws: every one is malformed and must be refused with
# a ConfigurationError that names the file.
def _ssd(old, new):
    return SSD_TEXT.replace(old, new, 1).encode()


def _annotation(json_text):
    start, end = SSD_TEXT.index("<cosim:Settings>") + len("<cosim:Settings>"), SSD_TEXT.index("</cosim:Settings>")
    return (SSD_TEXT[:start] + json_text + SSD_TEXT[end:]).encode()


def _utf16_with(doctype, description="E1 by hand"):
    body = SSD_TEXT.split("?>", 1)[1].replace('description="E1 by hand"', f'description="{description}"', 1)
    return ("<?xml version='1.0' encoding='UTF-16'?>" + doctype + body).encode("utf-16")


def _archive(members, compression=zipfile.ZIP_STORED, edit=None):
    """An archive's bytes; ``edit(data, at)`` changes them, ``at`` the first central directory entry."""
    buffer = io.BytesIO()
    write_archive(buffer, members, compression)
    data = bytearray(buffer.getvalue())
    if edit:
        edit(data, data.index(b"PK\x01\x02"))
    return bytes(data)


def _flags(value, name_byte=None):
    def edit(data, at):
        data[at + 8:at + 10] = struct.pack("<H", value)
        if name_byte is not None:
            data[at + 46] = name_byte
    return edit


def _first_data_byte(data, at):  # the stored member's first byte, 30 + name length after its local header
    data[30 + len("SystemStructure.ssd")] ^= 0xff


def _deflate_garbage(data, at):
    data[30 + len("SystemStructure.ssd"):30 + len("SystemStructure.ssd") + 4] = b"\xff\xff\xff\xff"


def _empty_second_name(data, at):
    """The second central directory entry's one-byte name removed (zipfile writes no empty name)."""
    entry = data.index(b"PK\x01\x02", at + 4)
    data[entry + 28:entry + 30] = struct.pack("<H", 0)
    del data[entry + 46]
    end = data.index(b"PK\x05\x06")
    size = struct.unpack("<I", data[end + 12:end + 16])[0]
    data[end + 12:end + 16] = struct.pack("<I", size - 1)


MINI = ("SystemStructure.ssd", MINI_SSD)
FOUND = [
    # cosim.swap.from_data, cosim.swap.load (cosim.system.read_document)
    pytest.param("from_data", {"ports": {"x": {"name": "a", "factor": 10 ** 309}}},
                 id="map-integer-factor-beyond-float"),
    pytest.param("map", b"\x80", id="map-file-not-utf-8"),
    pytest.param("map", b"[" * 100000, id="map-file-nested-too-deep"),
    pytest.param("map", b'{"ports": {"x": {"name": "a", "factor": 1%s}}}' % (b"0" * 4300),
                 id="map-file-4301-digit-integer"),
    pytest.param("map", None, id="map-file-is-a-folder"),
    # cosim.ssp.read of an .ssd
    pytest.param("ssd", _utf16_with("<!DOCTYPE ssd:SystemStructureDescription>"), id="ssd-utf-16-doctype"),
    pytest.param("ssd", _utf16_with('<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY e "expanded">]>', "&e;"),
                 id="ssd-utf-16-entity"),
    pytest.param("ssd", _ssd("encoding='UTF-8'", "encoding='TTF-8'"), id="ssd-unknown-encoding"),
    pytest.param("ssd", _ssd('stopTime="2.0"', 'stopTime="abc"'), id="ssd-stop-time-not-a-number"),
    pytest.param("ssd", _annotation("[]"), id="ssd-annotation-a-list"),
    pytest.param("ssd", _annotation("null"), id="ssd-annotation-null"),
    pytest.param("ssd", _annotation('{"signals": []}'), id="ssd-signals-a-list"),
    pytest.param("ssd", _annotation('{"signals": {"x_d": 1}}'), id="ssd-signal-a-number"),
    pytest.param("ssd", _annotation('{"signals": {"x_d": {"targets": 1}}}'), id="ssd-signal-targets-a-number"),
    pytest.param("ssd", _annotation('{"signals": {"x_d": {"targets": [1]}}}'), id="ssd-signal-target-not-a-name"),
    pytest.param("ssd", _annotation("[" * 100000), id="ssd-annotation-nested-too-deep"),
    pytest.param("ssd", _annotation('{"step": 1' + "0" * 4300 + "}"), id="ssd-annotation-4301-digit-integer"),
    pytest.param("ssd", _ssd('<ssv:Parameter name="M">', "<ssv:Parameter>"), id="ssd-parameter-without-name"),
    # cosim.ssp.read of an .ssp
    pytest.param("ssp", _archive([MINI, (".", b"")]), id="ssp-member-named-dot"),
    pytest.param("ssp", _archive([MINI, ("a", b""), ("a/b", b"")]), id="ssp-member-file-and-folder"),
    pytest.param("ssp", _archive([("SystemStructure.ssd/", b""), MINI]), id="ssp-ssd-also-a-folder"),
    pytest.param("ssp", _archive([MINI, ("x" * 300, b"")]), id="ssp-member-name-too-long"),
    pytest.param("ssp", _archive([MINI], edit=_first_data_byte), id="ssp-member-crc-wrong"),
    pytest.param("ssp", _archive([MINI], zipfile.ZIP_DEFLATED, _deflate_garbage), id="ssp-member-not-deflate"),
    pytest.param("ssp", _archive([MINI], edit=_flags(0x1)), id="ssp-member-encrypted"),
    pytest.param("ssp", _archive([MINI], edit=_flags(0x20)), id="ssp-member-patched-data"),
    pytest.param("ssp", _archive([MINI], edit=_flags(0x800, 0xff)), id="ssp-member-name-not-utf-8"),
    pytest.param("ssp", _archive([MINI, ("a", b"")], edit=_empty_second_name), id="ssp-member-with-an-empty-name"),
]


@pytest.mark.parametrize("reader, content", FOUND)
def test_inputs_found_by_fuzzing_are_refused(work, reader, content):
    folder = work / "found"
    folder.mkdir(exist_ok=True)
    if reader == "from_data":
        where, read = "found.json", lambda: swap.from_data(content, "found.json")
    else:
        path = folder / {"map": "map.json", "ssd": "found.ssd", "ssp": "found.ssp"}[reader]
        shutil.rmtree(path, ignore_errors=True)
        path.unlink(missing_ok=True)
        if content is None:
            path.mkdir()
        else:
            path.write_bytes(content)
        where, read = str(path), (lambda: swap.load(path)) if reader == "map" else (lambda: ssp.read(path))
    with extraction_sandbox(work) as (inputs, check):
        result, error = outcome(read, ConfigurationError)
        check()
    assert error is not None, f"not refused: {result!r}"[:500]
    assert_names_where(error, where)


# --- testbed datagrams -----------------------------------------------------------------------
# the layout of docs/testbed-protocol.md, written here independently of protocol.py
MAGIC = 0x59525243
SIZES = {COMMAND: 60, STATE: 84, HELLO: 60, WELCOME: 116}
KEY, NUMBER = bytes(range(32)), 0x12345678
SESSION = Session(NUMBER, Authenticator(KEY))
u16, u32, u64 = st.integers(0, 2 ** 16 - 1), st.integers(0, 2 ** 32 - 1), st.integers(0, 2 ** 64 - 1)
edge_finite = st.sampled_from([-0.0, 0.0, 5e-324, -5e-324, 2.2250738585072009e-308, 2.225073858507201e-308,
                               -1.7976931348623157e308, 1.7976931348623157e308])  # subnormals, the extremes
finite = st.floats(allow_nan=False, allow_infinity=False) | edge_finite
any_float = finite | st.sampled_from([math.nan, -math.nan, math.inf, -math.inf]) | st.floats()
unknown_flags = st.sampled_from([1 << k for k in range(4, 32)]) | st.integers(16, 2 ** 32 - 1)
FIELDS = ("magic", "version", "type", "session", "values", "flags", "reserved", "mac")


def _mac(data):
    return hmac.new(KEY, data, hashlib.sha256).digest()[:16]


def what_the_bytes_say(data, expected):
    """(the message's fields, None) for a datagram the documentation accepts in session NUMBER
    with KEY as its key, else (None, the reason)."""
    if len(data) < 20:
        return None, "shorter than the 20-byte header"
    magic, version, kind, number, sequence = struct.unpack_from("<IHHIQ", data)
    if magic != MAGIC:
        return None, "magic"
    if version != 3:
        return None, "protocol version"
    if kind not in SIZES:
        return None, "message type"
    if len(data) != SIZES[kind]:
        return None, "size"
    if kind != expected:
        return None, "message type"
    if expected != WELCOME and number != (0 if expected == HELLO else NUMBER):
        return None, "session"
    if _mac(data[:-16]) != data[-16:]:
        return None, "MAC"
    if kind in (HELLO, WELCOME) and sequence:
        return None, "not 0"
    duration = lambda seconds: math.isfinite(seconds) and 0.0 < seconds <= 1e4  # noqa: E731
    if kind == HELLO:
        patience, = struct.unpack_from("<d", data, 36)
        return ((data[20:36], patience), None) if duration(patience) else (None, "patience")
    if kind == WELCOME:
        idle, clock = struct.unpack_from("<dd", data, 84)
        rig = data[52:84].rstrip(b"\0")
        if not number:
            return None, "session 0"
        if not duration(idle):
            return None, "idle limit"
        try:
            name = rig.decode("utf-8")
        except UnicodeDecodeError:
            return None, "rig name"
        if "\0" in name:
            return None, "rig name"
        return ((number, data[20:36], data[36:52], name, idle, clock), None) if math.isfinite(clock) else (None, "clock")
    values = struct.unpack_from("<3d" if kind == COMMAND else "<5d", data, 20)
    if not all(map(math.isfinite, values)):
        return None, "non-finite"
    if kind == COMMAND:
        return (sequence, *values), None
    flags, reserved = struct.unpack_from("<II", data, 60)
    if flags & ~0b1111:
        return None, "unknown flags"
    if reserved:
        return None, "reserved field"
    return (sequence, *values, flags), None


def same(a, b):
    """Field by field, floats bit for bit (-0.0, subnormals)."""
    pack = lambda v: struct.pack("<d", v) if isinstance(v, float) else v  # noqa: E731
    return len(a) == len(b) and all(type(x) is type(y) and pack(x) == pack(y) for x, y in zip(a, b))


def assert_decoded_as_the_bytes_say(data, expected):
    fields, reason = what_the_bytes_say(data, expected)
    auth = Authenticator(KEY)
    message, error = outcome(lambda: protocol.decode(data, expected, auth, 0 if expected == HELLO else NUMBER),
                             ProtocolError)
    if error is not None:
        assert fields is None, f"refused a valid datagram: {error}"
        assert reason in str(error), f"refused for {error}; the reason is its {reason}"
        return
    assert fields is not None, f"decoded {message} from a datagram with a bad {reason}"
    assert same(tuple(message), fields), (message, fields)  # a message is a NamedTuple of its fields
    encoders = {COMMAND: lambda m: protocol.encode_command(SESSION, m),
                STATE: lambda m: protocol.encode_state(SESSION, m),
                HELLO: lambda m: protocol.encode_hello(auth, m), WELCOME: lambda m: protocol.encode_welcome(auth, m)}
    assert encoders[expected](message) == data


@st.composite
def datagrams(draw):
    """(datagram, expected type) from random header fields, floats and flags, MACed with KEY: a
    valid message with none, one or a few of its fields (its MAC among them) given any value."""
    kind = draw(st.sampled_from(sorted(SIZES)))
    wild = draw(st.sets(st.sampled_from(FIELDS), max_size=3))
    number = draw(u32) if "session" in wild else (0 if kind == HELLO else NUMBER)
    header = struct.pack("<IHHIQ", draw(u32) if "magic" in wild else MAGIC, draw(u16) if "version" in wild else 3,
                         draw(u16) if "type" in wild else kind, number, draw(u64))
    if kind in (HELLO, WELCOME):
        body = draw(st.binary(min_size=16 * (kind - 2), max_size=16 * (kind - 2)))
        if kind == WELCOME:
            body += (draw(st.binary(min_size=32, max_size=32)) if "values" in wild
                     else draw(RIG_NAMES).encode().ljust(32, b"\0"))
        body += struct.pack("<d", draw(any_float if "values" in wild else st.floats(1e-4, 1e4)))
        if kind == WELCOME:
            body += struct.pack("<d", draw(any_float if "values" in wild else finite))
    else:
        values = [draw(any_float if "values" in wild else finite) for _ in range(3 if kind == COMMAND else 5)]
        body = struct.pack(f"<{len(values)}d", *values)
        if kind == STATE:
            flags = draw(unknown_flags | u32) if "flags" in wild else draw(st.integers(0, 15))
            body += struct.pack("<II", flags, draw(u32) if "reserved" in wild else 0)
    data = header + body
    data += draw(st.binary(min_size=16, max_size=16)) if "mac" in wild else _mac(data)
    expected = draw(st.sampled_from([kind, kind, kind, *sorted(SIZES)]))  # mostly the type sent
    return data, expected


@settings(FUZZ, max_examples=600)
@given(datagrams())
def test_a_datagram_of_any_fields_decodes_to_those_fields_or_is_refused_with_the_reason(datagram):
    assert_decoded_as_the_bytes_say(*datagram)


def _valid(draw, kind):
    if kind == COMMAND:
        return protocol.encode_command(SESSION, draw(st.builds(Command, u64, finite, finite, finite)))
    if kind == STATE:
        return protocol.encode_state(SESSION, draw(st.builds(State, u64, finite, finite, finite, finite, finite,
                                                             st.integers(0, 15))))
    nonce = st.binary(min_size=16, max_size=16)
    patience = st.floats(1e-4, protocol.MAX_PATIENCE)
    if kind == HELLO:
        return protocol.encode_hello(SESSION.auth, protocol.Hello(draw(nonce), draw(patience)))
    return protocol.encode_welcome(SESSION.auth, protocol.Welcome(draw(st.integers(1, 2 ** 32 - 1)), draw(nonce),
                                                                  draw(nonce), draw(RIG_NAMES), draw(patience),
                                                                  draw(finite)))


@st.composite
def damaged_datagrams(draw):
    """(datagram, expected type): a valid message with bits flipped, bytes overwritten, cut or added."""
    kind = draw(st.sampled_from(sorted(SIZES)))
    data = draw(mutated_bytes(_valid(draw, kind), max_edits=3))
    return data, draw(st.sampled_from([kind, kind, kind, *sorted(SIZES)]))


@settings(FUZZ, max_examples=600)
@given(damaged_datagrams())
def test_a_damaged_valid_datagram_decodes_to_what_its_bytes_say_or_is_refused_with_the_reason(datagram):
    assert_decoded_as_the_bytes_say(*datagram)


# The receivers themselves, the testbed's (testbed.receiver.Receiver, which the emulator serves)
# and the bridge's (testbed.link.Link.answer), are fed 100,000 random and 100,000 mutated
# datagrams each: a plain seeded generator, not hypothesis, for the count. The C receiver gets the
# same from tests/test_c_testbed.py, built with AddressSanitizer.
RECEIVER_FUZZ = 100_000
SENDER = ("127.0.0.1", 9)


def _random_datagram(rng):
    """Random bytes, or (half the time) a well-formed header of a random type and its size, so that
    the MAC check is reached."""
    if rng.random() < 0.5:
        return rng.randbytes(rng.randrange(0, 161))
    kind = rng.choice(sorted(SIZES))
    number = rng.choice([0, NUMBER, rng.getrandbits(32)])
    return struct.pack("<IHHIQ", MAGIC, 2, kind, number, rng.getrandbits(64)) + rng.randbytes(SIZES[kind] - 20)


def _mutated(rng, data):
    """``data`` changed by 1 to 4 bit flips, byte sets, truncations or extensions (never unchanged)."""
    original, data = data, bytearray(data)
    while bytes(data) == original:
        for _ in range(rng.randint(1, 4)):
            edit, at = rng.randrange(4), rng.randrange(max(1, len(data)))
            if edit == 0 and data:
                data[at] ^= 1 << rng.randrange(8)
            elif edit == 1 and data:
                data[at] = rng.randrange(256)
            elif edit == 2:
                del data[at:]
            else:
                data += rng.randbytes(rng.randint(1, 16))
    return bytes(data)


def test_the_testbeds_receiver_acts_on_no_random_or_mutated_datagram():
    rng = random.Random(31)
    receiver = Receiver(KEY, clock=lambda: 0.0)  # the fuzzing takes seconds: no session ends meanwhile
    bridge = Authenticator(KEY)
    welcome = receiver.handle(protocol.encode_hello(bridge, protocol.Hello(b"h" * 16)), SENDER)[1]
    session = Session.derive(KEY, protocol.decode(welcome, WELCOME, bridge))
    assert receiver.handle(protocol.encode_command(session, Command(1, 0.005, 1.0)), SENDER)[0] == "command"
    acted = 0
    for _ in range(RECEIVER_FUZZ):
        acted += receiver.handle(_random_datagram(rng), SENDER) is not None
    for k in range(RECEIVER_FUZZ):
        # a fresh valid command (the next sequence number) or HELLO (a new nonce), changed
        valid = (protocol.encode_command(session, Command(2 + k, 0.005 * k, rng.uniform(-50, 50))) if k % 2 else
                 protocol.encode_hello(bridge, protocol.Hello(rng.randbytes(16))))
        acted += receiver.handle(_mutated(rng, valid), SENDER) is not None
    assert acted == 0
    assert sum(receiver.counters[kind] for kind in DROPS) == 2 * RECEIVER_FUZZ
    assert receiver.counters["handshakes"] == 1
    # and it still acts on the next valid command: nothing above moved its session on
    assert receiver.handle(protocol.encode_command(session, Command(2, 0.01, 1.0)), SENDER)[0] == "command"


def test_the_bridges_receiver_takes_no_random_or_mutated_datagram():
    rng = random.Random(32)
    link = Link("127.0.0.1", 9)
    link.session, link.sequence = SESSION, 5
    taken = []

    def receive(data):
        try:
            taken.append(link.answer(data, 5))
        except ProtocolError:
            pass
    for _ in range(RECEIVER_FUZZ):
        receive(_random_datagram(rng))
    for k in range(RECEIVER_FUZZ):
        valid = protocol.encode_state(SESSION, State(5, 0.005 * k, rng.uniform(-1, 1), 0.1, 0.0, 0.0, 0))
        receive(_mutated(rng, valid))
    link.close()
    assert taken == []
    assert link.answer(valid, 5).sequence == 5  # the unchanged datagram is taken
