"""What every figure of the package shares: the image formats of ``--plot``, the check
that matplotlib (an optional extra) is installed, and a figure as the bytes of a file."""

from __future__ import annotations

import io
from pathlib import Path

from generator.errors import SpacegenError

PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")
"""File types that --plot writes (matplotlib's, chosen by the suffix)."""


def require_matplotlib(option: str = "--plot") -> None:
    """A SpacegenError when plots cannot be drawn (matplotlib is an optional extra): a
    command checks it before doing any work."""
    try:
        import matplotlib.figure  # noqa: F401
    except ImportError:
        raise SpacegenError(f"{option} needs matplotlib, which is not installed: pip install 'spacegen[plot]'"
                            f" (or leave out {option})") from None


def figure_bytes(fig, path: str | Path, dpi: float) -> bytes:
    """The content of an image file of ``fig`` for ``path``: its suffix picks the format
    (png without one); writes nothing.  A SpacegenError that names ``path`` when
    matplotlib cannot draw it."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=Path(path).suffix.lower().lstrip(".") or "png", dpi=dpi)
    except (OSError, ValueError) as err:
        raise SpacegenError(f"{path}: cannot draw the plot ({err})") from None
    return buf.getvalue()
