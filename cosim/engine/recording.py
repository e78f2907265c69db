"""Results streamed to CSV while a run goes: every row is on disk once it is computed.

Numbers are written as numbers (a Boolean as 1 or 0, an Integer or Enumeration as its integer,
a Real in full precision), texts quoted; the header names the columns.
"""
import csv

import numpy as np


class CsvRecorder:
    """Writes ``time`` and the given columns; use as ``recorder(time, values)``.

    Each row is flushed, so a run that stops (an FMU error, Ctrl-C, a crash of the process)
    keeps every row before it.
    """

    def __init__(self, path, columns):
        self.path = path
        self.file = open(path, "w", newline="")
        csv.writer(self.file).writerow(["time", *columns])
        self.writer = csv.writer(self.file, quoting=csv.QUOTE_NONNUMERIC)  # numbers bare, texts quoted
        self.file.flush()
        self.rows = 0

    def __call__(self, time, values):
        self.writer.writerow([time, *(int(value) if isinstance(value, bool) else value for value in values)])
        self.file.flush()
        self.rows += 1

    def written(self):
        """The rows on disk (an interrupt can land between a row's write and the count of rows)."""
        self.file.flush()
        with open(self.path, "rb") as file:
            return sum(chunk.count(b"\n") for chunk in iter(lambda: file.read(1 << 20), b"")) - 1

    def close(self):
        self.file.close()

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
