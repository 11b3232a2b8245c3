"""Execution level of the NPS Phoenix (Marco & Healey, AUV '96, section 3).

The 10 Hz servo level: the model-based predictor (eqs 4, 5) with the sonar
fix update (eqs 22-24), the sliding-mode pose controller (eqs 8-18), the
voltage allocation (eq 6), a depth hold on the vertical thrusters and a
watchdog. ``level.ExecutionLevel`` ties them together; ``service.py`` (the
lead's) puts it on the message bus.
"""

from execution.params import (ControlParams, ExecutionParams, ParamsError,
                              VehicleParams, load_params)
from execution.errors import ExecutionError, ExecutionInputError

__all__ = [
    "ControlParams", "ExecutionParams", "ParamsError", "VehicleParams",
    "load_params", "ExecutionError", "ExecutionInputError",
]
