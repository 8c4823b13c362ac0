"""What an :class:`~generator.analysis.run.Analysis` gives the user: the text report, the
marker-fit warnings, the per-sample series CSV and the figure."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from generator.analysis.run import Analysis
from generator.fileio import atomic_open, write_bytes
from generator.plotting import figure_bytes, require_matplotlib


def _fmt(v) -> str:
    if v is None:
        return "none"
    return "(" + ", ".join(f"{x:+.4f}" for x in v) + ")"


def _fixed_axis_lines(an: Analysis) -> list[str]:
    """epsilon, p*, the fitted axis and its spread; one line saying they are undefined when
    there is no fit (fewer than 3 usable rotation samples: at rest, pure translation, too
    short a record), instead of lines of nan."""
    fa, th = an.fixed_axis, an.thresholds
    if fa.n_used < 3 or math.isnan(fa.epsilon):
        return [f"  epsilon, mean pitch p* and fitted axis: undefined ({fa.reason or 'no fit'})"]
    return [
        f"  epsilon = max|L - L*| = {fa.epsilon:.4g}   (eps_max {th.eps_max:g}; B in units of "
        f"{th.length_scale:g} m, about {_fmt(fa.origin)})",
        f"  mean pitch p* = {fa.mean_pitch:.4g} m/rad   (pitch_max {th.pitch_max:g})",
        f"  fitted axis: direction {_fmt(fa.direction)}, point {_fmt(fa.point)} m",
        f"    ISA spread about it: {math.degrees(fa.rms_angle):.3g} deg RMS, "
        f"{fa.rms_distance * 1000:.3g} mm RMS",
    ]


def text_report(an: Analysis) -> str:
    m, fa, sp, th = an.motion, an.fixed_axis, an.spherical, an.thresholds
    c = an.isa.counts()
    kinds = [x.kind for x in an.acceleration]
    lines = [
        f"{an.source}: motion of {m.b} relative to {m.a}, in the frame of {m.a}",
        f"  {len(m.t)} samples, dt = {m.dt:.6g} s; ISA: {c['rotation']} rotation, "
        f"{c['translation']} translation, {c['undefined']} undefined "
        f"(omega_min {th.omega_min:g} rad/s, v_min {th.v_min:g} m/s)",
        *_fixed_axis_lines(an),
        f"  revolute joint: {'yes' if fa.revolute else 'no'}"
        + ("" if fa.revolute else f": {fa.reason}"),
        f"  spherical joint: {'yes' if sp.spherical else 'no'}"
        + ("" if sp.spherical else f": {sp.reason}")
        + (f"; centre {_fmt(sp.centre)} m, RMS distance {sp.rms_distance * 1000:.3g} mm"
           if sp.centre is not None else ""),
        f"  acceleration centre: point at {kinds.count('point')} samples, line at "
        f"{kinds.count('line')}, none at {kinds.count('none')} (cond_max {th.cond_max:g})",
    ]
    for body, fit in an.marker_fits.items():
        lines.append(f"  marker fit of {body}: {fit.markers} markers, RMS residual "
                     f"{fit.rms * 1000:.3g} mm, largest {fit.residual[fit.worst] * 1000:.3g} mm "
                     f"at t = {m.t[fit.worst]:g} s (limit {fit.limit * 1000:.3g} mm)")
    return "\n".join(lines)


def fit_warnings(an: Analysis) -> list[str]:
    """One line per body of the pair whose markers do not fit a rigid body (:attr:`MarkerFit.large`)."""
    out = []
    for body, fit in an.marker_fits.items():
        if fit.large:
            out.append(f"{an.source}: body {body!r}: the markers do not move as one rigid body: "
                       f"marker-fit RMS residual {fit.residual[fit.worst] * 1000:.3g} mm at "
                       f"t = {an.motion.t[fit.worst]:g} s ({fit.rms * 1000:.3g} mm over all samples),"
                       f" above {fit.limit * 1000:.3g} mm (markers of two bodies under one name, "
                       "a swapped label, a wrong unit?)")
    return out


def write_series(f, an: Analysis) -> None:
    s = an.isa
    names = ["t", "isa", "omega", "speed", "ux", "uy", "uz", "px", "py", "pz", "pitch",
             "deviation", "acc", "acc_x", "acc_y", "acc_z", "acc_dx", "acc_dy", "acc_dz", "cond_G"]
    w = csv.writer(f, lineterminator="\n")
    w.writerow(names)
    for i, ac in enumerate(an.acceleration):
        pt = ac.point if ac.point is not None else [math.nan] * 3
        dr = ac.direction if ac.direction is not None else [math.nan] * 3
        nums = [s.angular_speed[i], s.speed[i], *s.direction[i], *s.point[i], s.pitch[i],
                an.fixed_axis.deviation[i]]
        w.writerow([repr(float(s.t[i])), s.kind[i], *(f"{x:.9g}" for x in nums), ac.kind,
                    *(f"{x:.9g}" for x in [*pt, *dr, ac.condition])])


def write_series_csv(path: str | Path, an: Analysis) -> None:
    """Per-sample ISA and acceleration-centre table (see docs/analysis.md), written
    through a temporary file (:func:`generator.fileio.atomic_open`)."""
    with atomic_open(path, "the series") as f:
        write_series(f, an)


def plot_analysis(an: Analysis, path: str | Path) -> None:
    """Save a figure: the ISA locus in 3D with the fitted axis, and ``|L - L*|``
    and the pitch over time.  The format follows the suffix; the file is replaced
    only once the figure is complete."""
    write_bytes(path, render_plot(an, path), "the plot")


def render_plot(an: Analysis, path: str | Path) -> bytes:
    """The figure of :func:`plot_analysis` in the format of ``path``'s suffix."""
    return figure_bytes(analysis_figure(an), path, dpi=110)


