"""Tests of generator.analysis on synthetic motions with closed-form answers.

The motions are built here with scipy's Rotation, independently of the code
under test; expected ISAs, pitches and acceleration centres come from the
closed-form kinematics written next to each test.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from generator.algebra import skew3
from generator.analysis import (
    ENTRY_NAMES,
    MIN_SPREAD,
    PoseSequence,
    Thresholds,
    acceleration_centre,
    acceleration_centres,
    analyze_file,
    analyze_motion,
    auto_window,
    check_options,
    fit_marker_poses,
    fit_pose,
    isa,
    isa_series,
    load_poses,
    pose_derivatives,
    relative_motion,
    rigid_twist,
    spherical_test,
    velocity_acceleration,
    write_poses_csv,
)
from generator.analysis.centres import plane_normal_vector
from generator.cli import main
from generator.errors import SpacegenError
from tests.conftest import ROOT


def main_analyze(argv: list[str]) -> int:
    """The exit status of ``spacegen analyze ARGV`` (argparse exits on its own errors)."""
    try:
        return main(["analyze", *argv])
    except SystemExit as exit_:
        return exit_.code

# --- motion builders ---------------------------------------------------------

def T(R, p):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


def rotvec(u, angle):
    return Rotation.from_rotvec(np.outer(np.atleast_1d(angle), u)).as_matrix()


def screw_motion(u, c, theta, pitch=0.0, M0=np.eye(4)):
    """Rotation by theta about the axis of direction u through c, with a slide
    pitch*theta along it, applied to the constant pose M0: (N, 4, 4)."""
    u = np.asarray(u, float)
    R = rotvec(u, theta)
    p = c - R @ c + pitch * np.asarray(theta)[:, None] * u
    return np.einsum("nij,jk->nik", np.array([T(r, q) for r, q in zip(R, p)]), M0)


def add_noise(M, rng, pos_sd=0.5e-3, rot_sd_deg=0.2):
    """Independent Gaussian noise per sample: pos_sd (m) per axis and a
    rotation of rot_sd_deg (deg) per axis, applied in frame 0."""
    out = M.copy()
    rv = rng.normal(size=(len(M), 3)) * math.radians(rot_sd_deg)
    out[:, :3, :3] = Rotation.from_rotvec(rv).as_matrix() @ M[:, :3, :3]
    out[:, :3, 3] += rng.normal(size=(len(M), 3)) * pos_sd
    return out


def smooth_path(t, rng, amp_r=0.5, amp_p=0.3):
    """A smooth arbitrary motion of a body (used for a moving reference body A)."""
    k = rng.normal(size=(3, 3))
    ang = amp_r * np.sin(np.outer(t, [0.7, 1.1, 0.9]) + k[0])
    R = Rotation.from_euler("zyx", ang).as_matrix()
    p = amp_p * np.sin(np.outer(t, [0.5, 0.8, 1.3]) + k[1])
    return np.array([T(r, q) for r, q in zip(R, p)])


def random_pose(rng):
    return T(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.1)


def perp(c, u):
    """The point of the line through c along unit u nearest the origin."""
    return c - (c @ u) * u


def same_line_direction(d, u):
    return min(np.linalg.norm(d - u), np.linalg.norm(d + u))


def write_csv(path, t, bodies):
    """Pose CSV written straight from the documented format."""
    header = ["t"] + [f"{b}_M{r}{c}" for b in bodies for r in range(3) for c in range(4)]
    rows = [[t[i]] + [M[i, r, c] for M in bodies.values() for r in range(3) for c in range(4)]
            for i in range(len(t))]
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(",".join(repr(float(x)) for x in row) + "\n")
    return path


U_AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
C_AXIS = np.array([0.12, -0.05, 0.08])


def hinge(fs=200.0, duration=3.0, pitch=0.0, M0=None):
    """An elbow-like swing theta = 0.6 + 0.8 sin(pi t) about U_AXIS through C_AXIS."""
    t = np.arange(0.0, duration, 1.0 / fs)
    theta = 0.6 + 0.8 * np.sin(np.pi * t)
    M0 = np.eye(4) if M0 is None else M0
    return t, theta, screw_motion(U_AXIS, C_AXIS, theta, pitch, M0)


def analyse(t, M, a_pose=None, window=0, **kw):
    bodies = {"B": M} if a_pose is None else {"A": a_pose, "B": a_pose @ M}
    seq = PoseSequence(t, bodies)
    motion = relative_motion(seq, "world" if a_pose is None else "A", "B", window=window,
                             **{k: kw.pop(k) for k in ("derivative", "ends") if k in kw})
    return analyze_motion(motion, **kw)


# --- derivatives --------------------------------------------------------------

def test_w_and_h_match_closed_form_joint_formulas():
    """For a joint of constant screw L: W = L q', H = L q'' + L^2 q'^2 (docs/math.md, "Chains")."""
    fs = 200.0
    t, theta, M = hinge(fs)
    dq = 0.8 * np.pi * np.cos(np.pi * t)
    ddq = -0.8 * np.pi**2 * np.sin(np.pi * t)
    L = np.zeros((4, 4))
    L[:3, :3] = skew3(U_AXIS)
    L[:3, 3] = -np.cross(U_AXIS, C_AXIS)
    W_exact = L[None] * dq[:, None, None]
    H_exact = L[None] * ddq[:, None, None] + (L @ L)[None] * dq[:, None, None] ** 2
    Ms, dM, ddM = pose_derivatives(M, 1 / fs)
    W, H = velocity_acceleration(Ms, dM, ddM)
    # truncation errors: dt^2/6 |M'''| inside and dt^2/3 |M'''| at the one-sided
    # ends for W; dt^2/12 |M''''| inside and 11 dt^2/12 |M''''| at the ends for H.
    # R = 1 + sin(q) K + (1 - cos q) K^2 with q' < 2.6, q'' < 8, q''' < 25,
    # q'''' < 78 gives |(sin q)'''| < q'^3 + 3q'q'' + q''' < 100 and
    # |(sin q)''''| < 900, so |M'''| < 250 and |M''''| < 2000 entrywise.
    dt2 = (1 / fs) ** 2
    assert np.abs(W[1:-1] - W_exact[1:-1]).max() < dt2 / 6 * 250
    assert np.abs(W[[0, -1]] - W_exact[[0, -1]]).max() < dt2 / 3 * 250
    assert np.abs(H[1:-1] - H_exact[1:-1]).max() < dt2 / 12 * 2000
    assert np.abs(H[[0, -1]] - H_exact[[0, -1]]).max() < 11 * dt2 / 12 * 2000
    # halving dt divides the interior error by about 4 (second order)
    t2, _, M2 = hinge(2 * fs)
    W2, H2 = velocity_acceleration(*pose_derivatives(M2, 1 / (2 * fs)))
    e1 = np.abs(W[1:-1] - W_exact[1:-1]).max()
    e2 = np.abs(W2[2:-2:2] - W_exact[1:-1]).max()
    assert 3.0 < e1 / e2 < 5.0
    h1 = np.abs(H[1:-1] - H_exact[1:-1]).max()
    h2 = np.abs(H2[2:-2:2] - H_exact[1:-1]).max()
    assert 3.0 < h1 / h2 < 5.0


def test_ends_nan_option_marks_the_end_samples():
    t, _, M = hinge()
    _, dM, ddM = pose_derivatives(M, t[1] - t[0], ends="nan")
    assert np.all(np.isnan(dM[[0, -1]])) and np.all(np.isfinite(dM[1:-1]))
    an = analyse(t, M, ends="nan")
    assert an.isa.kind[0] == an.isa.kind[-1] == "undefined"
    _, dM, _ = pose_derivatives(M, t[1] - t[0], window=11, derivative="savgol", ends="nan")
    assert np.all(np.isnan(dM[:5])) and np.all(np.isnan(dM[-5:])) and np.all(np.isfinite(dM[5:-5]))


def test_relative_motion_frames_follow_the_composition_rules():
    """W_AB(0) = W_0B - W_0A and H_AB(0) = H_0B - H_0A - 2 W_0A W_AB(0) (docs/math.md,
    "Chains"); W_AB(B) = M_AB^-1 W_AB(A) M_AB."""
    rng = np.random.default_rng(3)
    t, _, M_AB = hinge()
    MA = smooth_path(t, rng)
    seq = PoseSequence(t, {"A": MA, "B": MA @ M_AB})
    w_0a = relative_motion(seq, "world", "A")
    w_0b = relative_motion(seq, "0", "B")
    rel0 = relative_motion(seq, "A", "B", frame="world")
    relA = relative_motion(seq, "A", "B")
    relB = relative_motion(seq, "A", "B", frame="B")
    # both sides are O(dt^2) estimates of the same exact quantities
    s = slice(1, -1)
    assert np.abs(rel0.W - (w_0b.W - w_0a.W))[s].max() < 1e-3
    H_expected = w_0b.H - w_0a.H - 2 * w_0a.W @ rel0.W
    assert np.abs(rel0.H - H_expected)[s].max() < 2e-2
    Minv = np.linalg.inv(relA.M)
    assert np.allclose(relB.W, Minv @ relA.W @ relA.M, atol=1e-9)


# --- ISA and the revolute test ----------------------------------------------

def test_fixed_axis_rotation_gives_that_axis_and_a_revolute_verdict():
    rng = np.random.default_rng(1)
    t, theta, M = hinge(M0=random_pose(rng))
    MA = smooth_path(t, rng)
    an = analyse(t, M, a_pose=MA)
    rot = an.isa.rotation
    assert rot.sum() > 0.9 * len(t)
    P_expected = perp(C_AXIS, U_AXIS)
    for d, P, p in zip(an.isa.direction[rot], an.isa.point[rot], an.isa.pitch[rot]):
        assert same_line_direction(d, U_AXIS) < 1e-9
        assert np.linalg.norm(P - P_expected) < 1e-4
        assert abs(p) < 1e-6
    fa = an.fixed_axis
    assert fa.epsilon < 1e-3 and abs(fa.mean_pitch) < 1e-6 and fa.revolute
    assert same_line_direction(fa.direction, U_AXIS) < 1e-9
    assert np.linalg.norm(fa.point - P_expected) < 1e-5
    assert np.linalg.norm(fa.mean_point - P_expected) < 1e-5
    # the axis is fixed in A; the ISA directions do not change, so no centre
    assert an.spherical.centre is None and not an.spherical.spherical
    # G = q'' K + q'^2 K^2 is singular along U: the acceleration centre is the axis
    lines = [c for c in an.acceleration if c.kind == "line"]
    assert len(lines) > 0.9 * len(t)
    for c in lines:
        assert same_line_direction(c.direction, U_AXIS) < 1e-6
        assert np.linalg.norm(c.point - P_expected) < 1e-3


def test_epsilon_about_the_frame_origin_is_still_small_for_a_fixed_axis():
    t, _, M = hinge()
    an = analyse(t, M, origin=(0.0, 0.0, 0.0))
    assert an.fixed_axis.epsilon < 1e-3 and an.fixed_axis.revolute


def test_screw_motion_has_its_pitch_and_fails_the_revolute_test():
    pitch = 0.02
    t, _, M = hinge(pitch=pitch)
    an = analyse(t, M)
    rot = an.isa.rotation
    assert np.abs(an.isa.pitch[rot] - pitch).max() < 1e-5
    assert abs(an.fixed_axis.mean_pitch - pitch) < 1e-5
    assert an.fixed_axis.epsilon < 1e-3
    assert not an.fixed_axis.revolute and "p*" in an.fixed_axis.reason
    assert same_line_direction(an.fixed_axis.direction, U_AXIS) < 1e-9
    assert np.linalg.norm(an.fixed_axis.point - perp(C_AXIS, U_AXIS)) < 1e-4


def test_pure_translation_is_reported_without_division_by_zero():
    fs = 100.0
    t = np.arange(0, 2, 1 / fs)
    d = np.stack([0.1 * t, 0.05 * np.sin(t), 0.02 * t**2], axis=1)
    v = np.stack([0.1 + 0 * t, 0.05 * np.cos(t), 0.04 * t], axis=1)
    M = np.array([T(np.eye(3), p) for p in d])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        an = analyse(t, M)
        still = analyse(t, np.repeat(np.eye(4)[None], len(t), axis=0))
    assert np.all(an.isa.kind == "translation")
    # difference error dt^2/6 |d'''| = 1e-4/6 * 0.05 m/s on |v| > 0.1 m/s, x2 at the ends
    assert np.allclose(an.isa.direction, v / np.linalg.norm(v, axis=1)[:, None], atol=2e-5)
    assert np.all(np.isinf(an.isa.pitch)) and np.all(np.isnan(an.isa.point))
    assert an.fixed_axis.n_used == 0 and not an.fixed_axis.revolute
    assert math.isnan(an.fixed_axis.epsilon)
    assert all(c.kind == "none" and c.point is None for c in an.acceleration)
    assert np.all(still.isa.kind == "undefined")
    d = an.to_dict()
    # at rest, the rounding of the differentiated poses is no acceleration centre
    for fs, n, p0 in ((100.0, 200, (0.0, 0.0, 0.0)), (50.0, 50, (0.3, -1.2, 0.8)), (1000.0, 300, (2.0, 0.0, 0.0))):
        tt = np.arange(n) / fs
        rest = np.repeat(T(Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix(), p0)[None], n, axis=0)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            at_rest = analyse(tt, rest)
        assert all(c.kind == "none" for c in at_rest.acceleration), fs
    assert d["epsilon"] is None and d["revolute"] is False
    json.dumps(d, allow_nan=False)


def test_isa_of_single_twists():
    W = np.zeros((4, 4))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert isa(W).kind == "undefined"
        W[:3, 3] = [0.0, 0.3, 0.4]
        i = isa(W)
        assert i.kind == "translation" and np.allclose(i.direction, [0, 0.6, 0.8])
        assert i.speed == 0.5
    # rotation about z through (1, 2, 0) at 2 rad/s with pitch 0.1: v = -w x P + p w
    w = np.array([0.0, 0.0, 2.0])
    P = np.array([1.0, 2.0, 0.0])
    W[:3, :3] = [[0, -2, 0], [2, 0, 0], [0, 0, 0]]
    W[:3, 3] = -np.cross(w, P) + 0.1 * w
    i = isa(W)
    assert i.kind == "rotation" and np.allclose(i.direction, [0, 0, 1])
    assert np.allclose(i.point, P) and math.isclose(i.pitch, 0.1) and i.angular_speed == 2.0
    assert isa(W, omega_min=3.0).kind == "translation"


# --- planar motion: rolling disc ---------------------------------------------

def rolling_disc(t, r, phi):
    """A disc of radius r rolling on the x axis (plane z = 0): centre (r phi, r, 0),
    rotation -phi about z."""
    return np.array([T(Rotation.from_rotvec([0, 0, -p]).as_matrix(), [r * p, r, 0]) for p in phi])


def rolling_disc_expected(r, phi, dphi, ddphi):
    """Closed form.  ISA: the contact point (r phi, 0, 0), direction z.
    Acceleration centre: with rho = x - C, w_z = -phi', alpha_z = -phi'',
    a(x) = C'' + alpha_z e_z x rho - w_z^2 rho = 0 and C'' = (r phi'', 0) give
    rho = r phi'' (phi'^2, -phi'') / (phi'^4 + phi''^2); the centre is a line
    along z through C + rho."""
    contact = np.stack([r * phi, 0 * phi, 0 * phi], axis=1)
    k = r * ddphi / (dphi**4 + ddphi**2)
    centre = np.stack([r * phi + k * dphi**2, r - k * ddphi, 0 * phi], axis=1)
    return contact, centre


def test_rolling_disc_isa_and_acceleration_centre():
    fs, r = 200.0, 0.1
    t = np.arange(0, 1.5, 1 / fs)
    phi, dphi, ddphi = 1.0 * t + 1.0 * t**2, 1.0 + 2.0 * t, 2.0 + 0 * t
    contact, centre = rolling_disc_expected(r, phi, dphi, ddphi)
    an = analyse(t, rolling_disc(t, r, phi))
    assert np.all(an.isa.rotation)
    # the differences shrink |w| by (phi' dt)^2/6 < 7e-5 (relative) while the
    # lever arm to the origin reaches 0.37 m: errors of a few 1e-5 m
    assert np.abs(an.isa.point - contact)[1:-1].max() < 5e-5
    assert np.abs(an.isa.point - contact).max() < 2e-4
    assert np.abs(np.abs(an.isa.direction[:, 2]) - 1).max() < 1e-12
    for c, expected in zip(an.acceleration, centre):
        assert c.kind == "line" and abs(abs(c.direction[2]) - 1) < 1e-9
        assert np.linalg.norm(c.point - expected) < 1e-4
    planar = analyse(t, rolling_disc(t, r, phi), plane_normal=(0, 0, 1))
    for c, expected in zip(planar.acceleration, centre):
        assert c.kind == "line" and np.linalg.norm(c.point - expected) < 1e-4


def test_acceleration_centre_of_a_constructed_h():
    rng = np.random.default_rng(5)
    w, al, P = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    G = skew3(al) + skew3(w) @ skew3(w)
    H = np.zeros((4, 4))
    H[:3, :3] = G
    H[:3, 3] = -G @ P   # the point P has zero acceleration
    cond = np.linalg.cond(G)
    c = acceleration_centre(H, cond_max=2 * cond)
    assert c.kind == "point" and np.allclose(c.point, P)
    assert math.isclose(c.condition, cond)
    assert acceleration_centre(H, cond_max=cond / 2).point is None
    # w parallel to alpha and a with a component along them: no point at all
    H[:3, :3] = skew3(w) + skew3(w) @ skew3(w)
    H[:3, 3] = w
    assert acceleration_centre(H).kind == "none"


# --- knee-like and spherical joints ------------------------------------------

def test_knee_like_rolling_axis_fails_the_revolute_test():
    """A femoral condyle of radius rho rolling on the tibial plateau (y = 0 of A)
    at a constant rate: the ISA is the contact line x = x0 + rho phi; all its
    L = (e_z, (0, -x, 0)) share U, so epsilon = max|x - mean x| / length_scale
    = rho (phi_max - phi_min) / 2 / length_scale over the samples used (all but
    the two end samples, whose differences are one-sided)."""
    rng = np.random.default_rng(7)
    fs, rho, x0 = 200.0, 0.03, -0.01
    t = np.arange(0, 1.0, 1 / fs)
    phi = 2.0 * t
    M_AB = np.array([T(Rotation.from_rotvec([0, 0, -p]).as_matrix(), [x0 + rho * p, rho, 0])
                     for p in phi])
    an = analyse(t, M_AB, a_pose=smooth_path(t, rng))
    assert np.abs(an.isa.point[:, 0] - (x0 + rho * phi)).max() < 1e-5
    expected = rho * (phi[-2] - phi[1]) / 2 / Thresholds().length_scale
    assert math.isclose(an.fixed_axis.epsilon, expected, rel_tol=1e-3)
    assert an.fixed_axis.epsilon > Thresholds().eps_max
    assert not an.fixed_axis.revolute and "epsilon" in an.fixed_axis.reason
    # with a screw-home-like tibial rotation coupled to flexion the axis also tilts
    M_tilt = np.array([T(Rotation.from_rotvec([0, 0.15 * p, 0]).as_matrix(), [0, 0, 0]) @ m
                       for p, m in zip(phi, M_AB)])
    tilt = analyse(t, M_tilt)
    assert tilt.fixed_axis.epsilon > an.fixed_axis.epsilon and not tilt.fixed_axis.revolute


def spherical_motion(t, c, M0=np.eye(4)):
    ang = np.stack([0.6 * np.sin(2 * np.pi * 0.4 * t), 0.5 * np.sin(2 * np.pi * 0.3 * t + 1),
                    0.4 * np.sin(2 * np.pi * 0.55 * t + 2)], axis=1)
    R = Rotation.from_euler("ZXY", ang).as_matrix()
    return np.array([T(r, c - r @ c) @ M0 for r in R])


def test_spherical_joint_centre_is_recovered():
    """Rotations about varying axes through c: every ISA passes through c with
    zero pitch, and c has zero acceleration, so it is the acceleration centre
    wherever G is invertible."""
    rng = np.random.default_rng(11)
    c = np.array([0.02, 0.05, -0.03])
    t = np.arange(0, 4, 1 / 100.0)
    an = analyse(t, spherical_motion(t, c, random_pose(rng)))
    sp = an.spherical
    assert sp.spherical and np.linalg.norm(sp.centre - c) < 1e-4 and sp.rms_distance < 1e-3
    assert not an.fixed_axis.revolute
    points = [x for x in an.acceleration if x.kind == "point"]
    assert len(points) > 0.9 * len(t)
    assert np.median([np.linalg.norm(x.point - c) for x in points]) < 1e-3


# --- the same motions with measurement noise ---------------------------------
# 0.5 mm and 0.2 deg (per axis, per sample) at 200 Hz, smoothed over 0.25 s.

def test_noisy_fixed_axis():
    # over 40 seeds this hinge gave epsilon 0.08 (median), 0.12 (90th
    # percentile), 0.25 (max) at 200 Hz: see docs/analysis.md
    rng = np.random.default_rng(21)
    fs = 200.0
    t, _, M = hinge(fs, M0=random_pose(rng))
    an = analyse(t, add_noise(M, rng), window=auto_window(1 / fs, len(t)))
    fa = an.fixed_axis
    assert math.degrees(math.acos(abs(fa.direction @ U_AXIS))) < 1.0
    assert np.linalg.norm(fa.point - perp(C_AXIS, U_AXIS)) < 3e-3
    assert abs(fa.mean_pitch) < 1e-3
    assert fa.revolute, fa.reason


def test_noisy_screw_motion():
    rng = np.random.default_rng(22)
    fs, pitch = 200.0, 0.02
    t, _, M = hinge(fs, pitch=pitch)
    an = analyse(t, add_noise(M, rng), window=auto_window(1 / fs, len(t)), derivative="savgol")
    assert abs(an.fixed_axis.mean_pitch - pitch) < 2e-3
    assert not an.fixed_axis.revolute


def test_noisy_rolling_disc():
    rng = np.random.default_rng(23)
    fs, r = 200.0, 0.1
    t = np.arange(0, 1.5, 1 / fs)
    phi, dphi, ddphi = 1.0 * t + 1.0 * t**2, 1.0 + 2.0 * t, 2.0 + 0 * t
    contact, centre = rolling_disc_expected(r, phi, dphi, ddphi)
    M = add_noise(rolling_disc(t, r, phi), rng)
    an = analyse(t, M, window=auto_window(1 / fs, len(t)), plane_normal=(0, 0, 1))
    inner = slice(len(t) // 10, -len(t) // 10)
    isa_err = np.linalg.norm((an.isa.point - contact)[inner, :2], axis=1)
    assert np.median(isa_err) < 3e-3 and isa_err.max() < 1.5e-2
    acc_err = [np.linalg.norm((c.point - e)[:2]) for c, e in
               zip(an.acceleration[inner], centre[inner]) if c.point is not None]
    assert len(acc_err) == len(centre[inner])
    assert np.median(acc_err) < 2e-2


def test_noisy_translation():
    rng = np.random.default_rng(24)
    fs = 200.0
    t = np.arange(0, 2, 1 / fs)
    v = np.array([0.3, -0.1, 0.2])
    M = np.array([T(np.eye(3), v * ti) for ti in t])
    an = analyse(t, add_noise(M, rng), window=auto_window(1 / fs, len(t)))
    tr = an.isa.kind == "translation"
    assert tr.mean() > 0.9
    ang = np.degrees(np.arccos(np.clip(an.isa.direction[tr] @ (v / np.linalg.norm(v)), -1, 1)))
    assert np.median(ang) < 2.0
    assert not an.fixed_axis.revolute


def test_noisy_spherical_joint():
    rng = np.random.default_rng(25)
    c = np.array([0.02, 0.05, -0.03])
    fs = 200.0
    t = np.arange(0, 4, 1 / fs)
    an = analyse(t, add_noise(spherical_motion(t, c), rng), window=auto_window(1 / fs, len(t)))
    assert an.spherical.spherical, an.spherical.reason
    assert np.linalg.norm(an.spherical.centre - c) < 2e-3
    # the acceleration centre needs second derivatives: centimetres, not millimetres
    points = [x.point for x in an.acceleration if x.kind == "point"]
    assert len(points) > 0.9 * len(t)
    assert np.median(np.linalg.norm(np.array(points) - c, axis=1)) < 0.05


# --- markers -------------------------------------------------------------------

MARKERS = np.array([[0.05, 0.0, 0.0], [0.0, 0.06, 0.01], [-0.04, -0.02, 0.03], [0.01, 0.02, -0.05]])


def test_marker_fit_recovers_a_known_pose():
    rng = np.random.default_rng(31)
    M = random_pose(rng)
    exact = MARKERS @ M[:3, :3].T + M[:3, 3]
    assert np.allclose(fit_pose(MARKERS, exact), M, atol=1e-12)
    noisy = exact + rng.normal(size=exact.shape) * 0.5e-3
    F = fit_pose(MARKERS, noisy)
    angle = np.degrees(Rotation.from_matrix(F[:3, :3] @ M[:3, :3].T).magnitude())
    assert angle < 1.0 and np.linalg.norm(F[:3, 3] - M[:3, 3]) < 1e-3
    # a missing marker leaves three: still a fit
    X = np.stack([exact, exact])
    X[1, 2] = np.nan
    poses, rms = fit_marker_poses(MARKERS, X)
    assert np.allclose(poses[1], M, atol=1e-12) and rms[1] < 1e-12


def test_collinear_markers_are_rejected():
    line = np.array([[0, 0, 0], [0.05, 0.01, 0], [0.1, 0.02, 0]], float)
    with pytest.raises(SpacegenError, match="collinear"):
        fit_pose(line, line)


def write_marker_csv(path, t, poses, markers):
    cols, names = [t], ["t"]
    for body, M in poses.items():
        X = np.einsum("nij,kj->nki", M[:, :3, :3], markers) + M[:, None, :3, 3]
        for k in range(len(markers)):
            for a, axis in enumerate("xyz"):
                names.append(f"{body}_m{k}_{axis}")
                cols.append(X[:, k, a])
    data = np.stack(cols, axis=1)
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in data:
            f.write(",".join(repr(float(x)) for x in row) + "\n")


def write_reference(path, bodies, markers):
    with open(path, "w") as f:
        f.write("body,marker,x,y,z\n")
        for b in bodies:
            for k, m in enumerate(markers):
                f.write(f"{b},m{k},{m[0]},{m[1]},{m[2]}\n")


def test_marker_file_with_reference_gives_the_poses(tmp_path):
    rng = np.random.default_rng(32)
    t, _, M = hinge(100.0, 1.0, M0=random_pose(rng))
    MA = smooth_path(t, rng)
    write_marker_csv(tmp_path / "m.csv", t, {"A": MA, "B": MA @ M}, MARKERS)
    write_reference(tmp_path / "ref.csv", ["A", "B"], MARKERS)
    seq = load_poses(tmp_path / "m.csv", tmp_path / "ref.csv")
    assert np.allclose(seq.pose("B"), MA @ M, atol=1e-9)
    an = analyze_file(tmp_path / "m.csv", "A", "B", marker_ref=tmp_path / "ref.csv")
    assert an.fixed_axis.revolute and same_line_direction(an.fixed_axis.direction, U_AXIS) < 1e-6


def test_marker_file_without_reference_defines_frames_at_the_first_sample(tmp_path):
    t, _, M = hinge(100.0, 1.0)
    write_marker_csv(tmp_path / "m.csv", t, {"B": M}, MARKERS)
    seq = load_poses(tmp_path / "m.csv")
    first = MARKERS @ M[0, :3, :3].T + M[0, :3, 3]
    assert np.allclose(seq.pose("B")[0], T(np.eye(3), first.mean(axis=0)), atol=1e-12)
    an = analyze_file(tmp_path / "m.csv", "world", "B")
    assert same_line_direction(an.fixed_axis.direction, U_AXIS) < 1e-6
    assert np.linalg.norm(an.fixed_axis.point - perp(C_AXIS, U_AXIS)) < 1e-3


def test_collinear_marker_reference_is_rejected(tmp_path, capsys):
    t, _, M = hinge(100.0, 1.0)
    line = np.array([[0, 0, 0], [0.05, 0.01, 0], [0.1, 0.02, 0]], float)
    write_marker_csv(tmp_path / "m.csv", t, {"B": M}, line)
    write_reference(tmp_path / "ref.csv", ["B"], line)
    with pytest.raises(SpacegenError, match="ref.csv: body B: markers m0, m1, m2 are collinear"):
        load_poses(tmp_path / "m.csv", tmp_path / "ref.csv")
    with pytest.raises(SpacegenError, match="m.csv: body B: .*collinear"):
        load_poses(tmp_path / "m.csv")
    rc = main_analyze([str(tmp_path / "m.csv"), "--pair", "world", "B", "--markers-ref",
                       str(tmp_path / "ref.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"{tmp_path / 'ref.csv'}: body B: markers m0, m1, m2 are collinear" in err, err


def test_too_few_markers_in_a_sample_names_the_line(tmp_path):
    t, _, M = hinge(100.0, 1.0)
    write_marker_csv(tmp_path / "m.csv", t, {"B": M}, MARKERS[:3])
    lines = (tmp_path / "m.csv").read_text().splitlines()
    row = lines[7].split(",")
    row[1:4] = ["", "", ""]   # marker m0 missing: two remain
    lines[7] = ",".join(row)
    (tmp_path / "m.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(SpacegenError, match=r"m.csv: line 8: body B: 2 markers present"):
        load_poses(tmp_path / "m.csv")


@pytest.mark.parametrize("value, expected", [
    ("inf", "a marker coordinate is infinite (a missing marker is an empty field or nan)"),
    ("-1e7", "a marker coordinate is beyond +-1e+06 (m)"),
])
def test_an_infinite_marker_coordinate_is_called_infinite(tmp_path, value, expected):
    t, _, M = hinge(100.0, 1.0)
    write_marker_csv(tmp_path / "m.csv", t, {"B": M}, MARKERS[:3])
    lines = (tmp_path / "m.csv").read_text().splitlines()
    row = lines[7].split(",")
    row[2] = value
    lines[7] = ",".join(row)
    (tmp_path / "m.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(SpacegenError, match=re.escape(f"m.csv: line 8: body B: {expected}")):
        load_poses(tmp_path / "m.csv")


# --- file formats and the command ---------------------------------------------

@pytest.fixture
def pose_csv(tmp_path):
    rng = np.random.default_rng(41)
    t, _, M = hinge(100.0, 2.0, M0=random_pose(rng))
    MA = smooth_path(t, rng)
    return write_csv(tmp_path / "poses.csv", t, {"femur": MA, "ulna": MA @ M})


def test_write_poses_csv_round_trip_and_npz(tmp_path, pose_csv):
    seq = load_poses(pose_csv)
    assert seq.bodies == ["femur", "ulna"] and math.isclose(seq.dt, 0.01)
    write_poses_csv(tmp_path / "again.csv", seq.t, seq.poses)
    again = load_poses(tmp_path / "again.csv")
    assert np.allclose(again.pose("ulna"), seq.pose("ulna"), rtol=0, atol=1e-14)
    np.savez(tmp_path / "p.npz", t=seq.t, **{f"{b}_{e}": seq.pose(b)[:, int(e[1]), int(e[2])]
                                              for b in seq.bodies for e in ENTRY_NAMES})
    npz = load_poses(tmp_path / "p.npz")
    assert np.allclose(npz.pose("femur"), seq.pose("femur"), atol=1e-15)


def test_cli_json(pose_csv, capsys):
    rc = main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--json", "--window", "0"])
    out = capsys.readouterr().out
    assert rc == 0
    d = json.loads(out)
    for key in ("epsilon", "mean_pitch", "axis", "revolute", "spherical", "thresholds"):
        assert key in d
    assert len(d["axis"]["direction"]) == 3 and len(d["axis"]["point"]) == 3
    assert all(isinstance(x, float) for x in d["axis"]["direction"] + d["axis"]["point"])
    assert d["revolute"] is True and d["epsilon"] < 1e-3
    assert same_line_direction(np.array(d["axis"]["direction"]), U_AXIS) < 1e-6
    assert np.linalg.norm(np.array(d["axis"]["point"]) - perp(C_AXIS, U_AXIS)) < 1e-4
    assert d["thresholds"]["eps_max"] == Thresholds().eps_max


def test_cli_text_thresholds_plot_and_series(pose_csv, tmp_path, capsys):
    fig, series = tmp_path / "fig.png", tmp_path / "series.csv"
    rc = main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--plot", str(fig),
                       "--series", str(series), "--pitch-max", "0", "--window", "7"])
    out = capsys.readouterr().out
    assert rc == 0 and "epsilon" in out and "revolute joint: no" in out and "p*" in out
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = series.read_text().splitlines()
    assert lines[0].startswith("t,isa,omega") and len(lines) == 201


def test_cli_world_pair(pose_csv, capsys):
    assert main_analyze([str(pose_csv), "--pair", "world", "femur", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pair"] == ["world", "femur"]


def _bad_inputs(tmp_path, pose_csv):
    good = pose_csv.read_text().splitlines()
    cases = {}

    def put(name, lines):
        p = tmp_path / name
        p.write_text("\n".join(lines) + "\n", encoding="utf-8")
        cases[name] = p

    put("short_row.csv", good[:5] + [good[5].rsplit(",", 1)[0]] + good[6:])
    fields = good[5].split(",")
    fields[1] = "abc"
    put("not_number.csv", good[:5] + [",".join(fields)] + good[6:])
    t_jump = good[7].split(",")
    t_jump[0] = str(float(t_jump[0]) + 0.004)
    put("nonuniform.csv", good[:7] + [",".join(t_jump)] + good[8:])
    put("few.csv", good[:4])
    nan_row = good[9].split(",")
    nan_row[3] = "nan"
    put("nan.csv", good[:9] + [",".join(nan_row)] + good[10:])
    bad_rot = good[9].split(",")
    bad_rot[1] = "2.0"
    put("not_rotation.csv", good[:9] + [",".join(bad_rot)] + good[10:])
    put("no_columns.csv", ["t,x", "0,1", "1,2", "2,3", "3,4", "4,5", "5,6"])
    put("missing_entry.csv", [",".join(r.split(",")[:-1]) for r in good])
    put("empty.csv", [])
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    cases["bad.npz"] = tmp_path / "bad.npz"
    rows = [r.split(",") for r in good[1:]]
    put("tiny_dt.csv", good[:1] + [",".join([repr(k * 1e-300)] + r[1:]) for k, r in enumerate(rows)])
    put("huge_t.csv", good[:1] + [",".join([repr(1e300 + k * 1e290)] + r[1:]) for k, r in enumerate(rows)])
    big = [list(r) for r in rows]
    big[3][4] = "1.7e308"           # femur_M03, a translation
    put("huge_coord.csv", good[:1] + [",".join(r) for r in big])
    return cases


def test_cli_bad_inputs_exit_2_with_one_line(tmp_path, pose_csv, capsys):
    cases = _bad_inputs(tmp_path, pose_csv)
    runs = [([str(p), "--pair", "femur", "ulna"], name) for name, p in cases.items()]
    runs += [([str(tmp_path / "missing.csv"), "--pair", "femur", "ulna"], "missing.csv"),
             ([str(pose_csv), "--pair", "femur", "tibia"], "poses.csv"),
             ([str(pose_csv), "--pair", "femur", "femur"], "poses.csv"),
             ([str(pose_csv), "--pair", "femur", "ulna", "--window", "4"], "poses.csv"),
             ([str(pose_csv), "--pair", "femur", "ulna", "--window", "999"], "poses.csv"),
             ([str(pose_csv), "--pair", "femur", "ulna", "--plot", str(pose_csv / "f.png")],
              "f.png")]
    for argv, name in runs:
        rc = main_analyze(argv)
        captured = capsys.readouterr()
        err = captured.err.strip()
        assert rc == 2, (name, err)
        assert name in err and len(err.splitlines()) == 1, (name, err)
        assert "Traceback" not in err and captured.out == ""
    messages = {}
    for name, p in cases.items():
        main_analyze([str(p), "--pair", "femur", "ulna"])
        messages[name] = capsys.readouterr().err
    assert "non-uniform" in messages["nonuniform.csv"]
    assert "at least" in messages["few.csv"]
    assert "not finite" in messages["nan.csv"] and "line 10" in messages["nan.csv"]
    assert "not a rotation" in messages["not_rotation.csv"]
    assert "fields" in messages["short_row.csv"] and "line 6" in messages["short_row.csv"]
    assert "not a number" in messages["not_number.csv"]
    assert "missing columns" in messages["missing_entry.csv"]
    assert "not an NPZ file" in messages["bad.npz"]
    assert "below 1e-09 s" in messages["tiny_dt.csv"]
    assert "beyond +-1e+09 s" in messages["huge_t.csv"]
    assert "femur_M03: 1.7e+308 is beyond" in messages["huge_coord.csv"]


def test_cli_bad_options_and_outputs(tmp_path, pose_csv, capsys):
    base = [str(pose_csv), "--pair", "femur", "ulna"]
    series = tmp_path / "s.csv"
    cases = [
        (base + ["--polyorder", "25"], "--polyorder must be from 0 to 10"),
        ([str(pose_csv), "--pair", "world", "0"], "both the inertial frame"),
        (base + ["--series", str(pose_csv)], "--series names the same file as the input POSES"),
        (base + ["--series", str(tmp_path / "s.png"), "--plot", str(tmp_path / "s.png")],
         "--plot names the same file as the output --series"),
        (base + ["--plot", str(tmp_path)], "is a folder"),
        (base + ["--series", str(series), "--plot", str(tmp_path / "p.xyz")], "must end with one of .png"),
        (base + ["--origin", "1e300", "0", "0"], "--origin must be finite and within"),
    ]
    few = tmp_path / "few.csv"
    few.write_text("\n".join(pose_csv.read_text().splitlines()[:7]) + "\n")
    cases.append(([str(few), "--pair", "femur", "ulna", "--polyorder", "6"], "--window auto: 6 samples"))
    for argv, expect in cases:
        assert main_analyze(argv) == 2, argv
        err = capsys.readouterr().err
        assert expect in err and "Traceback" not in err, (argv, err)
    assert not series.exists() and not (tmp_path / "p.xyz").exists()


def test_cli_bad_option_values(pose_csv, capsys):
    assert main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--eps-max", "-1"]) == 2
    assert "eps_max" in capsys.readouterr().err
    assert main_analyze([str(pose_csv)]) == 2
    assert "--pair" in capsys.readouterr().err


def test_cli_subprocess_bad_file(tmp_path):
    code = ("from generator.cli import main; "
            f"raise SystemExit(main(['analyze', {str(tmp_path / 'nope.csv')!r}, '--pair', 'a', 'b']))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert "nope.csv" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# --- outputs, names and thresholds ---------------------------------------------

def test_cli_series_cannot_overwrite_the_marker_reference(tmp_path, capsys):
    t, _, M = hinge(100.0, 1.0)
    write_marker_csv(tmp_path / "m.csv", t, {"B": M}, MARKERS)
    ref = tmp_path / "ref.csv"
    write_reference(ref, ["B"], MARKERS)
    before = ref.read_bytes()
    rc = main_analyze([str(tmp_path / "m.csv"), "--markers-ref", str(ref), "--pair", "world", "B",
                       "--series", str(ref)])
    err = capsys.readouterr().err
    assert rc == 2 and f"{ref}: --series names the same file as the input --markers-ref" in err
    assert len(err.strip().splitlines()) == 1
    assert ref.read_bytes() == before


def test_cli_outputs_in_missing_folders_are_made_as_simulate_does(tmp_path, pose_csv, capsys, monkeypatch):
    """The folders of --series and --plot are made (as simulate and sweep make theirs); one
    that cannot be (a file in the way) is refused before the analysis, and nothing is left."""
    import matplotlib  # noqa: F401
    base = [str(pose_csv), "--pair", "femur", "ulna"]
    series, plot = tmp_path / "a" / "b" / "s.csv", tmp_path / "c" / "p.png"
    assert main_analyze(base + ["--series", str(series), "--plot", str(plot)]) == 0
    capsys.readouterr()
    assert series.stat().st_size > 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "file").write_text("x\n", encoding="utf-8")
    calls = []
    monkeypatch.setattr("generator.analysis.run.relative_motion",
                        lambda *a, **k: calls.append(1) or relative_motion(*a, **k))
    assert main_analyze(base + ["--series", str(tmp_path / "file" / "s.csv")]) == 2
    captured = capsys.readouterr()
    assert "cannot write the series" in captured.err and len(captured.err.strip().splitlines()) == 1, captured.err
    assert captured.out == "" and not calls, "the analysis ran"
    assert (tmp_path / "file").read_text() == "x\n"


def test_cli_failed_plot_leaves_old_outputs_as_they_were(tmp_path, pose_csv, capsys, monkeypatch):
    series, fig = tmp_path / "s.csv", tmp_path / "f.png"
    series.write_text("old series\n", encoding="utf-8")
    fig.write_bytes(b"old figure")
    from matplotlib.figure import Figure

    def broken(self, *a, **k):
        raise OSError("No space left on device")

    monkeypatch.setattr(Figure, "savefig", broken)
    rc = main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--series", str(series),
                       "--plot", str(fig)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "f.png: cannot draw the plot" in err and len(err.splitlines()) == 1
    assert series.read_text() == "old series\n" and fig.read_bytes() == b"old figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "poses.csv", "s.csv"]


def test_cli_plot_and_series_replace_old_files(tmp_path, pose_csv, capsys):
    series, fig = tmp_path / "s.csv", tmp_path / "f.svg"
    series.write_text("old series\n", encoding="utf-8")
    fig.write_text("old figure", encoding="utf-8")
    assert main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--series", str(series),
                         "--plot", str(fig)]) == 0
    assert series.read_text().startswith("t,isa,omega") and "<svg" in fig.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.svg", "poses.csv", "s.csv"]


@pytest.mark.parametrize("how", ["rename", "write-protected", "folder"])
def test_cli_series_that_cannot_be_replaced_leaves_the_plot_too(tmp_path, pose_csv, capsys, monkeypatch, how):
    """The series and the plot are one set: when the series cannot be replaced (its rename
    fails, it is write-protected, or a folder took its place), the old plot stays."""
    series, fig = tmp_path / "s.csv", tmp_path / "f.svg"
    fig.write_text("old figure", encoding="utf-8")
    if how == "folder":
        series.mkdir()
    else:
        series.write_text("old series\n", encoding="utf-8")
    if how == "write-protected":
        series.chmod(0o444)
    if how == "rename":
        real = os.replace

        def replace(src, dst):
            if Path(dst).name == "s.csv":
                raise OSError(28, "No space left on device")
            return real(src, dst)

        monkeypatch.setattr(os, "replace", replace)
    rc = main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--plot", str(fig), "--series", str(series)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and str(series) in err, err
    assert ".partial" not in err
    assert fig.read_text() == "old figure"
    if how != "folder":
        assert series.read_text() == "old series\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.svg", "poses.csv", "s.csv"]


def test_body_named_world_is_ambiguous(tmp_path, capsys):
    """With a body called 'world', 'world' is an error and '0' is the inertial frame."""
    rng = np.random.default_rng(51)
    t, _, M = hinge(100.0, 2.0)
    path = write_csv(tmp_path / "w.csv", t, {"world": smooth_path(t, rng), "B": M})
    for pair in (["world", "B"], ["B", "world"], ["world", "0"]):
        assert main_analyze([str(path), "--pair", *pair]) == 2
        err = capsys.readouterr().err.strip()
        assert f"{path}: body 'world':" in err and "use '0' for the inertial frame" in err, err
        assert len(err.splitlines()) == 1
    assert main_analyze([str(path), "--pair", "0", "B", "--json", "--window", "0"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert same_line_direction(np.array(d["axis"]["direction"]), U_AXIS) < 1e-6
    assert np.linalg.norm(np.array(d["axis"]["point"]) - perp(C_AXIS, U_AXIS)) < 1e-4
    both = PoseSequence(t, {"world": M, "0": M})
    with pytest.raises(SpacegenError, match="body '0': .*; rename the body$"):
        both.pose("0")


def _nearest_odd(fs, seconds=0.25):
    """Brute force, in exact rationals: the odd n nearest seconds * fs, ties to the larger."""
    from fractions import Fraction
    x = Fraction(seconds) * fs
    return min(range(1, 2 * int(x) + 3, 2), key=lambda n: (abs(n - x), -n))


@pytest.mark.parametrize("fs", [30, 60, 100, 111, 120, 150, 200, 250, 333, 1000])
def test_auto_window_is_the_nearest_odd_number_of_samples(fs):
    t = np.arange(0.0, 4.0, 1.0 / fs)
    dt = PoseSequence(t, {}).dt
    assert auto_window(dt, len(t)) == _nearest_odd(fs)


def test_auto_window_keeps_its_minimum_and_maximum():
    assert auto_window(0.1, 100) == 5                 # 2.5 samples: 3 is nearest, 5 the least for order 3
    assert auto_window(0.1, 100, polyorder=4) == 7
    assert auto_window(0.001, 40) == 39               # 250 samples wanted, 40 there
    with pytest.raises(SpacegenError, match="fewer than the shortest window"):
        auto_window(0.01, 6, polyorder=5)


def test_min_spread_has_a_floor_above_rounding(capsys):
    t, _, M = hinge(100.0, 2.0, M0=random_pose(np.random.default_rng(1)))
    an = analyse(t, M)
    sp = spherical_test(an.isa, min_spread=1e-30, allowed=an.motion.centred)
    assert 0 <= sp.spread < 1e-12
    assert not sp.spherical and sp.centre is None and "vary too little" in sp.reason
    for bad in (0.0, 1e-20):
        with pytest.raises(SpacegenError, match="min_spread must be at least 1e-09"):
            Thresholds(min_spread=bad)
    assert Thresholds(min_spread=MIN_SPREAD).min_spread == MIN_SPREAD


def test_cli_min_spread_zero_is_an_error(pose_csv, capsys):
    assert main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--min-spread", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "min_spread must be at least 1e-09" in err and len(err.splitlines()) == 1


def test_time_step_message_shows_the_difference(tmp_path, capsys):
    """Times written as short decimals differ from a uniform grid by rounding: with
    --time-tol 0 the message must show two different numbers, each nearer its own value."""
    t, _, M = hinge(100.0, 1.0)
    path = write_csv(tmp_path / "p.csv", np.round(t, 2), {"B": M})
    times = np.array([float(r.split(",")[0]) for r in path.read_text().splitlines()[1:]])
    d = np.diff(times)
    typical = np.median(d)
    i = int(np.flatnonzero(d != typical)[0])
    assert main_analyze([str(path), "--pair", "world", "B", "--time-tol", "0"]) == 2
    err = capsys.readouterr().err
    m = re.search(rf"line {i + 3}: non-uniform sampling, step (\S+) s where the typical step is "
                  r"(\S+) s \(tolerance 0 of a step\)", err)
    assert m, err
    shown_step, shown_typical = float(m[1]), float(m[2])
    assert m[1] != m[2]
    assert abs(shown_step - d[i]) < abs(shown_step - typical)
    assert abs(shown_typical - typical) < abs(shown_typical - d[i])


# --- marker-fit residuals ------------------------------------------------------------

def kabsch_residuals(ref, X):
    """Per-sample RMS residual of the best rigid fit, by scipy's align_vectors."""
    rc = ref - ref.mean(axis=0)
    out = []
    for x in X:
        xc = x - x.mean(axis=0)
        R, _ = Rotation.align_vectors(xc, rc)
        out.append(np.sqrt(np.mean(np.sum((xc - R.apply(rc)) ** 2, axis=1))))
    return np.array(out)


