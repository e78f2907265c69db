"""The SSP that export-ssp writes runs in libcosim (libcosimpy), another master, and gives the
trajectories of our master in Jacobi mode (libcosim's own ordering): E1, whose constant x_d is a
parameter binding, and G2, whose trajectory (44) is the Trajectory44 FMU connected in the SSD."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim_helpers import cosim, results

COLUMNS = ("plant.x", "plant.x_dot", "plant.theta", "plant.theta_dot", "controller.F_a")


@pytest.mark.parametrize("name, signal", [("e1-proposed", ()), ("g2-proposed", ("x_d.x_d",))])
def test_libcosim_runs_the_exported_ssp_like_our_jacobi(tmp_path, name, signal):
    archive = tmp_path / f"{name}.ssp"
    assert cosim("export-ssp", name, archive).returncode == 0
    assert cosim("run", "--no-plot", name, "--algorithm", "jacobi", "--out", tmp_path / "ours").returncode == 0
    done = subprocess.run([sys.executable, Path(__file__).parent / "libcosim_run.py", archive, "20", *COLUMNS,
                           *signal], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    theirs = json.loads(done.stdout.strip().splitlines()[-1])
    ours = results(tmp_path / "ours" / "results.csv")
    ours_of = {"x_d.x_d": "x_d"}  # in libcosim, the signal is the output of the FMU that computes it
    for column in (*COLUMNS, *signal):
        steps = np.array(theirs[column]["steps"])
        assert len(steps) >= 3999 and steps[-1] >= 3999
        difference = np.array(theirs[column]["values"]) - ours[ours_of.get(column, column)][steps]
        assert np.max(np.abs(difference)) < 1e-9, column
