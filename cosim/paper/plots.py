"""Figures of runs: position, swing in degrees and actuator force over time."""
import math

import numpy as np


def subplots(nrows=1, ncols=1, figsize=None, **kwargs):
    """(figure, axes) as ``pyplot.subplots`` gives them, on a Figure of its own, written with
    ``savefig``: no pyplot (no global state to close), and matplotlib imported only when a
    figure is drawn, so a command that draws none starts without it (0.7 s of CPU)."""
    from matplotlib.figure import Figure
    figure = Figure(figsize=figsize)
    return figure, figure.subplots(nrows, ncols, **kwargs)


#: [dots per inch] the figures of runs are written at
DPI = 110


def envelope(t, y, pixels):
    """``(t, y)`` thinned to what a line ``pixels`` wide can show: the points split into ``pixels``
    runs of consecutive points, and of each run its first, lowest, highest and last, in their
    order. A line through them covers the pixels that one through every point covers, so no peak
    is lost, and drawing it costs the figure's width, not the run's length. Fewer than four
    points a pixel, or a value that is not finite (a gap matplotlib draws as one), are returned
    as they are."""
    t, y = np.asarray(t), np.asarray(y)
    n = len(y)
    if n <= 4 * pixels or not np.all(np.isfinite(y)):
        return t, y
    size = -(-n // pixels)
    padded = np.concatenate([y, np.full(size * pixels - n, y[-1])]).reshape(pixels, size)
    starts = np.arange(pixels) * size
    kept = np.concatenate([starts, starts + padded.argmin(axis=1), starts + padded.argmax(axis=1),
                           np.minimum(starts + size - 1, n - 1)])
    kept = np.unique(np.minimum(kept, n - 1))
    return t[kept], y[kept]


def line(axis, t, y, *style, **options):
    """``axis.plot`` of ``envelope(t, y)`` for the width of the axis's figure at ``DPI``."""
    return axis.plot(*envelope(t, y, int(math.ceil(axis.figure.get_figwidth() * DPI))), *style, **options)


def _axes(title):
    figure, axes = subplots(3, 1, sharex=True, figsize=(8, 7))
    axes[0].set_title(title)
    axes[0].set_ylabel("x [m]")
    axes[1].set_ylabel("theta [deg]")
    axes[2].set_ylabel("F_a [N]")
    axes[2].set_xlabel("t [s]")
    for axis in axes:
        axis.grid(True)
    return figure, axes


def overlay(runs, roles, title, path):
    """One figure of several runs: ``runs`` is [(label, results)] with the same metric roles."""
    figure, axes = _axes(title)
    for label, results in runs:
        t = results["time"]
        line(axes[0], t, results[roles["position"]], label=label)
        line(axes[1], t, np.degrees(results[roles["angle"]]), label=label)
        line(axes[2], t, results[roles["force"]], label=label)
    if runs:
        line(axes[0], runs[0][1]["time"], runs[0][1][roles["target"]], "k:", linewidth=0.8, label="x_d")
    axes[0].legend(loc="lower right", fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)


def run_plot(results, roles, name, description, path, types=None):
    """The figure of one run of the system ``name``; a system without metric roles gets every
    recorded Real column (``types``: {column: FMI type}; without it, every column of numbers)."""
    if roles:
        overlay([(name, results)], roles, description or name, path)
        return
    names = [n for n in results if n != "time" and results[n].dtype.kind == "f" and (types or {}).get(n, "Real") == "Real"]
    figure, axis = subplots(figsize=(8, 4))
    for name in names:
        line(axis, results["time"], results[name], label=name)
    axis.set_xlabel("t [s]")
    axis.grid(True)
    # beside the axes, never over a line: "best" would test every point of every line for a place
    axis.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
