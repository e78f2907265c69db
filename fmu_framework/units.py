"""The SI units the FMUs declare, as FMI 2.0 UnitDefinitions data."""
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
