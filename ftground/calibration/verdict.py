"""The verdict on a calibration: good, usable or poor, figure by figure against :data:`BARS`, with advice for
what to retake (and the figures it needs: how near the board came to the image corners, whether the
distortion folds)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ftground.calibration.detection import Detection
from ftground.calibration.solve import CalibrationResult
from onboard.vision.camera import CameraModel

#: regions of the image named in the coverage figures and advice (3 x 3, rows top to bottom)
REGION_NAMES = (("top-left", "top", "top-right"), ("left", "centre", "right"),
                ("bottom-left", "bottom", "bottom-right"))
#: a region counts as covered (in the advice and the heat map) when this fraction of it lies under some view's board
REGION_COVERED = 0.5
CORNER_NAMES = ("top-left", "top-right", "bottom-left", "bottom-right")


def corner_reach_px(views: Sequence[Detection], size: tuple[int, int]) -> dict[str, float]:
    """Distance (px) from each corner of the image to the nearest board corner detected in any view: how far
    the distortion fit extrapolates there."""
    w, h = size
    pts = np.concatenate([v.image_px for v in views]) if views else np.empty((0, 2))
    out = {}
    for name, (x, y) in zip(CORNER_NAMES, ((-0.5, -0.5), (w - 0.5, -0.5), (-0.5, h - 0.5), (w - 0.5, h - 0.5))):
        out[name] = float(np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y))) if len(pts) else float(math.hypot(w, h))
    return out


def distortion_fold(camera: CameraModel) -> float | None:
    """Where OpenCV's radial distortion turns back inside the image, as a fraction of the way from the
    principal point to the farthest image corner (None: monotonic across the whole image).

    A fitted polynomial that folds maps two rays to one pixel: the corners then lie
    beyond the data the fit saw (too few views there, or too many coefficients).
    """
    d = np.zeros(8)
    d[:min(8, camera.dist.size)] = camera.dist[:8]
    k1, k2, _, _, k3, k4, k5, k6 = d  # radial terms only: the fold is radial
    corners = np.array([[-0.5, -0.5], [camera.width - 0.5, -0.5], [-0.5, camera.height - 0.5],
                        [camera.width - 0.5, camera.height - 0.5]])
    r_img = float(max(math.hypot((x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy) for x, y in corners))
    r = np.linspace(0.0, 3.0 * r_img + 0.5, 4000)
    r2 = r * r
    rd = r * (1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3) / (1 + k4 * r2 + k5 * r2 ** 2 + k6 * r2 ** 3)
    inc = np.diff(rd) > 0
    if inc.all():
        return None
    first = int(np.argmin(inc))  # rd rises up to r[first], then falls
    peak = float(rd[first])
    return None if peak >= r_img else peak / r_img


@dataclass(frozen=True)
class Bars:
    """The bars of the verdict: a figure at or better than ``good`` is good, at or better than ``usable``
    usable, otherwise poor; the verdict is the worst figure."""

    rms_px: tuple[float, float] = (0.5, 1.0)
    rel_std: tuple[float, float] = (0.01, 0.03)
    views: tuple[int, int] = (15, 8)
    coverage: tuple[float, float] = (0.6, 0.35)
    corner_reach: tuple[float, float] = (0.10, 0.20)


BARS = Bars()
LEVELS = ("good", "usable", "poor")


@dataclass
class Check:
    name: str
    value: float
    level: str
    text: str
    bars: str


@dataclass
class Verdict:
    level: str  # good | usable | poor
    checks: list[Check]
    advice: list[str]
    retake: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"verdict": self.level,
                "checks": [{"name": c.name, "value": _json_num(c.value), "level": c.level, "text": c.text,
                            "bars": c.bars} for c in self.checks],
                "advice": self.advice, "retake": self.retake}


def _json_num(v: float) -> float | None:
    return None if v is None or not math.isfinite(float(v)) else round(float(v), 6)


def _level_low(v: float, bars: tuple[float, float]) -> str:
    return "good" if v <= bars[0] else ("usable" if v <= bars[1] else "poor")


def _level_high(v: float, bars: tuple[float, float]) -> str:
    return "good" if v >= bars[0] else ("usable" if v >= bars[1] else "poor")


def judge(result: CalibrationResult, bars: Bars = BARS) -> Verdict:
    """Good, usable or poor, figure by figure against ``bars``, and what to do about it."""
    checks: list[Check] = []
    advice: list[str] = []
    retake: list[str] = []
    # reprojection error
    lvl = _level_low(result.rms_px, bars.rms_px)
    checks.append(Check("rms_px", result.rms_px, lvl, f"RMS reprojection error {result.rms_px:.3f} px",
                        f"good <= {bars.rms_px[0]:g} px, usable <= {bars.rms_px[1]:g} px"))
    med = float(np.median(result.per_view_px))
    worst = [i for i in np.argsort(-result.per_view_px)
             if result.per_view_px[i] > max(bars.rms_px[0], 1.5 * med)]
    if lvl != "good":
        names = ", ".join(f"{result.views[i].source} ({result.per_view_px[i]:.2f} px)" for i in worst[:5])
        high = int(np.sum(result.per_view_px > bars.rms_px[1]))
        common = (f" {high} of the {len(result.views)} views are above {bars.rms_px[1]:g} px, so the cause is common "
                  "to the set, not a few bad shots." if high > len(result.views) / 2 else "")
        advice.append("The reprojection error is high: the usual causes are a board that is not flat (glue it on a "
                      "rigid panel), motion blur or rolling shutter (hold the camera and board still), a wrong square "
                      "size, or a board file for another board." + common
                      + (f" Views with the largest errors, to retake: {names}." if names else ""))
        retake += [result.views[i].source for i in worst[:5]]
    # uncertainty of the intrinsics
    rel = result.rel_std
    worst_rel = max(rel.values())
    lvl = _level_low(worst_rel, bars.rel_std)
    checks.append(Check("rel_std", worst_rel, lvl, "relative standard deviation " + ", ".join(
        f"{k} {100 * v:.2f} %" for k, v in rel.items()),
        f"largest of fx, fy, cx, cy: good <= {100 * bars.rel_std[0]:g} %, usable <= {100 * bars.rel_std[1]:g} %"))
    if lvl != "good":
        loose = [k for k, v in rel.items() if v > bars.rel_std[0]]
        advice.append(f"{', '.join(loose)} {'is' if len(loose) == 1 else 'are'} not pinned down: add views with "
                      "the board tilted 30-45 degrees toward each side (left, right, up, down) and at different "
                      "distances; views facing the camera square-on say little about the focal length.")
    # views
    n = len(result.views)
    lvl = _level_high(n, bars.views)
    checks.append(Check("views", n, lvl, f"{n} views used", f"good >= {bars.views[0]}, usable >= {bars.views[1]}"))
    if lvl != "good":
        advice.append(f"Only {n} views were used: take at least {bars.views[0]} sharp views of the whole board, "
                      "each from a different place and angle.")
    # coverage of the image
    lvl = _level_high(result.coverage, bars.coverage)
    checks.append(Check("coverage", result.coverage, lvl, f"{100 * result.coverage:.0f} % of the image area is "
                        "covered by the board in some view",
                        f"good >= {100 * bars.coverage[0]:g} %, usable >= {100 * bars.coverage[1]:g} %"))
    reach = corner_reach_px(result.views, result.image_size)
    diag = math.hypot(*result.image_size)
    worst_reach = max(reach.values()) / diag
    lvl_c = _level_low(worst_reach, bars.corner_reach)
    checks.append(Check("corner_reach", worst_reach, lvl_c, "nearest detected corner to each image corner: " + ", ".join(
        f"{k} {v:.0f} px" for k, v in reach.items()),
        f"farthest of the four, over the image diagonal ({diag:.0f} px): good <= {100 * bars.corner_reach[0]:g} %, "
        f"usable <= {100 * bars.corner_reach[1]:g} %"))
    if lvl_c != "good":
        far = [k for k, v in reach.items() if v / diag > bars.corner_reach[0]]
        advice.append(f"The {', '.join(far)} corner{'s' if len(far) > 1 else ''} of the image "
                      f"{'have' if len(far) > 1 else 'has'} no board corners near {'them' if len(far) > 1 else 'it'}: "
                      "hold the board right into each corner of the image"
                      + (" (a ChArUco board may run off the image; a chessboard must be seen whole)"
                         if result.spec.kind == "chessboard" else " (the board may run off the image there)") + ".")
    lacking = [REGION_NAMES[r][c] for r in range(3) for c in range(3) if result.regions[r, c] < REGION_COVERED
               and not (lvl_c != "good" and REGION_NAMES[r][c] in CORNER_NAMES)]  # the corners have their advice
    if lacking and lvl != "good":
        advice.append(f"No view covers enough of the {', '.join(lacking)} of the image: hold the board so that it "
                      "reaches into " + ("those regions" if len(lacking) > 1 else "that region")
                      + " (the lens distorts most at the edges and corners; a fit without views there extrapolates).")
    # distortion that folds inside the image
    fold = distortion_fold(result.camera)
    checks.append(Check("distortion_monotonic", 0.0 if fold is not None else 1.0, "poor" if fold is not None else "good",
                        "the distortion model is monotonic across the image" if fold is None else
                        f"the distortion model turns back at {100 * fold:.0f} % of the way to the image corners",
                        "must be monotonic across the image"))
    if fold is not None:
        advice.append("The fitted distortion folds inside the image, so the outer part of the image is wrong: add "
                      "views near the image corners, or fit fewer coefficients (--dist-coeffs 4).")
    # dropped views worth retaking
    for d in result.dropped:
        if d.kind in ("blurred", "outlier"):
            retake.append(d.source)
    blurred = [d.source for d in result.dropped if d.kind == "blurred"]
    if blurred:
        advice.append(f"{len(blurred)} view{'s were' if len(blurred) > 1 else ' was'} dropped as blurred ("
                      + ", ".join(blurred[:6]) + ("..." if len(blurred) > 6 else "")
                      + "): focus, more light, shorter exposure, hold still.")
    level = max((c.level for c in checks), key=LEVELS.index)
    seen: set[str] = set()
    retake = [s for s in retake if not (s in seen or seen.add(s))]
    return Verdict(level, checks, advice, retake)


@dataclass(frozen=True)
class StoredQuality:
    """What a camera file says of its own calibration (the nodes :func:`camera_file_extra` writes)."""

    level: str | None  # good | usable | poor; None: the file states no verdict (a file from another tool)
    rms_px: float | None

    @classmethod
    def of_extra(cls, extra: dict) -> "StoredQuality":
        level = extra.get("calibration_verdict")
        rms = extra.get("rms_reprojection_error_px")
        return cls(level if level in LEVELS else None,
                   float(rms) if isinstance(rms, (int, float)) and math.isfinite(float(rms)) else None)

    def text(self) -> str:
        if self.level is None:
            return "no verdict stated"
        return self.level + ("" if self.rms_px is None else f", RMS {self.rms_px:.3f} px")


def better_than(old: StoredQuality, new: StoredQuality) -> bool:
    """Whether the calibration already on file is better than a new one: a better verdict, or the same verdict
    with a smaller RMS reprojection error. A file that states no verdict is not known to be better."""
    if old.level is None:
        return False
    if new.level is None:
        return True
    if old.level != new.level:
        return LEVELS.index(old.level) < LEVELS.index(new.level)
    return old.rms_px is not None and new.rms_px is not None and old.rms_px < new.rms_px
