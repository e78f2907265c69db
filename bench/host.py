"""What the benchmarks say about the machine they measured on."""
import os
import platform
from pathlib import Path


def cpu():
    """The processor's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe():
    """"<cpu>, <n> cores, Python <version>"."""
    return f"{cpu()}, {os.cpu_count()} cores, Python {platform.python_version()}"
