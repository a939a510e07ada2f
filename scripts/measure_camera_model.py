#!/usr/bin/env python3
"""Measure the camera model of the fast camera mode from rendered frames; write its parameter file.

For each camera degradation, ``--samples`` random poses of the landing's kind (camera 0.35-10 m above the pad,
log-uniform; the pad 0-32 degrees off the vertical; roll and pitch of a few degrees; any heading; a descent
with some horizontal speed and body rates for the motion blur): a frame from 1/25 s earlier primes the
detector's tracking, as in a flight, then the frame itself is rendered (``onboard.sim.camera.SimCamera``) and
detected (``onboard.core.vision.PadVision``, the flight's detection). For every marker wholly in view and
large enough to decode (the model's own visibility rule), it records whether the detector found it and how
far its refined corners lie from the true projection. Binned by range (camera to pad centre, m) and view
angle (pad normal to line of sight, degrees):

- ``p_found``: the fraction of such markers found, per marker (outer, inner);
- ``sigma_px``: the corner error's standard deviation per image coordinate (px), robust (1.4826 x the
  median absolute error), per marker;
- ``detect_ms``: the detector's median compute time (for the record: the lockstep flight delivers every
  observation ``processing_latency_s`` after the exposure in both camera modes).

Bins with fewer than ``--min-count`` markers take the value of the nearest bin that has enough. The file
records its provenance: pad, camera, degradations, sample counts, the command, the software version. As a
check it also flies the model at as many poses drawn the same way and reports the pad position error (m) of both, per range
bin. Progress on stderr; one JSON summary as the last line.

    .venv/bin/python scripts/measure_camera_model.py [--samples 600] [--out onboard/params/camera_noise.yaml]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onboard import __version__  # noqa: E402
from onboard.core.vision import PadVision  # noqa: E402
from onboard.files import write_atomic  # noqa: E402
from onboard.flight.rotations import quat_from_euler  # noqa: E402
from onboard.sim import camera_model as cm  # noqa: E402
from onboard.sim.camera import CLEAN, MILD, Degradation, SimCamera  # noqa: E402
from onboard.sim.lockstep_camera import DEGRADATIONS  # noqa: E402
from onboard.vision.camera import sr305_camera  # noqa: E402
from onboard.vision.pad import PadLayout  # noqa: E402

RANGE_EDGES_M = [0.0, 1.0, 2.0, 3.5, 5.5, 8.0, 14.0]
ANGLE_EDGES_DEG = [0.0, 12.0, 24.0, 90.0]
FRAME_PERIOD_S = 0.04


def _degradation(name: str, rng: np.random.Generator) -> Degradation:
    return CLEAN if name == "clean" else MILD if name == "mild" else Degradation.random(rng)


def _pose(rng: np.random.Generator):
    """A vehicle state (rb: pos, vel, quat, omega) with the camera above the pad at the origin."""
    h = float(np.exp(rng.uniform(math.log(0.35), math.log(10.0))))
    off = h * math.tan(math.radians(rng.uniform(0.0, 32.0)))
    az = rng.uniform(0.0, 2 * math.pi)
    roll, pitch = (float(np.clip(x, -12, 12)) for x in rng.normal(0.0, 4.0, 2))
    yaw = rng.uniform(-math.pi, math.pi)
    q = np.asarray(quat_from_euler(math.radians(roll), math.radians(pitch), yaw), dtype=float)
    vel = np.array([*rng.normal(0.0, 0.3, 2), min(0.8, 0.15 + 0.25 * h)])
    omega = rng.normal(0.0, 0.1, 3)
    rb = np.zeros(13)
    rb[0:3] = [off * math.cos(az), off * math.sin(az), -(h + 0.05)]
    rb[3:6], rb[6:10], rb[10:13] = vel, q, omega
    return rb


def _match(det: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Detected corners (4, 2) minus the true ones, in the cyclic order that fits best."""
    best = min(range(4), key=lambda k: float(np.sum((np.roll(det, k, axis=0) - true) ** 2)))
    return np.roll(det, best, axis=0) - true


