"""Misbehaving: steps like any model until t >= ``at``, then ends its process, never returns
or raises, in one of the ways a bug of a model's can (tests/test_separate_process.py runs it in a worker
process of its own, whose host must outlive it)."""
import ctypes
import os
import sys
import time

from fmu_framework import model
from fmu_framework.variables import Variable

WAYS = ("abort", "segfault", "exit", "hang", "raise", "none")


class Misbehaving(model.Model):
    """``y`` follows time; from ``at`` on, a step does what ``how`` names."""

    description = "Steps like any model until t >= at, then aborts, segfaults, exits, hangs or raises (a test model)"
    SNAPSHOT = ("time",)
    VARIABLES = (
        Variable("y", "output", "the end of the last completed step", 0.0, "s"),
        Variable("at", "parameter", "the time from which a step misbehaves", 0.01, "s", 0.0, 1e9),
        Variable("how", "parameter", "what a step does from then on", "abort", "", kind="Enumeration", items=WAYS),
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0  # [s] the end of the last step

    def step(self, current_time, step_size):
        if current_time >= self.at and self.how != "none":
            if self.how == "abort":
                os.abort()
            elif self.how == "segfault":
                ctypes.string_at(0)
            elif self.how == "exit":
                sys.exit(3)
            elif self.how == "raise":
                self.log_status(f"Misbehaving '{self.instance_name}': about to raise at t = {current_time:g} s",
                                "warning")
                raise RuntimeError(f"a bug of the model's at t = {current_time:g} s")
            else:
                while True:
                    time.sleep(1.0)
        self.time = current_time + step_size

    def compute_outputs(self):
        self.y = self.time
