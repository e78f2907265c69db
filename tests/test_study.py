"""Study execution: failures are recorded and the study goes on, a stopped study resumes
without redoing its finished runs, another study's folder is refused, and a Dask LocalCluster
computes what the local worker processes compute."""
import csv

import pytest

from cosim.paper import project_fmus, runner
from cosim import scenario
from cosim.studies import study
from cosim.studies.study import Pool, Run, Study
from cosim.system import ConfigurationError

SCENARIO = "e1-proposed"
STOP = 2.0


def _runs(values, name="controller.k_p"):
    return [(i, SCENARIO, Run(SCENARIO, ((name, v),), STOP)) for i, v in enumerate(values)]


def _rows(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


@pytest.fixture(scope="module")
def pool():
    with Pool(2) as workers:
        yield workers


def test_a_record_equals_a_single_run_of_the_same_settings(pool, tmp_path):
    """The study's metrics against crane-cosim run's path (results.csv, metrics.json)."""
    study = Study(tmp_path / "study", "test", {"case": 1}, ["controller.k_p"], [SCENARIO])
    record, = study.execute(_runs([2.0]), pool)
    system = scenario.load(SCENARIO, project_fmus.resolve)
    system.set("controller.k_p=2.0")
    system.stop_time = STOP
    direct = runner.run(system, tmp_path / "direct", plot=False)
    assert record["status"] == "ok"
    assert record["settling_time"] is direct["settling_time"] is None  # 2 s is too short to settle
    for name, value in direct.items():
        if value is not None:
            assert record[name] == pytest.approx(value, rel=1e-12, abs=1e-15, nan_ok=True), name


def test_failing_runs_are_recorded_and_the_others_go_on(pool, tmp_path):
    study = Study(tmp_path, "test", {"case": 2}, ["controller.alpha", "controller.kappa"], [SCENARIO])
    runs = [(0, SCENARIO, Run(SCENARIO, (("controller.alpha", 1.0), ("controller.kappa", 44.0)), STOP)),
            (1, SCENARIO, Run(SCENARIO, (("controller.alpha", 1e-6), ("controller.kappa", 1e6)), STOP)),  # diverges
            (2, SCENARIO, Run(SCENARIO, (("controller.alpha", 1.0), ("controller.kappa", -1.0)), STOP))]  # out of range
    ok, diverged, refused = study.execute(runs, pool)
    assert ok["status"] == "ok" and ok["theta_max_deg"] > 0
    assert diverged["status"] == "failed" and "fmi2DoStep returned discard" in diverged["error"]
    assert "non-finite" in diverged["error"]
    assert refused["status"] == "failed" and "controller.kappa = -1.0 is outside" in refused["error"]
    rows = {row["run"]: row for row in _rows(tmp_path / "runs.csv")}
    assert rows["1"]["status"] == "failed" and rows["1"]["theta_max_deg"] == ""
    assert rows["0"]["status"] == "ok"


def test_a_stopped_study_resumes_without_redoing_finished_runs(pool, tmp_path):
    study = Study(tmp_path, "test", {"case": 3}, ["controller.k_p"], [SCENARIO])
    study.execute(_runs([1.0, 2.0, 3.0, 4.0]), pool)
    header, *rows = (tmp_path / "runs.csv").read_text().splitlines()
    kept = rows[:2]
    (tmp_path / "runs.csv").write_text("\n".join([header, *kept]) + "\n")  # as if stopped after two runs
    calls = []
    resumed = Study(tmp_path, "test", {"case": 3}, ["controller.k_p"], [SCENARIO])
    records = resumed.execute(_runs([1.0, 2.0, 3.0, 4.0]), pool,
                              progress=lambda count, total, skipped, failed, seconds: calls.append((total, skipped)))
    lines = (tmp_path / "runs.csv").read_text().splitlines()
    assert lines[1:3] == kept and len(lines) == 5  # the finished rows untouched, two new ones
    assert calls[-1] == (2, 2)  # two runs to do, two done before
    assert all(record["status"] == "ok" for record in records)
    assert sorted(row["controller.k_p"] for row in _rows(tmp_path / "runs.csv")) == ["1.0", "2.0", "3.0", "4.0"]


def test_another_studys_folder_is_refused(tmp_path):
    study = Study(tmp_path, "test", {"case": 4}, ["controller.k_p"], [SCENARIO])
    study.write_provenance()
    with pytest.raises(ConfigurationError, match="holds another study"):
        Study(tmp_path, "test", {"case": 5}, ["controller.k_p"], [SCENARIO])


def test_provenance_names_versions_fmus_and_command(tmp_path):
    import json
    Study(tmp_path, "test", {"case": 6}, ["controller.k_p"], [SCENARIO]).write_provenance(seed=7)
    stored = json.loads((tmp_path / "study.json").read_text())
    assert stored["seed"] == 7 and stored["versions"]["fmpy"] and stored["command"]
    assert len(stored["fmus"]) == 2 and all(len(digest) == 64 for digest in stored["fmus"].values())


def test_a_dask_local_cluster_of_two_workers_computes_what_local_workers_do(pool, tmp_path):
    values = [1.5, 2.8, 3.5]
    local = Study(tmp_path / "local", "test", {"case": 7}, ["controller.k_p"], [SCENARIO]).execute(_runs(values), pool)
    with Pool(2, dask="local") as cluster:
        assert "LocalCluster of 2 workers" in cluster.describe()
        remote = Study(tmp_path / "dask", "test", {"case": 7}, ["controller.k_p"], [SCENARIO]).execute(_runs(values), cluster)
    assert repr(local) == repr(remote)  # equal to the last bit (repr: NaN equals NaN)


def test_a_bad_dask_address_is_a_clear_error():
    with pytest.raises(ConfigurationError, match="no Dask scheduler answers"):
        Pool(1, dask="tcp://127.0.0.1:9", connect_timeout=1.0)


def test_a_worker_that_dies_stops_the_study_keeping_the_finished_runs(tmp_path):
    """A hard crash of a worker (as of an FMU's native code) cannot be survived inside it; the
    study stops with a message that says how to resume, and the finished rows stay."""
    import os
    import signal
    from cosim.studies.study import StudyStopped
    study = Study(tmp_path, "test", {"case": 8}, ["controller.k_p"], [SCENARIO])
    with Pool(1) as workers:
        def kill_after_the_first(count, total, skipped, failed, seconds):
            if count == 1:
                for process in list(workers._pool._processes.values()):
                    os.kill(process.pid, signal.SIGKILL)
        with pytest.raises(StudyStopped, match="a worker process died.*run the same command again to resume"):
            study.execute(_runs([1.0, 2.0, 3.0, 4.0]), workers, kill_after_the_first)
    rows = _rows(tmp_path / "runs.csv")
    assert len(rows) >= 1 and all(row["status"] == "ok" for row in rows)
    resumed = Study(tmp_path, "test", {"case": 8}, ["controller.k_p"], [SCENARIO])
    with Pool(1) as workers:
        records = resumed.execute(_runs([1.0, 2.0, 3.0, 4.0]), workers)
    assert [record["status"] for record in records] == ["ok"] * 4


@pytest.mark.parametrize("workers", [0, -2])
def test_a_worker_count_below_one_is_refused(workers):
    with pytest.raises(ConfigurationError, match=f"--workers {workers}: expected at least 1"):
        Pool(workers)


def test_workers_replaced_after_their_quota_give_the_same_records(pool, tmp_path, monkeypatch):
    """pythonfmu leaks a little at each instantiation, so local workers hand over to fresh
    processes after study.RUNS_PER_WORKER runs each; here after 2, so 6 runs meet 3 processes."""
    values = [1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    monkeypatch.setattr(study, "RUNS_PER_WORKER", 2)
    with Pool(1) as recycled:
        fresh = Study(tmp_path / "recycled", "test", {"case": 9}, ["controller.k_p"], [SCENARIO]).execute(
            _runs(values), recycled)
    kept = Study(tmp_path / "kept", "test", {"case": 9}, ["controller.k_p"], [SCENARIO]).execute(_runs(values), pool)
    assert [r["status"] for r in fresh] == ["ok"] * 6
    assert repr(fresh) == repr(kept)  # repr: theta_res_deg is NaN in a 2 s run