def _decompose(err: np.ndarray, true: np.ndarray) -> dict:
    """A marker's corner errors (4, 2) as a common shift (2 px), a common growth along the corners' directions
    from the marker centre (px, + outward) and what is left (8 px)."""
    centre = true.mean(axis=0)
    out_dir = (true - centre) / np.linalg.norm(true - centre, axis=1, keepdims=True)
    shift = err.mean(axis=0)
    grow = float(np.mean(np.sum((err - shift) * out_dir, axis=1)))
    resid = err - shift - grow * out_dir
    return {"shift_px": shift.tolist(), "grow_px": grow, "resid_px": resid.ravel().tolist()}


def measure(degradation: str, samples: int, seed: int, pad: PadLayout, camera) -> list[dict]:
    rng = np.random.default_rng([seed, DEGRADATIONS.index(degradation)])
    sim = SimCamera(camera, pad)
    vision_pts = cm.ModelVision(pad, camera, None, rng)  # only its geometry (visible markers) is used here
    roles = {m.marker_id: m.role for m in pad.markers}
    out = []
    for s in range(samples):
        rb = _pose(rng)
        t_cp, R_cp = cm.pad_in_camera(camera, (0.0, 0.0), rb)
        seen = vision_pts.visible_markers(t_cp, R_cp)
        if not seen:
            continue
        vision = PadVision(pad, camera)  # a fresh detector, primed by one frame as in a flight
        prev = rb.copy()
        prev[0:3] -= rb[3:6] * FRAME_PERIOD_S
        for state, t in ((prev, 0.0), (rb, FRAME_PERIOD_S)):
            try:
                img = sim.render(state[0:3], state[6:10], state[10:13], state[3:6], _degradation(degradation, rng),
                                 rng)
            except ValueError:
                img = None
            det = None if img is None else vision.detect(img, t, state[6:10])
        if det is None:
            continue
        rng_m, angle = cm.view_geometry(t_cp, R_cp)
        found = {m.marker_id: np.array(m.corners_px, dtype=float) for m in det.markers}
        pos_err = None if det.pad is None else float(np.linalg.norm(np.array(det.pad.t_cam_pad_m) - t_cp))
        for mid, (pts, _) in seen.items():
            row = {"range_m": rng_m, "angle_deg": angle, "role": roles[mid], "found": mid in found,
                   "detect_ms": det.elapsed_ms, "pad_pos_err_m": pos_err, "sample": s}
            if mid in found:
                row.update(_decompose(_match(found[mid], pts[:4]), pts[:4]))
            out.append(row)
        if (s + 1) % 50 == 0:
            print(f"{degradation}: {s + 1}/{samples} poses", file=sys.stderr)
    return out


def _bins(rows):
    r = np.array([x["range_m"] for x in rows])
    a = np.array([x["angle_deg"] for x in rows])
    i = np.clip(np.searchsorted(RANGE_EDGES_M, r, side="right") - 1, 0, len(RANGE_EDGES_M) - 2)
    j = np.clip(np.searchsorted(ANGLE_EDGES_DEG, a, side="right") - 1, 0, len(ANGLE_EDGES_DEG) - 2)
    return i, j


def _fill(values: np.ndarray, counts: np.ndarray, min_count: int) -> np.ndarray:
    """Bins with too few samples take the nearest good bin's value (range steps count as angle steps)."""
    good = np.argwhere(counts >= min_count)
    out = values.copy()
    if good.size == 0:
        return out
    for idx in np.argwhere(counts < min_count):
        d = np.abs(good - idx).sum(axis=1)
        out[tuple(idx)] = values[tuple(good[int(np.argmin(d))])]
    return out


def _robust_sd(x: np.ndarray, centre: float) -> float:
    """1.4826 x the median absolute deviation from ``centre``: the standard deviation of a normal sample,
    unmoved by the odd far-off corner."""
    return 1.4826 * float(np.median(np.abs(x - centre))) if x.size else 0.0


