"""The shared FMI plumbing of the project's FMUs.

Runtime (packed into every FMU): ``units`` and ``variables`` (what a model declares) and
``model`` (the pythonfmu slave base class that validates every call). Build time only:
``model_description`` (completes pythonfmu's XML), ``native`` (the status layer) and
``build`` (assembles an FMU). The runtime modules import each other relatively only, so the
build can pack them under a name unique to each FMU (pythonfmu issue 228).
"""
