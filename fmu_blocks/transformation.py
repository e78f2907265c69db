"""LinearTransformation: y = factor u + offset, the conversion of one value between two FMUs.

A closed loop packed as one FMU links its FMUs' ports directly; where a map file or the FMUs'
declared units make a value differ between the two ends of a connection (a vendor plant in mm
and deg), the value passes through one of these, as SSP's ssc:LinearTransformation would
convert it.
"""
from fmu_framework import model
from fmu_framework.variables import Variable


class LinearTransformation(model.Model):
    """y = factor u + offset, with direct feed-through."""

    description = "Linear transformation y = factor u + offset of one value, as SSP's ssc:LinearTransformation"
    VARIABLES = (
        Variable("u", "input", "value in the unit of the connection's start", 0.0, "1"),
        Variable("y", "output", "factor u + offset, in the unit of the connection's end", 0.0, "1",
                 depends_on=("u",)),
        Variable("factor", "parameter", "factor of the transformation", 1.0, "1", -1e12, 1e12),
        Variable("offset", "parameter", "offset of the transformation", 0.0, "1", -1e12, 1e12),
    )

    def compute_outputs(self):
        self.y = self.factor * self.u + self.offset
