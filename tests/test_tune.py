"""crane-cosim tune: the search finds gains no worse than the paper's that meet the constraints,
which a separate run of the tuned gains confirms."""
import json

import pytest

from cosim.studies.study import Run, evaluate
from cosim.system import ConfigurationError
from cosim.studies.tune import parse_constraint
from cosim_helpers import cosim


def test_parse_constraint():
    assert parse_constraint("theta_max_deg<=5") == ("theta_max_deg", "<=", 5.0)
    assert parse_constraint(" F_a_max >= 1e1 ") == ("F_a_max", ">=", 10.0)
    with pytest.raises(ConfigurationError, match="METRIC<=LIMIT"):
        parse_constraint("swing<=5")


def test_tuned_gains_are_no_worse_than_the_papers_and_meet_the_constraints(tmp_path):
    done = cosim("tune", "--scenarios", "g1-proposed-xd1", "--params", "controller.k_p,controller.kappa",
                 "--constraint", "theta_max_deg<=4", "--max-evaluations", "8", "--workers", "2", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "tune.json").read_text())
    assert result["paper"] == {"controller.k_p": 1.1, "controller.kappa": 40.0}
    assert result["feasible"] and result["evaluations"] <= 8 + 1
    both = result["scenarios"]["g1-proposed-xd1"]
    assert both["tuned"]["settling_time"] <= both["paper"]["settling_time"]
    again = evaluate(Run("g1-proposed-xd1", tuple(result["tuned"].items())))  # a separate run, in this process
    assert again["settling_time"] == pytest.approx(both["tuned"]["settling_time"], abs=1e-12)
    assert again["theta_max_deg"] <= 4.0
    assert (tmp_path / "tune.png").exists()
