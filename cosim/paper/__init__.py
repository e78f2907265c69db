"""The paper's measures of a run: ``metrics`` (Table 1 and the settling time), ``plots``,
``runner`` (a run with its results.csv, metrics.json and plot), ``project_fmus`` (the project's
own FMUs, built on first use) and ``scenarios/`` (every scenario of the paper, as data).

Add a metric here without touching the engine. It may use ``cosim.engine``, ``cosim.ssp``,
``cosim.swap`` and ``cosim.system``.
"""
