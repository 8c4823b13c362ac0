"""``spacegen animate``: a 3D animation of a flight written by ``spacegen simulate --out``.

Each frame draws, at the flight time ``t0 + k / fps`` (the trajectory row nearest to it):
every segment, as lines (its origin to its centre of mass and to its children's origins)
or as the ellipsoid of its inertia (the uniform solid ellipsoid with the segment's mass,
centre of mass and inertia tensor); the trunk frame (x red, y green, z blue); and the
angular momentum about the centre of mass, drawn from the centre of mass.  The view
follows the centre of mass.  The trajectory holds the trunk's pose only: the limbs come
from the flight's motion file (``--motion``; held at its ends outside its span), and are
drawn at q = 0 without it.  The poses of the segments come from the numpy reference
(:mod:`generator.reference`).

matplotlib's writers make the file: Pillow for GIF, ffmpeg (when on the PATH) for MP4.
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

from generator import reference
from generator import simulate as S
from generator.errors import SpacegenError
from generator.fileio import write_text
from generator.model import Model
from generator.rotations import ROT_TOL, trunk_angles
from generator.tables import read_table

FORMATS = ("gif", "mp4")
MAX_FPS = 240.0
MIN_FPS = 0.002
"""Fewest frames per second: 500 s a frame, within the longest frame a GIF holds (655.35 s,
16 bits of hundredths of a second; Pillow fails on a longer one)."""
MAX_GIF_FPS = 50.0
"""Most frames per second in a GIF: its frames last whole hundredths of a second, and
viewers (browsers) play a frame of 0 or 1 hundredth for a tenth of a second."""
MAX_FRAMES = 20_000
MAX_GIF_FRAMES = 2_000
"""Most frames in a GIF: Pillow holds every frame of one in memory until it writes the file
(about 0.7 MB a frame here, so 1.4 GB; 20000 frames would be 14 GB); an MP4 streams them."""
MATCH_TOL = 1e-6
"""How far (m, or relative for the momentum) the trajectory's first centre of mass and
angular momentum may be from the model's before a warning says they do not match."""


def check_output(path: str | Path) -> None:
    """A SpacegenError, before anything is drawn, when ``path`` cannot be written by the
    writers at hand (matplotlib missing; MP4 without ffmpeg; another suffix) or its folder
    does not exist (it is not made)."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise SpacegenError(f"{path}: the animation must end with .gif or .mp4")
    folder = Path(path).parent
    if not folder.is_dir():
        problem = "is not a folder" if folder.exists() else "does not exist"
        raise SpacegenError(f"{path}: the folder {folder} {problem}; nothing was written")
    try:
        from matplotlib import animation
    except ImportError:
        raise SpacegenError("spacegen animate needs matplotlib (pip install 'spacegen[plot]')") from None
    if suffix == "mp4" and not animation.writers.is_available("ffmpeg"):
        raise SpacegenError(f"{path}: writing MP4 needs ffmpeg on the PATH (not found); install it, or"
                            " write a .gif")


def _is_gif(path: str | Path | None) -> bool:
    return path is not None and Path(path).suffix.lower() == ".gif"


def check_fps(fps: float, path: str | Path | None = None) -> None:
    """A SpacegenError unless ``fps`` is from :data:`MIN_FPS` to :data:`MAX_FPS` (to
    :data:`MAX_GIF_FPS` for a ``path`` ending with .gif)."""
    if not MIN_FPS <= fps <= MAX_FPS:
        raise SpacegenError(f"--fps {fps:g}: must be from {MIN_FPS:g} (a frame lasts at most"
                            f" {1 / MIN_FPS:g} s) to {MAX_FPS:g}")
    if _is_gif(path) and fps > MAX_GIF_FPS:
        raise SpacegenError(f"--fps {fps:g}: a GIF holds at most {MAX_GIF_FPS:g} frames per second (its frames"
                            " last whole hundredths of a second, and viewers play shorter ones at 10 per"
                            " second); use a lower --fps, or write an MP4")


def gif_durations(n: int, fps: float) -> list[int]:
    """The lengths (ms, whole hundredths of a second, as a GIF keeps them) of ``n`` frames
    at ``fps``: frame k starts at k / fps rounded to a hundredth, so that the animation
    keeps to the flight's time instead of losing the rounding of every frame."""
    starts = np.round(100.0 * np.arange(n + 1) / fps)
    return [int(10 * d) for d in np.diff(starts)]