def fit(rows: list[dict], min_count: int) -> dict:
    shape = (len(RANGE_EDGES_M) - 1, len(ANGLE_EDGES_DEG) - 1)
    table: dict = {"p_found": {}, "sigma_px": {}, "shift_px": {}, "grow_bias_px": {}, "grow_px": {}, "counts": {},
                   "detect_ms": None}
    for role in cm.ROLES:
        rr = [x for x in rows if x["role"] == role]
        n = np.zeros(shape, int)
        k = np.zeros(shape, int)
        errs = [[[] for _ in range(shape[1])] for _ in range(shape[0])]
        shifts = [[[] for _ in range(shape[1])] for _ in range(shape[0])]
        grows = [[[] for _ in range(shape[1])] for _ in range(shape[0])]
        if rr:
            i, j = _bins(rr)
            for x, a, b in zip(rr, i, j):
                n[a, b] += 1
                if x["found"]:
                    k[a, b] += 1
                    errs[a][b].extend(x["resid_px"])
                    shifts[a][b].extend(x["shift_px"])
                    grows[a][b].append(x["grow_px"])
        p = np.where(n > 0, k / np.maximum(n, 1), 0.0)
        sig, sh, gb, gs = (np.zeros(shape) for _ in range(4))
        ns = np.zeros(shape, int)
        for a in range(shape[0]):
            for b in range(shape[1]):
                ns[a, b] = len(grows[a][b])
                if not ns[a, b]:
                    continue
                sig[a, b] = _robust_sd(np.array(errs[a][b]), 0.0)
                sh[a, b] = _robust_sd(np.array(shifts[a][b]), 0.0)
                g = np.array(grows[a][b])
                gb[a, b] = float(np.median(g))
                gs[a, b] = _robust_sd(g, gb[a, b])
        table["p_found"][role] = np.round(_fill(p, n, min_count), 4).tolist()
        table["sigma_px"][role] = np.round(_fill(sig, ns, min_count), 4).tolist()
        table["shift_px"][role] = np.round(_fill(sh, ns, min_count), 4).tolist()
        table["grow_bias_px"][role] = np.round(_fill(gb, ns, min_count), 4).tolist()
        table["grow_px"][role] = np.round(_fill(gs, ns, min_count), 4).tolist()
        table["counts"][role] = {"in_view": n.tolist(), "found": k.tolist()}
    ms = np.array([x["detect_ms"] for x in rows])
    i, _ = _bins(rows)
    table["detect_ms"] = [round(float(np.median(ms[i == a])), 2) if np.any(i == a) else None
                          for a in range(shape[0])]
    return table


def rendered_check(rows: list[dict]) -> dict:
    """The rendered detection's pad position error (m) by range bin: median over the poses it found."""
    by_sample = {}
    for x in rows:
        by_sample.setdefault(x["sample"], x)
    out = {}
    for b in range(len(RANGE_EDGES_M) - 1):
        lo, hi = RANGE_EDGES_M[b], RANGE_EDGES_M[b + 1]
        xs = [x for x in by_sample.values() if lo <= x["range_m"] < hi]
        rend = [x["pad_pos_err_m"] for x in xs if x["pad_pos_err_m"] is not None]
        out[f"{lo:g}-{hi:g}"] = {"poses": len(xs), "rendered_found": len(rend),
                                 "rendered_median_m": round(float(np.median(rend)), 4) if rend else None}
    return out


