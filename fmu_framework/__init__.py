"""The shared FMI plumbing of the project's FMUs.

Runtime (packed into every FMU): ``units`` and ``variables`` (what a model declares),
``model`` (the base class of the models, which validates every call) and the slave of the
FMU's FMI version, ``fmi2`` (pythonfmu) or ``fmi3`` (pythonfmu3). Build time only:
``model_description`` (completes pythonfmu's FMI 2.0 XML), ``model_description3`` (writes the
FMI 3.0 XML), ``native`` (the status layers) and ``build`` (assembles an FMU). The runtime modules import each other relatively only, so the
build can pack them under a name unique to each FMU (pythonfmu issue 228).
"""