def read_trajectory(path: str | Path, model: Model) -> S.Trajectory:
    """The trajectory CSV of ``spacegen simulate --out`` (its columns :data:`simulate.COLUMNS`)."""
    src = str(path)
    table = read_table(path, "trajectory file")
    header = list(table.columns)
    missing = [c for c in S.COLUMNS if c not in header]
    if missing:
        raise SpacegenError(f"{src}: line {table.header_line}: missing columns {', '.join(missing)}"
                            " (expected the output of spacegen simulate --out)")
    extra = [c for c in header if c not in S.COLUMNS]
    if extra:
        raise SpacegenError(f"{src}: line {table.header_line}: unknown column {extra[0]!r}"
                            " (expected the output of spacegen simulate --out)")
    rows = np.column_stack([table.columns[c] for c in S.COLUMNS])
    if len(rows) < 2:
        raise SpacegenError(f"{src}: {len(rows)} row{'s' if len(rows) != 1 else ''}; a flight needs at least 2")
    bad = np.flatnonzero(~np.isfinite(rows).all(axis=1))
    if bad.size:
        raise SpacegenError(f"{src}: {table.where(int(bad[0]))}: not a finite number")
    with np.errstate(over="ignore"):
        d = np.diff(rows[:, 0])
    if (d <= 0).any():
        i = int(np.argmax(d <= 0)) + 1
        raise SpacegenError(f"{src}: {table.where(i)}, column t: time does not increase")
    if not np.isfinite(d).all():
        i = int(np.argmax(~np.isfinite(d))) + 1
        raise SpacegenError(f"{src}: {table.where(i)}, column t: {rows[i, 0]:g} s after {rows[i - 1, 0]:g} s,"
                            " a time step beyond a double")
    traj = S.Trajectory(model, "?", float(np.median(d)), rows)
    R = traj.M01[:, :3, :3]
    off = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    if (off > ROT_TOL).any() or (np.linalg.det(R) <= 0).any():
        i = int(np.argmax((off > ROT_TOL) | (np.linalg.det(R) <= 0)))
        raise SpacegenError(f"{src}: {table.where(i)}: M00..M22 is not a rotation")
    return traj


def joint_samples(traj: S.Trajectory, model: Model, motion: S.Motion | None, times) -> np.ndarray:
    """(len(times), nq) q of the limbs at ``times``, zero without a motion; before the
    motion's first sample and after its last the limbs are held there (:func:`joint_state`)."""
    return joint_state(model, motion, times)[0]


def joint_state(model: Model, motion: S.Motion | None, times) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd), each (len(times), nq), of the limbs at ``times``: the motion's within its
    span; outside it held at its first or last sample, q there and qd = 0 (``simulate``
    flies a motion over its own span only, and the continuation of its end spline pieces
    is no motion of the flight); zero without a motion."""
    times = np.asarray(times, dtype=float).ravel()
    if motion is None:
        return np.zeros((len(times), model.nq)), np.zeros((len(times), model.nq))
    inside = np.clip(times, motion.t[0], motion.t[-1])
    out = motion(inside)
    q, qd = out[:, 0, :], out[:, 1, :]
    qd[times != inside] = 0.0
    return q, qd


def check_match(traj: S.Trajectory, model: Model, motion: S.Motion | None) -> list[str]:
    """Warnings when the trajectory's first centre of mass or angular momentum is not the
    one ``model`` has there (another model or another motion), or outlasts the motion.
    The limbs at the first row are those drawn (:func:`joint_state`)."""
    out = []
    t0 = traj.t[0]
    q, qd = (x[0] for x in joint_state(model, motion, [t0]))
    res = reference.evaluate(model, reference.State(traj.M01[0], traj.W01[0], q, qd, np.zeros(model.nq)))
    if model.nq == 0:    # no limbs, no motion to give
        src, hint = "", "another model?"
    elif motion is None:
        src = " with the limbs at rest at q = 0"
        hint = "the limbs of the flight moved? give its motion file with --motion (or is it another model?)"
    else:
        src, hint = f" with {motion.source}", "another model or motion?"
    if np.abs(res.com - traj.com[0]).max() > MATCH_TOL:
        out.append(f"the trajectory's centre of mass at t = {t0:g} s is {np.linalg.norm(res.com - traj.com[0]):.3g} m"
                   f" from the one of model '{model.name}'{src}: {hint}")
    scale = max(np.linalg.norm(traj.h[0]), 1.0)
    if np.abs(res.h_com - traj.h[0]).max() > MATCH_TOL * scale:
        out.append(f"the trajectory's angular momentum at t = {t0:g} s is not the one of model '{model.name}'"
                   f"{src}: {hint}")
    if motion is not None and (traj.t[0] < motion.t[0] - 1e-9 or traj.t[-1] > motion.t[-1] + 1e-9):
        out.append(f"the trajectory ({traj.t[0]:g} to {traj.t[-1]:g} s) outlasts {motion.source}"
                   f" ({motion.t[0]:g} to {motion.t[-1]:g} s): the limbs are held at its ends")
    return out


def inertia_matrix(inertia) -> np.ndarray:
    """The 3x3 tensor of ``(Ixx, Iyy, Izz, Ixy, Iyz, Ixz)`` (model order, tensor entries)."""
    Ixx, Iyy, Izz, Ixy, Iyz, Ixz = (float(x) for x in inertia)
    return np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])


def ellipsoid(mass: float, I: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(semi-axes (3,), axes R (3, 3), columns): the uniform solid ellipsoid of ``mass``
    whose inertia about its centre is ``I``.  Along its principal axes a solid ellipsoid
    has I_x = m (b^2 + c^2) / 5, so a^2 = 5 (I_y + I_z - I_x) / (2 m)."""
    moments, R = np.linalg.eigh(np.asarray(I, dtype=float))
    sq = 5.0 * (moments.sum() - 2.0 * moments) / (2.0 * mass)
    return np.sqrt(np.maximum(sq, 0.0)), R


