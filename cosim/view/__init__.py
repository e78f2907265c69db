"""Seeing the crane: a run's rows drawn as the cart, the rope and the load.

``runs`` reads a run folder (results.csv and how the run was made), ``scene`` draws one or more
runs as stacked lanes, ``animate`` writes a GIF or MP4 of them, ``watch`` follows a run that is
being written, in a window of its own.

It may use ``cosim.paper`` (the metric roles) and what lies below it.
"""
