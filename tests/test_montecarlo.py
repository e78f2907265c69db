"""crane-cosim montecarlo: a Latin-hypercube design of the plant's parameters, the same samples
for every controller, and a summary that the journal reproduces."""
import csv
import json

import numpy as np
import pytest

from cosim.studies.montecarlo import design, parse_uncertain
from cosim.system import ConfigurationError
from cosim_helpers import cosim


def test_the_design_is_a_latin_hypercube_around_the_nominal_values():
    values = design(8, [("plant.m", 0.2), ("plant.l", 0.1)], [1.0, 0.75], seed=3)
    for column, (nominal, fraction) in zip(values.T, [(1.0, 0.2), (0.75, 0.1)]):
        strata = np.floor((column / nominal - (1 - fraction)) / (2 * fraction) * 8).astype(int)
        assert sorted(strata) == list(range(8))  # one sample in each of 8 equal strata
    assert np.array_equal(values, design(8, [("plant.m", 0.2), ("plant.l", 0.1)], [1.0, 0.75], seed=3))
    assert not np.array_equal(values, design(8, [("plant.m", 0.2), ("plant.l", 0.1)], [1.0, 0.75], seed=4))


@pytest.mark.parametrize("text", ["plant.m=20", "plant.m=120%", "m=20%", "plant.m=x%"])
def test_bad_uncertainties_are_refused(text):
    with pytest.raises(ConfigurationError, match="expected COMPONENT.PARAMETER=P%"):
        parse_uncertain(text)


def test_both_controllers_meet_the_same_samples_and_the_summary_follows_the_journal(tmp_path):
    done = cosim("montecarlo", "e1-proposed", "--samples", "3", "--uncertain", "plant.m=20%", "--uncertain",
                 "plant.l=10%", "--controllers", "e1-proposed,e1-energy", "--seed", "5", "--stop-time", "4",
                 "--workers", "2", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "runs.csv", newline="") as file:
        rows = sorted(csv.DictReader(file), key=lambda row: int(row["run"]))
    assert len(rows) == 6 and all(row["status"] == "ok" for row in rows)
    for proposed, energy in zip(rows[0::2], rows[1::2]):  # paired: one plant for both controllers
        assert proposed["label"] == "e1-proposed" and energy["label"] == "e1-energy"
        assert (proposed["plant.m"], proposed["plant.l"]) == (energy["plant.m"], energy["plant.l"])
    masses = [float(row["plant.m"]) for row in rows[0::2]]
    assert len(set(masses)) == 3 and all(0.8 <= m <= 1.2 for m in masses)  # the testbed's m = 1 kg, +-20 %
    summary = json.loads((tmp_path / "summary.json").read_text())
    swing = [float(row["theta_max_deg"]) for row in rows[1::2]]
    assert summary["controllers"]["e1-energy"]["theta_max_deg"]["mean"] == pytest.approx(np.mean(swing), rel=1e-12)
    assert summary["paired"]["pairs"] == 3 and summary["nominal"] == {"plant.m": 1.0, "plant.l": 0.75}
    assert (tmp_path / "montecarlo.png").exists() and "paired: e1-proposed swings less" in done.stdout
