"""A system packed as one FMU: ``container`` (``crane-cosim export-fmu``, with
fmu-manipulation-toolbox's container) and ``units`` (the units it writes into the container's
modelDescription).

It may use ``cosim.paper`` and what lies below it.
"""
