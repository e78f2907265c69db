"""The figures of long runs: a line is drawn through its envelope (cosim/paper/plots.py), no more
points than the figure has pixels, and looks as the line through every point does. The truth is
the data itself (each run of points keeps its extremes and ends) and matplotlib's own drawing of
every point."""
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from cosim.paper import plots

PIXELS = 880  # an 8 in figure at plots.DPI


def _walk(n, seed=1):
    """A long random walk on a slow wave, with a few narrow spikes: the hardest data to thin."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.005
    y = np.cumsum(rng.normal(size=n)) + 30 * np.sin(t / 50)
    y[rng.choice(n, 5, replace=False)] += 200.0
    return t, y


@pytest.mark.parametrize("n", [4 * PIXELS + 1, 100_003, 400_000])
def test_the_envelope_keeps_each_runs_first_last_lowest_and_highest_point(n):
    t, y = _walk(n)
    kept_t, kept_y = plots.envelope(t, y, PIXELS)
    assert len(kept_t) <= 4 * PIXELS and np.all(np.diff(kept_t) > 0)
    index = np.searchsorted(t, kept_t)
    assert np.array_equal(t[index], kept_t) and np.array_equal(y[index], kept_y)  # points of the data, in order
    size = -(-n // PIXELS)
    for start in range(0, n, size):
        run = slice(start, min(start + size, n))
        inside = (index >= start) & (index < run.stop)
        assert {start, run.stop - 1} <= set(index[inside])
        assert kept_y[inside].min() == y[run].min() and kept_y[inside].max() == y[run].max()


def test_short_and_not_finite_data_are_drawn_point_for_point():
    t, y = _walk(4 * PIXELS)
    assert np.array_equal(plots.envelope(t, y, PIXELS)[1], y)
    t, y = _walk(50_000)
    y[100] = np.nan
    assert len(plots.envelope(t, y, PIXELS)[1]) == 50_000


def _drawn(t, y, thin):
    """The RGB pixels of the line, and a function from data (t, y) to (pixel row, column)."""
    figure, axis = plots.subplots(figsize=(8, 3))
    (plots.line if thin else lambda a, *args, **kw: a.plot(*args, **kw))(axis, t, y, lw=1.0)
    axis.set_xlim(t[0], t[-1])
    axis.set_ylim(y.min() - 1, y.max() + 1)
    canvas = FigureCanvasAgg(figure)
    figure.set_dpi(plots.DPI)
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[:, :, :3].astype(int)
    return image, lambda point: (image.shape[0] - int(round(axis.transData.transform(point)[1])),
                                 int(round(axis.transData.transform(point)[0])))


def test_a_long_run_looks_as_with_every_point_and_keeps_its_spikes():
    """400,000 points of the hardest data: the same pixels to within antialiasing at the edges of
    the line (under 2 % of the figure touched at all, under 1 % by more than a quarter of the
    range), and the line reaches each spike's peak."""
    t, y = _walk(400_000)
    (every, _), (thinned, pixel) = _drawn(t, y, False), _drawn(t, y, True)
    touched = np.any(every != thinned, axis=2)
    assert touched.mean() < 0.02 and np.any(np.abs(every - thinned) > 64, axis=2).mean() < 0.01
    for spike in np.argsort(y)[-5:]:
        row, column = pixel((t[spike], y[spike]))
        near = (slice(row - 2, row + 3), slice(column - 2, column + 3))
        for image in (every, thinned):
            assert np.any(image[near] < 200), (spike, row, column)  # ink at the peak


def test_a_figure_drawn_in_the_drawing_process_is_the_one_drawn_here(tmp_path):
    """The runner draws plot.png in a process of its own (cosim/paper/drawing.py), started with the
    run so that matplotlib's import goes on beside it: the same bytes as the figure drawn in this
    process, for a run with the crane's metric roles and one without."""
    from cosim.paper import drawing
    t, y = _walk(50_000)
    results = {"time": t, "plant.x": y / 100, "plant.theta": np.sin(t) / 10, "controller.F_a": y, "x_d": t * 0 + 0.6}
    roles = {"position": "plant.x", "angle": "plant.theta", "force": "controller.F_a", "target": "x_d"}
    for case, job_roles in (("roles", roles), ("columns", None)):
        here, there = tmp_path / f"{case}-here.png", tmp_path / f"{case}-there.png"
        plots.run_plot(results, job_roles, "walk", "a random walk", here)
        drawing.Drawer().draw(results, job_roles, "walk", "a random walk", there)
        assert there.read_bytes() == here.read_bytes(), case


def test_a_figure_that_cannot_be_drawn_is_refused_with_what_the_drawing_process_said(tmp_path):
    from cosim.paper import drawing
    results = {"time": np.arange(3.0), "a.y": np.arange(3.0)}
    missing = tmp_path / "no such folder" / "plot.png"
    with pytest.raises(RuntimeError, match="could not be drawn .*No such file or directory"):
        drawing.Drawer().draw(results, None, "s", "", missing)
