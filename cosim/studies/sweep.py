"""Parameter sweeps: the full grid of some start values of a scenario, every run's metrics in
runs.csv, and curves (one parameter) or heat maps (two) of the metrics as sweep.png."""
import itertools
import math

import numpy as np

from ..paper import plots
from ..system import ConfigurationError
from .study import Run, Study

#: the metrics the figures show, with their axis labels
SHOWN = {"theta_max_deg": "max |theta| [deg]", "theta_res_deg": "residual swing [deg]",
         "settling_time": "transport time to 1 % [s]", "energy": "sum F_a^2 h [N^2 s]"}


def parse_grid(text):
    """("component.parameter", values) from "component.parameter=START:STOP:N"."""
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    problem = f"--grid {text!r}: expected COMPONENT.PARAMETER=START:STOP:N"
    if not sep or "." not in name or len(parts) != 3:
        raise ConfigurationError([problem])
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ConfigurationError([f"{problem} with numbers START, STOP and an integer N"]) from None
    if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise ConfigurationError([f"{problem}: N = {count} must be >= 1, START and STOP finite"])
    return name.strip(), [float(v) for v in np.linspace(start, stop, count)]


def sweep(scenario_name, grids, out_dir, pool, stop_time=None, progress=None):
    """Run the grid; returns (names, [(values, record)]) in grid order and writes sweep.png."""
    names = [name for name, _ in grids]
    if len(set(names)) != len(names):
        raise ConfigurationError([f"--grid names a parameter twice: {', '.join(names)}"])
    design = {"scenario": scenario_name, "grid": {name: values for name, values in grids}, "stop_time": stop_time}
    study = Study(out_dir, "sweep", design, names, [scenario_name])
    study.write_provenance()
    combos = list(itertools.product(*(values for _, values in grids)))
    runs = [(i, scenario_name, Run(scenario_name, tuple(zip(names, combo)), stop_time)) for i, combo in enumerate(combos)]
    records = study.execute(runs, pool, progress)
    found = list(zip(combos, records))
    plot(names, grids, found, study.out_dir / "sweep.png", scenario_name)
    return names, found


def plot(names, grids, found, path, title):
    """Curves for one swept parameter, heat maps for two; no figure for more."""
    if len(names) > 2:
        return None
    figure, axes = plots.subplots(2, 2, figsize=(10, 7.5))
    figure.suptitle(f"{title}: sweep of {' and '.join(names)} (blank or missing: failed or never settled)")
    for axis, (metric, label) in zip(axes.flat, SHOWN.items()):
        values = np.array([np.nan if r[metric] is None else r[metric] for _, r in found], dtype=float)
        if len(names) == 1:
            axis.plot(grids[0][1], values, "o-")
            axis.set_xlabel(names[0])
            axis.set_ylabel(label)
            axis.grid(True)
        else:
            first, second = grids[0][1], grids[1][1]
            mesh = axis.pcolormesh(second, first, values.reshape(len(first), len(second)), shading="nearest")
            figure.colorbar(mesh, ax=axis, label=label)
            axis.set_xlabel(names[1])
            axis.set_ylabel(names[0])
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    return path