def model_check(degradation: str, samples: int, seed: int, pad, camera, noise: cm.CameraNoise) -> dict:
    """The model's pad position error at poses drawn the same way, by range bin (median, m), and how often it
    gives a pose."""
    rng = np.random.default_rng([seed, 7, DEGRADATIONS.index(degradation)])
    vis = cm.ModelVision(pad, camera, noise.table(degradation), rng)
    res: dict[int, list] = {}
    for _ in range(samples):
        rb = _pose(rng)
        t_cp, R_cp = cm.pad_in_camera(camera, (0.0, 0.0), rb)
        if not vis.visible_markers(t_cp, R_cp):
            continue
        det = vis.detect(cm.ModelFrame(0.0, t_cp, R_cp), 0.0, rb[6:10])
        b = int(np.clip(np.searchsorted(RANGE_EDGES_M, np.linalg.norm(t_cp), side="right") - 1, 0,
                        len(RANGE_EDGES_M) - 2))
        res.setdefault(b, []).append(None if det.pad is None else
                                     float(np.linalg.norm(np.array(det.pad.t_cam_pad_m) - t_cp)))
    out = {}
    for b in range(len(RANGE_EDGES_M) - 1):
        e = [x for x in res.get(b, []) if x is not None]
        out[f"{RANGE_EDGES_M[b]:g}-{RANGE_EDGES_M[b + 1]:g}"] = {
            "model_poses": len(res.get(b, [])), "model_found": len(e),
            "model_median_m": round(float(np.median(e)), 4) if e else None}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=600, help="poses per degradation (default 600)")
    ap.add_argument("--degradations", default="clean,mild,random", help="comma-separated (default all)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--min-count", type=int, default=8, help="markers a bin needs for its own value (default 8)")
    ap.add_argument("--raw-out", default=None, help="also keep the per-marker measurements (JSON) here")
    ap.add_argument("--raw-in", default=None, help="fit the measurements of an earlier --raw-out instead of rendering")
    ap.add_argument("--out", default=str(ROOT / "onboard" / "params" / "camera_noise.yaml"),
                    help="the parameter file to write (atomically)")
    args = ap.parse_args()
    degs = [d.strip() for d in args.degradations.split(",") if d.strip()]
    bad = [d for d in degs if d not in DEGRADATIONS]
    if bad or not degs or args.samples < 1 or args.min_count < 1:
        ap.error(f"--degradations takes {', '.join(DEGRADATIONS)}; --samples and --min-count at least 1")
    pad, camera = PadLayout(), sr305_camera()
    t0 = time.perf_counter()
    data: dict = {"range_edges_m": RANGE_EDGES_M, "angle_edges_deg": ANGLE_EDGES_DEG, "degradations": {}}
    counts, raw = {}, {}
    earlier = json.loads(Path(args.raw_in).read_text()) if args.raw_in else None
    for d in degs:
        rows = earlier["rows"][d] if earlier else measure(d, args.samples, args.seed, pad, camera)
        raw[d] = rows
        table = fit(rows, args.min_count)
        data["degradations"][d] = {k: table[k] for k in ("p_found", "sigma_px", "shift_px", "grow_bias_px",
                                                          "grow_px")}
        data["degradations"][d].update({
                                   "detect_ms_by_range": table["detect_ms"], "counts": table["counts"]})
        counts[d] = {"poses": args.samples, "markers_in_view": len(rows),
                     "markers_found": sum(x["found"] for x in rows)}
    if args.raw_out:
        write_atomic(args.raw_out, json.dumps({"samples": args.samples, "seed": args.seed, "rows": raw}))
    noise = cm.parse_noise(data)
    checks = {}
    for d in degs:
        rend = rendered_check(raw[d])
        mod = model_check(d, args.samples, args.seed, pad, camera, noise)
        checks[d] = {k: {**rend[k], **mod[k]} for k in rend}
    data["provenance"] = {
        "written_by": "scripts/measure_camera_model.py",
        "command": " ".join(["scripts/measure_camera_model.py", *sys.argv[1:]]),
        "software_version": __version__,
        "pad": pad.to_dict(),
        "camera": {"name": camera.name, "width": camera.width, "height": camera.height,
                   "K": camera.K.round(4).tolist(), "dist": camera.dist.tolist()},
        "degradations": degs,
        "samples": counts,
        "seed": args.seed,
        "min_count": args.min_count,
        "frame_period_s": FRAME_PERIOD_S,
        "rules": "p_found and sigma_px per marker role on range_edges_m x angle_edges_deg; range: camera to pad "
                 "centre (m); view angle: pad normal to line of sight (deg); sigma_px: 1.4826 x median absolute "
                 "corner error per coordinate (px); a bin under min_count markers takes its nearest good bin",
        "pose_error_check_m": checks,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    header = ("# The measured camera model of the fast camera mode (onboard/sim/camera_model.py), written by\n"
              "# scripts/measure_camera_model.py from rendered frames; see provenance at the end. Do not edit by hand.\n")
    write_atomic(args.out, header + yaml.safe_dump(data, sort_keys=False, width=120))
    print(json.dumps({"out": args.out, "samples": counts, "pose_error_check_m": checks,
                      "wall_s": data["provenance"]["wall_s"], "load_average": os.getloadavg()}))


if __name__ == "__main__":
    main()
