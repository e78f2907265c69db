"""Studies: many runs of scenarios with changed start values, in worker processes or on Dask.

A run is a scenario and the start values it overrides (``Run``). ``Study.execute`` runs those
its journal (``runs.csv`` in the study's folder) lacks, in parallel, and appends each run to the
journal as it completes, with its metrics or its error. So a stopped study resumes without
redoing finished runs, and one failing run (diverging gains, an FMU error) is recorded and the
others go on. ``study.json`` beside it holds the design and the provenance: the command, the
project's and packages' versions, the FMUs' sha256, the seed.

Each worker process has its own FMU instances (and extracts each FMU once, see
``cosim.engine.scratch``). With Dask, each worker must have the project installed; one thread per
worker process, since a pythonfmu FMU runs in its process's interpreter.
"""
import csv
import difflib
import json
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import scenario
from ..engine.loading import read_description
from ..engine.master import Master, StepFailure
from ..paper import metrics, project_fmus
from ..paper.runner import sha256, versions
from ..system import ConfigurationError

#: the metrics every run records (metrics.table_1), in the journal's column order
METRICS = ("x_f", "x_f_error", "theta_max_deg", "theta_res_deg", "F_a_max", "energy", "settling_time")
#: what the journal keeps of a run after its status and error: the time an FMU ended the run (empty
#: when it ran to its stop time), then the metrics
RECORDED = ("ended_at", *METRICS)


@dataclass(frozen=True)
class Run:
    """One run: ``scenario`` (a name or .toml path) with ``overrides`` ((component.parameter,
    value), ...) and an optional stop time [s]."""

    scenario: str
    overrides: tuple = ()
    stop_time: float = None


def load(run):
    """The run's system, FMUs resolved, overrides applied."""
    system = scenario.load(run.scenario, project_fmus.resolve)
    for name, value in run.overrides:
        system.set(f"{name}={value!r}")
    if run.stop_time is not None:
        system.stop_time = run.stop_time
    return system


def check_parameters(scenario_name, names):
    """Refuse, before anything runs, names ("component.parameter") that the scenario's FMUs
    lack; a value out of range is a failed run instead, recorded with the others."""
    system = scenario.load(scenario_name, project_fmus.resolve)
    problems = []
    for name in names:
        component, _, variable = name.partition(".")
        if component not in system.components:
            problems.append(f"{name}: {scenario_name} has no component {component!r}; "
                            f"its components are {', '.join(system.components)}")
            continue
        source = system.components[component].source
        settable = [v.name for v in read_description(source).modelVariables
                    if v.causality in ("parameter", "input")]
        if variable not in settable:
            close = difflib.get_close_matches(variable, settable, n=5, cutoff=0.0)
            problems.append(f"{name}: {source} has no parameter {variable!r}; the closest are {', '.join(close)}")
    if problems:
        raise ConfigurationError(problems)


def evaluate(run, trajectory=False):
    """Run one and return its record: ``status`` "ok" or "failed", ``error``, the ``METRICS``
    (None where failed) and, with ``trajectory``, every recorded column as a list.

    Nothing a run can raise escapes: an error is the record's ``error`` text.
    """
    record = {"status": "failed", "error": "", **{name: None for name in RECORDED}}
    try:
        system = load(run)
        roles = system.annotations.get("metrics")
        if not roles:
            raise ConfigurationError([f"{run.scenario}: the scenario names no metric roles"])
        master = Master(system, base_dir=scenario.file(run.scenario).parent)
        problems = metrics.check_roles(roles, master.column_types())
        if problems:
            raise ConfigurationError([f"{run.scenario}: {problem}" for problem in problems])
        rows = []
        master.run(lambda t, values: rows.append((t, *values)))
        types = master.column_types()
        table = {name: np.array(column, dtype=str if types.get(name) == "String" else float)
                 for name, column in zip(["time", *master.columns()], zip(*rows))}
        record.update(metrics.from_results(table, roles, system.step * master.output_every), status="ok",
                      ended_at=master.ended[1] if master.ended else None)
        if trajectory:
            record["trajectory"] = {name: column.tolist() for name, column in table.items()}
    except (ConfigurationError, StepFailure) as error:
        record["error"] = " ".join(str(error).split())
    except Exception as error:  # a run's failure is data of the study, whatever it is
        record["error"] = f"{type(error).__name__}: {' '.join(str(error).split())}"
    return record


