"""`ftground calibrate`: print a calibration board, calibrate the camera from photos, a video or a live camera."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ftground.cli.common import fail, print_json

app = typer.Typer(help="Camera calibration: print a ChArUco board (or use a chessboard), photograph it, calibrate "
                  "the camera and get a verdict (good, usable, poor) with what to do about it.",
                  no_args_is_help=True)

_BOARD_HELP = ("The board: board.yaml from `ftground calibrate board`, chessboard:COLSxROWS:SQUARE_MM (inner "
               "corners, e.g. chessboard:9x6:25 for a board of 10 x 7 squares), or "
               "charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT][:legacy] (squares).")


@app.command("board")
def board(
    out: Path = typer.Option(..., "--out", help="Folder to write board.pdf, board.svg, board.png and board.yaml "
                             "into (created if missing; files already there are kept unless --force)."),
    force: bool = typer.Option(False, "--force", help="Replace board files already in the --out folder."),
    squares: str = typer.Option("7x5", "--squares", help="ChArUco squares across x down, e.g. 7x5."),
    square_mm: float = typer.Option(30.0, "--square-mm", help="Side of a square in mm."),
    marker_mm: float = typer.Option(22.0, "--marker-mm", help="Side of an ArUco marker in mm (black border "
                                    "included), smaller than the square; 70-80 % of it is usual."),
    dictionary: str = typer.Option("DICT_5X5_100", "--dict", help="ArUco dictionary of the markers (not the "
                                   "pad's DICT_4X4_50, so the board is never taken for the pad)."),
    legacy: bool = typer.Option(False, "--legacy", help="The pre-OpenCV-4.6 ChArUco layout (boards with an even "
                                "number of rows differ), for compatibility with older tools."),
    board_spec: Optional[str] = typer.Option(None, "--board", help="Instead of the ChArUco options: "
                                             "chessboard:COLSxROWS:SQUARE_MM (inner corners) or "
                                             "charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT][:legacy]."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (files, page, board) as the last "
                                  "line."),
) -> None:
    """Write a calibration board: board.pdf and board.svg (vector, true scale), a board.png preview and board.yaml.

    Sizes on the command line are in millimetres; board.yaml holds them in metres for `ftground calibrate run --board board.yaml`.

    Print the PDF at 100 % (actual size, no "fit to page"), check the 100 mm scale bar with a ruler, and glue the print flat on a rigid panel. If the printed square is not the size asked for, edit square_m (and marker_m) in board.yaml to the measured size.
    """
    from ftground.calibration import (
        CalibrationError,
        charuco_spec,
        parse_board,
        write_board_files,
    )
    from onboard.files import InputFileError

    try:
        if board_spec is not None:
            spec = parse_board(board_spec, legacy=True if legacy else None)
        else:
            spec = charuco_spec(squares, square_mm, marker_mm, dictionary, legacy)
        result = write_board_files(spec, out, force=force)
    except (CalibrationError, InputFileError) as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"{exc.filename or out}: {exc.strerror or exc}")
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)
    if json_out:
        print_json(result.to_dict(spec))
        return
    w_mm, h_mm = result.page_mm
    typer.echo(f"board: {spec.describe()}")
    typer.echo(f"wrote {result.files['pdf']} (1 page, {result.paper}, {w_mm:.0f} x {h_mm:.0f} mm, "
               f"{result.bytes['pdf']} bytes)")
    typer.echo(f"wrote {result.files['svg']} ({w_mm:.0f} x {h_mm:.0f} mm, {result.bytes['svg']} bytes)")
    typer.echo(f"wrote {result.files['png']} (preview)")
    typer.echo(f"wrote {result.files['yaml']} (for `ftground calibrate run --board {result.files['yaml']}`)")
    typer.echo("print at 100 % (actual size, no fit to page), check the 100 mm scale bar, glue it flat on a rigid panel")


@app.command("run")
def run(
    files: Optional[List[str]] = typer.Argument(None, help="Image files (as well as or instead of --images; an "
                                                "unquoted glob the shell expanded lands here)."),
    images: Optional[List[str]] = typer.Option(None, "--images", help="Images: a quoted glob like 'DIR/*.jpg', a "
                                               "folder, or a file; may be given more than once."),
    video: Optional[Path] = typer.Option(None, "--video", help="A video file of the board (any format OpenCV "
                                         "reads); well-spread, sharp, still frames are picked."),
    device: Optional[int] = typer.Option(None, "--device", help="A live camera (OpenCV camera number, e.g. 0); "
                                         "frames are picked as from a video for --duration-s seconds (Ctrl-C "
                                         "stops early and calibrates)."),
    board: str = typer.Option(..., "--board", help=_BOARD_HELP),
    out: Path = typer.Option(..., "--out", help="Camera file to write (OpenCV FileStorage YAML, read by "
                             "`ftground vision detect --camera` and the vehicle), with the quality figures. An "
                             "existing file is kept as FILE.bak when replaced; one that holds a better calibration "
                             "is not replaced (the new one goes to FILE.new.yaml) unless --force."),
    force: bool = typer.Option(False, "--force", help="Replace --out even when it holds a better calibration."),
    ros_yaml: Optional[Path] = typer.Option(None, "--ros-yaml", help="Also write a ROS camera_info YAML here."),
    report: Optional[Path] = typer.Option(None, "--report", help="Folder for PNG pictures: per-view errors, "
                                          "coverage heat map with the corners, an undistorted sample."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (camera, figures, per-view errors, "
                                  "dropped views with reasons, verdict, advice) as the last line."),
    legacy: Optional[bool] = typer.Option(None, "--legacy/--no-legacy", help="Force the pre-OpenCV-4.6 ChArUco "
                                          "layout on or off (default: as the board file says)."),
    dist_coeffs: int = typer.Option(5, "--dist-coeffs", help="Distortion coefficients to fit: 5 (k1 k2 p1 p2 k3), "
                                    "4 (k3 = 0: few views, or a lens with little distortion) or 8 (rational, wide "
                                    "angle lenses)."),
    max_views: Optional[int] = typer.Option(None, "--max-views", help="Use at most this many views, the most "
                                            "spread out (default: every good view of --images; 40 of a video or "
                                            "camera)."),
    max_blur_px: float = typer.Option(2.5, "--max-blur-px", help="Drop views whose edges are blurred more than this "
                                      "(the sigma of the edge, px; a sharp view reads about 1)."),
    still_px: float = typer.Option(1.0, "--still-px", help="Video and camera: drop frames where the board moved "
                                   "more than this many px per frame."),
    step: Optional[int] = typer.Option(None, "--step", help="Video: examine every N-th frame (default: about 600 "
                                       "frames of the whole video)."),
    duration_s: float = typer.Option(60.0, "--duration-s", help="Live camera: seconds to record."),
    name: str = typer.Option("camera", "--name", help="camera_name written into the camera file."),
    mount: Optional[Path] = typer.Option(None, "--mount", help="Camera file whose mounting on the vehicle (R_b_c, "
                                         "t_b_c_m, m) the result keeps, as FILE or FILE#CAMERA (#CAMERA: one camera "
                                         "of a stereo file); its intrinsics and image size are not used; "
                                         "default: the shipped camera file's (looking down, 5 cm below the "
                                         "centre of mass)."),
) -> None:
    """Calibrate the camera from views of the board; write the camera file and judge it.

    Views without the board, blurred, near-duplicate and outlier views are dropped, each with its reason. The result (image size, camera matrix in px, distortion, RMS reprojection error, per-view errors, standard deviations of the intrinsics, views used, coverage of the image) goes to --out, and ROS camera_info with --ros-yaml.

    The verdict: good, usable or poor, figure by figure against the bars printed with it (RMS reprojection error, relative standard deviation of fx fy cx cy, number of views, image area covered, how near the board came to each image corner, a distortion that does not fold), with advice for what to retake.

    Exit status: 0 good or usable, 1 poor (the camera file is still written, marked poor; over a better one it goes to FILE.new.yaml), 2 bad input (no images, no board found, unreadable files, wrong board file, too few views).
    """
    import math

    import cv2

    from ftground import calibration as cal
    from onboard.files import InputFileError
    from onboard.vision.camera_files import (
        CameraFileError,
        default_camera_path,
        load_mounting,
        save_opencv,
        save_ros,
    )

    sources = [s for s in (files or []) + (images or [])]
    given = sum(1 for x in (bool(sources), video is not None, device is not None) if x)
    if given != 1:
        fail("give exactly one source of views: --images 'DIR/*.jpg' (or image files), --video FILE or --device N"
             if given == 0 else "give only one of --images / image files, --video and --device")
    if dist_coeffs not in (4, 5, 8):
        fail(f"--dist-coeffs must be 4, 5 or 8, got {dist_coeffs}")
    if max_views is not None and max_views < cal.MIN_VIEWS:
        fail(f"--max-views must be at least {cal.MIN_VIEWS}")
    if not (math.isfinite(max_blur_px) and max_blur_px > 0) or not (math.isfinite(still_px) and still_px > 0):
        fail("--max-blur-px and --still-px must be positive")
    if step is not None and step < 1:
        fail("--step must be at least 1")
    for path, what in ((out, "--out"), (ros_yaml, "--ros-yaml")):
        if path is None:
            continue
        if path.is_dir():
            fail(f"{path}: is a folder; {what} needs a file name like camera.yaml")
        if not path.parent.is_dir():
            fail(f"{path.parent}: no such folder for {what}")
    if report is not None and report.exists() and not report.is_dir():
        fail(f"{report}: is a file; --report needs a folder")

    try:
        spec = cal.parse_board(board, legacy=legacy)
    except cal.CalibrationError as exc:
        fail(str(exc))
    try:
        mount_R_b_c, mount_t_b_c_m = load_mounting(mount if mount is not None else default_camera_path())
    except CameraFileError as exc:
        fail(str(exc))

    is_video = video is not None or device is not None
    total: int | None = None
    try:
        if sources:
            paths = cal.expand_images(sources)
            frames = cal.frames_from_files(paths)
            total = len(paths)
        else:
            cap = cal.open_capture(video=video, device=device)
            if video is not None:
                n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
                use_step = step if step is not None else (max(1, math.ceil(n / 600)) if n > 0 else 1)
                total = math.ceil(n / use_step) if n > 0 else None
                frames = cal.frames_from_capture(cap, video.name, step=use_step)
            else:
                frames = cal.frames_from_capture(cap, f"camera {device}", step=step or 1, duration_s=duration_s)
    except cal.CalibrationError as exc:
        fail(str(exc))

    progress, finish = _progress(total, device is not None)
    try:
        outcome = cal.run_calibration(
            frames, spec, video=is_video, max_views=max_views if max_views is not None else
            (40 if is_video else None), max_blur_px=max_blur_px, still_px=still_px, dist_coeffs=dist_coeffs,
            name=name, R_b_c=mount_R_b_c, t_b_c_m=mount_t_b_c_m, progress=progress,
            stop_on_interrupt=device is not None)
    except cal.CalibrationError as exc:
        finish()
        fail(str(exc))
    finish()
    result = outcome.result
    verdict = result.verdict
    extra = cal.camera_file_extra(result)
    written = {}
    new_q = cal.StoredQuality(verdict.level, float(result.rms_px))
    target, kept = _destination(out, new_q, force)
    try:  # the camera file last: a report or ROS file that cannot be written leaves no new camera file behind
        if report is not None:
            written.update({k: str(v) for k, v in cal.write_report(outcome, report).items()})
        if ros_yaml is not None:
            written["ros_yaml"] = str(save_ros(result.camera, ros_yaml, extra=extra))
        if kept is not None and target == out:
            shutil.copy2(out, kept)  # the calibration it replaces, beside it
        written["camera"] = str(save_opencv(result.camera, target, extra=extra, comment=_comment(result)))
    except (CameraFileError, cal.CalibrationError, InputFileError) as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"{exc.filename or report}: {exc.strerror or exc}")
    if target != out:
        typer.echo(f"warning: {out} holds a better calibration ({kept}) than this one ({new_q.text()}); it is "
                   f"kept, and this one was written to {target} (--force replaces it)", err=True)
    elif kept is not None:
        typer.echo(f"note: the calibration {out} held before is kept as {kept}", err=True)

    if json_out:
        d = cal.result_to_dict(outcome)
        d["files"] = written
        print_json(d)
    else:
        _print_result(outcome, written, is_video)
    if verdict.level == "poor":
        raise typer.Exit(1)


def _destination(out: Path, new_q, force: bool) -> tuple[Path, object]:
    """Where the new camera file goes, and what of the old one is kept: ``(out, None)`` when there is none;
    ``(out, out.bak)`` when it is replaced (the old file copied beside it first); ``(out.new.yaml, old quality)``
    when the file there holds a better calibration and ``force`` is not given: a calibration never replaces a
    better one without the operator saying so."""
    from ftground import calibration as cal
    from onboard.vision.camera_files import CameraFileError, read_camera_file

    if not out.exists():
        return out, None
    try:
        old_q = cal.StoredQuality.of_extra(read_camera_file(out).extra)
    except CameraFileError:
        old_q = cal.StoredQuality(None, None)  # not a camera file we can read: replaced, and kept as .bak
    if cal.better_than(old_q, new_q) and not force:
        return out.with_name(out.stem + ".new" + (out.suffix or ".yaml")), old_q.text()
    return out, out.with_name(out.name + ".bak")


def _comment(result) -> str:
    v = result.verdict
    return ("Camera calibration by `ftground calibrate run`; units and frames: CONVENTIONS.md.\n"
            f"board: {result.spec.describe()}\n"
            f"verdict: {v.level}; RMS reprojection error {result.rms_px:.3f} px over {len(result.views)} views\n"
            "camera frame: OpenCV (x right, y down, z along the optical axis); distortion: OpenCV order k1 k2 p1 p2 k3.\n"
            "R_b_c / t_b_c_m (mounting on the body, FRD) are copied, not calibrated.")


def _progress(total: int | None, live: bool):
    """A progress bar on stderr when it is a terminal (no output otherwise): (update, finish)."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    prog = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TextColumn("{task.fields[found]} with the board"), console=Console(stderr=True), transient=True)
    task = prog.add_task("live camera" if live else "detecting", total=total, found=0)
    prog.start()
    found = [0]

    def update(k: int, det) -> None:
        found[0] += int(det.found)
        prog.update(task, completed=k + 1, found=found[0])

    return update, prog.stop


