"""Removing the build machine's folders from the ELF files a self-contained FMU packs (packing.py).

A CPython installed under a user's home (pyenv: ``~/.pyenv/versions/3.X.Y``) names that folder in
what a self-contained FMU packs, twice: as the RUNPATH of libpython and of every extension module
(the loader's first place to look for what they need), and as the installation prefix compiled
into libpython (getpath's fallback where the interpreter is given no home). The packed runtime
uses neither: the status layer preloads the libraries an extension module needs, and the starter
gives the interpreter its home. Both are removed here, so that an FMU does not tell who built it
where, and a target machine that has the same folder does not load its libraries from there.
"""
import struct

import numpy as np
from elftools.elf.constants import SH_FLAGS
from elftools.elf.elffile import ELFFile
from elftools.elf.gnuversions import GNUVerDefSection, GNUVerNeedSection

#: the dynamic tags whose value is an offset into .dynstr
_STRING_TAGS = ("DT_NEEDED", "DT_SONAME", "DT_RPATH", "DT_RUNPATH", "DT_AUXILIARY", "DT_FILTER", "DT_CONFIG",
                "DT_DEPAUDIT", "DT_AUDIT")
#: DT_RPATH and DT_RUNPATH by number, as they stand in the dynamic section
_SEARCH_TAGS = {15: "DT_RPATH", 29: "DT_RUNPATH"}
_DYN = struct.Struct("<qQ")  # Elf64_Dyn: d_tag, d_val
_RELA = np.dtype([("offset", "<u8"), ("info", "<u8"), ("addend", "<i8")])  # Elf64_Rela
_R_X86_64_RELATIVE = 8


class ScrubError(RuntimeError):
    """A file cannot be rewritten safely; the message says which and why."""


def _elf(path, stream):
    elf = ELFFile(stream)
    if elf.elfclass != 64 or not elf.little_endian or elf["e_machine"] != "EM_X86_64":
        raise ScrubError(f"{path.name} is not a 64-bit x86-64 ELF file, the only kind whose folders are removed here")
    return elf


def _references(elf):
    """[(what, offset in .dynstr, text)] of every string the loader reads from .dynstr."""
    found = []
    dynamic = elf.get_section_by_name(".dynamic")
    for tag in dynamic.iter_tags() if dynamic else ():
        if tag.entry.d_tag in _STRING_TAGS:
            found.append((tag.entry.d_tag, tag.entry.d_val, getattr(tag, tag.entry.d_tag[3:].lower(), None)))
    symbols = elf.get_section_by_name(".dynsym")
    for symbol in symbols.iter_symbols() if symbols else ():
        found.append(("symbol", symbol.entry.st_name, symbol.name))
    for section in elf.iter_sections():
        if isinstance(section, GNUVerNeedSection):
            for needed, auxiliaries in section.iter_versions():
                found.append(("version file", needed.entry.vn_file, needed.name))
                found += [("version", auxiliary.entry.vna_name, auxiliary.name) for auxiliary in auxiliaries]
        elif isinstance(section, GNUVerDefSection):
            for _, auxiliaries in section.iter_versions():
                found += [("version", auxiliary.entry.vda_name, auxiliary.name) for auxiliary in auxiliaries]
    return found