class StudyStopped(RuntimeError):
    """A study stopped before its end; the message says why and how to resume."""


#: runs a local worker process makes before fresh processes take over. pythonfmu 0.7 leaks about
#: 1.5 KiB at every instantiation (its class search keeps a list and strings), 3 KiB per run
#: (bench/endurance.py); a worker's growth stays below 6 MiB, and starting fresh workers costs
#: about 0.65 s here, 0.15 % of the 440 s that 2000 E1 runs take.
RUNS_PER_WORKER = 2000


class Pool:
    """Where runs execute: ``workers`` local processes, or a Dask cluster.

    Parameters
    ----------
    workers : int
        Local worker processes (default: the machine's cores); with ``dask="local"``, the
        LocalCluster's workers.
    dask : str
        None (local processes), "local" (start a LocalCluster) or the address of an existing
        Dask scheduler ("tcp://host:8786").
    connect_timeout : float
        [s] to wait for the scheduler at a ``dask`` address to answer.
    """

    def __init__(self, workers=None, dask=None, connect_timeout=10.0):
        self.workers = (os.cpu_count() or 1) if workers is None else workers
        if self.workers < 1:
            raise ConfigurationError([f"--workers {workers}: expected at least 1"])
        self.dask = dask
        self._client = self._cluster = self._pool = None
        if dask:
            try:
                from distributed import Client, LocalCluster
            except ImportError:
                raise ConfigurationError(["--dask needs the distributed package: pip install -e '.[dask]'"]) from None
            if dask == "local":
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                             dashboard_address=None)
                self._client = Client(self._cluster)
            else:
                try:
                    self._client = Client(dask, timeout=connect_timeout)
                except OSError as error:
                    raise ConfigurationError([f"--dask {dask}: no Dask scheduler answers there ({error})"]) from None
        else:
            self._pool = self._processes()

    def _processes(self):
        # spawn: a fork of a process that has loaded an FMU would share its interpreter state
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def map_unordered(self, function, items):
        """Yield (item, function(item)) as each completes."""
        if self._client is not None:
            from distributed import as_completed as dask_completed
            futures = {self._client.submit(function, item, pure=False): item for item in items}
            for future in dask_completed(futures):
                yield futures[future], future.result()
        else:
            # in batches of RUNS_PER_WORKER runs per worker, each on fresh processes (Python
            # 3.11's max_tasks_per_child can deadlock the executor)
            items, batch = list(items), self.workers * RUNS_PER_WORKER
            for start in range(0, len(items), batch):
                if start:
                    self._pool.shutdown()
                    self._pool = self._processes()
                futures = {self._pool.submit(function, item): item for item in items[start:start + batch]}
                for future in as_completed(futures):
                    yield futures[future], future.result()

    def describe(self):
        if self.dask == "local":
            return f"a Dask LocalCluster of {self.workers} workers"
        return f"the Dask cluster at {self.dask}" if self.dask else f"{self.workers} worker processes"

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass
class Study:
    """A study's folder: ``runs.csv`` (the journal) and ``study.json`` (design, provenance).

    ``parameters`` are the overridden names, the journal's columns after ``run`` and ``label``.
    Opening a folder that holds another study (a different design) is refused.
    """

    out_dir: Path
    kind: str
    design: dict
    parameters: list
    scenarios: list = field(default_factory=list)
    done: dict = field(default_factory=dict)  # key() -> record

    def __post_init__(self):
        self.out_dir = Path(self.out_dir)
        self.columns = ["run", "label", *self.parameters, "status", "error", *RECORDED]
        self.journal = self.out_dir / "runs.csv"
        self.meta = self.out_dir / "study.json"
        self.fmus = {}
        for name in self.scenarios:
            for component in scenario.load(name, project_fmus.resolve).components.values():
                self.fmus[component.source] = sha256(component.source)
        if self.meta.exists():
            stored = json.loads(self.meta.read_text())
            if stored.get("kind") != self.kind or stored.get("design") != self.design:
                raise ConfigurationError([f"{self.out_dir} holds another study ({stored.get('kind')}, "
                                          f"{json.dumps(stored.get('design'))}); choose another --out or remove it"])
            if stored.get("fmus") != self.fmus:
                raise ConfigurationError([f"{self.out_dir}: its runs were made with other FMUs than these "
                                          f"({', '.join(self.fmus)}); choose another --out or remove it"])
        if self.journal.exists():
            with open(self.journal, newline="") as file:
                reader = csv.DictReader(file)
                if reader.fieldnames != self.columns:
                    raise ConfigurationError([f"{self.journal}: its columns are not this study's; "
                                              "choose another --out or remove it"])
                for row in reader:
                    self.done[(row["label"], *(row[name] for name in self.parameters))] = self._parse(row)

    def key(self, label, run):
        """A run's identity in the journal: its label and the values it sets, as written there."""
        overrides = dict(run.overrides)
        return (label, *(repr(overrides[name]) if name in overrides else "" for name in self.parameters))

    @staticmethod
    def _parse(row):
        record = {"status": row["status"], "error": row["error"]}
        for name in RECORDED:
            record[name] = float(row[name]) if row[name] not in ("", "None") else None
        return record

    def write_provenance(self, seed=None):
        self.out_dir.mkdir(parents=True, exist_ok=True)
        provenance = {"kind": self.kind, "design": self.design, "seed": seed, "command": sys.argv,
                      "versions": versions(), "fmus": self.fmus}
        self.meta.write_text(json.dumps(provenance, indent=2) + "\n")

    def execute(self, runs, pool, progress=None):
        """Run every run the journal lacks; returns the records of ``runs`` in their order.

        ``runs`` is a list of (index, label, Run); the journal's key of a run is its label and
        overrides, so a resumed study finds its finished runs whatever their order.
        """
        self.out_dir.mkdir(parents=True, exist_ok=True)
        pending = [(index, label, run) for index, label, run in runs if self.key(label, run) not in self.done]
        try:
            self._append(pending, len(runs), pool, progress)
        except (KeyboardInterrupt, BrokenProcessPool) as stop:
            why = "interrupted" if isinstance(stop, KeyboardInterrupt) else f"a worker process died ({stop})"
            raise StudyStopped(f"{why}; the {len(self.done)} finished runs are in {self.journal}: run the same "
                               "command again to resume") from None
        return [self.done[self.key(label, run)] for _, label, run in runs]

    def _append(self, pending, total, pool, progress):
        new_file = not self.journal.exists() or self.journal.stat().st_size == 0
        started, failed = time.monotonic(), 0
        with open(self.journal, "a", newline="") as file:
            writer = csv.writer(file)
            if new_file:
                writer.writerow(self.columns)
            for count, ((index, label, run), record) in enumerate(pool.map_unordered(_evaluate_entry, pending), 1):
                writer.writerow([index, *self.key(label, run), record["status"], record["error"],
                                 *(repr(record[m]) if record[m] is not None else "" for m in RECORDED)])
                file.flush()
                self.done[self.key(label, run)] = record
                failed += record["status"] != "ok"
                if progress:
                    progress(count, len(pending), total - len(pending), failed, time.monotonic() - started)


def _evaluate_entry(entry):
    return evaluate(entry[2])  # (index, label, run); module level, so workers can unpickle it


def evaluate_with_trajectory(run):
    return evaluate(run, trajectory=True)


def progress_printer(what):
    """A progress callback for ``Study.execute`` that writes one line to stderr."""
    tty = sys.stderr.isatty()
    shown = [-1]

    def show(count, total, skipped, failed, seconds):
        left = seconds / count * (total - count)
        line = (f"  {what}: {count}/{total} runs" + (f" ({skipped} done before)" if skipped else "")
                + (f", {failed} failed" if failed else "") + f", {seconds:.0f} s, about {left:.0f} s left")
        if tty:
            print("\r" + line + " " * 8, end="" if count < total else "\n", file=sys.stderr, flush=True)
        elif count == total or math.floor(10 * count / total) > shown[0]:
            shown[0] = math.floor(10 * count / total)
            print(line, file=sys.stderr, flush=True)
    return show
