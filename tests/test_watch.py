"""crane-cosim watch: a window that follows a run another process is writing, shows the crane,
and closes when the run's metrics.json appears; without a display, a message and no traceback.

The window opens on an X server of the test's own (Xvfb); a screenshot of it is checked for the
cart's and the load's colours. Nothing here depends on how fast the machine is: the writer
waits for the test's word before it writes the rest, and every wait is for an event.
"""
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import ImageGrab

from cosim.paper import project_fmus, runner
from cosim import scenario
from cosim.view.scene import CART, LOAD

PATIENCE = 120.0  # [s] to wait for an event before the test fails


@pytest.fixture(scope="module")
def display():
    """An X display of Xvfb's, for the module's tests."""
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (Debian: apt-get install xvfb): the watch window is not tested here")
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as answer:
        name = f":{answer.readline().strip()}"
    yield name
    server.kill()
    server.wait()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A finished 4 s run of E1, whose files the writer below replays."""
    out = tmp_path_factory.mktemp("recorded")
    system = scenario.load("e1-proposed", project_fmus.resolve)
    system.stop_time = 4.0
    runner.run(system, out, base_dir=scenario.SCENARIOS, plot=False)
    return out


WRITER = """
import pathlib, sys, time
source, target, release = map(pathlib.Path, sys.argv[1:4])
lines = (source / "results.csv").read_text().splitlines(keepends=True)
(target / "run.json").write_text((source / "run.json").read_text())
half = len(lines) // 2
with open(target / "results.csv", "w") as out:
    for number, line in enumerate(lines):
        if number == half:
            while not release.exists():  # the test has taken its screenshot
                time.sleep(0.05)
        out.write(line[:len(line) // 2]); out.flush()  # a line written in two pieces, as a run may
        out.write(line[len(line) // 2:]); out.flush()
        if number % 40 == 0:
            time.sleep(0.01)
(target / "metrics.json").write_text((source / "metrics.json").read_text())
"""


def _colour_pixels(image, colour, tolerance=12):
    rgb = np.asarray(image.convert("RGB"), dtype=int)
    wanted = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(rgb - wanted) <= tolerance, axis=2)))


def test_watch_follows_a_growing_file_shows_the_crane_and_ends_with_the_run(display, recorded, tmp_path):
    target, release = tmp_path / "live", tmp_path / "release"
    target.mkdir()
    environment = {**os.environ, "DISPLAY": display}
    watcher = subprocess.Popen([sys.executable, "-m", "cosim.cli", "watch", str(target)], env=environment,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(recorded), str(target), str(release)])
    try:
        deadline, cart, load = time.monotonic() + PATIENCE, 0, 0
        while time.monotonic() < deadline and not (cart > 200 and load > 50):
            time.sleep(0.5)
            screen = ImageGrab.grab(xdisplay=display)
            cart, load = _colour_pixels(screen, CART), _colour_pixels(screen, LOAD)
        if not (cart > 200 and load > 50):
            watcher.kill()
            pytest.fail(f"no crane in the window: {cart} cart and {load} load pixels; the watcher said "
                        f"{watcher.communicate()}")
        screen.save(tmp_path / "window.png")
        release.touch()
        out, err = watcher.communicate(timeout=PATIENCE)
    finally:
        writer.kill()
        watcher.kill()
    rows = len((recorded / "results.csv").read_text().splitlines()) - 1
    assert watcher.returncode == 0, err
    assert f"the run ended; {rows} rows drawn" in out and "Traceback" not in err


def test_run_with_watch_starts_a_watcher_that_ends_with_the_run(display, tmp_path):
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "e1-proposed", "--stop-time", "1", "--watch",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          env={**os.environ, "DISPLAY": display}, timeout=PATIENCE)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "metrics.json").is_file()


def test_without_a_display_it_says_so_and_exits_non_zero(tmp_path):
    environment = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "watch", str(tmp_path)], capture_output=True, text=True,
                          env=environment)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "crane-cosim watch needs a display, and DISPLAY is not set" in done.stderr
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "e1-proposed", "--watch", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, env=environment)
    assert done.returncode == 2 and "needs a display" in done.stderr and not (tmp_path / "out").exists()
