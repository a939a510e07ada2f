"""The Foxglove layout shipped with the project: a flight log's 3D view, camera, map, events and plots.

:func:`layout` builds it with the layout classes of Foxglove's own SDK (``foxglove.layouts``);
:data:`LAYOUT_PATH` is the JSON file it was written to (``ftground log layout`` prints the path or
writes a copy; import it in Foxglove with *Layouts > Import from file*). A test keeps the file equal
to what :func:`layout` builds, and checks that every topic it names is in a real flight log.

Panels: a 3D panel (root frame ``world``, following the vehicle's ``body`` frame; the vehicle and
truth poses, the pad's frame and its estimate, the pad and the waypoints from ``/scene``), the camera
image with the markers found, a map of ``/vehicle/location``, the log of events (``/log``), and plots
of the height (m, ``-pos_ned_m[2]`` as the estimate and the truth give it) and the FDI's nominal
residual (rad/s). See :mod:`onboard.log_foxglove` for the topics and frames.
"""

from __future__ import annotations

import json
from pathlib import Path

LAYOUT_PATH = Path(__file__).with_name("foxglove_layout.json")

#: the topics the layout names (written by :mod:`onboard.log_foxglove`, or project topics for the plots); the
#: 3D panel takes every transform of ``/tf`` without naming it
SHOWN_TOPICS = ("/scene", "/vehicle/pose", "/truth/pose", "/pad/pose", "/pad/estimate", "/camera/image",
                "/camera/markers", "/vehicle/location", "/log", "fc/vehicle_state", "truth/vehicle_state",
                "fdi/status")


def layout():
    """The layout, as ``foxglove.layouts.Layout``."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(
        title="3D: vehicle, pad, waypoints (world = east-north-up)",
        config=fl.ThreeDeeConfig(
            follow_tf="body", fixed_frame="world", follow_mode="follow-position",
            topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                    "/vehicle/pose": fl.BaseRendererPoseTopicSettings(visible=True),
                    "/truth/pose": fl.BaseRendererPoseTopicSettings(visible=True),
                    "/pad/pose": fl.BaseRendererPoseTopicSettings(visible=True),
                    "/pad/estimate": fl.BaseRendererPoseTopicSettings(visible=True)},
            location_fix_topic="/vehicle/location", enu_frame_id="world"))
    image = fl.ImagePanel(
        title="camera (2 Hz)",
        config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
            image_topic="/camera/image", annotations={"/camera/markers": fl.ImageAnnotationSettings(visible=True)})))
    map_panel = fl.MapPanel(title="map", config=fl.MapConfig(follow_topic="/vehicle/location", zoom_level=19))
    log_panel = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/log"))
    height = fl.PlotPanel(
        title="down (m; the height is minus this)",
        config=fl.PlotConfig(paths=[fl.PlotSeries(value="fc/vehicle_state.pos_ned_m[2]", label="down, estimate (m)"),
                                    fl.PlotSeries(value="truth/vehicle_state.pos_ned_m[2]", label="down, truth (m)")],
                             show_legend=True))
    residual = fl.PlotPanel(
        title="FDI nominal residual (rad/s)",
        config=fl.PlotConfig(paths=[fl.PlotSeries(value="fdi/status.residuals[0]", label="nominal residual"),
                                    fl.PlotSeries(value="fdi/status.thresholds[0]", label="threshold")],
                             show_legend=True))
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=1, content=image),
                                                         fl.SplitItem(proportion=1, content=map_panel)])
    top = fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=2, content=three_d),
                                                    fl.SplitItem(proportion=1, content=right)])
    bottom = fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=1, content=log_panel),
                                                       fl.SplitItem(proportion=1, content=height),
                                                       fl.SplitItem(proportion=1, content=residual)])
    return fl.Layout(content=fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=2, content=top),
                                                                          fl.SplitItem(proportion=1, content=bottom)]))


def layout_json() -> str:
    """The layout as the JSON text of :data:`LAYOUT_PATH` (indented, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":  # re-writes the shipped file: python -m ftground.foxglove_layout
    LAYOUT_PATH.write_text(layout_json())
    print(LAYOUT_PATH)