def _segments(model: Model, p=None):
    """Per body: its centre of mass, its children, and its ellipsoid (body frame)."""
    value = model.resolver(p)
    out = []
    for i, b in enumerate(model.bodies):
        com = np.array([float(value(x)) for x in b.com])
        axes, R = ellipsoid(float(value(b.mass)), inertia_matrix([value(x) for x in b.inertia]))
        children = [j for j in range(1, len(model.bodies)) if model.parent_index[j] == i]
        out.append((com, children, axes, R))
    return out


def body_poses(model: Model, M01: np.ndarray, q: np.ndarray, p=None) -> list[np.ndarray]:
    """M0i of every body (inertial frame) at trunk pose M01 and joint coordinates q."""
    z = np.zeros(model.nq)
    M1, _, _, _ = reference.kinematics(model, q, z, z, p)
    return [M01 @ M for M in M1]


def frame_rows(traj: S.Trajectory, fps: float, path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(times, row indices) of the frames: t0 + k / fps up to the last row, each drawn
    from the nearest row; at most :data:`MAX_FRAMES` (:data:`MAX_GIF_FRAMES` for a ``path``
    ending with .gif)."""
    t = traj.t
    with np.errstate(over="ignore"):
        span = float(t[-1] - t[0])
        count = np.floor(span * fps + 1e-9) + 1     # inf for a span beyond a double
    gif = _is_gif(path)
    limit = MAX_GIF_FRAMES if gif else MAX_FRAMES
    if not count <= limit:
        many = f"{int(count)}" if np.isfinite(count) else "too many"
        raise SpacegenError(f"--fps {fps:g}: {many} frames for {span:g} s of flight; the limit is"
                            f" {limit}{' for a GIF' if gif else ''} (use a lower --fps"
                            f"{', or write an MP4' if gif else ''})")
    n = int(count)
    times = t[0] + np.arange(n) / fps
    idx = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    idx = np.where(np.abs(t[idx - 1] - times) <= np.abs(t[idx] - times), idx - 1, idx)
    return times, idx


def animate(traj: S.Trajectory, model: Model, path: str | Path, *, motion: S.Motion | None = None,
            fps: float = 30.0, style: str = "lines", p=None) -> int:
    """Write the animation of ``traj`` to ``path`` (.gif or .mp4; replaced in one rename);
    returns the number of frames."""
    check_output(path)
    check_fps(fps, path)
    if style not in ("lines", "ellipsoids"):
        raise SpacegenError(f"--style {style!r}: expected lines or ellipsoids")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    times, idx = frame_rows(traj, fps, path)
    q = joint_samples(traj, model, motion, times)
    segs = _segments(model, p)
    poses = [body_poses(model, traj.M01[k], q[f], p) for f, k in enumerate(idx)]
    com = traj.com[idx]
    reach = max(np.linalg.norm(M[:3, 3] - c) + np.linalg.norm(s[0]) + (s[2].max() if style == "ellipsoids" else 0)
                for Ms, c in zip(poses, com) for M, s in zip(Ms, segs))
    half = 1.2 * max(reach, 0.1)
    h = traj.h[idx]
    hmax = np.linalg.norm(h, axis=1).max()
    angles = np.degrees(trunk_angles(traj.M01)[idx])
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")

    def draw(f: int):
        ax.cla()
        c = com[f]
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
        ax.set_zlim(c[2] - half, c[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        Ms = poses[f]
        for M, (bcom, children, axes, R) in zip(Ms, segs):
            o = M[:3, 3]
            g = M[:3, :3] @ bcom + o
            if style == "lines":
                pts = [(o, g)] + [(o, Ms[j][:3, 3]) for j in children]
                for a, b in pts:
                    ax.plot(*np.column_stack([a, b]), color="0.2", lw=2)
                ax.scatter(*g, color="0.2", s=8)
            else:
                surf = (sphere * axes) @ R.T @ M[:3, :3].T + g
                ax.plot_surface(surf[..., 0], surf[..., 1], surf[..., 2], color="tab:orange", alpha=0.5,
                                linewidth=0, shade=True)
        trunk = Ms[0]
        size = 0.4 * half
        for k, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
            ax.plot(*np.column_stack([trunk[:3, 3], trunk[:3, 3] + size * trunk[:3, k]]), color=colour, lw=2)
        if hmax > 0:
            tip = c + 0.8 * half * h[f] / hmax
            ax.plot(*np.column_stack([c, tip]), color="tab:purple", lw=3, label="angular momentum")
            ax.scatter(*tip, color="tab:purple", s=20, marker="^")
            ax.legend(loc="upper right", fontsize=8)
        som, tilt, twist = angles[f]
        ax.set_title(f"{model.name}  t = {times[f]:.3f} s\nsomersault {som:.0f}, tilt {tilt:.0f},"
                     f" twist {twist:.0f} deg", fontsize=10)
        return []

    path = Path(path)
    suffix = path.suffix.lower()
    writer = _gif_writer(animation)(fps=fps) if _is_gif(path) else animation.FFMpegWriter(fps=fps)
    try:
        # matplotlib's writers want a file name: render in a private folder, then
        # publish the bytes through the one output writer
        with tempfile.TemporaryDirectory(prefix="spacegen-animate-") as scratch:
            frames = Path(scratch) / f"flight{suffix}"
            anim = animation.FuncAnimation(fig, draw, frames=len(times), blit=False)
            anim.save(str(frames), writer=writer, dpi=80)
            data = frames.read_bytes()
    except subprocess.CalledProcessError as err:    # ffmpeg failed (no H.264 encoder in its build...)
        said = err.stderr.decode(errors="replace") if isinstance(err.stderr, bytes) else err.stderr or ""
        last = said.strip().splitlines()[-1:] or ["it printed nothing"]
        raise SpacegenError(f"{path}: ffmpeg failed (exit status {err.returncode}): {last[0]}; nothing was"
                            " written") from None
    except (OSError, RuntimeError, ValueError) as err:
        raise SpacegenError(f"{path}: cannot draw the animation ({err})") from None
    finally:
        plt.close(fig)
    write_text(path, data, "the animation")
    return len(times)


def _gif_writer(animation):
    """matplotlib's PillowWriter, whose frames all last int(1000 / fps) ms, which the GIF
    cuts to whole hundredths (at 30 fps 30 ms: the animation ran 10% fast); here they
    last :func:`gif_durations`."""
    from io import BytesIO

    from PIL import Image

    class GifWriter(animation.AbstractMovieWriter):
        def setup(self, fig, outfile, dpi=None):
            super().setup(fig, outfile, dpi=dpi)
            self.images = []

        def grab_frame(self, **savefig_kwargs):
            buf = BytesIO()
            self.fig.savefig(buf, **{**savefig_kwargs, "format": "rgba", "dpi": self.dpi})
            im = Image.frombuffer("RGBA", self.frame_size, buf.getbuffer(), "raw", "RGBA", 0, 1)
            self.images.append(im if im.getextrema()[3][0] < 255 else im.convert("RGB"))

        def finish(self):
            self.images[0].save(self.outfile, save_all=True, append_images=self.images[1:],
                                duration=gif_durations(len(self.images), self.fps), loop=0)

    return GifWriter
