"""Our FMUs in a host that is not Python: a small C importer (dlopen, fmi2Instantiate ...
fmi2DoStep) closes the E1 loop with libpython preloaded, as such hosts need on Linux, and
gets the master's results."""
import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
from fmpy import extract, read_model_description

from cosim_helpers import cosim, results

HERE = Path(__file__).resolve().parent / "c_importer"


def test_c_host_closes_the_e1_loop_like_the_master(fmus, tmp_path):
    compiler = shutil.which("cc") or shutil.which("gcc")
    assert compiler, "the tests need the system C compiler (cc)"
    host = tmp_path / "host"
    subprocess.run([compiler, "-O2", "-Wall", "-Werror", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", host,
                    HERE / "host.c", "-ldl"], check=True)
    plant_dir, controller_dir = extract(fmus["CranePlant"]), extract(fmus["CraneController"])
    descriptions = [read_model_description(fmus[model]) for model in ("CranePlant", "CraneController")]
    plant, controller = ({v.name: v.valueReference for v in d.modelVariables} for d in descriptions)
    names = ("x", "x_dot", "theta", "theta_dot")
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    assert libpython.is_file(), f"this Python has no shared libpython ({libpython}) to preload"
    environment = dict(os.environ, LD_PRELOAD=str(libpython))
    arguments = [host, plant_dir, "CranePlant", controller_dir, "CraneController", "4000", "0.005",
                 *(str(plant[n]) for n in names), *(str(controller[n]) for n in names),
                 str(controller["F_a"]), str(plant["F_a"]), *(d.guid for d in descriptions)]
    alone = subprocess.run(arguments, capture_output=True, text=True, cwd=tmp_path,
                           env={k: v for k, v in os.environ.items() if k != "LD_PRELOAD"})
    assert alone.returncode != 0  # without libpython the FMU says why
    assert "cannot load the Python FMU library" in alone.stderr and "LD_PRELOAD=libpython" in alone.stderr
    done = subprocess.run(arguments, capture_output=True, text=True, env=environment, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    (tmp_path / "host.csv").write_text(done.stdout)
    theirs = results(tmp_path / "host.csv")
    assert cosim("run", "e1-proposed", "--out", tmp_path / "master").returncode == 0
    ours = results(tmp_path / "master" / "results.csv")
    assert len(theirs) == len(ours) == 4001
    for name in names:
        assert np.max(np.abs(theirs[name] - ours[f"plant.{name}"])) < 1e-12, name
    assert np.max(np.abs(theirs["F_a"] - ours["controller.F_a"])) < 1e-12
