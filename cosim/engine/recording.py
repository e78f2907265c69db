"""Results streamed to CSV while a run goes: every row is on disk (written to the operating
system) at most ``FLUSH_EVERY`` of wall-clock time after it is computed, and at once when the run
ends or fails.

Numbers are written as numbers (a Boolean as 1 or 0, an Integer or Enumeration as its integer,
a Real in full precision), texts quoted; the header names the columns.
"""
import collections
import csv
import threading
import types

import numpy as np

#: the longest a computed row waits in the process before it is written [s]: what a SIGKILL of
#: the process, or a crash in an FMU's native code, can lose. (A write and flush per row cost 1
#: to 2 us of every step.)
FLUSH_EVERY = 0.1


class CsvRecorder:
    """Writes ``time`` and the given columns; use as ``recorder(time, values)``.

    A row is formatted at once and queued; a thread writes the queue to the file every
    ``FLUSH_EVERY``, and ``written`` and ``close`` (which the runner calls on any failure) write it
    at once: a run that stops (an FMU error, Ctrl-C) keeps every row before it, a killed process
    loses at most the rows of its last ``FLUSH_EVERY``, however long a step takes.
    """

    def __init__(self, path, columns):
        self.path = path
        self.names = ["time", *columns]
        # what was written, kept for ``table``: blocks of rows (arrays), the rows given one at a
        # time since the last block, None once a text was written
        self._blocks, self._rows = [], []
        self.file = open(path, "w", newline="")
        csv.writer(self.file).writerow(self.names)
        self.file.flush()
        self._queue = collections.deque()  # formatted rows not yet written: append and popleft are atomic
        self._lock = threading.Lock()      # one thread at a time writes the file
        self._error = None
        # numbers bare, texts quoted
        self.writer = csv.writer(types.SimpleNamespace(write=self._queue.append), quoting=csv.QUOTE_NONNUMERIC)
        self.rows = 0
        self._forms = {}  # the format of a block, by the types of its columns and its rows
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_now_and_then, name="results.csv", daemon=True)
        self._flusher.start()

    def __call__(self, time, values):
        if self._error is not None:  # a write failed (the disk is full): the run stops now
            raise self._error
        row = [time, *(int(value) if isinstance(value, bool) else value for value in values)]
        self.writer.writerow(row)
        self.rows += 1
        if self._blocks is not None:
            if any(isinstance(value, str) for value in row):
                self._blocks = self._rows = None  # a table with texts is read from the file
            else:
                self._rows.append(row)

    def write_rows(self, rows, width, kinds):
        """Rows as the compiled core gives them (cosim/engine/core.py): ``rows`` a flat memoryview
        of doubles, ``width`` to a row (the time, then the columns of FMI types ``kinds``), written
        as the csv module writes a row: a Real as its repr, an Integer, Enumeration or Boolean as
        its integer."""
        if self._error is not None:
            raise self._error
        count = len(rows) // width
        form = self._forms.get((kinds, count))
        if form is None:  # one format for the whole block: one % of its values, no tuple per row
            row = ",".join(["%r"] + ["%r" if kind == "Real" else "%d" for kind in kinds]) + "\r\n"
            form = self._forms[kinds, count] = row * count
        self._queue.append(form % tuple(rows.tolist()))
        self.rows += count
        if self._blocks is not None:
            self._keep_rows()
            self._blocks.append(np.array(rows).reshape(count, width))  # a copy: the core reuses its rows

    def _keep_rows(self):
        if self._rows:
            self._blocks.append(np.array(self._rows, dtype=float))
            self._rows = []

    def table(self):
        """What was written as ``read`` would read it back from the file: {name: array of floats},
        the values themselves (a Real's repr reads back to the same float, an Integer or Boolean
        to its integer); None where a column holds texts (then ``read`` the file). The rows are
        kept in memory as they are written, as much as ``read`` would hold, so a long run's
        results are not parsed back from the file: 0.7 s of 400,000 rows of six columns."""
        if self._blocks is None:
            return None
        self._keep_rows()
        table = np.concatenate(self._blocks) if self._blocks else np.empty((0, len(self.names)))
        self._blocks = [table]
        return dict(zip(self.names, table.T))

    def flush(self):
        """Write every queued row to the file; a write that failed, now or before, is raised
        (and then by every later row)."""
        with self._lock:
            if self._error is not None:
                raise self._error
            try:
                while self._queue:  # a row, or a block of rows, at a time: a full disk keeps all it could take
                    self.file.write(self._queue.popleft())
                self.file.flush()
            except OSError as error:
                self._error = error
                raise

    def _flush_now_and_then(self):
        while not self._stop.wait(FLUSH_EVERY):
            try:
                self.flush()
            except OSError:  # the disk is full: the run's own thread raises it at its next row
                return

    def written(self):
        """The rows on disk (an interrupt can land between a row's write and the count of rows;
        after a failed write, those before it)."""
        try:
            self.flush()
        except OSError:
            pass
        with open(self.path, "rb") as file:
            return sum(chunk.count(b"\n") for chunk in iter(lambda: file.read(1 << 20), b"")) - 1

    def close(self):
        self._stop.set()
        self._flusher.join()
        try:
            if self._error is None:  # else a row, flush or written has said it already
                self.flush()
        finally:
            try:
                self.file.close()
            except OSError:  # its buffer was what failed to be written: flush has said so
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read(path):
    """The columns of a results.csv as {name: array}: floats, and texts for a String column.

    numpy's loadtxt where every column is a number: on the 720,001 rows of a one-hour run
    genfromtxt peaks near 1 GB of memory, loadtxt at the size of the table. A file with texts
    is read row by row.
    """
    with open(path, newline="") as file:
        names = next(csv.reader(file))
        first = file.readline()
    if '"' not in first:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return dict(zip(names, table.T))
    with open(path, newline="") as file:
        next(file)
        rows = list(csv.reader(file, quoting=csv.QUOTE_NONNUMERIC))
    columns = list(zip(*rows)) if rows else [() for _ in names]
    return {name: np.array(column, dtype=str if column and isinstance(column[0], str) else float)
            for name, column in zip(names, columns)}