def test_non_rigid_marker_set_is_warned_about_and_reported(tmp_path, capsys):
    """Markers of two bodies that move differently, merged into one body 'seg' by the
    first-underscore rule, do not fit a rigid body; a rigid noisy body fits."""
    rng = np.random.default_rng(61)
    t, _, M = hinge(100.0, 2.0)
    X_b = np.einsum("nij,kj->nki", M[:, :3, :3], MARKERS) + M[:, None, :3, 3]
    X_a = np.broadcast_to(MARKERS[:3] + [0.3, 0.1, -0.2], X_b[:, :3].shape)
    rig = add_noise(smooth_path(t, rng), rng, 0.0, 0.0)
    X_r = np.einsum("nij,kj->nki", rig[:, :3, :3], MARKERS) + rig[:, None, :3, 3]
    X_r = X_r + rng.normal(size=X_r.shape) * 0.5e-3
    cols, names = [t], ["t"]
    for prefix, X in (("seg_A", X_a), ("seg_B", X_b), ("rig", X_r)):
        for k in range(X.shape[1]):
            for a, axis in enumerate("xyz"):
                names.append(f"{prefix}_m{k}_{axis}")
                cols.append(X[:, k, a])
    path = tmp_path / "mk.csv"
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in np.stack(cols, axis=1):
            f.write(",".join(repr(float(x)) for x in row) + "\n")

    assert main_analyze([str(path), "--pair", "rig", "seg", "--json"]) == 0
    captured = capsys.readouterr()
    fits = json.loads(captured.out)["marker_fit"]
    X_seg = np.concatenate([X_a, X_b], axis=1)
    for body, X in (("seg", X_seg), ("rig", X_r)):
        ref = X[0] - X[0].mean(axis=0)
        expected = kabsch_residuals(ref, X)
        radius = np.sqrt(np.mean(np.sum(ref ** 2, axis=1)))
        f = fits[body]
        assert f["markers"] == X.shape[1]
        assert math.isclose(f["max_residual"], expected.max(), rel_tol=1e-6)
        assert math.isclose(f["rms_residual"], np.sqrt(np.mean(expected ** 2)), rel_tol=1e-6)
        assert f["max_residual_t"] == t[np.argmax(expected)]
        assert math.isclose(f["radius"], radius, rel_tol=1e-12)
        assert math.isclose(f["limit"], max(0.005, 0.05 * radius), rel_tol=1e-12)
    assert fits["seg"]["large"] and fits["seg"]["max_residual"] > 0.05
    assert not fits["rig"]["large"] and fits["rig"]["max_residual"] < 2e-3
    warnings_ = captured.err.strip().splitlines()
    assert len(warnings_) == 1
    assert warnings_[0].startswith(f"spacegen analyze: warning: {path}: body 'seg': ")
    assert f"{fits['seg']['max_residual'] * 1000:.3g} mm" in warnings_[0]

    assert main_analyze([str(path), "--pair", "world", "rig"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "marker fit of rig: 4 markers" in captured.out
    assert main_analyze([str(path), "--pair", "world", "seg"]) == 0
    assert "marker fit of seg: 7 markers" in capsys.readouterr().out


def test_pose_file_has_no_marker_fit(pose_csv, capsys):
    assert main_analyze([str(pose_csv), "--pair", "femur", "ulna", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["marker_fit"] is None and captured.err == ""


# --- fast motion and the default window (docs/analysis.md, "Smoothing") ------------

@pytest.mark.parametrize("a_off, b_off", [(0.0, 0.0), (0.4, 0.0), (0.0, 0.4), (1.0, 0.4)])
def test_smoothing_keeps_a_perfect_joint_perfect_wherever_the_frames_are(a_off, b_off):
    """A perfect hinge at 3 Hz (+-0.8 rad) and a perfect ball joint, with A's and B's origins
    a_off and b_off metres from the joint: whatever the window, the hinge's axis is fixed
    (eps 0) and the ball's centre found (the smoothing is linear in the pose entries, so the
    smoothed motion keeps the joint's axis or centre; W is the rigid twist of its velocity
    field), and the peak angular speed is kept to 3 %: the 0.25 s window spans most of a
    period, and the smoothed entries shrink, but M' M^-1 does not."""
    fs = 100.0
    t = np.arange(0.0, 4.0, 1 / fs)
    u, c = np.array([2.0, -1.0, 2.0]) / 3, np.array([-0.1, 0.2, 0.05])
    off = np.cross(u, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(u, [0.0, 0.0, 1.0]))
    a_pose = np.broadcast_to(T(rotvec([0.0, 1.0, 0.0], 0.3)[0], c + a_off * off), (len(t), 4, 4)).copy()
    b_frame = T(np.eye(3), c + b_off * np.cross(u, off))
    hinge = np.linalg.inv(a_pose[0]) @ screw_motion(u, c, 0.8 * np.sin(2 * np.pi * 3.0 * t), M0=b_frame)
    ball = np.linalg.inv(a_pose[0]) @ spherical_motion(t, c, b_frame)
    u_a, c_a = a_pose[0][:3, :3].T @ u, np.linalg.inv(a_pose[0]) @ np.append(c, 1.0)
    for window in (0, 11, auto_window(1 / fs, len(t))):
        an = analyse(t, hinge, a_pose, window=window)
        assert an.fixed_axis.epsilon < 1e-9 and an.fixed_axis.revolute
        assert same_line_direction(an.fixed_axis.direction, u_a) < 1e-9
        assert np.linalg.norm(an.fixed_axis.point - perp(c_a[:3], u_a)) < 1e-9
        sp = analyse(t, ball, a_pose, window=window).spherical
        assert sp.spherical and np.linalg.norm(sp.centre - c_a[:3]) < 1e-9 and sp.rms_distance < 1e-9
    peak = 0.8 * 2 * np.pi * 3.0
    inner = slice(50, -50)
    assert abs(analyse(t, hinge, a_pose).isa.angular_speed[inner].max() / peak - 1) < 0.02   # central differences
    smoothed = analyse(t, hinge, a_pose, window=auto_window(1 / fs, len(t))).isa.angular_speed[inner].max()
    assert abs(smoothed / peak - 1) < 0.03


def test_library_arguments_are_checked(tmp_path):
    """The library refuses what the command line refuses, with a SpacegenError naming it."""
    t = np.linspace(0, 1, 51)
    W = np.zeros((51, 4, 4))
    with pytest.raises(SpacegenError, match="W: expected \\(N, 4, 4\\)"):
        isa_series(t[:3], np.zeros((16, 3, 3)))
    with pytest.raises(SpacegenError, match="t: expected 51 times, one per W"):
        isa_series(t[:3], W)
    flat = isa_series(t[:, None], W.reshape(51, 16))       # other layouts of the same values
    assert np.array_equal(flat.kind, isa_series(t, W).kind)
    H = np.zeros((4, 4))
    for bad in ([0, 0, 0], [np.nan, 0, 1], [0, 1]):
        with pytest.raises(SpacegenError, match="plane normal"):
            acceleration_centre(H, normal=bad)
    with pytest.raises(SpacegenError, match="H: expected a 4x4"):
        acceleration_centre(np.zeros((3, 3)))
    assert acceleration_centre(np.eye(4).ravel()).kind == acceleration_centre(np.eye(4)).kind
    M = np.array([T(Rotation.from_rotvec([0, 0, 0.5 * np.sin(2 * x)]).as_matrix(), [0, 0, 0]) for x in t])
    path = tmp_path / "p.csv"
    write_csv(path, t, {"B": M})
    assert analyze_file(path, "world", "B", window=11.0).options["window"] == 11
    for kw, msg in [({"origin": [0.5, 0.2]}, "origin must be 3 numbers"), ({"window": 5.5}, "window must be 'auto'"),
                    ({"window": "big"}, "window must be 'auto'"), ({"time_tol": float("nan")}, "time_tol"),
                    ({"plane_normal": [0, 0, 0]}, "plane normal")]:
        with pytest.raises(SpacegenError, match=msg):
            analyze_file(path, "world", "B", **kw)
    assert Thresholds(eps_max=np.float32(0.2)).eps_max == np.float32(0.2)


def test_rigid_twist_keeps_a_twist_and_moves_with_the_frame():
    """A rigid twist is its own rigid twist. A velocity field with a symmetric part gets the
    axis where it is nearest to parallel to w; moving the frame's origin by d moves that
    line by d, as for any twist, and the pitch with it when the symmetric part does not
    stretch along w (a field that does has no single speed along its axis)."""
    rng = np.random.default_rng(21)
    w, v = rng.normal(size=3), rng.normal(size=3)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    F = np.zeros((1, 4, 4))
    F[0, :3, :3], F[0, :3, 3] = K, v
    assert np.allclose(rigid_twist(F), F, atol=1e-14)
    u = w / np.linalg.norm(w)
    across = np.eye(3) - np.outer(u, u)
    for S, pitch_too in ((0.05 * rng.normal(size=(3, 3)), False), (across @ rng.normal(size=(3, 3)) @ across, True)):
        G = F.copy()
        G[0, :3, :3] += 0.5 * (S + S.T)
        d = rng.normal(size=3)
        Td = T(np.eye(3), d)
        a, b = isa(rigid_twist(G)[0]), isa(rigid_twist(Td @ G @ np.linalg.inv(Td))[0])
        assert same_line_direction(a.direction, b.direction) < 1e-12
        assert np.linalg.norm(np.cross(a.point + d - b.point, b.direction)) < 1e-12
        assert abs(a.pitch - b.pitch) < 1e-12 or not pitch_too
        field = G[0, :3, :3] @ a.point + G[0, :3, 3]
        assert np.linalg.norm(field - (field @ a.direction) * a.direction) < np.linalg.norm(v - (v @ u) * u)


def test_equal_times_are_reported_short(tmp_path):
    path = tmp_path / "p.csv"
    rows = [[0.01 * k] + [float(x) for x in np.eye(4)[:3].ravel()] for k in range(30)]
    rows[20][0] = rows[19][0]
    header = "t," + ",".join(f"B_M{r}{c}" for r in range(3) for c in range(4))
    path.write_text(header + "\n" + "\n".join(",".join(repr(x) for x in row) for row in rows) + "\n")
    with pytest.raises(SpacegenError, match=r"line 22: time does not increase \(0\.19 then 0\.19\)"):
        load_poses(path)


def test_condition_of_no_motion_is_nan_not_a_ratio_of_rounding_errors():
    rng = np.random.default_rng(11)
    w, al = rng.normal(size=3), rng.normal(size=3)
    G = skew3(al) + skew3(w) @ skew3(w)
    H = np.zeros((4, 4))
    H[:3, :3] = G
    moving = acceleration_centres(np.stack([H, 1e-9 * H, np.zeros((4, 4))]), floor=1e-6)
    assert moving[0].kind == "point" and math.isclose(moving[0].condition, np.linalg.cond(G))
    for c in moving[1:]:
        assert c.kind == "none" and math.isnan(c.condition)
    planar = acceleration_centres(np.stack([H, 1e-9 * H]), normal=(0, 0, 1), floor=1e-6)
    assert planar[0].kind == "line" and np.isfinite(planar[0].condition)
    assert planar[1].kind == "none" and math.isnan(planar[1].condition)


# --- strict numbers, option errors, ignored columns ------------------------------------

def ab_poses(tmp_path, name="ab.csv", extra=None):
    """30 samples of a hinge B on a moving A; ``extra``: more columns {name: values}."""
    rng = np.random.default_rng(5)
    t, _, M = hinge(100.0, 0.3)
    MA = smooth_path(t, rng)
    path = write_csv(tmp_path / name, t, {"A": MA, "B": MA @ M})
    if extra:
        lines = path.read_text().splitlines()
        lines = [lines[0] + "," + ",".join(extra)] + [
            line + "," + ",".join(repr(float(v[k])) for v in extra.values()) for k, line in enumerate(lines[1:])]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize("text", ["0_1", "１.５", "١٢"])
def test_pose_and_marker_numbers_are_plain_ascii(tmp_path, capsys, text):
    path = ab_poses(tmp_path)
    lines = path.read_text().splitlines()
    row = lines[6].split(",")
    row[2] = text
    lines[6] = ",".join(row)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert main_analyze([str(path), "--pair", "A", "B"]) == 2
    assert capsys.readouterr().err == f"spacegen analyze: error: {path}: line 7, column A_M01: not a number: {text!r}\n"
    t, _, M = hinge(100.0, 0.3)
    write_marker_csv(tmp_path / "m.csv", t, {"B": M}, MARKERS)
    ref = tmp_path / "ref.csv"
    ref.write_text(f"body,marker,x,y,z\nB,m0,0.05,0,0\nB,m1,0,{text},0.01\nB,m2,-0.04,-0.02,0.03\n", encoding="utf-8")
    assert main_analyze([str(tmp_path / "m.csv"), "--markers-ref", str(ref), "--pair", "world", "B"]) == 2
    assert capsys.readouterr().err == f"spacegen analyze: error: {ref}: line 3, column y: not a number: {text!r}\n"


@pytest.mark.parametrize("args, expected", [
    (["--pair", "A"], "argument --pair: expected 2 arguments"),
    (["--pair", "A", "B", "--frob"], "unrecognized arguments: --frob"),
    (["--pair", "A", "B", "--eps-max", "0_1"], "argument --eps-max: '0_1' is not a number"),
    (["--pair", "A", "B", "--cond-max", "１"], "argument --cond-max: '１' is not a number"),
    (["--pair", "A", "B", "--origin", "0", "0", "1_0"], "argument --origin: '1_0' is not a number"),
    (["--pair", "A", "B", "--polyorder", "1_0"], "argument --polyorder: '1_0' is not a whole number"),
    (["--pair", "A", "B", "--plane-normal", "nan", "0", "1"], "argument --plane-normal: 'nan' is not finite"),
])
def test_argument_errors_start_with_spacegen_analyze(tmp_path, capsys, args, expected):
    """As README.md says (and every other message of analyze does): 'spacegen analyze: error:'."""
    assert main_analyze([str(ab_poses(tmp_path)), *args]) == 2
    err = capsys.readouterr().err
    assert err == f"spacegen analyze: error: {expected} (see spacegen analyze -h)\n", err


def test_a_window_in_other_digits_is_refused(tmp_path, capsys):
    assert main_analyze([str(ab_poses(tmp_path)), "--pair", "A", "B", "--window", "١١"]) == 2
    assert "--window must be 'auto' or a number of samples, got '١١'" in capsys.readouterr().err


@pytest.mark.parametrize("normal", [(1e-300, 0, 0), (0, 0, 1e-200), (1e300, 1e300, 0), (5e-324, 0, 5e-324),
                                    (1.7e308, -1.7e308, 1.7e308)])
def test_a_plane_normal_of_any_size_is_its_direction(normal):
    unit = np.sign(normal) * (np.abs(normal) == max(np.abs(normal)))
    unit = unit / np.linalg.norm(unit)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = plane_normal_vector(normal)
        rng = np.random.default_rng(2)
        H = np.zeros((5, 4, 4))
        H[:, :3, :] = rng.normal(size=(5, 3, 4))
        scaled, plain = acceleration_centres(H, normal=normal), acceleration_centres(H, normal=unit)
    assert np.allclose(got, unit, rtol=0, atol=1e-15)
    assert [(c.kind, c.condition) for c in scaled] == [(c.kind, c.condition) for c in plain]


def test_cli_plane_normal_tiny_huge_or_zero(tmp_path, capsys):
    path = ab_poses(tmp_path)
    outs = []
    for normal in (["1e-300", "0", "0"], ["1e-200", "0", "0"], ["1e300", "1e300", "0"], ["1", "0", "0"]):
        assert main_analyze([str(path), "--pair", "A", "B", "--json", "--plane-normal", *normal]) == 0
        captured = capsys.readouterr()
        assert captured.err == ""
        outs.append(json.loads(captured.out)["acceleration_centre"])
    assert outs[0] == outs[1] == outs[3]
    assert main_analyze([str(path), "--pair", "A", "B", "--plane-normal", "0", "-0", "0"]) == 2
    assert capsys.readouterr().err == ("spacegen analyze: error: --plane-normal: (0, 0, 0) is zero; a plane"
                                       " needs a non-zero normal\n")
    for bad in ([np.inf, 0, 1], [np.nan, 0, 0]):
        with pytest.raises(SpacegenError, match=r"plane normal: \((inf|nan), 0, \d\) is not finite"):
            plane_normal_vector(bad)


def test_unknown_pose_columns_are_warned_about(tmp_path, capsys):
    """As simulate warns about the columns it ignores: one line that lists them."""
    n = 30
    path = ab_poses(tmp_path, extra={"A_M99": np.ones(n), "junk": np.zeros(n), "B_M30": np.zeros(n)})
    assert main_analyze([str(path), "--pair", "A", "B", "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == (f"spacegen analyze: warning: {path}: line 1: ignored 3 columns that the analysis"
                            " does not read (the pose columns are <body>_M00 ... <body>_M23): A_M99, junk, B_M30\n")
    clean = ab_poses(tmp_path, "clean.csv")
    assert json.loads(captured.out)["epsilon"] == pytest.approx(
        analyze_file(clean, "A", "B").fixed_axis.epsilon, rel=1e-12)
    assert main_analyze([str(clean), "--pair", "A", "B"]) == 0 and capsys.readouterr().err == ""
    seq = load_poses(path)
    np.savez(tmp_path / "p.npz", t=seq.t, odd=seq.t, **{f"{b}_{e}": seq.pose(b)[:, int(e[1]), int(e[2])]
                                                           for b in seq.bodies for e in ENTRY_NAMES})
    assert load_poses(tmp_path / "p.npz").warnings == [
        (f"{tmp_path / 'p.npz'}: ignored 1 array that the analysis does not read (the pose columns are"
         " <body>_M00 ... <body>_M23): odd")]


def test_unknown_marker_columns_are_warned_about(tmp_path, capsys):
    t, _, M = hinge(100.0, 0.3)
    path = tmp_path / "m.csv"
    write_marker_csv(path, t, {"A": np.broadcast_to(np.eye(4), M.shape), "B": M}, MARKERS)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0] + ",A_m9_w,note"] + [ln + ",1,2" for ln in lines[1:]]) + "\n", encoding="utf-8")
    assert main_analyze([str(path), "--pair", "A", "B"]) == 0
    assert capsys.readouterr().err == (
        f"spacegen analyze: warning: {path}: line 1: ignored 2 columns that the analysis does not read"
        " (the marker columns are <body>_<marker>_x/_y/_z): A_m9_w, note\n")
    ref = tmp_path / "ref.csv"
    write_reference(ref, ["B"], MARKERS)
    assert main_analyze([str(path), "--markers-ref", str(ref), "--pair", "world", "B"]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"spacegen analyze: warning: {path}: line 1: ignored 14 columns that the analysis does"
                          " not read (the marker columns are those of the markers in the reference): A_m0_x,"
                          " A_m0_y, A_m0_z, A_m1_x, A_m1_y, A_m1_z and 8 more\n"), err
    assert len(err.splitlines()) == 1


# --- the options: one check for the library and the command ---------------------

@pytest.mark.parametrize("kw, flags, library, command", [
    ({"time_tol": 1.0}, ["--time-tol", "1"], "time_tol must be in [0, 1), got 1",
     "--time-tol must be in [0, 1), got 1"),
    ({"time_tol": -0.5}, ["--time-tol", "-0.5"], "time_tol must be in [0, 1), got -0.5",
     "--time-tol must be in [0, 1), got -0.5"),
    ({"window": -3}, ["--window", "-3"], "window must be >= 0, got -3", "--window must be >= 0, got -3"),
    ({"window": "3x"}, ["--window", "3x"], "window must be 'auto' or a number of samples, got '3x'",
     "--window must be 'auto' or a number of samples, got '3x'"),
    ({"polyorder": 11}, ["--polyorder", "11"], "polyorder must be from 0 to 10", "--polyorder must be from 0 to 10"),
    ({"polyorder": -1}, ["--polyorder", "-1"], "polyorder must be from 0 to 10", "--polyorder must be from 0 to 10"),
    ({"origin": [2e6, 0, 0]}, ["--origin", "2e6", "0", "0"], "origin must be finite and within +-1e+06 m",
     "--origin must be finite and within +-1e+06 m"),
    ({"plane_normal": [0, 0, 0]}, ["--plane-normal", "0", "0", "0"], "plane normal: (0, 0, 0) is zero",
     "--plane-normal: (0, 0, 0) is zero"),
])
def test_library_callers_get_the_checks_of_the_command(tmp_path, capsys, kw, flags, library, command):
    """analyze_file and check_options refuse what the command refuses, with the same message
    (the option named as the library's argument); --time-tol 1 was refused by the command
    only, --polyorder 11 and --origin 2e6 were accepted by the library."""
    path = ab_poses(tmp_path)
    with pytest.raises(SpacegenError) as err:
        analyze_file(path, "A", "B", **kw)
    assert str(err.value).startswith(library), str(err.value)
    with pytest.raises(SpacegenError) as err:
        check_options(**kw)
    assert str(err.value).startswith(library), str(err.value)
    assert main_analyze([str(path), "--pair", "A", "B", *flags]) == 2
    out = capsys.readouterr().err
    assert out.startswith(f"spacegen analyze: error: {command}") and len(out.splitlines()) == 1, out


def test_a_time_tol_of_a_whole_step_is_refused_by_the_pose_readers(tmp_path):
    with pytest.raises(SpacegenError, match=r"time_tol must be in \[0, 1\), got 1"):
        load_poses(ab_poses(tmp_path), time_tol=1)


def test_check_options_gives_the_window_and_order_as_used():
    assert check_options("auto", 3) == ("auto", 3)
    assert check_options(" 11 ", 2.0) == (11, 2)
    assert check_options(np.int64(0), np.int32(0), time_tol=0, origin=[1e6, 0, -1e6]) == (0, 0)


def test_an_os_error_of_analyze_has_its_prefix(tmp_path, capsys, monkeypatch):
    """Every error line of analyze starts with 'spacegen analyze: error:' (an OSError that
    reached the command line read 'spacegen: error:')."""
    import generator.cli.analyze as command

    def broken(*args, **kwargs):
        raise OSError(5, "Input/output error", str(tmp_path / "ab.csv"))

    monkeypatch.setattr(command, "analyze_file", broken)
    assert main_analyze([str(ab_poses(tmp_path)), "--pair", "A", "B"]) == 2
    assert capsys.readouterr().err == f"spacegen analyze: error: {tmp_path / 'ab.csv'}: Input/output error\n"
