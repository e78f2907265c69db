"""A general FMI 2.0 co-simulation master, and the paper's crane scenarios as data.

Modules by concern: ``system`` (the description of a system: components, connections,
parameters, signals), ``signals`` (inputs no FMU produces), ``scenario`` (scenario files),
``ssp`` (SSP 1.0 reading and writing), ``master`` (stepping the FMUs), ``recording`` (results
streamed to CSV), ``metrics``, ``plots``, ``report`` and ``cli`` (the ``crane-cosim`` command).
The master knows nothing about cranes: it steps the FMUs a system names.
"""
