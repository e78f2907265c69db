"""``crane-cosim report``: every paper scenario, the Table 1 style table, the paper's claims
beside the measured figures, and figures in the style of the paper's Figs. 1-4 and 6-8."""
import math
import os
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np

from . import scenario
from .engine import recording
from .paper import plots, project_fmus, runner
from .system import ConfigurationError, read_document
from .text import shown

REPORT_DATA = Path(__file__).resolve().parent / "report.toml"
ANIMATION_FPS = 10  # the report's animations: small enough for a README
MODEL = Path(__file__).resolve().parent.parent / "docs" / "model.md"  # the project's reading of the paper
#: what a report file may hold; each is optional but the paper's report.toml gives every one
SECTIONS = ("scenarios", "figures", "animations", "table_1", "claims", "studies")
COLUMNS = (("x_f", "x_f [m]", "{:.4f}"), ("theta_max_deg", "θ_max [deg]", "{:.2f}"),
           ("theta_res_deg", "θ_res [deg]", "{:.2f}"), ("F_a_max", "max abs F_a [N]", "{:.2f}"),
           ("energy", "∫F_a² dt [N² s]", "{:.2f}"), ("settling_time", "settling [s]", "{:.2f}"))


def _swing(results, window):
    t = results["time"]
    inside = (t >= window[0]) & (t <= window[1])
    return float(np.degrees(np.max(np.abs(results["plant.theta"][inside]))))


def evaluate(claim, measured, results):
    """(measured text, holds) for one claim of report.toml."""
    if "swing_after" in claim:
        data = results[claim["scenario"]]
        for key in ("swing_after", "swing_during"):
            start, end = claim[key]
            if not np.any((data["time"] >= start) & (data["time"] <= end)):  # the window is beyond the run
                return f"no row of the run in {key} [{start:g}, {end:g}] s", False
        after, during = _swing(data, claim["swing_after"]), _swing(data, claim["swing_during"])
        return f"{after:.3f} deg after vs {during:.3f} deg during", after < claim["ratio_below"] * during
    names = list(measured) if claim["scenario"] == "*" else [claim["scenario"]]
    values = {name: measured[name][claim["metric"]] for name in names}
    unmeasured = [name for name, value in values.items() if value is None]
    if unmeasured:  # settling_time of a run that never settles
        return f"{claim['metric']} not measured ({', '.join(unmeasured)})", False
    if "below_scenario" in claim:
        other = measured[claim["below_scenario"]][claim["metric"]]
        value = values[names[0]]
        return f"{value:.4g} vs {other:.4g}", value < other
    if "below" in claim:
        worst = max(values, key=values.get)
        return f"largest {values[worst]:.4g} ({worst})" if len(values) > 1 else f"{values[worst]:.4g}", values[worst] < claim["below"]
    value = values[names[0]]
    return f"{value:.4g}", value > claim["above"]


def _cell(value, fmt):
    return "-" if value is None else fmt.format(value)


