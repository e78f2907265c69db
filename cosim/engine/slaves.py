"""fmpy's co-simulation slaves, their FMI functions' ctypes prototypes found once per class.

fmpy's slave finds the argument and result types of every FMI function from its Python methods'
signatures (``inspect.signature``) each time one is made: 2 ms for an FMI 2.0 slave and 5 ms for
an FMI 3.0 one, at every run's start, more than the FMU's own instantiation. The prototypes
depend on the class alone, so the first slave of a class finds them as fmpy does and later ones
take them over. Everything else is fmpy's.
"""
from fmpy import fmi2, fmi3


class _Prototyped:
    """Before fmpy's slave class: its ``_loadFunctions`` done by fmpy once per class."""

    def _loadFunctions(self):
        prototypes = type(self).__dict__.get("_prototypes")
        if prototypes is None:
            super()._loadFunctions()
            type(self)._prototypes = {name: (function.argnames, function.argtypes, function.restype)
                                      for name, function in self._functions.items()}
            return
        for name, (argnames, argtypes, restype) in prototypes.items():
            function = getattr(self.dll, name)  # an AttributeError for a function missing, as in fmpy
            function.argnames, function.argtypes, function.restype = argnames, argtypes, restype
            self._functions[name] = function


# fmpy takes the FMI version's prefix of the functions from the class's name: FMU2..., FMU3...
class FMU2Slave(_Prototyped, fmi2.FMU2Slave):
    """fmpy's ``FMU2Slave``."""


class FMU3Slave(_Prototyped, fmi3.FMU3Slave):
    """fmpy's ``FMU3Slave``."""
