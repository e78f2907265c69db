"""docs/model.md, the project's reading of the paper, says what the code does: a section for
every scenario, the parameter tables of crane/parameters.py, the simulated Table 1 rows the
scenarios give, only tests and functions that exist; and no file of the repository refers to
a path outside it."""
import ast
import os
import re
import tomllib
from pathlib import Path

import pytest

from cosim.paper import project_fmus, runner
from cosim import scenario
from crane import parameters

ROOT = Path(__file__).resolve().parent.parent
MODEL = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")


def _table(marker):
    """The rows of the table between <!-- MARKER --> and its end marker, as lists of cells."""
    block = MODEL.split(f"<!-- {marker} -->")[1].split("<!-- end of")[0]
    rows = [[cell.strip() for cell in line.strip().strip("|").split("|")] for line in block.strip().splitlines()]
    return rows[0], rows[2:]


def test_every_scenario_has_its_section():
    missing = [name for name in scenario.names() if f"### `{name}`" not in MODEL]
    assert not missing, f"docs/model.md has no section for {missing}"


@pytest.mark.parametrize("marker", ["plant", "proposed", "energy"])
def test_the_parameter_tables_are_those_of_crane_parameters(marker):
    header, rows = _table(f"parameters: {marker}")
    names = header[1:-1]  # between "set" and "source"
    assert rows
    for row in rows:
        values = getattr(parameters, row[0])
        assert set(values) == set(names), row[0]
        assert {name: float(cell) for name, cell in zip(names, row[1:-1])} == values, row[0]


def test_the_simulated_table_1_rows_are_those_the_scenarios_give(tmp_path):
    """The 'this simulation' rows equal fresh runs to the digits shown; the 'paper' rows are the
    paper's Table 1 (cosim/report.toml)."""
    _, rows = _table("table 1")
    paper = tomllib.loads((ROOT / "cosim" / "report.toml").read_text(encoding="utf-8"))["table_1"]
    keys = ("x_f", "theta_max_deg", "theta_res_deg", "F_a_max", "energy")
    for name, source, *cells in rows:
        if source == "paper (hardware)":
            assert [float(c) for c in cells] == [paper[name][k] for k in keys], name
            continue
        measured = runner.run(scenario.load(name, project_fmus.resolve), tmp_path / name, base_dir=scenario.SCENARIOS, plot=False)
        shown = [f"{measured['x_f']:.4f}"] + [f"{measured[k]:.2f}" for k in keys[1:]]
        assert cells == shown, name


def test_every_test_and_function_the_page_cites_exists():
    cited = re.findall(r"`((?:tests|crane|cosim)/\w+\.py)::(\w+)`", MODEL)
    assert len(cited) > 15
    missing = []
    for file, name in cited:
        tree = ast.parse((ROOT / file).read_text(encoding="utf-8"))
        if name not in {node.name for node in tree.body if isinstance(node, (ast.FunctionDef, ast.ClassDef))}:
            missing.append(f"{file}::{name}")
    assert not missing, f"docs/model.md cites what does not exist: {missing}"


OUTSIDE = ("SPEC" + ".md", "paper" + ".txt", "../" + "shared")  # the paper's reading outside the repository
SKIPPED = {".git", ".venv", "build", "results", "__pycache__", ".pytest_cache", ".hypothesis"}


def test_no_file_of_the_repository_refers_to_a_path_outside_it():
    found = []
    for folder, folders, files in os.walk(ROOT):
        folders[:] = [f for f in folders if f not in SKIPPED and not f.endswith(".egg-info")]  # not walked
        for name in files:
            path = Path(folder) / name
            if path.suffix in (".py", ".md", ".toml", ".c", ".h", ".xml", ".txt", ".json", ""):
                text = path.read_text(encoding="utf-8", errors="replace")
                found += [f"{path.relative_to(ROOT)}: {outside}" for outside in OUTSIDE if outside in text]
    assert not found, found
