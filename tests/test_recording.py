"""results.csv as the recorder writes it, and the table it keeps of the same rows
(cosim/engine/recording.py): what the runner computes the metrics and draws the figure from
is what reading the file back gives."""
import array

import numpy as np

from cosim.engine import recording
from cosim.engine.recording import CsvRecorder


def test_the_rows_kept_are_the_rows_read_back_from_the_file(tmp_path):
    """Blocks of rows as the compiled core gives them, with a row given alone after them (a run
    that an FMU ends early): Reals of every magnitude, Integers and Booleans."""
    path = tmp_path / "results.csv"
    rng = np.random.default_rng(3)
    with CsvRecorder(path, ["a.x", "a.n", "a.on"]) as recorder:
        for block in range(3):
            rows = np.column_stack([np.arange(5) * 0.1 + block, rng.normal(size=5) * 10.0 ** rng.integers(-300, 300, 5),
                                    rng.integers(-5, 5, 5), rng.integers(0, 2, 5)]).astype(float)
            recorder.write_rows(memoryview(array.array("d", rows.ravel())), 4, ("Real", "Integer", "Boolean"))
        recorder(9.9, [1 / 3, 7, True])
    kept, read = recorder.table(), recording.read(path)
    assert list(kept) == list(read) == ["time", "a.x", "a.n", "a.on"]
    for name in read:
        assert np.ascontiguousarray(kept[name]).tobytes() == read[name].tobytes(), name
    assert len(read["time"]) == 16


def test_a_table_with_texts_is_not_kept_and_is_read_from_the_file(tmp_path):
    path = tmp_path / "results.csv"
    with CsvRecorder(path, ["a.x", "a.label"]) as recorder:
        recorder(0.0, [1.5, "one, \"quoted\""])
        recorder(0.1, [2.5, "two"])
    assert recorder.table() is None
    read = recording.read(path)
    assert list(read["a.label"]) == ["one, \"quoted\"", "two"] and list(read["a.x"]) == [1.5, 2.5]
