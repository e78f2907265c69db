"""The hardware-in-the-loop path on loopback: the master steps the CraneTestbed bridge FMU
against the lockstep emulator, closes the E1 loop from encoder positions, survives lost answers
and stops cleanly, keeping its rows, when the testbed goes silent."""
import threading
import time

import numpy as np
import pytest

from cosim.paper import project_fmus, runner
from cosim import scenario
from cosim.paper.runner import RunFailed
from cosim_helpers import results
from fmi_instance import OK, Instance
from testbed import keys, protocol
from testbed.emulator import Emulator, Faults


@pytest.fixture
def emulator(start_emulator):
    return start_emulator


def _system(port, stop_time=20.0):
    system = scenario.load("hil-e1-proposed", project_fmus.resolve)
    system.components["plant"].parameters["port"] = port
    system.stop_time = stop_time
    return system


def _wait_for_zero_force(server):
    """The emulator's force once it is zero, or after a minute (a guard against a hang)."""
    deadline = time.monotonic() + 60.0
    while server.force != 0.0 and time.monotonic() < deadline:
        time.sleep(0.001)
    return server.force


def test_lockstep_loop_reaches_the_target_from_encoder_positions(emulator, tmp_path):
    server = emulator()
    system = _system(server.address[1])
    # a lost answer here can only be a datagram lost on loopback: 0.5 s, not the scenario's
    # 50 ms, so that a busy machine's scheduling (the emulator is a thread of this process) is not
    # counted as one
    system.components["plant"].parameters["timeout"] = 0.5
    metrics = runner.run(system, tmp_path, plot=False)
    # E1 in simulation with measured rates: x_f 0.603 m, theta_max 7.0 deg; here the rates are
    # estimated from 0.1 mm / 0.1 deg encoders
    assert metrics["x_f"] == pytest.approx(0.6, abs=0.01)
    assert metrics["theta_max_deg"] == pytest.approx(7.0, abs=1.0)
    run = results(tmp_path / "results.csv")
    assert np.all(run["plant.x_dot"] == 0.0)  # an encoder-only testbed: the controller estimated them
    # initialization, 4000 steps, the zero force of fmi2Terminate, and a retry for any answer
    # that came later than 0.5 s (none on an idle machine); the lockstep clock answers a retry
    # and the final zero force (both at a time it has reached) with the same measurement
    lost = run["plant.lost_answers"][-1]
    assert server.counters["answered"] == 4002 + lost
    assert server.counters["repeated"] == 1 + lost
    assert server.counters["handshakes"] == 1


def test_ten_percent_lost_answers_are_survived_and_counted(emulator, tmp_path):
    server = emulator(faults=Faults(drop=0.1, seed=7))
    metrics = runner.run(_system(server.address[1], stop_time=5.0), tmp_path, plot=False)
    run = results(tmp_path / "results.csv")
    lost, dropped = run["plant.lost_answers"][-1], server.counters["dropped_by_fault"]
    assert 60 < dropped < 140  # about 10 % of 1001
    # every dropped answer is counted as lost; an answer later than the 50 ms wait, on a busy
    # machine, is counted too, and discarded when it comes
    assert dropped <= lost <= dropped + run["plant.discarded"][-1] + 1
    assert metrics["x_f"] > 0.3  # and the loop went on


def test_a_silent_testbed_stops_the_run_with_a_clear_error_keeping_the_rows(emulator, tmp_path):
    server = emulator(faults=Faults(silent_after=300))
    system = _system(server.address[1])
    system.components["plant"].parameters["timeout"] = 1.0  # no answer is late on a busy machine, then
    with pytest.raises(RunFailed) as failure:
        runner.run(system, tmp_path, plot=False)
    message = str(failure.value)
    assert "stopped at step 299" in message and "did not answer at t = 1.495 s" in message
    assert f"127.0.0.1:{server.address[1]}" in message and "4 attempts of 1 s each" in message
    assert len(results(tmp_path / "results.csv")) == 300  # the points t_0 .. t_299 before the failed step
    # the bridge commanded zero force when it gave up; the emulator's thread takes it in its own time
    assert _wait_for_zero_force(server) == 0.0


class _JunkFirst(Emulator):
    """A lockstep emulator that sends random datagrams and stale (authentic) answers before each real one."""

    def _send(self, state, address):
        for _ in range(3):
            self.socket.sendto(self.random.randbytes(self.random.choice([0, 12, 28, 59, 60, 61, 200])), address)
        stale = protocol.State(state.sequence - 1, 0.0, 9.0, 9.0, 0.0, 0.0, 0)  # an earlier sequence
        self.socket.sendto(self.receiver.encode_state(stale), address)
        super()._send(state, address)


def test_the_bridge_discards_malformed_and_stale_datagrams(tmp_path):
    server = _JunkFirst(faults=Faults(seed=11))
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    try:
        metrics = runner.run(_system(server.address[1], stop_time=2.0), tmp_path, plot=False)
    finally:
        server.stop()
        thread.join(2.0)
    run = results(tmp_path / "results.csv")
    assert run["plant.discarded"][-1] >= 4 * 400  # every junk and stale datagram, counted
    assert run["plant.x"].max() < 1.0  # and none of them was taken for a state (the stale ones say 9 m)
    assert metrics["x_f"] > 0.1


