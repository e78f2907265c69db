"""The SI units the FMUs declare, as UnitDefinitions data (the same in FMI 2.0 and 3.0)."""
import math

DEGREE = 180.0 / math.pi

#: unit name -> (SI base-unit exponents, display units as (name, factor))
UNITS = {
    "1": ({}, ()),
    "s": ({"s": 1}, ()),
    "Hz": ({"s": -1}, ()),
    "m": ({"m": 1}, (("mm", 1000.0),)),
    "m/s": ({"m": 1, "s": -1}, ()),
    "m/s2": ({"m": 1, "s": -2}, ()),
    "rad": ({"rad": 1}, (("deg", DEGREE),)),
    "rad/s": ({"rad": 1, "s": -1}, (("deg/s", DEGREE),)),
    "rad/s2": ({"rad": 1, "s": -2}, ()),
    "kg": ({"kg": 1}, ()),
    "N": ({"kg": 1, "m": 1, "s": -2}, ()),
    "N/m": ({"kg": 1, "s": -2}, ()),
    "N.s/m": ({"kg": 1, "s": -1}, ()),
    "N.s2/m2": ({"kg": 1, "m": -1}, ()),
    "kg2/s": ({"kg": 2, "s": -1}, ()),
    "1/s3": ({"s": -3}, ()),
}

#: the display unit a tool should show by default, where SI is awkward to read
PREFERRED_DISPLAY = {"rad": "deg", "rad/s": "deg/s"}

#: the unit of the time derivative of a state in each unit (model exchange's der(...) variables)
DERIVATIVE_UNIT = {"m": "m/s", "m/s": "m/s2", "rad": "rad/s", "rad/s": "rad/s2"}
