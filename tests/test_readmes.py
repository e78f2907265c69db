"""The model READMEs' variable tables are the ones generated from the built FMUs."""
import pytest

import build_fmus
from fmu_framework import readme


@pytest.mark.parametrize("path", build_fmus.READMES, ids=lambda p: p.parent.name)
def test_variable_tables_match_the_fmus(fmus, path):
    text = path.read_text(encoding="utf-8")
    assert readme.models_in(text)
    assert readme.update(text, fmus) == text, f"run: python build_fmus.py --update-readmes ({path})"
