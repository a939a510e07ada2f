"""`ftground vision`: run the pad detector on images (real photos or rendered frames)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Table

from ftground.cli.common import fail, print_json

app = typer.Typer(help="The vision pipeline on images: markers, corners, the pad's position.", no_args_is_help=True)


@app.command("detect")
def detect(
    images: List[Path] = typer.Argument(..., help="Image files (any format OpenCV reads; colour is converted to grey)."),
    pad: Optional[Path] = typer.Option(None, "--pad", help="Pad layout (pad.yaml from `ftground pad generate`); "
                                       "default: the paper's pad."),
    camera: Optional[Path] = typer.Option(None, "--camera", help="Camera file (OpenCV FileStorage YAML or XML, ROS "
                                          "camera_info, Kalibr, EuRoC; onboard.vision.camera_files), as "
                                          "FILE or FILE#CAMERA: #CAMERA picks one camera of a stereo file (#1 for "
                                          "M1/D1, #cam0, #left); default: the RealSense SR305 colour stream. A "
                                          "model of another image size is scaled to the image; a file that "
                                          "states no image size takes each image's (px)."),
    json_out: bool = typer.Option(False, "--json", help="End with one JSON object: a list of results per image."),
) -> None:
    """Find the pad in each image: marker ids, corners (pixels), the pad's origin in the camera frame (m).

    The camera frame is OpenCV's: x right, y down, z along the optical axis. Each
    image is searched on its own (no tracking between files). Exit status: 0 when
    the pad was found in every image, 1 when it was missing in some, 2 on bad input.
    """
    import cv2

    from onboard.vision.camera import CameraModel, sr305_camera
    from onboard.vision.camera_files import CameraFileError, read_camera_file
    from onboard.vision.detector import PadDetector
    from onboard.vision.pad import PadError, PadLayout

    try:
        layout = PadLayout.load(pad) if pad is not None else PadLayout()
        camfile = None if camera is None else read_camera_file(
            camera, on_warning=lambda m: typer.echo(f"warning: {m}", err=True))
        model: CameraModel | None = sr305_camera() if camfile is None else (
            camfile.model() if camfile.size is not None else None)  # None: the size of each image
    except (PadError, CameraFileError) as exc:
        fail(str(exc))
    results = []
    detectors: dict[tuple[int, int], PadDetector] = {}
    for path in images:
        if not path.is_file():
            fail(f"{path}: no such image file")
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            fail(f"{path}: not an image OpenCV can read")
        h, w = img.shape
        key = (w, h)
        if key not in detectors:
            if model is None:
                try:
                    cam = camfile.model((w, h))
                except CameraFileError as exc:
                    fail(f"{exc} (image {path})")
            else:
                cam = model if (model.width, model.height) == key else model.scaled(w, h)
            detectors[key] = PadDetector(layout, cam)
        r = detectors[key].detect(img, 0.0)
        results.append({
            "image": str(path),
            "size_px": [w, h],
            "camera_scaled": model is not None and key != (model.width, model.height),
            "found": r.found,
            "markers": [{"id": m.marker_id, "size_m": m.size_m, "corners_px": [list(c) for c in m.corners_px],
                         "t_cam_marker_m": list(m.t_cam_marker_m)} for m in r.markers],
            "t_cam_pad_m": list(r.pad.t_cam_pad_m) if r.pad else None,
            "range_m": r.pad.range_m if r.pad else None,
            "reprojection_error_px": r.pad.reprojection_error_px if r.pad else None,
            "elapsed_ms": round(r.elapsed_ms, 3),
        })
    if json_out:
        print_json({"pad": layout.to_dict(), "camera": model.name if model is not None else camfile.name,
                    "results": results})
    else:
        table = Table("image", "markers", "pad in camera frame (m)", "range (m)", "time (ms)")
        for res in results:
            ids = ", ".join(str(m["id"]) for m in res["markers"]) or "-"
            pos = "-" if res["t_cam_pad_m"] is None else "(" + ", ".join(f"{v:+.3f}" for v in res["t_cam_pad_m"]) + ")"
            rng = "-" if res["range_m"] is None else f"{res['range_m']:.3f}"
            table.add_row(res["image"], ids, pos, rng, f"{res['elapsed_ms']:.1f}")
        Console().print(table)
    raise typer.Exit(0 if all(r["found"] for r in results) else 1)


