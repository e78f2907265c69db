"""Gain tuning: a search of controller start values (scipy's COBYLA) for the shortest transport
time over several scenarios at once, with the swing and the force as constraints.

The paper gives no tuning guideline (Remark 4). The objective is the mean over the scenarios
of the transport time to 1 % (``settling_time``); a run that never settles counts as twice
its stop time, a failed run as ten times. Each constraint (``theta_max_deg<=5``) holds in every
scenario. The search moves in u = ln(value / start), within a factor of 10 of the start values,
so that gains of different sizes move alike. Every run is in runs.csv: a stopped tuning that is
started again replays the same search from the journal and goes on where it stopped.
"""
import json
import math
import re

import numpy as np
from scipy.optimize import minimize

from .. import scenario
from ..paper import plots
from ..system import ConfigurationError
from .montecarlo import nominal
from .study import METRICS, Run, Study, evaluate_with_trajectory

OBJECTIVE = "settling_time"
RANGE = math.log(10.0)  # the search stays within a factor of 10 of the start values


def parse_constraint(text):
    """(metric, "<=" or ">=", limit) from "theta_max_deg<=5"."""
    found = re.fullmatch(r"\s*(\w+)\s*(<=|>=)\s*([-+0-9.eE]+)\s*", text)
    if not found or found.group(1) not in METRICS:
        raise ConfigurationError([f"--constraint {text!r}: expected METRIC<=LIMIT or METRIC>=LIMIT with METRIC one of "
                                  f"{', '.join(METRICS)}"])
    try:
        return found.group(1), found.group(2), float(found.group(3))
    except ValueError:
        raise ConfigurationError([f"--constraint {text!r}: {found.group(3)!r} is not a number"]) from None


def _cost(record, stop_time):
    if record["status"] != "ok":
        return 10 * stop_time
    return 2 * stop_time if record[OBJECTIVE] is None else record[OBJECTIVE]


def _margin(record, constraint):
    """>= 0 where the constraint holds."""
    metric, relation, limit = constraint
    if record["status"] != "ok" or record[metric] is None or not math.isfinite(record[metric]):
        return -1e3
    return limit - record[metric] if relation == "<=" else record[metric] - limit


def tune(scenarios, params, constraints, out_dir, pool, max_evaluations=60, stop_time=None, progress=None):
    """Search; returns the result (also tune.json) and writes tune.png (both responses)."""
    start = np.array([nominal(scenarios[0], name) for name in params])
    if np.any(start <= 0):
        raise ConfigurationError([f"{name} = {value:g} in {scenarios[0]}: the search scales the start values, so each "
                                  "must be > 0" for name, value in zip(params, start) if value <= 0])
    horizon = {name: (stop_time or _stop_time(name)) for name in scenarios}
    study = Study(out_dir, "tune", {"scenarios": scenarios, "params": params, "constraints": [list(c) for c in constraints],
                                    "max_evaluations": max_evaluations, "stop_time": stop_time}, params, scenarios)
    study.write_provenance()
    history = []

    def at(u):
        values = tuple(float(v) for v in start * np.exp(u))
        for found_values, records in history:
            if found_values == values:
                return records
        base = len(history) * len(scenarios)
        runs = [(base + k, name, Run(name, tuple(zip(params, values)), stop_time)) for k, name in enumerate(scenarios)]
        records = study.execute(runs, pool, progress)
        history.append((values, records))
        return records

    def objective(u):
        return float(np.mean([_cost(r, horizon[n]) for n, r in zip(scenarios, at(u))]))

    margins = [{"type": "ineq", "fun": (lambda u, k=k, c=c: _margin(at(u)[k], c))}
               for k in range(len(scenarios)) for c in constraints]
    minimize(objective, np.zeros(len(params)), method="COBYLA", constraints=margins,
             bounds=[(-RANGE, RANGE)] * len(params), options={"maxiter": max_evaluations, "rhobeg": 0.5})

    def feasible(records):
        return all(_margin(r, c) >= 0 for r in records for c in constraints) and all(r["status"] == "ok" for r in records)
    scored = [(not feasible(records), np.mean([_cost(r, horizon[n]) for n, r in zip(scenarios, records)]), values, records)
              for values, records in history]
    _, _, best, best_records = min(scored, key=lambda s: (s[0], s[1]))
    paper_records = history[0][1]
    result = {"objective": f"mean {OBJECTIVE} over the scenarios", "constraints": [" ".join(map(str, c)) for c in constraints],
              "evaluations": len(history), "feasible": feasible(best_records),
              "paper": dict(zip(params, map(float, start))), "tuned": dict(zip(params, best)),
              "scenarios": {name: {"paper": p, "tuned": t} for name, p, t in zip(scenarios, paper_records, best_records)}}
    (study.out_dir / "tune.json").write_text(json.dumps(result, indent=2) + "\n")
    both = [(name, which, Run(name, tuple(zip(params, values)), stop_time))
            for which, values in (("paper", tuple(map(float, start))), ("tuned", best)) for name in scenarios]
    responses = {(item[0], item[1]): record for item, record in pool.map_unordered(_trajectory, both)}
    plot(scenarios, responses, study.out_dir / "tune.png", result)
    return result


def _stop_time(name):
    return scenario.load(name).stop_time


def _trajectory(item):
    return evaluate_with_trajectory(item[2])  # (scenario, "paper" or "tuned", run)


def plot(scenarios, responses, path, result):
    figure, axes = plots.subplots(2, len(scenarios), figsize=(4.5 * len(scenarios), 6.5), squeeze=False, sharex="col")
    gains = lambda values: ", ".join(f"{k.split('.')[-1]} = {v:.4g}" for k, v in values.items())  # noqa: E731
    figure.suptitle(f"paper: {gains(result['paper'])}    tuned: {gains(result['tuned'])}")
    for column, name in enumerate(scenarios):
        for which, style in (("paper", "--"), ("tuned", "-")):
            record = responses[(name, which)]
            trajectory = record.get("trajectory")
            if not trajectory:
                continue
            roles = scenario.load(name).annotations["metrics"]
            time = np.array(trajectory["time"])
            plots.line(axes[0, column], time, trajectory[roles["position"]], style, label=which)
            plots.line(axes[1, column], time, np.degrees(trajectory[roles["angle"]]), style, label=which)
        axes[0, column].set_title(name)
        axes[0, column].set_ylabel("x [m]")
        axes[1, column].set_ylabel("theta [deg]")
        axes[1, column].set_xlabel("t [s]")
        for axis in axes[:, column]:
            axis.grid(True)
            axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    return path
