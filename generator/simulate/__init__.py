"""Simulated flight from prescribed limb motion (``spacegen simulate``).

- :mod:`~generator.simulate.motion`: motion files and their splines;
- :mod:`~generator.simulate.flight`: the flight through the generated C integrators;
- :mod:`~generator.simulate.output`: the trajectory CSV and plot;
- :mod:`~generator.simulate.integrators`: limb samples per step and numpy versions of the methods.
"""

from generator.simulate.flight import (
    COLUMNS,
    Trajectory,
    momentum_drift,
    parameter_verdict,
    parse_pose,
    parse_twist,
    same_model,
    simulate,
    simulate_many,
)
from generator.simulate.motion import Motion, motion_from_arrays, read_motion
from generator.simulate.output import plot, write_csv

__all__ = ["COLUMNS", "Motion", "Trajectory", "momentum_drift", "motion_from_arrays", "parameter_verdict", "parse_pose",
           "parse_twist", "plot", "read_motion", "same_model", "simulate", "simulate_many", "write_csv"]
