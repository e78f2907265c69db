"""The model READMEs' variable tables are the ones generated from the built FMUs, and every test
docs/robustness.md cites exists."""
import ast
import re
from pathlib import Path

import pytest

import build_fmus
from fmu_framework import readme


@pytest.mark.parametrize("path", build_fmus.READMES, ids=lambda p: p.parent.name)
def test_variable_tables_match_the_fmus(fmus, path):
    text = path.read_text(encoding="utf-8")
    assert readme.models_in(text)
    assert readme.update(text, fmus) == text, f"run: python build_fmus.py --update-readmes ({path})"


def test_every_test_the_robustness_table_cites_exists():
    tests = Path(__file__).resolve().parent
    text = (tests.parent / "docs" / "robustness.md").read_text(encoding="utf-8")
    cited = re.findall(r"`(test_\w+\.py)::(test_\w+)`", text)
    assert len(cited) > 60
    defined = {}
    for file in {file for file, _ in cited}:
        tree = ast.parse((tests / file).read_text(encoding="utf-8"))
        defined[file] = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    missing = [f"{file}::{name}" for file, name in cited if name not in defined[file]]
    assert not missing, f"docs/robustness.md cites tests that do not exist: {missing}"
