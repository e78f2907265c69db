"""The master, which knows FMI and not cranes: ``master`` steps the FMUs a system names,
``loading`` loads and checks them, ``wiring`` connects their ports, ``exchange`` moves the values,
``signals`` and ``transformations`` act on inputs and connections, ``realtime`` paces a run,
``recording`` streams its rows, ``scratch`` keeps the extracted FMUs.

It may use ``cosim.system`` only: nothing of the paper, of ``crane/`` or of an FMU package.
"""
