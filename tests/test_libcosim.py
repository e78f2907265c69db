"""The SSP that export-ssp writes runs in libcosim (libcosimpy), another master, and gives the
trajectories of our master in Jacobi mode (libcosim's own ordering)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from cosim_helpers import cosim, results

COLUMNS = ("plant.x", "plant.x_dot", "plant.theta", "plant.theta_dot", "controller.F_a")


def test_libcosim_runs_the_exported_ssp_like_our_jacobi(tmp_path):
    archive = tmp_path / "e1.ssp"
    assert cosim("export-ssp", "e1-proposed", archive).returncode == 0
    assert cosim("run", "e1-proposed", "--algorithm", "jacobi", "--out", tmp_path / "ours").returncode == 0
    done = subprocess.run([sys.executable, Path(__file__).parent / "libcosim_run.py", archive, "20", *COLUMNS],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    theirs = json.loads(done.stdout.strip().splitlines()[-1])
    ours = results(tmp_path / "ours" / "results.csv")
    for column in COLUMNS:
        steps = np.array(theirs[column]["steps"])
        assert len(steps) >= 3999 and steps[-1] >= 3999
        assert np.max(np.abs(np.array(theirs[column]["values"]) - ours[column][steps])) < 1e-9, column