def analysis_figure(an: Analysis):
    """The matplotlib Figure of :func:`plot_analysis`: the ISA locus in a cube of equal
    scales around the fitted axis, ``|L - L*|`` and the pitch over time."""
    require_matplotlib()
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)
    from matplotlib.figure import Figure

    s, fa, th = an.isa, an.fixed_axis, an.thresholds
    fig = Figure(figsize=(11, 5), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    idx = np.flatnonzero(np.isfinite(fa.deviation))
    centre = fa.point if np.all(np.isfinite(fa.point)) else np.zeros(3)
    reach = 0.025
    if idx.size:
        U, P = s.direction[idx], s.point[idx]
        Q = P + U * np.sum((centre - P) * U, axis=1, keepdims=True)
        half = max(0.02, 2.0 * float(np.percentile(np.linalg.norm(Q - centre, axis=1), 90)))
        reach = 1.25 * half
        colours = (s.t[idx] - s.t[0]) / max(s.t[-1] - s.t[0], 1e-12)
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        for q, u, col in zip(Q, U, colours):
            seg = np.stack([q - half * u, q + half * u])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=cmap(col), lw=0.6, alpha=0.6)
        if np.all(np.isfinite(fa.direction)):
            seg = np.stack([centre - 1.2 * half * fa.direction, centre + 1.2 * half * fa.direction])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="k", lw=2.5, label="fitted axis")
            ax.legend(loc="upper left")
    if an.spherical.centre is not None:
        ax.scatter(*an.spherical.centre, color="r", s=30)
        reach = max(reach, 1.1 * float(np.max(np.abs(an.spherical.centre - centre))))
    # a cube of equal scales around the axis: the locus in proportion, ticks without offsets
    for lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        lim(c - reach, c + reach)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.get_major_formatter().set_useOffset(False)
    ax.set_box_aspect((1, 1, 1), zoom=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)", labelpad=10)
    ax.set_title(f"ISA of {an.motion.b} in {an.motion.a}, used samples (colour: time)")
    a1 = fig.add_subplot(2, 2, 2)
    a1.plot(s.t, fa.deviation, lw=1)
    a1.axhline(th.eps_max, color="r", ls="--", lw=1, label=f"eps_max {th.eps_max:g}")
    a1.set_ylabel("|L - L*|")
    a1.set_title(f"epsilon = {fa.epsilon:.4g}, revolute: {'yes' if fa.revolute else 'no'}")
    a1.legend(loc="upper right")
    a2 = fig.add_subplot(2, 2, 4, sharex=a1)
    a2.plot(s.t, np.where(np.isfinite(fa.deviation), s.pitch, np.nan), lw=1)
    for sgn in (1, -1):
        a2.axhline(sgn * th.pitch_max, color="r", ls="--", lw=1)
    a2.set_ylabel("pitch (m/rad)")
    a2.set_xlabel("t (s)")
    a2.set_title(f"p* = {fa.mean_pitch:.4g} m/rad")
    return fig
