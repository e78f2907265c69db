"""FMI cross-check files (modelica/fmi-cross-check): an FMU with its input signals, reference
results and simulation options, laid out as ``fmus/2.0/cs/<platform>/<tool>/<version>/<Model>/``.

The reference results are the FMU's own, simulated with fmpy as the rules ask of an exporting
tool; ``tests/test_cross_check.py`` checks them against independent solutions and replays them.
"""
import shutil
from pathlib import Path

from fmpy import simulate_fmu
from fmpy.util import write_csv

TOOL = "gantry-crane-fmus"


def write(fmu_path, out_dir, version, inputs, stop_time, step_size, start_values=None, platform="linux64"):
    """Write the cross-check folder of one FMU; returns that folder.

    Parameters
    ----------
    fmu_path : path
        The FMU.
    out_dir : path
        The root of the cross-check tree.
    version : str
        The exporting tool's version (a folder level of the tree).
    inputs : numpy structured array
        ``time`` [s] and one column per input, or None for an FMU run without inputs.
    stop_time, step_size : float
        The experiment [s]; the step is also the output interval.
    start_values : dict
        Start values the reference run uses (written to the ReadMe).
    """
    fmu_path = Path(fmu_path)
    model = fmu_path.stem
    folder = Path(out_dir) / "fmus" / "2.0" / "cs" / platform / TOOL / version / model
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu_path, folder / fmu_path.name)
    result = simulate_fmu(fmu_path, stop_time=stop_time, step_size=step_size, output_interval=step_size,
                          input=inputs, start_values=start_values or {})
    if inputs is not None:
        write_csv(folder / f"{model}_in.csv", inputs)
    write_csv(folder / f"{model}_ref.csv", result)
    (folder / f"{model}_ref.opt").write_text(
        f"StartTime, 0.0\nStopTime, {stop_time!r}\nStepSize, {step_size!r}\nRelTol, 1e-06\n")
    (folder / "ReadMe.txt").write_text(
        f"{model}: reference results of the FMU itself, simulated with fmpy at a fixed step of {step_size} s"
        f" to {stop_time} s.\nStart values: {start_values or 'the defaults of the FMU'}.\n")
    return folder