@pytest.mark.parametrize("ending", ["reset", "freeInstance"])
def test_a_bridge_dropped_without_terminate_leaves_the_drive_at_zero_force(emulator, fmus, ending):
    """pythonfmu releases the instance on fmi2Reset or fmi2FreeInstance without fmi2Terminate;
    the drive must not keep the last force (a failed run frees its FMUs that way)."""
    server = emulator()
    bridge = Instance(fmus["CraneTestbed"])
    bridge.initialize(port=server.address[1])
    for k in range(5):
        assert bridge.set(F_a=7.5) == OK
        assert bridge.call("doStep", k * 0.005, 0.005)[0] == OK
    assert server.force == 7.5
    bridge.call(ending)
    assert _wait_for_zero_force(server) == 0.0
    if ending == "reset":
        bridge.slave.freeInstance()


def test_the_c_testbed_runs_e1_as_the_python_emulator(emulator, c_testbed, tmp_path):
    """hil-e1-proposed in lockstep against testbed/c's program (simulated backend) and against the
    Python emulator: the same crane, integrated by a C port of the same integrator, measured by
    the same encoders, so the same run to 1e-12 (in fact to the bit)."""
    from c_testbed import running
    server = emulator()
    python_run = _system(server.address[1])
    python_run.components["plant"].parameters["timeout"] = 2.0  # no answer is late on a busy machine
    runner.run(python_run, tmp_path / "python", plot=False)
    with running(c_testbed, "--clock", "lockstep") as testbed:
        c_run = _system(testbed.address[1])
        c_run.components["plant"].parameters["timeout"] = 2.0
        runner.run(c_run, tmp_path / "c", plot=False)
    python, c = results(tmp_path / "python" / "results.csv"), results(tmp_path / "c" / "results.csv")
    assert len(python) == len(c) == 4001
    for name in python.dtype.names:
        assert np.max(np.abs(python[name] - c[name])) <= 1e-12, name
    assert testbed.counters["answered"] == server.counters["answered"] == 4002


def _keyed_run(port, tmp_path, name, key_file):
    system = _system(port, stop_time=0.5)
    system.components["plant"].parameters.update(key_file=str(key_file), timeout=0.5, retries=1)
    return runner.run(system, tmp_path / name, plot=False)


def test_a_keyed_link_needs_the_same_key_at_both_ends(emulator, tmp_path, caplog, monkeypatch):
    right, wrong, readable = (tmp_path / f"{name}.key" for name in ("right", "wrong", "readable"))
    for path in (right, wrong, readable):
        keys.generate(path)
    readable.chmod(0o640)
    server = emulator(key=keys.load(right))
    assert _keyed_run(server.address[1], tmp_path, "right", right)["x_f"] > 0.0
    monkeypatch.setenv(keys.KEY_FILE_VARIABLE, str(right))  # the same key, named by the environment
    assert _keyed_run(server.address[1], tmp_path, "environment", "")["x_f"] > 0.0
    assert server.counters["handshakes"] == 2 and server.counters["bad_mac"] == 0
    with pytest.raises(RunFailed) as failure:
        _keyed_run(server.address[1], tmp_path, "wrong", wrong)
    message = str(failure.value)
    assert "no session with the testbed at 127.0.0.1" in message and "2 handshakes of 0.5 s each" in message
    assert f"its key is not this bridge's (key file {wrong})" in message
    # the testbed's end: each HELLO dropped, the first logged with the reason
    assert server.counters["bad_mac"] == 2 and server.counters["handshakes"] == 2
    assert "its key is not this testbed's key, or it is a forgery" in caplog.text
    with pytest.raises(RunFailed, match=r"can be read or written by others than its owner \(mode 0640\)"):
        _keyed_run(server.address[1], tmp_path, "readable", readable)
    monkeypatch.setenv(keys.KEY_FILE_VARIABLE, str(tmp_path / "missing.key"))
    with pytest.raises(RunFailed, match=f"missing.key does not exist.*named by {keys.KEY_FILE_VARIABLE}"):
        _keyed_run(server.address[1], tmp_path, "missing", "")


def test_the_bridge_refuses_a_testbed_off_loopback_without_a_key(tmp_path):
    system = _system(47800, stop_time=0.5)
    system.components["plant"].parameters["host"] = "10.255.255.254"
    with pytest.raises(RunFailed, match="the bridge does not talk to 10.255.255.254 without a key: it is not a "
                                        "loopback address"):
        runner.run(system, tmp_path, plot=False)


def test_the_bridge_fmu_refuses_a_testbed_of_another_rig_by_name(emulator, tmp_path):
    """The FMU's rig parameter: a testbed that names another rig fails the initialization, saying
    which rig answered; the rig it names runs."""
    server = emulator(rig="lab rig 2")
    system = _system(server.address[1], stop_time=0.5)
    system.components["plant"].parameters.update(rig="lab rig 1", timeout=1.0)
    with pytest.raises(RunFailed, match="is the rig 'lab rig 2', not 'lab rig 1' as the bridge's rig parameter says"):
        runner.run(system, tmp_path / "other", plot=False)
    system.components["plant"].parameters["rig"] = "lab rig 2"
    assert runner.run(system, tmp_path / "named", plot=False)["x_f"] > 0.0
