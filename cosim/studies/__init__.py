"""Studies over many runs: ``study`` (the runs on worker processes or Dask, their table and
provenance), ``sweep`` (a grid), ``montecarlo`` (sampled uncertainty), ``tune`` (gains under
constraints), ``identify`` (a plant's parameters fitted to a recording). A new study goes here.

It may use ``cosim.paper`` and what lies below it.
"""