def _print_result(outcome, written: dict, is_video: bool) -> None:
    from rich.console import Console
    from rich.table import Table

    from ftground.calibration import INTRINSIC_NAMES

    r = outcome.result
    v = r.verdict
    cam = r.camera
    con = Console(highlight=False)
    con.print(f"board: {r.spec.describe()}")
    con.print(f"{outcome.frames} {'frames' if is_video else 'images'}"
              f", {len(r.views)} views used, {len(r.dropped)} dropped; image {cam.width} x {cam.height} px")
    if r.dropped:
        t = Table("dropped", "reason", title=None, show_edge=False)
        counts: dict[str, int] = {}
        for d in r.dropped:
            counts[d.kind] = counts.get(d.kind, 0) + 1
        shown = r.dropped if len(r.dropped) <= 40 else [d for d in r.dropped if d.kind != "no_board"][:40]
        for d in shown:
            t.add_row(d.source, d.reason)
        con.print(t)
        if len(shown) < len(r.dropped):
            con.print(f"({len(r.dropped) - len(shown)} more dropped: " +
                      ", ".join(f"{n} {k}" for k, n in counts.items()) + "; all of them with --json)")
    t = Table("view", "error (px)", "corners", "edge blur (px)", show_edge=False)
    for d, e in zip(r.views, r.per_view_px):
        t.add_row(d.source, f"{e:.3f}", str(d.n), f"{d.blur_px:.2f}")
    con.print(t)
    std = r.std
    con.print(f"fx {cam.fx:.2f} ± {std['fx']:.2f}  fy {cam.fy:.2f} ± {std['fy']:.2f}  "
              f"cx {cam.cx:.2f} ± {std['cx']:.2f}  cy {cam.cy:.2f} ± {std['cy']:.2f} px")
    con.print("distortion " + "  ".join(f"{n} {val:+.5f} ± {std.get(n, float('nan')):.5f}"
                                        for n, val in zip(INTRINSIC_NAMES[4:], cam.dist)))
    con.print(f"RMS reprojection error {r.rms_px:.3f} px; coverage {100 * r.coverage:.0f} % of the image")
    for p in written.values():
        con.print(f"wrote {p}")
    con.print("")
    t = Table("figure", "value", "level", "bars", show_edge=False)
    for c in v.checks:
        t.add_row(c.name, c.text, c.level, c.bars)
    con.print(t)
    con.print(f"verdict: {v.level.upper()}"
              + {"good": " (fit for flight)", "usable": " (fit for flight; better views would improve it)",
                 "poor": " (do not fly with it: recalibrate)"}[v.level])
    for a in v.advice:
        con.print(f"- {a}")
    if v.retake:
        con.print("retake: " + ", ".join(v.retake))
