"""Text from files shown safely on a terminal: control characters (C0, DEL, C1) written as
escapes, so that a name, a key or a CSV header cannot move the cursor, retitle or clear the
user's terminal (ESC, CSI U+009B, BEL ...)."""
import io
import re

_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f]")
_LAYOUT = re.compile("[\x00-\x08\x0b-\x0c\x0e-\x1f\x7f-\x9f]")  # all but \t, \n and \r
_NAMED = {"\t": "\\t", "\n": "\\n", "\r": "\\r"}


def _escape(match):
    character = match.group()
    return _NAMED.get(character) or (f"\\x{ord(character):02x}")


def shown(text):
    """``text`` on one line with every control character as an escape (\\x1b, \\x9b, \\n)."""
    return _CONTROL.sub(_escape, str(text))


def shown_lines(text):
    """``text`` with its line breaks and tabs kept and every other control character escaped."""
    return _LAYOUT.sub(_escape, str(text))


class EscapingStream(io.TextIOBase):
    """A text stream that writes to ``stream`` with every control character escaped but line
    breaks, tabs and carriage returns (a progress line redrawn in place). The command line's
    last line of defence: its messages escape what they quote themselves."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text):
        self.stream.write(shown_lines(text))
        return len(text)

    def writable(self):
        return True

    def flush(self):
        self.stream.flush()

    def isatty(self):
        return self.stream.isatty()

    def fileno(self):
        return self.stream.fileno()

    @property
    def encoding(self):
        return self.stream.encoding
