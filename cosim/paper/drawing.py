"""plot.png drawn in a process of its own, started as ``crane-cosim run`` starts: matplotlib's
import (0.4 to 0.7 s, more than a 20 s crane run itself) goes on beside the run, on another core,
and only the drawing is left when the run ends. Where no process can be started, the figure is
drawn here. (A process that draws many figures, the report's, imports matplotlib once itself.)

    python -m cosim.paper.drawing    # what a Drawer starts: it reads one job from stdin
"""
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

from . import plots


class Drawer:
    """A process that imports matplotlib when it is made and draws one run's figure
    (``plots.run_plot``) when ``draw`` gives it the run's results."""

    def __init__(self):
        root = str(Path(__file__).resolve().parents[2])  # where cosim is, installed or not
        environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}
        self._said = tempfile.TemporaryFile()  # its stderr: a file, which never fills up as a pipe can
        try:
            self._process = subprocess.Popen([sys.executable, "-m", __name__], stdin=subprocess.PIPE,
                                             stdout=subprocess.DEVNULL, stderr=self._said, env=environment)
        except OSError:
            self._process = None

    def draw(self, results, roles, name, description, path, types=None):
        """``plots.run_plot`` of these in the process; RuntimeError with what it said if it failed."""
        job = (results, roles, name, description, path, types)
        if self._process is None:
            plots.run_plot(*job)
            return
        try:
            pickle.dump(job, self._process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._process.stdin.close()
        except (BrokenPipeError, OSError):
            pass  # it has ended: what it said tells why
        code = self._process.wait()
        self._said.seek(0)
        said = self._said.read().decode(errors="replace")
        self._said.close()
        if code != 0:
            raise RuntimeError(f"the figure {path} could not be drawn (the drawing process ended with {code}): "
                               f"{said.strip() or 'it said nothing'}")
        sys.stderr.write(said)  # matplotlib's warnings, as a figure drawn here would give them

    def cancel(self):
        """End the process without a figure (the run failed); nothing once it has drawn."""
        if self._process is not None and self._process.returncode is None:
            self._process.kill()
            self._process.wait()
            self._process.stdin.close()
        self._said.close()


def main():
    from matplotlib import figure  # noqa: F401 -- the import, while the run goes
    job = pickle.load(sys.stdin.buffer)
    try:
        plots.run_plot(*job)
    except Exception as error:  # said to the runner, which raises it as the run's
        print(f"{type(error).__name__}: {error}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
