"""Limits on what a file from someone else can make crane-cosim do: how much an archive may
expand to, how large a system, a CSV or a recording may be, how many steps one evaluation of
``identify`` may take. Each is a default a user raises for a file they trust, with
``crane-cosim --limit NAME=VALUE`` or the environment variable ``CRANE_COSIM_LIMITS``
("NAME=VALUE,NAME=VALUE"), which worker processes inherit. docs/security.md lists them.
"""
import os

from .system import ConfigurationError

VARIABLE = "CRANE_COSIM_LIMITS"
#: name: (default, what it counts)
DEFAULTS = {
    "archive-bytes": (2 * 1024 ** 3, "bytes extracted from one archive (an SSP or an FMU)"),
    "archive-members": (10_000, "files in one archive"),
    "components": (1_000, "components of one system"),
    "connections": (100_000, "connections of one system (its bindings included)"),
    "csv-rows": (10_000_000, "rows of one CSV signal or recording"),
    "csv-columns": (10_000, "columns of one CSV signal or recording"),
    "evaluation-steps": (10_000_000, "steps of one simulation that identify runs per evaluation"),
}


def parse(text, where=VARIABLE):
    """{name: value} of "NAME=VALUE,..." (a VALUE may be written 2e9); raises
    ConfigurationError naming ``where`` and the entry."""
    found = {}
    for entry in filter(None, (part.strip() for part in text.split(","))):
        name, sep, value = entry.partition("=")
        name = name.strip()
        if name not in DEFAULTS:
            raise ConfigurationError([f"{where}: {entry!r}: no limit is named {name!r}; the limits are "
                                      f"{', '.join(DEFAULTS)}"])
        try:
            number = float(value)
            if not sep or not number.is_integer() or number < 1:
                raise ValueError
        except ValueError:
            raise ConfigurationError([f"{where}: {entry!r}: expected {name}=N, N a whole number >= 1"]) from None
        found[name] = int(number)
    return found


def value(name):
    """The limit ``name`` (a key of DEFAULTS) in force: CRANE_COSIM_LIMITS's, else the default."""
    return parse(os.environ.get(VARIABLE, "")).get(name, DEFAULTS[name][0])


def raise_to(assignments):
    """Set limits for this process and the workers it starts: ``assignments`` are "NAME=VALUE"
    texts (``--limit``), over those of CRANE_COSIM_LIMITS; all are checked before any is set."""
    merged = parse(os.environ.get(VARIABLE, ""))  # checked here, before a run, even with no --limit
    for text in assignments:
        merged.update(parse(text, "--limit"))
    if merged:
        os.environ[VARIABLE] = ",".join(f"{name}={number}" for name, number in merged.items())


def check(name, count, what):
    """Refuse ``what`` (a file, an archive, naming where) when ``count`` exceeds the limit ``name``."""
    limit = value(name)
    if count > limit:
        raise ConfigurationError([f"{what}: {count:,} {DEFAULTS[name][1]} exceed the limit {name} = {limit:,}; "
                                  f"if you trust the file, raise it: crane-cosim --limit {name}=N"])


def check_system(components, connections, what):
    """Refuse a system (``what`` names it, or its file) of more components or connections than
    the limits components and connections allow: a scenario's or an SSP's, whatever reads it."""
    check("components", components, what)
    check("connections", connections, what)
