"""crane-cosim animate: the crane drawn where the rows put it, the frames a GIF has, lanes for
several runs, an MP4 where ffmpeg is, and every bad input refused by name."""
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from conftest import VENDOR
from cosim.paper import project_fmus, runner
from cosim import scenario
from cosim.system import ConfigurationError
from cosim.view import animate, runs
from cosim.view.scene import Scene
from cosim_helpers import cosim

ROLES = {"position": "plant.x", "target": "x_d", "angle": "plant.theta", "force": "controller.F_a"}


@pytest.fixture(scope="module")
def e1_runs(tmp_path_factory):
    """2 s of E1 with each law, as crane-cosim run writes them."""
    out = tmp_path_factory.mktemp("runs")
    for name in ("e1-proposed", "e1-energy"):
        system = scenario.load(name, project_fmus.resolve)
        system.stop_time = 2.0
        runner.run(system, out / name, base_dir=scenario.SCENARIOS, plot=False)
    return out / "e1-proposed", out / "e1-energy"


def _folder(path, rows, roles=ROLES, length=0.8, header=None):
    """A run folder written by hand: run.json and results.csv of ``rows`` (t, x, theta, F_a, x_d)."""
    path.mkdir(parents=True, exist_ok=True)
    (path / "run.json").write_text(json.dumps({"system": path.name, "metrics": roles,
                                               "components": {"plant": {"parameters": {"l": length}}}}))
    lines = [header or "time,plant.x,plant.theta,controller.F_a,x_d"] + [",".join(map(repr, row)) for row in rows]
    (path / "results.csv").write_text("\n".join(lines) + "\n")
    return path


def _swinging(count=400, h=0.005):
    """A cart moving to a moving target with its load swinging, row by row."""
    return [(k * h, 0.5 * math.sin(0.7 * k * h), 0.3 * math.sin(3.1 * k * h), 2.0 * math.cos(k * h), 0.1 * k * h)
            for k in range(count)]


def test_the_load_is_drawn_at_x_plus_l_sin_theta_and_minus_l_cos_theta(tmp_path):
    run = runs.load(_folder(tmp_path / "swing", _swinging()))
    scene = Scene([run])
    canvas = FigureCanvasAgg(scene.figure)
    lane = scene.lanes[0]
    for index in (0, 57, 211, 399):
        lane.draw(index)
        canvas.draw()
        x, theta, l = run.position[index], run.angle[index], run.length
        expected = (x + l * math.sin(theta), -l * math.cos(theta))
        assert np.allclose(np.ravel(lane.load.get_data()), expected, atol=1e-12)
        rope_x, rope_y = lane.rope.get_data()
        assert np.allclose([rope_x[0], rope_y[0], rope_x[1], rope_y[1]], [x, 0.0, *expected], atol=1e-12)
        cart_x, _ = lane.cart.get_xy()
        assert cart_x + lane.cart.get_width() / 2 == pytest.approx(x)
        assert lane.target_marker.get_data()[0][0] == run.target[index]  # the target moves with x_d
        assert f"t = {run.time[index]:6.2f} s" in lane.readout.get_text()
        assert f"θ = {math.degrees(theta):6.2f}°" in lane.readout.get_text()
    # equal aspect: a metre is as long across as it is down, so the geometry is the crane's
    transform = lane.axes.transData
    (x0, y0), (x1, y1) = transform.transform([(0.0, 0.0), (1.0, 1.0)])
    assert x1 - x0 == pytest.approx(y1 - y0, rel=1e-6)


def test_a_gif_has_duration_times_fps_over_speed_frames_of_one_size(e1_runs, tmp_path):
    out = tmp_path / "e1.gif"
    done = cosim("animate", e1_runs[0], "--out", out, "--fps", "10", "--speed", "2")
    assert done.returncode == 0, done.stderr
    image = Image.open(out)
    assert abs(image.n_frames - (2.0 * 10 / 2 + 1)) <= 1
    sizes = set()
    for frame in range(image.n_frames):
        image.seek(frame)
        sizes.add(image.size)
        assert image.info["duration"] == 100  # the GIF's frame duration field [ms] at 10 fps (no clock involved)
    assert len(sizes) == 1
    assert "frames" in done.stderr and "11/11" in done.stderr  # the progress bar's last state


