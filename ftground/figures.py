"""Pictures the ground tools write (plots, calibration reports): rendered in memory, written atomically."""

from __future__ import annotations

from pathlib import Path

from onboard.files import write_atomic


def save_figure(fig, out: str | Path, dpi: float | None = None) -> Path:
    """Render ``fig`` (its format from ``out``'s extension, PNG by default), close it, and write the file
    atomically (:func:`onboard.files.write_atomic`): a full disk or a folder in the way leaves no half picture."""
    import io

    import matplotlib.pyplot as plt

    out = Path(out)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=dpi, format=out.suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
    return write_atomic(out, buf.getvalue())

