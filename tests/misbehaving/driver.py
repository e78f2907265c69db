"""A Python host (fmpy) that steps the Misbehaving FMU four times from t = 0 in 5 ms steps, set to
misbehave as its arguments say, and lives on: it prints whether the status layer took the model
object from this process's Python ("handed over: ..."), each step's outcome and y after it, fmpy's
log of every message, then frees the instance and prints "alive" and its pid.

    python driver.py FOLDER GUID HOW_VR HOW Y_VR [FMI]

FMI is 2 (the default) or 3: the FMU's version, and fmpy's class for it.
"""
import os
import sys

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

folder, guid, how_vr, how, y_vr = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
fmi3 = sys.argv[6:] == ["3"]
slave = (FMU3Slave if fmi3 else FMU2Slave)(guid=guid, unzipDirectory=folder, modelIdentifier="Misbehaving",
                                          instanceName="m")
slave.instantiate(loggingOn=True)
made = [module.Model._made for name, module in sys.modules.items() if name.endswith("fmu_framework.model")]
print("handed over:", bool(made) and not made[0], flush=True)
if fmi3:
    slave.setInt64([how_vr], [how])
    slave.enterInitializationMode(startTime=0.0)
else:
    slave.setInteger([how_vr], [how])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
slave.exitInitializationMode()
for k in range(4):
    try:
        slave.doStep(k * 0.005, 0.005)
        print("step", k, "ok", flush=True)
        print("y", k, (slave.getFloat64 if fmi3 else slave.getReal)([y_vr])[0], flush=True)
    except FMICallException as failure:
        print("step", k, "status", failure.status, flush=True)
slave.freeInstance()
print("alive", os.getpid(), flush=True)