def studies(settings, out_dir, log):
    """Run the report's Monte Carlo and tuning afresh; returns their Markdown lines."""
    from .studies.montecarlo import SUMMARISED, montecarlo
    from .studies.study import Pool
    from .studies.tune import parse_constraint, tune
    mc, tuning = settings["montecarlo"], settings["tune"]
    for folder in ("montecarlo", "tune"):
        shutil.rmtree(out_dir / folder, ignore_errors=True)  # the report's studies are always fresh
    with Pool() as pool:
        log(f"Monte Carlo: {mc['samples']} samples x {len(mc['controllers'])} controllers on {pool.describe()}")
        result = montecarlo(mc["scenario"], mc["samples"], list(mc["uncertain"].items()), out_dir / "montecarlo", pool,
                            mc["seed"], mc["controllers"], mc["swing_bound"])
        log(f"tuning {', '.join(tuning['params'])} over {', '.join(tuning['scenarios'])}")
        tuned = tune(tuning["scenarios"], tuning["params"], [parse_constraint(c) for c in tuning["constraints"]],
                     out_dir / "tune", pool, tuning["max_evaluations"])
    spread = ", ".join(f"{name} +-{fraction:.0%}" for name, fraction in mc["uncertain"].items())
    lines = ["", "## Monte Carlo: E1 with an uncertain load", "",
             f"{mc['samples']} Latin-hypercube samples of the testbed plant ({spread} around the nominal values, seed "
             f"{mc['seed']}), the same samples for both controllers; the controllers keep the nominal model "
             "(`crane-cosim montecarlo`). Mean and 5th / 95th percentiles; `within` is the share of runs with "
             f"max |θ| <= {mc['swing_bound']:g} deg.", "",
             "| controller | runs | failed | within | " + " | ".join(SUMMARISED) + " |",
             "|---|---|---|---|" + "---|" * len(SUMMARISED)]
    for controller, entry in result["controllers"].items():
        cells = ["-" if entry[m] is None else f"{entry[m]['mean']:.3g} ({entry[m]['p5']:.3g}-{entry[m]['p95']:.3g})"
                 for m in SUMMARISED]
        lines.append(f"| {controller} | {entry['runs']} | {entry['failed']} | {entry['within_swing_bound']:.0%} | "
                     + " | ".join(cells) + " |")
    if "paired" in result:
        paired = result["paired"]
        lines += ["", f"Paired: {paired['first']} swings less than {paired['second']} in "
                  f"{paired['share_where_first_swings_less']:.0%} of the {paired['pairs']} samples (mean difference of "
                  f"max |θ| {paired['mean_theta_max_difference_deg']:.2f} deg)."]
    lines += ["", "![Monte Carlo](montecarlo/montecarlo.png)", "",
              "## Tuned gains for G1", "",
              f"`crane-cosim tune` (COBYLA, {tuned['evaluations']} evaluations of the three G1 scenarios at once): "
              f"the shortest mean transport time to 1 % with {', '.join(tuned['constraints'])} in every scenario"
              + ("." if tuned["feasible"] else "; no evaluated point met every constraint, the least costly is shown."),
              "", "| gain | paper | tuned |", "|---|---|---|"]
    lines += [f"| {name} | {tuned['paper'][name]:.4g} | {tuned['tuned'][name]:.4g} |" for name in tuned["paper"]]
    lines += ["", "| scenario | gains | " + " | ".join(title for _, title, _ in COLUMNS) + " |",
              "|---|---|" + "---|" * len(COLUMNS)]
    for name, both in tuned["scenarios"].items():
        for which in ("paper", "tuned"):
            record = both[which]
            cells = ([_cell(record[key], fmt) for key, _, fmt in COLUMNS] if record["status"] == "ok"
                     else [f"failed: {record['error']}"] + [""] * (len(COLUMNS) - 1))
            lines.append(f"| {name} | {which} | " + " | ".join(cells) + " |")
    lines += ["", "![Tuned gains](tune/tune.png)"]
    return lines


def animations(listed, out_dir, log):
    """Draw the report's animations from its runs (``out_dir/runs``); returns their Markdown lines."""
    from .view import animate, runs
    lines = ["", "## Animations", "",
             "The crane as the runs moved it (`crane-cosim animate`), in real time: the cart, the rope, the load with "
             "a fading trail, the target (green) and the readout of t, θ and F_a.", ""]
    for animation in listed:
        path = out_dir / animation["file"]
        frames = animate.write([runs.load(out_dir / "runs" / name) for name in animation["scenarios"]], path,
                               ANIMATION_FPS, 1.0, dpi=72, progress=animate.progress_bar)
        log(f"animation: {path} ({frames} frames, {path.stat().st_size / 1e6:.2f} MB)")
        lines += [f"### {animation['title']}", "", f"![{animation['title']}]({animation['file']})", "",
                  f"{frames} frames at {ANIMATION_FPS} fps, {path.stat().st_size / 1e6:.2f} MB.", ""]
    return lines


#: the figures a report writes (Markdown links them as images) and its metrics, of cosim.paper.metrics
FIGURE_FORMATS = (".png", ".svg", ".pdf")
METRICS = ("x_f", "x_f_error", "theta_max_deg", "theta_res_deg", "F_a_max", "energy", "settling_time")


def _number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


