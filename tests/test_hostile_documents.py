"""Files from someone else are data (issue 40): a state file, a report config, a recording, a map
file, crafted from the project's own outputs, are refused through the command line with exit
status 2 and one line a problem that names the file and the key, never a traceback, and nothing
is written outside the folder the command was given. The limits (cosim/limits.py) hold with their
messages, set here through CRANE_COSIM_LIMITS.

A costly output (a run with a saved state) is made once for the module."""
import base64
import json
import os
import zlib

import pytest

from cosim_helpers import cosim

#: where the model's text begins in a serialized FMU state (docs/importing.md, "The serialized form")
TEXT_AT = 200


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(the state file of e1-proposed at 1 s, its run's folder, a folder with the plant's FMU)."""
    work = tmp_path_factory.mktemp("hostile")
    state = work / "e1.state"
    done = cosim("run", "--no-plot", "e1-proposed", "--stop-time", "1", "--save-state", f"1.0={state}", "--out", work / "run")
    assert done.returncode == 0, done.stderr
    done = cosim("fmus", "CranePlant", "--out", work / "fmus")
    assert done.returncode == 0, done.stderr
    return state, work / "run", work / "fmus"


def refused(done, *expected):
    """Exit status 2, one line of stderr a problem (after the "cannot run:" line of several), each
    ``expected`` text among them, and no traceback."""
    lines = done.stderr.splitlines()
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr + done.stdout, done.stderr
    problems = lines[1:] if lines[0] == "crane-cosim: cannot run:" else lines
    assert len(problems) == max(1, len(expected)), done.stderr
    for text in expected:
        assert any(text in line for line in problems), (text, done.stderr)
    return problems


def _set(path, value):
    """A change of a state document: the value at ``path`` (a tuple of keys) replaced."""
    def change(document):
        *parents, last = path
        for key in parents:
            document = document[key]
        document[last] = value
    return change


@pytest.mark.parametrize("changes, expected", [
    ([_set(("states", "plant"), "!!!not base64"), _set(("states", "controller"), 5), _set(("step",), True),
      _set(("time",), "1"), _set(("saved from", "components", "plant"), 3)],
     ["states.plant is a text ('!!!not base64'), expected base64 text", "states.controller is a number (5), expected",
      "step is true or false (True), expected a whole number >= 0", "time is a text ('1'), expected a number [s]",
      '"saved from".components.plant is a number (3), expected an object of sha256, fmi, parameters']),
    ([_set(("saved from",), [1])], ['"saved from" is a list ([1]), expected an object']),
    ([_set(("step",), 10 ** 9)], ["step 1000000000 at time 1.0 s is not a communication point of this run"]),
    ([_set(("states",), {"plant\x1b[2J": "AA=="})], ["states: the file has states of plant\\x1b[2J, expected one"]),
])
def test_a_state_file_of_any_shape_is_refused_naming_the_file_and_the_key(saved, tmp_path, changes, expected):
    state, _, _ = saved
    document = json.loads(state.read_text())
    for change in changes:
        change(document)
    crafted = tmp_path / "crafted.state"
    crafted.write_text(json.dumps(document))
    done = cosim("run", "--no-plot", "e1-proposed", "--from-state", crafted, "--out", tmp_path / "out")
    refused(done, *(f"--from-state {crafted}: {key}" for key in expected))
    assert "\x1b" not in done.stderr and not (tmp_path / "out").exists()


def test_an_fmu_state_of_a_value_of_the_wrong_type_is_refused_by_the_fmu(saved, tmp_path):
    """A state file whose plant state is well formed (its length and CRC-32 right) with M a text:
    the plant refuses it at fmi2SetFMUstate and the run stops before its first step, saying why."""
    state, _, _ = saved
    document = json.loads(state.read_text())
    data = base64.b64decode(document["states"]["plant"])
    length = int.from_bytes(data[TEXT_AT - 8:TEXT_AT], "little")
    model = json.loads(data[TEXT_AT:TEXT_AT + length])
    model["variables"]["M"] = "6.5"
    text = json.dumps(model, separators=(",", ":")).encode()
    body = data[:TEXT_AT - 8] + len(text).to_bytes(8, "little") + text
    document["states"]["plant"] = base64.b64encode(body + zlib.crc32(body).to_bytes(4, "little")).decode()
    crafted = tmp_path / "crafted.state"
    crafted.write_text(json.dumps(document))
    done = cosim("run", "--no-plot", "e1-proposed", "--from-state", crafted, "--out", tmp_path / "out")
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert 'fmi2SetFMUstate: the FMU state gives M (a Real) the value "6.5", which is not a float' in done.stderr


def test_an_ssp_signal_whose_arguments_are_a_text_is_refused(tmp_path):
    import re
    import zipfile
    exported = tmp_path / "g2.ssp"
    assert cosim("export-ssp", "g2-energy", exported).returncode == 0
    with zipfile.ZipFile(exported) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    ssd = members["SystemStructure.ssd"].decode()
    members["SystemStructure.ssd"] = re.sub(r'"arguments": \{[^}]*\}', '"arguments": "xx"', ssd).encode()
    crafted = tmp_path / "crafted.ssp"
    with zipfile.ZipFile(crafted, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    refused(cosim("run", "--no-plot", "--system", crafted, "--out", tmp_path / "out"), "arguments")


REPORT = '''scenarios = ["e1-proposed"]
[[figures]]
file = "e1.png"
title = "E1"
scenarios = ["e1-proposed"]
[[claims]]
text = "E1 ends near its target"
scenario = "e1-proposed"
metric = "x_f_error"
below = 0.01
'''


@pytest.mark.parametrize("changes, expected", [
    ([('metric = "x_f_error"\n', ""), ('title = "E1"\n', 'title = 5\ncolour = "red"\n'),
      ('[[figures]]', 'animations = 3\n[[figures]]'),
      ('below = 0.01', 'below = 0.01\n[[claims]]\ntext = "t"\nscenario = "e1-proposed"\nmetric = "speed"\n'
                       'above = 1.0\nbelow = "low"\n[[claims]]\nscenario = "*"\nswing_after = [1, 2]\n'
                       'swing_during = "x"\nratio_below = 0.5\n[table_1.e1-proposed]\nx_f = "0.6"\n')],
     ["claims[1]: no 'metric'", "figures[1]: title = 5 is not a text", "figures[1]: 'colour' is not a key of figures",
      "'animations' must be a list of tables", "claims[2]: metric 'speed' is not one of x_f, x_f_error",
      "claims[2]: below = 'low' is not a finite number", "claims[2]: comparisons below, above",
      "claims[3]: no 'text'", "claims[3]: swing_during = 'x' is not [start, end] in s",
      "claims[3]: a swing claim is of one scenario, not '*'",
      "table_1.e1-proposed must be a table of x_f, theta_max_deg, theta_res_deg, F_a_max, energy = numbers"]),
    ([('[[figures]]\nfile = "e1.png"', "".join(f'[[figures]]\nfile = "{file}"\ntitle = "E1"\nscenarios = '
                                               '["e1-proposed"]\n' for file in ("../e1.png", "a/../../e1.png",
                                                                                 "ABSOLUTE", "link/e1.png", "e1.exe"))
       + '[[figures]]\nfile = "e1.png"')],
     ["figures[1]: file '../e1.png' must be a path relative to the report's folder (--out), without '..'",
      "figures[2]: file 'a/../../e1.png' must be a path relative", "figures[3]: file '/",
      "figures[4]: file 'link/e1.png' leads outside the report's folder", "figures[5]: file 'e1.exe' is not .png or "
      ".svg or .pdf"]),
])
def test_a_report_config_of_any_shape_is_refused_before_any_scenario_runs(tmp_path, changes, expected):
    """Each problem one line naming the file and the key; a figure's file anywhere but inside --out
    (absolute, with '..', through a link that leads out) refused; nothing written, here or there."""
    outside, out = tmp_path / "outside", tmp_path / "out"
    outside.mkdir()
    out.mkdir()
    (out / "link").symlink_to(outside)
    text = REPORT
    for old, new in changes:
        assert old in text
        text = text.replace(old, new.replace("ABSOLUTE", str(outside / "e1.png")))
    config = tmp_path / "report.toml"
    config.write_text(text)
    refused(cosim("report", "--config", config, "--out", out), *(f"{config}: {line}" for line in expected))
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["link", "out", "outside", "report.toml"]


def _recording(saved, path, rows=None, times=None, extra=""):
    """A recording made of the run's results.csv: its first ``rows`` rows, its times replaced by
    ``times`` where given, ``extra`` text appended."""
    _, run, _ = saved
    lines = (run / "results.csv").read_text().splitlines()
    lines = lines[:1 + (rows or len(lines))]
    if times is not None:
        lines = [lines[0]] + [f"{t}," + line.partition(",")[2] for t, line in zip(times, lines[1:])]
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def _identify(recording, out, env=None):
    return cosim("identify", recording, "--params", "plant.M", "--out", out, env=env)


def test_identify_refuses_a_recording_beyond_its_limits_before_anything_runs(saved, tmp_path):
    """0, 1e6 and 2e6 s are 4e8 steps of 5 ms per evaluation; the rows and the columns of a
    recording are counted as it is read: a row beyond the limit is refused before the rows after
    it are read (the bad one after it is never met)."""
    out = tmp_path / "out"
    far = _recording(saved, tmp_path / "far.csv", rows=3, times=[0, 1e6, 2e6])
    refused(_identify(far, out), f"recording {far} (2e+06 s at the plant's step 0.005 s, --step): 400,000,000 steps of "
            "one simulation that identify runs per evaluation exceed the limit evaluation-steps = 10,000,000; if you "
            "trust the file, raise it: crane-cosim --limit evaluation-steps=N")
    whole = _recording(saved, tmp_path / "whole.csv")  # 1 s: 200 steps
    refused(_identify(whole, out, env={"CRANE_COSIM_LIMITS": "evaluation-steps=100"}),
            "200 steps of one simulation that identify runs per evaluation exceed the limit evaluation-steps = 100")
    long = _recording(saved, tmp_path / "long.csv", rows=40, extra="not,a,row,of,numbers\n")
    refused(_identify(long, out, env={"CRANE_COSIM_LIMITS": "csv-rows=30"}),
            f"recording {long}: 31 rows of one CSV signal or recording exceed the limit csv-rows = 30")
    refused(_identify(whole, out, env={"CRANE_COSIM_LIMITS": "csv-columns=4"}),
            f"recording {whole}: 9 columns of one CSV signal or recording exceed the limit csv-columns = 4")
    assert not out.exists()


@pytest.mark.parametrize("extra, expected", [
    ("\x00,1,2\n", "column 'time' (time) has a value that is not a number: '\\x00' at row 42"),
    ("0.205," + "1" * 200_000 + "\n", "not a CSV file the reader takes: field larger than field limit"),
    ("nan,0,0,0,0,0,0,0,0\n", "column 'time' (time) is nan at row 42; every value must be finite"),
    ("," * 20_000_000 + "\n", "a line is longer than 10,000,000 characters"),
])
def test_a_malformed_recording_is_one_line_without_a_traceback(saved, tmp_path, extra, expected):
    recording = _recording(saved, tmp_path / "bad.csv", rows=40, extra=extra)
    problems = refused(_identify(recording, tmp_path / "out"), expected)
    assert problems[0].startswith(f"crane-cosim: recording {recording}: ")
    assert not (tmp_path / "out").exists()


def test_a_recording_that_is_not_utf8_is_refused(saved, tmp_path):
    recording = _recording(saved, tmp_path / "bad.csv", rows=3)
    recording.write_bytes(recording.read_bytes() + b"\xff\xfe,1\n")
    refused(_identify(recording, tmp_path / "out"), f"recording {recording}: not UTF-8 text")


@pytest.mark.parametrize("content, expected", [
    (b"[1]", "the map must be a JSON object, got [1]"),
    (b"\xff\xfe", "not UTF-8 text"),
    (b"[" * 100_000, "not valid JSON: nested too deeply"),
    (b'{"parameters": {"M": {"name": "a", "factor": 1e400}}}', "parameters.M: factor must be a finite number, got inf"),
    (b'{"ports": {"x\\u001b[2J": 5}}', "ports.x\\x1b[2J: expected a name"),
])
def test_a_malformed_map_file_is_one_line_without_a_traceback(saved, tmp_path, content, expected):
    _, _, fmus = saved
    path = tmp_path / "map.json"
    path.write_bytes(content)
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={fmus / 'CranePlant.fmu'}", "--map", f"plant={path}",
                 "--out", tmp_path / "out")
    refused(done, expected)
    assert "\x1b" not in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("content", [b"\xff\xfe", b'{"parameters": {"plant.M": 1%s}}' % (b"0" * 5000)])
def test_a_malformed_set_file_is_one_line_without_a_traceback(tmp_path, content):
    path = tmp_path / "identified.json"
    path.write_bytes(content)
    refused(cosim("run", "--no-plot", "e1-proposed", "--set-file", path, "--out", tmp_path / "out"), f"--set-file {path}")
