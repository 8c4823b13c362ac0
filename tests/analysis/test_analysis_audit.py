"""Audit tests of generator.analysis against closed forms and invariants built here.

The motions are made with scipy's Rotation (or by hand), independently of the code under
test; each expected value is written next to its test with where it comes from.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from generator.analysis import (
    PoseSequence,
    acceleration_centre,
    analyze_motion,
    fixed_axis_test,
    isa_series,
    relative_motion,
    write_poses_csv,
)
from tests.analysis.test_analysis import main_analyze


def screw(u, c, theta, pitch=0.0):
    """(N, 4, 4): rotation by theta about the axis through c along unit u, with a slide
    of pitch * theta along it."""
    u = np.asarray(u, float)
    c = np.asarray(c, float)
    R = Rotation.from_rotvec(np.outer(theta, u)).as_matrix()
    M = np.repeat(np.eye(4)[None], len(theta), axis=0)
    M[:, :3, :3] = R
    M[:, :3, 3] = c - R @ c + pitch * np.asarray(theta)[:, None] * u
    return M


def analyse(t, M, window=0, **kw):
    return analyze_motion(relative_motion(PoseSequence(t, {"B": M}), "world", "B", window=window), **kw)


# --- the acceleration centre of a screw does not depend on where the origin is ------------

@pytest.mark.parametrize("distance", [0.1, 1.0, 3.0, 30.0])
def test_accelerating_screw_has_no_zero_acceleration_point_wherever_the_axis_is(distance):
    """theta = 2t + t^2/2 about z, pitch 0.01 m/rad: every point of the axis accelerates
    along it at p theta'' = 0.01 m/s^2, and the points off the axis accelerate more (their
    acceleration has that same axial part), so no point has zero acceleration
    (docs/analysis.md: "none ... a screw whose acceleration has an axial part").  Where the
    axis lies relative to the frame origin is a choice of frame and cannot change that."""
    t = np.arange(0, 2, 0.01)
    theta = 2 * t + 0.5 * t**2
    an = analyse(t, screw([0, 0, 1], [distance, 0, 0], theta, 0.01))
    kinds = [c.kind for c in an.acceleration]
    assert kinds.count("none") == len(t), (distance, {k: kinds.count(k) for k in set(kinds)})


@pytest.mark.parametrize("distance", [0.1, 3.0, 30.0])
def test_accelerating_hinge_has_its_axis_as_the_zero_acceleration_line(distance):
    """The same motion with pitch 0: the axis points stay fixed, so the zero-acceleration
    points are the axis (x = distance, y = 0, along z), wherever it lies."""
    t = np.arange(0, 2, 0.01)
    theta = 2 * t + 0.5 * t**2
    an = analyse(t, screw([0, 0, 1], [distance, 0, 0], theta, 0.0))
    for c in an.acceleration:
        assert c.kind == "line"
        assert abs(abs(c.direction[2]) - 1) < 1e-9
        assert np.linalg.norm(c.point - [distance, 0, 0]) < 1e-6 * max(1.0, distance)


def test_a_constructed_inconsistent_singular_h_is_no_centre_far_from_the_origin():
    """G = skew(al) + skew(w)^2 with al parallel to w (rank 2, null space along w), and
    a = -G c + s w/|w|: the points x have acceleration G (x - c) + s u, whose part along u is
    s whatever x is, so no point has zero acceleration, however far c is from the origin."""
    u = np.array([1.0, 2.0, 2.0]) / 3
    w, al = 2.0 * u, 1.0 * u
    def K(x):
        return np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])

    G = K(al) + K(w) @ K(w)
    for c in ([0.05, 0.0, 0.0], [5.0, -3.0, 1.0], [50.0, 20.0, -10.0]):
        c = np.asarray(c) - (np.asarray(c) @ u) * u
        H = np.zeros((4, 4))
        H[:3, :3] = G
        H[:3, 3] = -G @ c + 0.01 * u
        assert acceleration_centre(H).kind == "none", c
        H[:3, 3] = -G @ c                      # consistent: the line through c along u
        ac = acceleration_centre(H)
        assert ac.kind == "line" and np.linalg.norm(ac.point - c) < 1e-9 * max(1, np.linalg.norm(c))


# --- epsilon with a tiny length scale --------------------------------------------------

@pytest.mark.parametrize("scale", [1e-3, 1e-160, 1e-200, 1e-300])
def test_epsilon_is_the_norm_of_its_parts_at_any_length_scale(scale):
    """epsilon = max |(U - U*, (B - B*)/scale)| (docs/analysis.md), computed here from
    the ISAs of a wobbling axis; for scale <= 1e-160, (B - B*)^2 / scale^2 overflows or
    scale^2 underflows in a naive sum of squares, but the norm itself is finite."""
    t = np.arange(0, 2, 0.01)
    n = len(t)
    tilt = 0.05 * np.sin(3 * t)
    U = np.stack([np.sin(tilt), np.zeros(n), np.cos(tilt)], axis=1)
    P = np.stack([0.1 + 0.01 * np.cos(2 * t), 0.2 + 0 * t, 0 * t], axis=1)
    W = np.zeros((n, 4, 4))
    om = 2.0
    for k in range(n):
        w, v = om * U[k], -np.cross(om * U[k], P[k])
        W[k, :3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
        W[k, :3, 3] = v
    s = isa_series(t, W)
    origin = np.zeros(3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fa = fixed_axis_test(s, origin=origin, length_scale=scale, omega_frac=0.0)
    B = np.cross(P, U)          # B of a pitch-0 axis: v/|w| = P x U
    dU, dB = U - U.mean(axis=0), B - B.mean(axis=0)
    expected = max(math.hypot(np.linalg.norm(a), np.linalg.norm(b) / scale) for a, b in zip(dU, dB))
    assert math.isfinite(fa.epsilon)
    assert math.isclose(fa.epsilon, expected, rel_tol=1e-6)


def test_cli_tiny_length_scale_prints_no_python_warning(tmp_path, capsys):
    t = np.arange(0, 2, 0.01)
    path = tmp_path / "rot.csv"
    write_poses_csv(path, t, {"B": screw([0, 0, 1], [0.3, 0.2, 0], 2 * t)})
    assert main_analyze([str(path), "--pair", "world", "B", "--length-scale", "1e-200", "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    eps = json.loads(out)["epsilon"]
    assert eps is not None and math.isfinite(eps)


# --- numbers in exponent notation after an option -------------------------------------

@pytest.mark.parametrize("args", [["--origin", "0.3", "-2e-1", "0"],
                                  ["--origin", "3e-1", "0.2", "-0e0"],
                                  ["--plane-normal", "-1e-300", "0", "-1E-300"]])
def test_negative_numbers_in_exponent_notation_are_values(tmp_path, capsys, args):
    """``--origin 0.3 -2e-1 0`` is the point (0.3, -0.2, 0): argparse alone takes ``-2e-1``
    for an option (only ``-2`` and ``-.2`` look like numbers to it)."""
    t = np.arange(0, 2, 0.01)
    path = tmp_path / "rot.csv"
    write_poses_csv(path, t, {"B": screw([0, 0, 1], [0.3, -0.2, 0], 2 * t)})
    assert main_analyze([str(path), "--pair", "world", "B", *args, "--json"]) == 0, capsys.readouterr().err
    d = json.loads(capsys.readouterr().out)
    if args[0] == "--origin":
        assert np.allclose(d["epsilon_origin"], [float(x) for x in args[1:]])
    else:
        assert d["options"]["plane_normal"] == [float(x) for x in args[1:]]
    # the fitted axis is the closed-form one: along z through (0.3, -0.2)
    assert np.allclose(np.abs(d["axis"]["direction"]), [0, 0, 1], atol=1e-9)
    assert np.allclose(d["axis"]["point"], [0.3, -0.2, 0], atol=1e-9)


def test_a_negative_threshold_in_exponent_notation_gets_the_threshold_message(tmp_path, capsys):
    t = np.arange(0, 2, 0.01)
    path = tmp_path / "rot.csv"
    write_poses_csv(path, t, {"B": screw([0, 0, 1], [0.3, -0.2, 0], 2 * t)})
    assert main_analyze([str(path), "--pair", "world", "B", "--eps-max", "-1e-3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "eps_max must be a finite number >= 0" in err[0], err


# --- undefined results are said to be undefined ----------------------------------------

def test_text_report_of_a_body_at_rest_says_undefined_not_nan(tmp_path, capsys):
    """At rest there is no ISA (docs/analysis.md: kind undefined), so epsilon, p*, the
    fitted axis and its spread do not exist: the report says so instead of printing nan."""
    t = np.arange(0, 2, 0.01)
    path = tmp_path / "still.csv"
    write_poses_csv(path, t, {"B": np.repeat(np.eye(4)[None], len(t), axis=0)})
    assert main_analyze([str(path), "--pair", "world", "B"]) == 0
    out = capsys.readouterr().out
    assert "nan" not in out.lower(), out
    assert "undefined" in out
    assert "revolute joint: no" in out and "spherical joint: no" in out


# --- the ISA panel of --plot ---------------------------------------------------------------

@pytest.mark.parametrize("distance", [0.0, 0.4, 30.0])
def test_the_isa_panel_is_a_cube_of_equal_scales_around_the_fitted_axis(distance):
    """Exact hinge data put every ISA on the axis: the panel shows it in proportion (equal
    ranges on x, y, z around the axis, at least a few cm) with plain tick labels, not a
    sheet of rounding noise on axes 1e-15 wide read through an offset."""
    import matplotlib  # noqa: F401
    from generator.analysis.report import analysis_figure

    t = np.arange(0, 2, 0.01)
    an = analyse(t, screw([0, 1, 0], [distance, 0.0, -0.4], 0.8 * np.sin(3 * t)))
    assert an.fixed_axis.revolute
    ax = analysis_figure(an).axes[0]
    ranges = [ax.get_xlim(), ax.get_ylim(), ax.get_zlim()]
    widths = [hi - lo for lo, hi in ranges]
    assert widths[0] >= 0.05 - 1e-9 and np.allclose(widths, widths[0])
    for (lo, hi), c in zip(ranges, an.fixed_axis.point):
        assert np.isclose((lo + hi) / 2, c)
    assert not any(a.get_major_formatter().get_useOffset() for a in (ax.xaxis, ax.yaxis, ax.zaxis))