#: what a value of a report file's key must be: (test, in words)
_KINDS = {
    "text": (lambda v: isinstance(v, str) and v != "", "a text"),
    "names": (lambda v: isinstance(v, list) and v != [] and all(isinstance(n, str) for n in v),
              "a list of scenario names"),
    "number": (_number, "a finite number"),
    "count": (lambda v: type(v) is int and v >= 1, "a whole number >= 1"),
    "window": (lambda v: isinstance(v, list) and len(v) == 2 and all(map(_number, v)) and v[0] <= v[1],
               "[start, end] in s"),
    "fractions": (lambda v: isinstance(v, dict) and all(_number(f) and f >= 0 for f in v.values()),
                  "a table of COMPONENT.PARAM = fraction"),
}
#: the keys of each entry of a section: key -> kind; None: any key (table_1 is checked apart)
_ENTRIES = {
    "figures": {"file": "text", "title": "text", "scenarios": "names"},
    "animations": {"file": "text", "title": "text", "scenarios": "names"},
    "claims": {"text": "text", "scenario": "text", "metric": "text", "below": "number", "above": "number",
               "below_scenario": "text", "swing_after": "window", "swing_during": "window", "ratio_below": "number"},
    "montecarlo": {"scenario": "text", "controllers": "names", "samples": "count", "uncertain": "fractions",
                   "seed": "count", "swing_bound": "number"},
    "tune": {"scenarios": "names", "params": "names", "constraints": "names", "max_evaluations": "count"},
}
_SWING = ("swing_after", "swing_during", "ratio_below")
_COMPARED = ("below", "above", "below_scenario")


def _entry_problems(where, entry, section, required):
    """The problems of one entry (a table) of ``section``: not a table, a key missing of
    ``required``, unknown or of the wrong kind; one line each."""
    keys = _ENTRIES[section]
    if not isinstance(entry, dict):
        return [f"{where}: expected a table of {', '.join(keys)}, got {shown(repr(entry)):.80}"]
    problems = [f"{where}: {shown(repr(key))} is not a key of {section} ({', '.join(keys)})"
                for key in entry if key not in keys]
    problems += [f"{where}: no {key!r}" for key in required if key not in entry]
    for key, value in entry.items():
        test, words = _KINDS.get(keys.get(key), (lambda v: True, ""))
        if not test(value):
            problems.append(f"{where}: {key} = {shown(repr(value)):.80} is not {words}")
    return problems


def _claim_problems(where, claim):
    """A claim is a metric against a value or a scenario, or a swing after against during."""
    if "swing_after" in claim or "ratio_below" in claim or "swing_during" in claim:
        problems = _entry_problems(where, claim, "claims", ("text", "scenario", *_SWING))
        problems += [f"{where}: {key!r} is not for a swing claim (swing_after, swing_during, ratio_below)"
                     for key in ("metric", *_COMPARED) if key in claim]
        if claim.get("scenario") == "*":
            problems.append(f"{where}: a swing claim is of one scenario, not '*'")
        return problems
    problems = _entry_problems(where, claim, "claims", ("text", "scenario", "metric"))
    compared = [key for key in _COMPARED if key in claim]
    if len(compared) != 1:
        problems.append(f"{where}: {'no comparison' if not compared else 'comparisons ' + ', '.join(compared)}; a "
                        "claim compares its metric with one of below, above or below_scenario, or is a swing claim "
                        "(swing_after, swing_during, ratio_below)")
    if isinstance(claim.get("metric"), str) and claim["metric"] not in METRICS:
        problems.append(f"{where}: metric {shown(repr(claim['metric']))} is not one of {', '.join(METRICS)}")
    if claim.get("scenario") == "*" and "below_scenario" in claim:
        problems.append(f"{where}: below_scenario compares one scenario with another, not '*'")
    return problems


def _file_problems(where, file, out_dir, formats):
    """A figure's or an animation's ``file``: a relative path of ``formats`` that stays inside
    ``out_dir`` (a report file from someone else must not write anywhere else)."""
    if not isinstance(file, str) or not file:
        return []  # said by _entry_problems
    path = Path(file)
    if path.suffix.lower() not in formats:
        return [f"{where}: file {shown(repr(file))} is not {' or '.join(formats)}"]
    if path.is_absolute() or ".." in path.parts or file.startswith("~"):
        return [f"{where}: file {shown(repr(file))} must be a path relative to the report's folder (--out), "
                "without '..'"]
    if out_dir is not None:
        inside = Path(out_dir).resolve()
        if not (inside / path).resolve().is_relative_to(inside):  # a link inside --out that leads outside
            return [f"{where}: file {shown(repr(file))} leads outside the report's folder {inside}"]
    return []


