"""Monte Carlo robustness: a Latin-hypercube design of uncertain plant parameters, the same
samples for every controller (paired comparisons), a summary and distribution plots.

Each uncertain parameter is drawn uniformly within +-p % of its nominal value (the scenario's
value, or the FMU's start value where the scenario sets none). Only the named component's
values change: the controller keeps its nominal model, as on a real crane whose load is not
known exactly (the paper's experiment set 2, with the whole range instead of one case).
"""
import json
import math

import numpy as np
from scipy.stats import qmc

from .. import scenario
from ..engine.loading import read_description
from ..paper import plots, project_fmus
from ..system import ConfigurationError
from .study import Run, Study
from .sweep import SHOWN

SUMMARISED = ("theta_max_deg", "theta_res_deg", "x_f_error", "settling_time", "energy", "F_a_max")


def parse_uncertain(text):
    """("component.parameter", fraction) from "component.parameter=20%"."""
    name, sep, spec = text.partition("=")
    problem = f"--uncertain {text!r}: expected COMPONENT.PARAMETER=P% with 0 < P < 100"
    if not sep or "." not in name or not spec.endswith("%"):
        raise ConfigurationError([problem])
    try:
        fraction = float(spec[:-1]) / 100
    except ValueError:
        raise ConfigurationError([problem]) from None
    if not 0 < fraction < 1:
        raise ConfigurationError([problem])
    return name.strip(), fraction


def nominal(scenario_name, name):
    """The value of ``component.parameter`` in a scenario: its own, or the FMU's start value."""
    system = scenario.load(scenario_name, project_fmus.resolve)
    component, _, variable = name.partition(".")
    if component not in system.components:
        raise ConfigurationError([f"{name}: {scenario_name} has no component {component!r}"])
    value = system.components[component].parameters.get(variable)
    if value is None:
        found = {v.name: v for v in read_description(system.components[component].source).modelVariables}
        if variable not in found or found[variable].type != "Real" or found[variable].causality != "parameter":
            raise ConfigurationError([f"{name}: {system.components[component].source} has no Real parameter {variable!r}"])
        value = float(found[variable].start)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigurationError([f"{name} = {value!r} in {scenario_name}: only numbers can be uncertain"])
    return float(value)


def design(samples, uncertain, nominals, seed):
    """The Latin-hypercube samples: an array (samples x parameters) of true values."""
    if samples < 1:
        raise ConfigurationError([f"--samples {samples}: expected at least 1"])
    unit = qmc.LatinHypercube(d=len(uncertain), seed=seed).random(samples)
    fractions = np.array([fraction for _, fraction in uncertain])
    return np.array(nominals) * (1 + fractions * (2 * unit - 1))


def montecarlo(scenario_name, samples, uncertain, out_dir, pool, seed=1, controllers=None, swing_bound=5.0,
               stop_time=None, progress=None):
    """Run every sample with every controller scenario; returns the summary (also summary.json)
    and writes montecarlo.png."""
    controllers = controllers or [scenario_name]
    names = [name for name, _ in uncertain]
    nominals = [nominal(scenario_name, name) for name in names]
    for controller in controllers:
        for name in names:
            nominal(controller, name)  # every controller scenario has the component and parameter
    values = design(samples, uncertain, nominals, seed)
    study = Study(out_dir, "montecarlo", {"scenario": scenario_name, "samples": samples, "seed": seed,
                                          "uncertain": dict(uncertain), "nominal": dict(zip(names, nominals)),
                                          "controllers": controllers, "stop_time": stop_time},
                  names, controllers)
    study.write_provenance(seed)
    runs = [(i * len(controllers) + c, controller, Run(controller, tuple(zip(names, map(float, sample))), stop_time))
            for i, sample in enumerate(values) for c, controller in enumerate(controllers)]
    records = study.execute(runs, pool, progress)
    by_controller = {c: records[k::len(controllers)] for k, c in enumerate(controllers)}
    result = summary(by_controller, swing_bound)
    result.update(samples=samples, seed=seed, uncertain=dict(uncertain), nominal=dict(zip(names, nominals)))
    (study.out_dir / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    plot(by_controller, study.out_dir / "montecarlo.png", scenario_name, samples)
    return result


def _column(records, metric):
    return np.array([math.nan if r[metric] is None else r[metric] for r in records if r["status"] == "ok"], dtype=float)


def summary(by_controller, swing_bound):
    """Per controller: runs, failures, the share within the swing bound, and per metric the
    mean and the 5th, 50th and 95th percentiles (over runs where the metric exists); for two
    controllers, the paired comparison of their swing, sample by sample."""
    result = {"swing_bound_deg": swing_bound, "controllers": {}}
    for controller, records in by_controller.items():
        ok = [r for r in records if r["status"] == "ok"]
        entry = {"runs": len(records), "failed": len(records) - len(ok),
                 "within_swing_bound": sum(r["theta_max_deg"] <= swing_bound for r in ok) / len(records)}
        for metric in SUMMARISED:
            column = _column(records, metric)
            column = column[np.isfinite(column)]
            entry[metric] = ({"mean": float(column.mean()), **{f"p{q}": float(np.percentile(column, q)) for q in (5, 50, 95)},
                              "of_runs": len(column)} if len(column) else None)
        result["controllers"][controller] = entry
    if len(by_controller) == 2:
        (a, first), (b, second) = by_controller.items()
        pairs = [(x["theta_max_deg"], y["theta_max_deg"]) for x, y in zip(first, second)
                 if x["status"] == y["status"] == "ok"]
        if pairs:
            result["paired"] = {"pairs": len(pairs), "share_where_first_swings_less": sum(x < y for x, y in pairs) / len(pairs),
                                "mean_theta_max_difference_deg": float(np.mean([x - y for x, y in pairs])),
                                "first": a, "second": b}
    return result


def plot(by_controller, path, title, samples):
    figure, axes = plots.subplots(2, 2, figsize=(10, 7.5))
    figure.suptitle(f"{title}: Monte Carlo, {samples} Latin-hypercube samples of the plant, same for every controller")
    for axis, (metric, label) in zip(axes.flat, SHOWN.items()):
        for controller, records in by_controller.items():
            column = _column(records, metric)
            column = np.sort(column[np.isfinite(column)])
            if len(column):
                axis.step(column, np.arange(1, len(column) + 1) / len(records), where="post", label=controller)
        axis.set_xlabel(label)
        axis.set_ylabel("share of runs at or below")
        axis.grid(True)
        if axis.get_lines():
            axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    return path