def without_runpath(path):
    """Remove DT_RUNPATH and DT_RPATH, and the folders they name, from the ELF file ``path``
    (rewritten in place); returns the folders removed.

    The dynamic section's other entries move up over them, as ``patchelf --remove-rpath`` does,
    and the folders' text in .dynstr is overwritten with NULs, but for any tail of it that
    another name shares (the linker merges a string into the end of a longer one)."""
    data = bytearray(path.read_bytes())
    with open(path, "rb") as stream:
        elf = _elf(path, stream)
        dynamic, strings = elf.get_section_by_name(".dynamic"), elf.get_section_by_name(".dynstr")
        if dynamic is None:
            return []  # linked statically: the loader searches nothing for it
        before = _references(elf)
    start, count = dynamic["sh_offset"], dynamic["sh_size"] // _DYN.size
    entries = [bytes(data[start + n * _DYN.size:start + (n + 1) * _DYN.size]) for n in range(count)]
    search = [_DYN.unpack(entry)[1] for entry in entries if _DYN.unpack(entry)[0] in _SEARCH_TAGS]
    if not search:
        return []
    kept = [entry for entry in entries if _DYN.unpack(entry)[0] not in _SEARCH_TAGS]
    data[start:start + count * _DYN.size] = b"".join(kept) + bytes(_DYN.size * (count - len(kept)))  # DT_NULL
    shared = {offset for what, offset, _ in before if what not in _SEARCH_TAGS.values()}
    removed = []
    for offset in search:
        begin = strings["sh_offset"] + offset
        end = data.index(0, begin)
        removed.append(data[begin:end].decode(errors="replace"))
        end = min([strings["sh_offset"] + other for other in shared if offset <= other < offset + end - begin] + [end])
        data[begin:end] = bytes(end - begin)
    path.write_bytes(data)
    with open(path, "rb") as stream:
        after = _references(_elf(path, stream))
    if after != [reference for reference in before if reference[0] not in _SEARCH_TAGS.values()]:
        raise ScrubError(f"removing the RUNPATH {', '.join(removed)} of {path.name} changed its other names")
    return removed


def _pointed_at(elf, data):
    """The addresses the code of ``elf`` takes RIP-relative (``lea disp32(%rip)``, whose
    displacement ends the instruction) and the targets of its relocated pointers: every place
    that can name a string, read generously (any 4 bytes of code are taken as a displacement)."""
    targets = []
    for section in elf.iter_sections():
        if section["sh_flags"] & SH_FLAGS.SHF_EXECINSTR and section["sh_type"] == "SHT_PROGBITS":
            code = np.frombuffer(data, np.uint8, section["sh_size"], section["sh_offset"]).astype(np.uint32)
            if len(code) >= 4:
                displacement = (code[:-3] | code[1:-2] << 8 | code[2:-1] << 16 | code[3:] << 24).view(np.int32)
                targets.append(section["sh_addr"] + np.arange(len(code) - 3) + 4 + displacement.astype(np.int64))
        elif section["sh_type"] == "SHT_RELA":
            table = np.frombuffer(data, _RELA, section["sh_size"] // _RELA.itemsize, section["sh_offset"])
            targets.append(table["addend"][(table["info"] & 0xFFFFFFFF) == _R_X86_64_RELATIVE])
        elif section["sh_type"] in ("SHT_REL", "SHT_RELR"):
            raise ScrubError(f"{elf.stream.name}: its relocations ({section.name}) are not read here")
    return np.concatenate(targets) if targets else np.zeros(0, np.int64)


def without_prefix(path, prefix):
    """Overwrite the installation ``prefix`` compiled into the library ``path`` (libpython:
    configure's --prefix, getpath's fallback) with slashes, but for its last folder's name
    (rewritten in place); returns how many copies were overwritten.

    The linker may have merged another string into the end of this one (libpython 3.11's
    version "3.11.7" is the end of "/root/.pyenv/versions/3.11.7"), so the last name is kept,
    and a prefix that code or a pointer names anywhere else inside it is refused."""
    data = bytearray(path.read_bytes())
    name = prefix.encode()
    head = len(name) - len(name.rpartition(b"/")[2])  # up to and with the last slash
    with open(path, "rb") as stream:
        elf = _elf(path, stream)
        targets = _pointed_at(elf, data)
        constants = elf.get_section_by_name(".rodata")
    low, high = constants["sh_offset"], constants["sh_offset"] + constants["sh_size"]
    places = []  # where the prefix is a whole string: at the section's start or after a NUL
    at = data.find(name + b"\0", low, high)
    while at != -1:
        if at == low or data[at - 1] == 0:
            places.append(at)
        at = data.find(name + b"\0", at + 1, high)
    for place in places:
        address = constants["sh_addr"] + place - constants["sh_offset"]
        inside = targets[(targets > address) & (targets < address + head)]
        if len(inside):
            raise ScrubError(f"{path.name}: its code names {hex(int(inside[0]))}, inside the prefix {prefix} compiled "
                             f"at {hex(address)}; overwriting it would change another string")
        data[place:place + head] = b"/" * head
    path.write_bytes(data)
    return len(places)
