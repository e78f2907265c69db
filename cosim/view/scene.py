"""The crane drawn from a run's rows: the rail, the cart at x, the rope of length l at angle theta,
the load at (x + l sin theta, -l cos theta), the target x_d, a fading trail of the load and a
readout of t, theta and F_a. One lane per run, stacked, on one time base.

Data coordinates are metres with equal aspect, so the drawn geometry is the crane's own.
"""
import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

TRAIL = 1.5  # [s] of the load's path drawn behind it, fading
#: the most segments a trail is drawn with: at 5 ms a row, 1.5 s are 300 rows, five times what a
#: frame shows of a path a few dozen pixels long, and the trail's segments were a third of a frame's cost
TRAIL_SEGMENTS = 60
CART = "#1f5fa8"
LOAD = "#c0392b"


def load_position(x, theta, l):
    """Where the load is [m]: (x + l sin theta, -l cos theta), the rail at height 0."""
    return x + l * math.sin(theta), -l * math.cos(theta)


class Lane:
    """One run in one axes: its artists, moved by ``draw``."""

    def __init__(self, axes, run):
        self.axes, self.run = axes, run
        l = run.length
        self.cart_size = (0.3 * l, 0.12 * l)
        axes.set_aspect("equal")
        axes.set_title(run.label, loc="left", fontsize=10)
        axes.set_yticks([])
        axes.set_xlabel("x [m]", fontsize=8)
        axes.tick_params(labelsize=8)
        self.rail = axes.axhline(0.0, color="0.35", lw=2, zorder=1)
        self.target = axes.axvline(0.0, color="#2e8b57", lw=1, ls="--", zorder=1)
        self.target_marker, = axes.plot([], [], "v", color="#2e8b57", ms=8, zorder=2)
        self.trail = LineCollection([], colors=LOAD, linewidths=1.5, zorder=2)
        axes.add_collection(self.trail)
        self.rope, = axes.plot([], [], color="0.15", lw=1.5, zorder=3)
        self.cart = Rectangle((0.0, 0.0), *self.cart_size, color=CART, zorder=4)
        axes.add_patch(self.cart)
        self.load, = axes.plot([], [], "o", color=LOAD, ms=11, zorder=5)
        self.readout = axes.text(0.995, 0.03, "", transform=axes.transAxes, ha="right", va="bottom",
                                 family="monospace", fontsize=8)
        self.fit()

    def moving(self):
        """The artists ``draw`` moves; the rest of the lane is the same in every frame."""
        return (self.target, self.target_marker, self.trail, self.rope, self.cart, self.load, self.readout)

    def fit(self):
        """Limits that hold the run's whole travel and its target (grown while a run is followed)."""
        run, l = self.run, self.run.length
        points = np.concatenate([run.position, run.target, [0.0]])
        self.axes.set_xlim(points.min() - 0.8 * l, points.max() + 0.8 * l)
        self.axes.set_ylim(-1.3 * l, 0.35 * l)

    def draw(self, index):
        """Show row ``index`` of the run."""
        run, l = self.run, self.run.length
        x, theta, force, target, t = (run.position[index], run.angle[index], run.force[index], run.target[index],
                                      run.time[index])
        load = load_position(x, theta, l)
        width, height = self.cart_size
        self.cart.set_xy((x - width / 2, -height / 2))
        self.rope.set_data([x, load[0]], [0.0, load[1]])
        self.load.set_data([load[0]], [load[1]])
        self.target.set_xdata([target, target])
        self.target_marker.set_data([target], [0.22 * l])
        first = int(np.searchsorted(run.time, t - TRAIL))
        stride = max(1, -(-(index - first) // TRAIL_SEGMENTS))
        rows = np.arange(index, first - 1, -stride)[::-1]  # the current row always, evenly back from it
        xs = run.position[rows] + l * np.sin(run.angle[rows])
        ys = -l * np.cos(run.angle[rows])
        points = np.column_stack([xs, ys])
        segments = np.stack([points[:-1], points[1:]], axis=1) if len(points) > 1 else np.zeros((0, 2, 2))
        self.trail.set_segments(segments)
        self.trail.set_alpha(None)
        self.trail.set_color([(0.75, 0.22, 0.17, a) for a in np.linspace(0.0, 0.8, len(segments))])
        self.readout.set_text(f"t = {t:6.2f} s   θ = {math.degrees(theta):6.2f}°   F_a = {force:7.2f} N")
        return load


class Scene:
    """Lanes of runs, stacked in one figure (Agg, for files), on one time base [s]."""

    def __init__(self, runs, width=6.4, dpi=100, figure=None, axes=None):
        self.runs = runs
        if figure is None:
            spans = [r.position.max() - r.position.min() + 1.6 * r.length if len(r.position) else 2 * r.length
                     for r in runs]
            heights = [1.65 * r.length * width / s for r, s in zip(runs, spans)]
            figure = Figure(figsize=(width, max(1.4, sum(heights) + 0.55 * len(runs))), dpi=dpi)
            axes = figure.subplots(len(runs), 1, squeeze=False)[:, 0]
            figure.set_layout_engine("tight")
        self.figure = figure
        self.lanes = [Lane(a, run) for a, run in zip(axes, runs)]

    def duration(self):
        """[s] from the earliest first row to the latest last row."""
        return max(r.time[-1] for r in self.runs) - min(r.time[0] for r in self.runs)

    def show(self, t):
        """Every lane at time ``t`` [s]: its last row at or before ``t`` (rows are not interpolated)."""
        for lane in self.lanes:
            index = max(0, int(np.searchsorted(lane.run.time, t + 1e-9, side="right")) - 1)
            lane.draw(index)

    def frames(self, times):
        """RGBA pixels (a (height, width, 4) uint8 array, valid until the next frame) of the scene
        at each of ``times`` [s]. The still parts (axes, ticks, rail, titles) are drawn and laid
        out once and only the moving artists are redrawn over them: an animation costs what
        its moving parts cost, not a full figure per frame."""
        canvas = FigureCanvasAgg(self.figure)
        moving = [artist for lane in self.lanes for artist in lane.moving()]
        for artist in moving:
            artist.set_animated(True)
        canvas.draw()
        self.figure.set_layout_engine("none")  # laid out above, once: the limits never change
        still = canvas.copy_from_bbox(self.figure.bbox)
        for t in times:
            canvas.restore_region(still)
            self.show(t)
            for artist in moving:
                self.figure.draw_artist(artist)
            yield np.asarray(canvas.buffer_rgba())