def read_config(path=None, out_dir=None):
    """The report file at ``path`` (default the paper's, report.toml), checked before anything
    runs: every section's entries of the keys and kinds a report uses, each figure's and
    animation's file a relative path inside ``out_dir`` (the report's folder), and ``scenarios``
    (default every simulated scenario) holding every scenario a figure, an animation, a row of
    Table 1 or a claim names. Every problem is one line of one ConfigurationError."""
    path = Path(path) if path is not None else REPORT_DATA
    return config_from_data(read_document(path, "report file", tomllib.loads, tomllib.TOMLDecodeError, "TOML"), path,
                            out_dir)


def config_from_data(data, path, out_dir=None):
    """``read_config`` of the parsed ``data`` of the report file ``path`` (a name in messages)."""
    problems = [f"{path}: {shown(repr(key))} is not a section of a report file ({', '.join(SECTIONS)})"
                for key in data if key not in SECTIONS]
    simulated = [name for name in scenario.names() if not scenario.load(name).annotations.get("hardware")]
    names = data.setdefault("scenarios", simulated)
    if not _KINDS["names"][0](names):
        problems.append(f"{path}: 'scenarios' = {shown(repr(names)):.80} is not a list of scenario names")
        names = data["scenarios"] = []
    for key in ("figures", "animations", "claims"):
        data.setdefault(key, [])
        if not isinstance(data[key], list):
            problems.append(f"{path}: {key!r} must be a list of tables ([[{key}]]), got {shown(repr(data[key])):.80}")
            data[key] = []
    for key, formats in (("figures", FIGURE_FORMATS), ("animations", animate_formats())):
        for number, entry in enumerate(data[key], start=1):
            where = f"{path}: {key}[{number}]"
            problems += _entry_problems(where, entry, key, ("file", "title", "scenarios"))
            problems += _file_problems(where, entry.get("file") if isinstance(entry, dict) else None, out_dir,
                                       formats)
    for number, claim in enumerate(data["claims"], start=1):
        where = f"{path}: claims[{number}]"
        problems += _claim_problems(where, claim) if isinstance(claim, dict) else \
            _entry_problems(where, claim, "claims", ())
    data.setdefault("table_1", {})
    if not isinstance(data["table_1"], dict):
        problems.append(f"{path}: 'table_1' must be a table of scenario -> the paper's values")
        data["table_1"] = {}
    for name, paper in data["table_1"].items():
        keys = [key for key, _, _ in COLUMNS[:5]]
        if not isinstance(paper, dict) or not all(key in keys and _number(v) for key, v in paper.items()):
            problems.append(f"{path}: table_1.{shown(name)} must be a table of {', '.join(keys)} = numbers")
    if "studies" in data:
        studied = data["studies"]
        if not isinstance(studied, dict) or set(studied) != {"montecarlo", "tune"}:
            problems.append(f"{path}: 'studies' must be the tables studies.montecarlo and studies.tune")
        else:
            for key in ("montecarlo", "tune"):
                problems += _entry_problems(f"{path}: studies.{key}", studied[key], key, tuple(_ENTRIES[key]))
    named = {("scenario", n) for n in names}
    # the scenarios named by the entries of a report's shape (the others are said above)
    drawn = [f for f in data["figures"] + data["animations"] if isinstance(f, dict) and _KINDS["names"][0](f.get("scenarios"))]
    wanted = [(f"figure {f.get('file')!r}", n) for f in drawn for n in f["scenarios"]]
    wanted += [("Table 1", n) for n in data["table_1"]]
    wanted += [(f"claim {c.get('text')!r}", n) for c in data["claims"] if isinstance(c, dict)
               for n in (c.get("scenario"), c.get("below_scenario")) if isinstance(n, str) and n != "*"]
    problems += [f"{path}: {shown(what)} needs the scenario {shown(repr(n))}, which 'scenarios' does not run"
                 for what, n in wanted if ("scenario", n) not in named]
    problems += [f"{path}: 'scenarios': {shown(repr(n))} is not a simulated scenario ({', '.join(simulated)})"
                 for n in names if n not in simulated]
    if problems:
        raise ConfigurationError(problems)
    return data


def animate_formats():
    """The animation files ``crane-cosim animate`` writes (cosim.view.animate, imported on use)."""
    from .view.animate import FORMATS
    return FORMATS


