"""crane-cosim sweep: the full grid as runs.csv, curves or heat maps, and bad grids refused."""
import csv

import pytest

from cosim.studies.sweep import parse_grid
from cosim.system import ConfigurationError
from cosim_helpers import cosim


def test_parse_grid_spans_start_to_stop():
    assert parse_grid("controller.k_p=1:3:5") == ("controller.k_p", [1.0, 1.5, 2.0, 2.5, 3.0])


@pytest.mark.parametrize("text, says", [("k_p=1:2:3", "COMPONENT.PARAMETER"), ("controller.k_p=1:2", "START:STOP:N"),
                                        ("controller.k_p=1:x:3", "numbers"), ("controller.k_p=1:2:0", "N = 0")])
def test_bad_grids_are_refused_with_what_was_expected(text, says):
    with pytest.raises(ConfigurationError, match=says):
        parse_grid(text)


def test_a_two_parameter_sweep_writes_every_run_and_heat_maps(tmp_path):
    done = cosim("sweep", "e1-proposed", "--grid", "controller.k_p=2:3:2", "--grid", "controller.kappa=30:50:2",
                 "--stop-time", "3", "--workers", "2", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "runs.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    assert sorted((row["controller.k_p"], row["controller.kappa"]) for row in rows) == [
        ("2.0", "30.0"), ("2.0", "50.0"), ("3.0", "30.0"), ("3.0", "50.0")]
    assert all(row["status"] == "ok" for row in rows)
    # more damping, less swing (Remark 4's trade-off, seen on the grid)
    swing = {(row["controller.k_p"], row["controller.kappa"]): float(row["theta_max_deg"]) for row in rows}
    assert swing[("2.0", "50.0")] < swing[("2.0", "30.0")] and swing[("3.0", "50.0")] < swing[("3.0", "30.0")]
    assert (tmp_path / "sweep.png").stat().st_size > 10_000 and (tmp_path / "study.json").exists()
    assert "4 runs, 0 failed" in done.stdout


def test_an_unknown_parameter_is_refused_before_anything_runs(tmp_path):
    done = cosim("sweep", "e1-proposed", "--grid", "controller.kp=1:2:2", "--workers", "1", "--out", str(tmp_path))
    assert done.returncode == 2 and "has no parameter 'kp'; the closest are k_p" in done.stderr


def test_an_unknown_component_is_a_clear_error(tmp_path):
    done = cosim("sweep", "e1-proposed", "--grid", "crane.k_p=1:2:2", "--workers", "1", "--out", str(tmp_path))
    assert done.returncode == 2 and "no component 'crane'" in done.stderr
    assert not (tmp_path / "runs.csv").exists()  # refused before anything ran
