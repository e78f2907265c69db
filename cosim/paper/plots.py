"""Figures of runs: position, swing in degrees and actuator force over time."""
import numpy as np


def subplots(nrows=1, ncols=1, figsize=None, **kwargs):
    """(figure, axes) as ``pyplot.subplots`` gives them, on a Figure of its own, written with
    ``savefig``: no pyplot (no global state to close), and matplotlib imported only when a
    figure is drawn, so a command that draws none starts without it (0.7 s of CPU)."""
    from matplotlib.figure import Figure
    figure = Figure(figsize=figsize)
    return figure, figure.subplots(nrows, ncols, **kwargs)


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
        axes[0].plot(t, results[roles["position"]], label=label)
        axes[1].plot(t, np.degrees(results[roles["angle"]]), label=label)
        axes[2].plot(t, results[roles["force"]], label=label)
    if runs:
        axes[0].plot(runs[0][1]["time"], runs[0][1][roles["target"]], "k:", linewidth=0.8, label="x_d")
    axes[0].legend(loc="lower right", fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def run_plot(results, roles, system, path, types=None):
    """The figure of one run; a system without metric roles gets every recorded Real column
    (``types``: {column: FMI type}; without it, every column of numbers)."""
    if roles:
        overlay([(system.name, results)], roles, system.description or system.name, path)
        return
    names = [n for n in results if n != "time" and results[n].dtype.kind == "f" and (types or {}).get(n, "Real") == "Real"]
    figure, axis = subplots(figsize=(8, 4))
    for name in names:
        axis.plot(results["time"], results[name], label=name)
    axis.set_xlabel("t [s]")
    axis.grid(True)
    axis.legend(fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
