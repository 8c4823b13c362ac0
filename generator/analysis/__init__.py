"""Kinematic analysis of measured motion with the 4x4 matrices (Legnani and Casolo).

From a uniformly sampled sequence of poses ``M_0i(t)`` (or of marker positions,
fitted to poses) the package computes the velocity and acceleration matrices
``W = M' M^-1`` and ``H = M'' M^-1`` by central differences, the instantaneous
screw axis (ISA) of the relative motion of two bodies from ``L = W/|w|``, the
joint-model tests of the seed paper (revolute: ``eps = max |L - L*|`` and the
mean pitch ``p*``; spherical: the point nearest all ISAs) and the acceleration
centre ``P* = -G^-1 a``.  See docs/math.md and docs/analysis.md.

Units: seconds, metres, radians.  Arrays of poses and matrices have shape
(N, 4, 4), sample index first.  ``W_AB(k)`` is the motion of body B relative to
body A expressed in frame k; ``M_AB = M_0A^-1 M_0B``.

One module per step:

- :mod:`.poses`: pose tables to a :class:`PoseSequence`, and back to CSV;
- :mod:`.markers`: marker trajectories fitted to poses;
- :mod:`.derivatives`: smoothing, ``M'``, ``M''``, then W and H of a body pair;
- :mod:`.isa`: the instantaneous screw axes;
- :mod:`.joints`: the fixed-axis (revolute) and spherical tests;
- :mod:`.centres`: the acceleration centres;
- :mod:`.thresholds`: the thresholds of the ISA and of the verdicts;
- :mod:`.run`: the whole analysis of a file (:func:`analyze_file`);
- :mod:`.report`: the text report, the series CSV and the figure.
"""

from generator.analysis.centres import (
    AccelerationCentre,
    acceleration_centre,
    acceleration_centres,
)
from generator.analysis.derivatives import (
    Motion,
    auto_window,
    pose_derivatives,
    relative_motion,
    relative_poses,
    rigid_twist,
    smooth_poses,
    velocity_acceleration,
)
from generator.analysis.isa import ISA, ISASeries, isa, isa_series
from generator.analysis.joints import (
    FixedAxisTest,
    SphericalTest,
    fixed_axis_test,
    spherical_test,
    used_samples,
)
from generator.analysis.markers import (
    MarkerFit,
    fit_marker_poses,
    fit_pose,
    load_marker_reference,
    markers_from_table,
)
from generator.analysis.poses import (
    ENTRY_NAMES,
    MIN_SAMPLES,
    WORLD,
    PoseSequence,
    poses_from_table,
    write_poses_csv,
)
from generator.analysis.report import plot_analysis, write_series_csv
from generator.analysis.run import Analysis, analyze_file, analyze_motion, check_options, load_poses
from generator.analysis.thresholds import MIN_SPREAD, Thresholds
from generator.rotations import project_rotation
from generator.tables import Table, read_table

__all__ = [
    "WORLD", "MIN_SAMPLES", "MIN_SPREAD", "ENTRY_NAMES", "Thresholds", "Table", "PoseSequence",
    "MarkerFit", "Motion", "ISA", "ISASeries", "FixedAxisTest", "SphericalTest",
    "AccelerationCentre", "Analysis",
    "read_table", "load_poses", "poses_from_table", "markers_from_table",
    "load_marker_reference", "fit_pose", "fit_marker_poses", "write_poses_csv",
    "project_rotation", "auto_window", "smooth_poses", "pose_derivatives", "velocity_acceleration", "rigid_twist",
    "relative_poses", "relative_motion", "isa", "isa_series", "used_samples", "fixed_axis_test",
    "spherical_test", "acceleration_centre", "acceleration_centres", "analyze_motion", "analyze_file",
    "check_options", "write_series_csv", "plot_analysis",
]
