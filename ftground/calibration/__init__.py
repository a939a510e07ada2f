"""Camera calibration: boards, their print files, detection, view selection, calibration, a verdict.

Frames (files, a video, a live camera) -> :func:`detect_board` per frame (corners,
ids, an edge-blur figure) -> :func:`select_views` (drops blurred and near-duplicate
views, and for a video moving ones; spreads a video's views over poses) ->
:func:`calibrate_views` (``cv2.calibrateCameraExtended``; outlier views, then, in a
good fit, single misplaced corners left out and the fit redone) -> :func:`judge`
(good / usable / poor against :data:`BARS`, with advice) -> :func:`camera_file_extra`
(the quality figures for ``save_opencv``/``save_ros``). :func:`run_calibration` does
it all; :func:`write_report` draws the pictures.

One module per stage; this package re-exports their public names:

- :mod:`~ftground.calibration.errors`: :class:`CalibrationError`, the one error (bad input, with the reason).
- :mod:`~ftground.calibration.boards`: the board definition: :class:`BoardSpec` (ChArUco or chessboard, the
  board frame, ``board.yaml`` load/save), :func:`parse_board` (``--board`` text), :func:`charuco_spec`
  (the CLI's ChArUco options).
- :mod:`~ftground.calibration.drawing`: the board drawn: :func:`board_drawing` (print primitives, mm) and
  :func:`board_texture` (a top-view raster).
- :mod:`~ftground.calibration.board_files`: the printed page and its files: :func:`build_board_sheet`,
  :func:`board_pdf`, :func:`board_svg`, :func:`write_board_files` (``board.pdf/svg/png/yaml``), drawn and
  written with :mod:`ftground.printing`.
- :mod:`~ftground.calibration.sources`: image loading: :class:`Frame`, :func:`expand_images`,
  :func:`frames_from_files`, :func:`open_capture`, :func:`frames_from_capture`.
- :mod:`~ftground.calibration.detection`: corner detection: :class:`Detection`, :class:`BoardDetector`,
  :func:`detect_board`, :func:`edge_blur_px`, :func:`diagnose_no_board`.
- :mod:`~ftground.calibration.selection`: view selection: :class:`Dropped`, :func:`select_views`,
  :func:`view_distance`.
- :mod:`~ftground.calibration.solve`: the fit: :class:`CalibrationResult`, :func:`calibrate_views`,
  :func:`coverage_maps`.
- :mod:`~ftground.calibration.verdict`: the verdict and advice: :class:`Bars`, :data:`BARS`, :class:`Verdict`,
  :func:`judge`, and the figures it needs (:func:`corner_reach_px`, :func:`distortion_fold`).
- :mod:`~ftground.calibration.pipeline`: the whole run: :func:`collect`, :func:`run_calibration`,
  :class:`RunOutcome`.
- :mod:`~ftground.calibration.export`: the result as data: :func:`camera_file_extra` (camera file nodes),
  :func:`result_to_dict` (the JSON summary).
- :mod:`~ftground.calibration.report`: the report pictures: :func:`write_report`.

Synthetic views of a board (for the tests and ``scripts/bench_calibration.py``) live in
``tests/calib_views.py``.

Units: pixels for image quantities, metres for the board (mm only at the CLI and on
the printed label). Every random thing takes a ``numpy.random.Generator``.
"""

from ftground.calibration.board_files import (
    BOARD_FILE_NAMES,
    BoardFiles,
    BoardSheet,
    board_pdf,
    board_svg,
    build_board_sheet,
    write_board_files,
)
from ftground.calibration.boards import BOARD_FILE, DEFAULT_DICTIONARY, BoardSpec, charuco_spec, parse_board
from ftground.calibration.detection import (
    MIN_CORNERS,
    BoardDetector,
    Detection,
    detect_board,
    diagnose_no_board,
    edge_blur_px,
)
from ftground.calibration.drawing import board_drawing, board_texture
from ftground.calibration.errors import CalibrationError
from ftground.calibration.export import camera_file_extra, result_to_dict
from ftground.calibration.pipeline import RunOutcome, collect, run_calibration
from ftground.calibration.report import write_report
from ftground.calibration.selection import Dropped, select_views, view_distance
from ftground.calibration.solve import (
    INTRINSIC_NAMES,
    MIN_VIEWS,
    CalibrationResult,
    calibrate_views,
    coverage_maps,
)
from ftground.calibration.sources import (
    IMAGE_EXTENSIONS,
    Frame,
    expand_images,
    frames_from_capture,
    frames_from_files,
    open_capture,
)
from ftground.calibration.verdict import (
    BARS,
    CORNER_NAMES,
    LEVELS,
    REGION_COVERED,
    REGION_NAMES,
    Bars,
    Check,
    StoredQuality,
    Verdict,
    better_than,
    corner_reach_px,
    distortion_fold,
    judge,
)

__all__ = [
    "BARS", "BOARD_FILE", "BOARD_FILE_NAMES", "CORNER_NAMES", "DEFAULT_DICTIONARY", "IMAGE_EXTENSIONS",
    "INTRINSIC_NAMES", "LEVELS", "MIN_CORNERS", "MIN_VIEWS", "REGION_COVERED", "REGION_NAMES",
    "Bars", "BoardDetector", "BoardFiles", "BoardSheet", "BoardSpec", "CalibrationError", "CalibrationResult",
    "Check", "Detection", "Dropped", "Frame", "RunOutcome", "StoredQuality", "Verdict",
    "better_than", "board_drawing", "board_pdf", "board_svg", "board_texture", "build_board_sheet", "calibrate_views",
    "camera_file_extra", "charuco_spec", "collect", "corner_reach_px", "coverage_maps", "detect_board",
    "diagnose_no_board", "distortion_fold", "edge_blur_px", "expand_images", "frames_from_capture",
    "frames_from_files", "judge", "open_capture", "parse_board", "result_to_dict", "run_calibration",
    "select_views", "view_distance", "write_board_files", "write_report",
]