def test_two_runs_make_two_labelled_lanes_on_one_time_base(e1_runs, tmp_path):
    loaded = [runs.load(folder) for folder in e1_runs]
    scene = Scene(loaded)
    assert [lane.axes.get_title(loc="left") for lane in scene.lanes] == ["e1-proposed", "e1-energy"]
    scene.show(1.0)
    for lane in scene.lanes:
        assert "t =   1.00 s" in lane.readout.get_text()
    out = tmp_path / "both.gif"
    done = cosim("animate", *e1_runs, "--out", out, "--fps", "5")
    assert done.returncode == 0 and "2 lanes" in done.stdout
    assert Image.open(out).n_frames == 11


def test_a_swapped_vendor_plant_animates_through_its_metric_roles(vendor_fmu, tmp_path):
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", VENDOR / "map.json",
                 "--stop-time", "1", "--out", tmp_path / "vendor")
    assert done.returncode == 0, done.stderr
    done = cosim("animate", tmp_path / "vendor", "--fps", "5")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "vendor" / "animation.gif").is_file()


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed (Debian: apt-get install ffmpeg): "
                    "the MP4 output is not tested")
def test_an_mp4_where_ffmpeg_is(e1_runs, tmp_path):
    out = tmp_path / "e1.mp4"
    done = cosim("animate", e1_runs[0], "--out", out, "--fps", "10")
    assert done.returncode == 0, done.stderr
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                            "stream=nb_read_frames", "-of", "csv=p=0", str(out)], capture_output=True, text=True)
    assert abs(int(probe.stdout.strip()) - 21) <= 1


def test_without_ffmpeg_an_mp4_is_refused_in_one_line(e1_runs, tmp_path):
    bare = tmp_path / "bin"
    bare.mkdir()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "animate", str(e1_runs[0]), "--out",
                           str(tmp_path / "x.mp4")], capture_output=True, text=True, env={**os.environ, "PATH": str(bare)})
    assert done.returncode == 2
    assert "an MP4 needs ffmpeg on PATH, which this machine lacks (Debian: apt-get install ffmpeg)" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize("make, message", [
    (lambda p: p.mkdir(), "neither metrics.json nor run.json"),
    (lambda p: _folder(p, []).joinpath("results.csv").unlink(), "no results.csv"),
    (lambda p: _folder(p, []).joinpath("results.csv").write_text(""), "empty (not even a header)"),
    (lambda p: _folder(p, []), "a header and no rows"),
    (lambda p: _folder(p, _swinging(3)).joinpath("results.csv").write_text(
        "time,plant.x,plant.theta,controller.F_a,x_d\n0.0,0.0,0.0,1.0,0.6\n0.005,0.0"), "is cut off (a truncated file)"),
    (lambda p: _folder(p, _swinging(3), header="time,plant.x,controller.F_a,x_d,extra"),
     "no column 'plant.theta' (the swing angle)"),
    (lambda p: _folder(p, _swinging(3), roles={k: v for k, v in ROLES.items() if k != "angle"}),
     "the run names no metric role 'angle' (the swing angle"),
    (lambda p: _folder(p, _swinging(3), length=None), "gives no rope length l"),
])
def test_bad_input_is_refused_naming_what_is_wrong(tmp_path, make, message):
    folder = tmp_path / "bad"
    make(folder)
    with pytest.raises(ConfigurationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        runs.load(folder)
    done = cosim("animate", folder, "--out", tmp_path / "x.gif")
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("args, message", [(["--out", "x.avi"], "is written as .gif or .mp4, not .avi"),
                                           (["--fps", "0"], "--fps 0.0: expected frames per second"),
                                           (["--speed", "-1"], "--speed -1.0: expected a factor > 0")])
def test_an_output_or_rate_it_cannot_write_is_refused_before_drawing(e1_runs, tmp_path, args, message):
    done = cosim("animate", e1_runs[0], *args, cwd=tmp_path)
    assert done.returncode == 2 and message in done.stderr


def test_frame_times_are_decimated_rows_in_real_time_by_default():
    assert animate.frame_times(2.0, 20, 1.0) == [j / 20 for j in range(41)]
    assert len(animate.frame_times(20.0, 10, 2.0)) == 101


def test_a_testbed_run_takes_the_rope_length_of_the_controllers_model(tmp_path):
    """The testbed bridge has no l; the controller's nominal model is the run's one rope length."""
    folder = _folder(tmp_path / "hil", _swinging(3))
    made = json.loads((folder / "run.json").read_text())
    made["components"] = {"plant": {"parameters": {"host": "127.0.0.1"}}, "controller": {"parameters": {"l": 0.75}}}
    (folder / "run.json").write_text(json.dumps(made))
    assert runs.load(folder).length == 0.75
    assert runs.load(folder, length=0.9).length == 0.9  # --length wins
