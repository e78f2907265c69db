"""The emulator's log lines, off the loop that serves the protocol and runs the crane's clock and
watchdog: a bounded queue, written to stderr by a thread of its own. A stderr that nobody reads
(a full pipe, a terminal stopped with Ctrl-S) then stops that thread, never the loop; what a full
queue drops is counted, and said once the queue has room again (testbed/c/crane_testbed.c does
the same with its threads' messages)."""
import logging
import queue
import threading

#: log lines the queue holds; beyond them, lines are dropped and counted
CAPACITY = 64


class Notes(logging.Handler):
    """A logging handler that never blocks its caller: each record, formatted, goes into a queue of
    ``capacity`` lines that a daemon thread writes to ``stream``; ``dropped`` counts the lines a
    full queue refused."""

    def __init__(self, stream, capacity=CAPACITY, format="%(message)s"):
        super().__init__()
        self.setFormatter(logging.Formatter(format))
        self.stream = stream
        self.lines = queue.Queue(capacity)
        self.dropped = 0
        self._said = 0  # of the dropped lines, those said so far
        self._writer = threading.Thread(target=self._write, name="crane-testbed notes", daemon=True)
        self._writer.start()

    def emit(self, record):
        try:
            self.lines.put_nowait(self.format(record))
        except queue.Full:
            self.dropped += 1

    def _write(self):
        while (line := self.lines.get()) is not None:
            if self.dropped > self._said:  # read by this thread alone; a count a line late is no matter
                line = (f"{self.dropped - self._said} log lines were dropped: their queue of "
                        f"{self.lines.maxsize} was full (stderr was not read)\n{line}")
                self._said = self.dropped
            try:
                self.stream.write(line + "\n")
                self.stream.flush()
            except (OSError, ValueError):  # a closed stderr: nothing more to say
                return

    def close(self, wait=1.0):
        """Let the writer finish what is queued, waiting at most ``wait`` [s]: a writer blocked on a
        stderr nobody reads is left behind (a daemon, it does not keep the process alive)."""
        try:
            self.lines.put(None, timeout=wait)
        except queue.Full:
            pass
        self._writer.join(wait)
        super().close()
