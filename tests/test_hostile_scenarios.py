"""Scenario files from someone else are data (issue 40): a signal calls only registered code,
their text cannot reach the terminal as control characters, and the limits are the user's to
raise. Each case runs through the command line, as the receiver of a file would."""
import os

import pytest

from cosim_helpers import cosim, signal_package

E1 = '''
[components.plant]
fmu = "CranePlant"
[components.controller]
fmu = "CraneController"
'''


def _one_line(done):
    """The refusal: exit 2, one line on stderr, no traceback."""
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr + done.stdout
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    return done.stderr


@pytest.mark.parametrize("function", ["pydoc:pipepager", "os:system", "subprocess:getoutput",
                                      "crane.signals:math", "crane.signals:__builtins__", "crane.signals"])
def test_a_signal_function_a_file_names_is_called_only_if_registered(tmp_path, function):
    """The crafted call that ran `id` before: the marker file never appears, for any module a
    file might name, the library's own modules' other attributes included."""
    marker = tmp_path / "MARKER"
    path = tmp_path / "hostile.toml"
    path.write_text(E1 + f'''
[signals.x_d]
kind = "function"
function = "{function}"
arguments = {{cmd = "id > {marker}"}}
targets = ["controller.x_d"]
''')
    stderr = _one_line(cosim("run", "--no-plot", path, "--out", tmp_path / "out"))
    assert f"function {function!r} is not a signal function a file may call" in stderr
    assert "entry-point group gantry_crane_fmus.signals" in stderr  # how to register one
    assert not marker.exists()


def test_a_function_an_installed_package_registers_is_called(tmp_path):
    """The way the docs give: a package's entry point in gantry_crane_fmus.signals."""
    module = tmp_path / "modules" / "user_signals.py"
    module.parent.mkdir()
    module.write_text("def ramp(t, rate=0.1):\n    return rate * t\n")
    env = signal_package(tmp_path / "installed", ["user_signals:ramp"], [module.parent])
    path = tmp_path / "ramp.toml"
    path.write_text("stop_time = 0.5\n" + E1 + '''
[signals.x_d]
kind = "function"
function = "user_signals:ramp"
arguments = {rate = 0.2}
targets = ["controller.x_d"]
''')
    done = cosim("run", "--no-plot", path, "--out", tmp_path / "out", env=env)
    assert done.returncode == 0, done.stderr
    last = (tmp_path / "out" / "results.csv").read_text().splitlines()[-1].split(",")
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0].split(",")
    assert float(last[header.index("x_d")]) == pytest.approx(0.2 * 0.5)
    # unregistered, the same module is refused although it is importable
    _one_line(cosim("run", "--no-plot", path, "--out", tmp_path / "out2", env={"PYTHONPATH": str(module.parent)}))


def test_arguments_that_are_not_a_table_are_refused_in_one_line(tmp_path):
    path = tmp_path / "arguments.toml"
    path.write_text(E1 + '''
[signals.x_d]
kind = "function"
function = "crane.signals:trajectory_44"
arguments = "xx"
targets = ["controller.x_d"]
''')
    assert "arguments" in _one_line(cosim("run", "--no-plot", path, "--out", tmp_path / "out"))


ESCAPES = ("\x1b]0;retitled\x07", "\x1b[2J", "\u009b2J", "\x7f", "\r")


def _raw_controls(text):
    return [c for c in text if (ord(c) < 32 and c not in "\n") or 0x7f <= ord(c) <= 0x9f]


@pytest.mark.parametrize("where", ["key", "signal name", "csv header", "description"])
def test_control_characters_of_a_file_are_shown_as_escapes(tmp_path, where):
    """A terminal never receives a control character that a file holds: ESC, CSI (U+009B), BEL,
    DEL, CR are written as \\x1b, \\x9b, ... wherever the file's text is quoted."""
    hostile = "".join(ESCAPES)
    toml_text = hostile.encode("unicode_escape").decode().replace("\\x", "\\u00")  # TOML's \\uXXXX escapes
    body = E1
    if where == "key":
        body += f'"{toml_text}" = 1\n'
    elif where == "signal name":
        body += f'[signals."{toml_text}"]\nkind = "constant"\nvalue = 1.0\ntargets = ["nowhere.x"]\n'
    elif where == "csv header":
        (tmp_path / "x_d.csv").write_text(f"time,{hostile}\n0,1\n1,2\n", encoding="utf-8")
        body += '[signals.x_d]\nkind = "csv"\nfile = "x_d.csv"\ncolumn = "x_d"\ntargets = ["controller.x_d"]\n'
    else:  # `run` prints the description as the run starts
        body = (f'description = "{toml_text}"\nstop_time = 0.01\n' + body
                + '[signals.x_d]\nkind = "constant"\nvalue = 0.6\ntargets = ["controller.x_d"]\n')
    path = tmp_path / "escapes.toml"
    path.write_text(body, encoding="utf-8")
    done = cosim("run", "--no-plot", path, "--out", tmp_path / "out")
    assert done.returncode == (0 if where == "description" else 2), done.stderr
    printed = done.stdout + done.stderr
    assert not _raw_controls(printed), repr(printed)
    assert "\\x1b]0;retitled\\x07" in printed and "\\x9b2J" in printed, printed


def test_a_csv_signal_beyond_the_row_limit_is_refused_until_the_user_raises_it(tmp_path):
    (tmp_path / "x_d.csv").write_text("time,x_d\n" + "".join(f"{k * 0.005},0.6\n" for k in range(401)))
    path = tmp_path / "rows.toml"
    path.write_text('stop_time = 0.1\n' + E1 + '[signals.x_d]\nkind = "csv"\nfile = "x_d.csv"\ncolumn = "x_d"\n'
                    'targets = ["controller.x_d"]\n')
    env = {"CRANE_COSIM_LIMITS": "csv-rows=400"}
    stderr = _one_line(cosim("run", "--no-plot", path, "--out", tmp_path / "out", env=env))
    assert "401 rows of one CSV signal or recording exceed the limit csv-rows = 400" in stderr
    assert "crane-cosim --limit csv-rows=N" in stderr
    done = cosim("--limit", "csv-rows=1000", "run", path, "--out", tmp_path / "out", env=env)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("limit, message", [("csv-rows", "expected csv-rows=N, N a whole number >= 1"),
                                            ("csv-rows=0.5", "expected csv-rows=N"),
                                            ("rows=5", "no limit is named 'rows'; the limits are archive-bytes")])
def test_a_malformed_limit_is_refused_by_name(tmp_path, limit, message):
    assert message in _one_line(cosim("--limit", limit, "list"))


def test_the_environment_limits_are_checked_too(tmp_path):
    path = tmp_path / "e1.toml"
    path.write_text('stop_time = 0.01\n' + E1 + '[signals.x_d]\nkind = "constant"\nvalue = 0.6\ntargets = ["controller.x_d"]\n')
    stderr = _one_line(cosim("run", "--no-plot", path, "--out", tmp_path / "out", env={"CRANE_COSIM_LIMITS": "csv-rows=x"}))
    assert "CRANE_COSIM_LIMITS: 'csv-rows=x'" in stderr
    assert os.environ.get("CRANE_COSIM_LIMITS") is None
