"""Archives from someone else (an .ssp, an .fmu) opened as data.

Before anything is extracted or read, an archive is refused when it holds more members than the
limit archive-members, declares more bytes than archive-bytes, names a member that would be
written outside its folder, or holds members whose data overlap (a "zip bomb" of overlapping
entries expands a few kilobytes into gigabytes, each member quoting the next one's header) or
whose local header is not the one its central directory entry describes. While extracting, each
member is streamed and the bytes written are counted against archive-bytes, since a member's
declared size is only what the archive says.
"""
import struct
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from .. import limits
from ..system import ConfigurationError
from ..text import shown

_LOCAL_HEADER = b"PK\x03\x04"
_LOCAL_HEADER_SIZE = 30  # bytes before the name and the extra field (APPNOTE 4.3.7)
_CHUNK = 1 << 20  # [bytes] read from a member at a time
#: what a damaged or unusual archive raises: bad CRCs and headers, deflate errors, encryption,
#: truncation, undecodable names, members that clash with folders or are too long, offsets out of
#: the file (a ConfigurationError is a ValueError too: catch it first)
DAMAGED = (zipfile.BadZipFile, zlib.error, OSError, EOFError, RuntimeError, NotImplementedError, UnicodeDecodeError,
           ValueError)


def climbing_member(names):
    """The first archive member name that would be written outside the extraction folder
    (absolute, with "..", a drive or a backslash), or None."""
    for member in names:
        pure = PurePosixPath(member)
        if pure.is_absolute() or ".." in pure.parts or ":" in member or "\\" in member:
            return member
    return None


def check(archive, what):
    """Refuse the open ``zipfile.ZipFile`` ``archive`` (``what`` names it in messages) before
    anything of it is read: the limits archive-members and archive-bytes (as declared), members
    that climb out, members whose data overlap or whose local header does not match."""
    infos = archive.infolist()
    limits.check("archive-members", len(infos), what)
    limits.check("archive-bytes", sum(info.file_size for info in infos), f"{what} (as its members declare)")
    member = climbing_member(info.filename for info in infos)
    if member is not None:
        raise ConfigurationError([f"{what}: member '{shown(member)}' would be written outside the extraction folder; "
                                  "the archive is refused"])
    spans = sorted((_span(archive, info, what), f"member '{shown(info.filename)}'") for info in infos)
    spans.append(((archive.start_dir, archive.start_dir), "the central directory"))
    for ((_, end), name), ((start, _), next_name) in zip(spans, spans[1:]):
        if start < end:
            raise ConfigurationError([f"{what}: {name} and {next_name} overlap (bytes {start:,} to {end:,}); each "
                                      "member's data must be its own, the archive is refused"])


def _span(archive, info, what):
    """[first, end) bytes of a member in the file: its local header, name, extra field and data."""
    archive.fp.seek(info.header_offset)
    header = archive.fp.read(_LOCAL_HEADER_SIZE)
    if len(header) < _LOCAL_HEADER_SIZE or header[:4] != _LOCAL_HEADER:
        raise ConfigurationError([f"{what}: member '{shown(info.filename)}': its central directory entry points to "
                                  f"byte {info.header_offset:,}, where no local header is; the archive is refused"])
    name_length, extra_length = struct.unpack("<HH", header[26:30])
    name = archive.fp.read(name_length)
    if name != info.orig_filename.encode("utf-8" if info.flag_bits & 0x800 else "cp437", errors="replace"):
        raise ConfigurationError([f"{what}: member '{shown(info.filename)}': its local header names "
                                  f"'{shown(name.decode('cp437'))}'; the central directory and the local headers "
                                  "must agree, the archive is refused"])
    start = info.header_offset + _LOCAL_HEADER_SIZE + name_length + extra_length
    return info.header_offset, start + info.compress_size


def read_member(archive, name, what):
    """The bytes of the member ``name`` of a checked archive, at most archive-bytes of them."""
    parts = []
    with archive.open(name) as source:
        _copy(source, parts.append, 0, f"{what}: member '{shown(name)}'")
    return b"".join(parts)


def _copy(source, write, before, what):
    """Write an open member's bytes with ``write``, ``before`` bytes of its archive already
    extracted; returns the archive's bytes extracted with these."""
    total = before
    while chunk := source.read(_CHUNK):
        total += len(chunk)
        limits.check("archive-bytes", total, what)  # before the chunk is kept: a bomb never lands
        write(chunk)
    return total


def extract(path, folder, kind):
    """Extract the archive at ``path`` (``kind``: "SSP archive", "FMU") into the empty ``folder``
    [path], refusing it by the checks of ``check`` and when its members expand beyond
    archive-bytes; returns ``folder``."""
    root = Path(folder).resolve()
    what = f"{path}"
    try:
        with zipfile.ZipFile(path) as archive:
            check(archive, what)
            total = 0
            for info in archive.infolist():
                if not info.filename:  # no file can have it
                    raise ConfigurationError([f"{what}: not a readable {kind}: a member has an empty name"])
                target = root / PurePosixPath(info.filename)
                if not target.resolve().is_relative_to(root):
                    raise ConfigurationError([f"{what}: member '{shown(info.filename)}' would be written outside the "
                                              "extraction folder; the archive is refused"])
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(info) as source, open(target, "wb") as out:
                    total = _copy(source, out.write, total, f"{what} (extracting '{shown(info.filename)}')")
    except ConfigurationError:  # a ValueError, as some of the damaged archive's are
        raise
    except DAMAGED as error:
        raise ConfigurationError([f"{what}: not a readable {kind}: {shown(error)}"]) from None
    return folder
