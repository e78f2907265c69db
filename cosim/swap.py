"""Swapping a component of a system for any FMI 2.0 co-simulation FMU (a vendor's plant, a
hardware-in-the-loop bridge), with a map file for FMUs that speak their own names."""
from pathlib import Path

from .master import Master
from .system import ConfigurationError


def swap(system, component, fmu_path, mapping=None, base_dir="."):
    """Replace the FMU of ``component`` in ``system`` (in place).

    The wiring is fixed first with the original FMUs, so that a system which relies on the
    same-name rule keeps exactly its connections; the master then checks the new FMU against
    them, through ``mapping`` (a ``cosim.mapping.Mapping``) where given.
    """
    if component not in system.components:
        raise ConfigurationError([f"--swap {component}=...: no component {component!r}; "
                                  f"the components are {', '.join(system.components)}"])
    if not Path(fmu_path).is_file():
        raise ConfigurationError([f"--swap {component}={fmu_path}: the FMU file does not exist"])
    if not system.connections:
        system.connections = list(Master(system, base_dir=base_dir).connections)
    system.components[component].source = str(fmu_path)
    system.components[component].mapping = mapping
    return system
