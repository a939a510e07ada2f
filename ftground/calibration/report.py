"""The report pictures of a run: per-view errors, a coverage heat map with the detected corners, an
undistorted sample."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ftground.calibration.errors import CalibrationError
from ftground.calibration.pipeline import RunOutcome
from ftground.calibration.verdict import BARS, REGION_COVERED, judge
from ftground.figures import save_figure
from onboard.files import write_atomic


def write_report(outcome: RunOutcome, out_dir: str | Path) -> dict[str, Path]:
    """``per_view_errors.png``, ``coverage.png`` (heat map with the detected corners) and
    ``undistorted.png`` (a used view and its undistorted image side by side)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = outcome.result
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"{out}: is a file, not a folder (--report needs a folder)")
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    w, h = r.image_size
    v = r.verdict or judge(r)

    # --- per-view errors (used views, then the outliers that were dropped)
    names = [d.source for d in r.views]
    errs = list(r.per_view_px)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.28 * len(names) + 2.0), 4.0), dpi=110)
    colours = ["tab:blue" if e <= BARS.rms_px[0] else ("tab:orange" if e <= BARS.rms_px[1] else "tab:red")
               for e in errs]
    ax.bar(range(len(names)), errs, color=colours)
    ax.axhline(r.rms_px, color="k", lw=1.0, label=f"overall RMS {r.rms_px:.3f} px")
    ax.axhline(BARS.rms_px[0], color="tab:green", ls="--", lw=0.8, label=f"good <= {BARS.rms_px[0]:g} px")
    ax.axhline(BARS.rms_px[1], color="tab:orange", ls="--", lw=0.8, label=f"usable <= {BARS.rms_px[1]:g} px")
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("RMS reprojection error (px)")
    outliers = [d for d in r.dropped if d.kind == "outlier"]
    ax.set_title(f"Per-view reprojection error, {len(names)} views ({v.level})"
                 + (f"; {len(outliers)} outlier views dropped" if outliers else ""))
    ax.legend(fontsize=8)
    fig.tight_layout()
    files["per_view_errors"] = out / "per_view_errors.png"
    save_figure(fig, files["per_view_errors"])

    # --- coverage heat map with the detected corners
    fig, ax = plt.subplots(figsize=(8.0, 8.0 * h / w + 0.8), dpi=110)
    cell = r.cell_px
    im = ax.imshow(r.count_map, extent=(-0.5, r.count_map.shape[1] * cell - 0.5, r.count_map.shape[0] * cell - 0.5,
                                        -0.5), cmap="magma", interpolation="nearest", vmin=0)
    for d in r.views:
        ax.plot(d.image_px[:, 0], d.image_px[:, 1], ".", ms=2.0, color="cyan", alpha=0.8)
    for k in (1, 2):
        ax.axvline(k * w / 3 - 0.5, color="w", lw=0.6, ls=":")
        ax.axhline(k * h / 3 - 0.5, color="w", lw=0.6, ls=":")
    for i in range(3):
        for j in range(3):
            frac = r.regions[i, j]
            ax.text((j + 0.5) * w / 3, (i + 0.5) * h / 3, f"{100 * frac:.0f} %", color="w" if frac >= REGION_COVERED
                    else "tab:red", ha="center", va="center", fontsize=11, fontweight="bold")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_title(f"Coverage: {100 * r.coverage:.0f} % of the image under the board in some view "
                 f"(dots: detected corners)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03, label="views covering")
    fig.tight_layout()
    files["coverage"] = out / "coverage.png"
    save_figure(fig, files["coverage"])

    # --- undistorted sample
    if outcome.sample is not None:
        img = outcome.sample
        und = cv2.undistort(img, r.camera.K, r.camera.dist)
        both = np.hstack([img, np.full((h, 8), 255, np.uint8), und])
        both = cv2.cvtColor(both, cv2.COLOR_GRAY2BGR)
        scale = max(1.0, both.shape[1] / 2400)
        if scale > 1.0:
            both = cv2.resize(both, (round(both.shape[1] / scale), round(both.shape[0] / scale)),
                              interpolation=cv2.INTER_AREA)
        fs = max(0.6, both.shape[0] / 700)
        for x0, text in ((10, "as taken"), (both.shape[1] // 2 + 10, "undistorted (same camera matrix)")):
            cv2.putText(both, text, (x0, round(30 * fs)), cv2.FONT_HERSHEY_SIMPLEX, fs, (0, 0, 255), 2, cv2.LINE_AA)
        files["undistorted"] = out / "undistorted.png"
        ok, png = cv2.imencode(".png", both)
        if not ok:
            raise CalibrationError(f"{files['undistorted']}: cannot encode the picture")
        write_atomic(files["undistorted"], png.tobytes())
    return files