def report(out_dir, log=print, config=None):
    """Run the scenarios of the report file ``config`` (default the paper's, report.toml: every
    shipped simulated scenario) into ``out_dir/runs`` and write ``out_dir/report.md`` with its
    figures; returns (measured metrics by scenario, [(claim, measured text, holds)])."""
    out_dir = Path(out_dir)
    data = read_config(config, out_dir)
    names = data["scenarios"]
    measured, results, systems = {}, {}, {}
    started = time.monotonic()
    for number, name in enumerate(names, start=1):
        system = scenario.load(name, lambda source: project_fmus.resolve(source, log=log))
        run_dir = out_dir / "runs" / name
        measured[name] = runner.run(system, run_dir, base_dir=scenario.SCENARIOS, command=["crane-cosim", "report"])
        results[name] = recording.read(run_dir / "results.csv")
        systems[name] = system
        m = measured[name]
        log(f"[{number:2}/{len(names)}] {name:17} x_f {m['x_f']:.4f} m  θ_max {m['theta_max_deg']:5.2f} deg  "
            f"energy {m['energy']:8.2f} N² s  ({time.monotonic() - started:.0f} s)")
    for figure in data["figures"]:
        runs = [(name, results[name]) for name in figure["scenarios"]]
        (out_dir / figure["file"]).parent.mkdir(parents=True, exist_ok=True)  # a folder of --out (read_config)
        plots.overlay(runs, systems[figure["scenarios"][0]].annotations["metrics"], figure["title"], out_dir / figure["file"])
    claims = [(claim, *evaluate(claim, measured, results)) for claim in data["claims"]]

    # the model's page, linked from wherever the report is written (an installed package has no
    # docs/: then it is named)
    if MODEL.is_file():
        link = Path(os.path.relpath(MODEL, out_dir.resolve())).as_posix()
        model, section_8 = f"[docs/model.md]({link})", f"[docs/model.md, section 8]({link}#8-comparison-with-the-paper)"
    else:
        model, section_8 = "docs/model.md of the project's source", "docs/model.md, section 8, of the project's source"
    lines = ["# Gantry crane co-simulation report", "",
             "Every simulated scenario of `crane-cosim list`, run with the project's FMUs by the co-simulation master "
             "(Gauss-Seidel, 5 ms). Metrics as in the paper's Table 1; `settling` is the time after which "
             f"|x - x_d| stays within 1 % of the final target. The equations, parameters, scenarios and metrics: "
             f"{model}.", "",
             "## Table 1 for every scenario", "",
             "| scenario | " + " | ".join(title for _, title, _ in COLUMNS) + " |",
             "|---|" + "---|" * len(COLUMNS)]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(_cell(measured[name][key], fmt) for key, _, fmt in COLUMNS) + " |")
    lines += ["", "## The hardware experiments beside the simulation", "",
              "Table 1 of the paper was measured on the testbed; this simulation uses the friction model (4) "
              "alone, which lacks the testbed's other damping, so its swings and energies are larger "
              f"({section_8}). The model is not tuned to the "
              "table. The ranking is what carries over.", "",
              "| scenario | source | " + " | ".join(title for _, title, _ in COLUMNS[:5]) + " |",
              "|---|---|" + "---|" * 5]
    for name, paper in data["table_1"].items():
        lines.append(f"| {name} | paper (hardware) | " + " | ".join(_cell(paper.get(key), fmt) for key, _, fmt in COLUMNS[:5]) + " |")
        lines.append(f"| {name} | this simulation | " + " | ".join(_cell(measured[name][key], fmt) for key, _, fmt in COLUMNS[:5]) + " |")
    lines += ["", "## The paper's claims", "", "| claim | measured | holds |", "|---|---|---|"]
    for claim, text, holds in claims:
        lines.append(f"| {claim['text']} | {text} | {'yes' if holds else '**no**'} |")
    if "studies" in data:
        lines += studies(data["studies"], out_dir, log)
    lines += animations(data["animations"], out_dir, log)
    lines += ["", "## Figures", ""]
    for figure in data["figures"]:
        lines += [f"### {figure['title']}", "", f"![{figure['title']}]({figure['file']})", ""]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    log(f"report: {out_dir / 'report.md'}")
    return measured, claims
