"""A finished flight's log as the dashboard's telemetry: a timeline over the messages of an MCAP flight log.

:class:`Replay` reads the topics the dashboard draws from a flight log (:func:`onboard.log.read_log`; a
PX4 ULog is first imported into one by the command line, ``ftground.logimport``) into memory, in
vehicle time order, and answers the :class:`web.state.DashboardState` at any time of the flight:
:meth:`Replay.seek` ingests the messages up to that time (forward: only the new ones; backward: the
state is rebuilt from the start, as the live dashboard would have drawn it). The log keeps the camera
only as its Foxglove view (``/camera/image``, JPEG, about 2 Hz; :mod:`onboard.log_foxglove`): those
images come back as ``camera/frame`` messages (without the marker outlines, which the view keeps apart).
No vehicle, no sockets, no threads: the dashboard's wiring plays it (``web.dashboard``).
"""

from __future__ import annotations

import base64
import bisect
import os
from collections.abc import Iterable, Iterator

import cv2
import numpy as np

from onboard.log import LogError, log_summary, read_log
from onboard.msgs import CameraFrame
from web.state import DashboardState

#: the Foxglove view of the camera in the flight log
IMAGE_VIEW = "/camera/image"

#: most messages a replay holds (about 1.5 h of a flight at the log's rates); a longer log is refused
MAX_MESSAGES = 3_000_000


class ReplayError(ValueError):
    """A log that cannot be replayed (one sentence)."""


class Replay:
    """The drawable topics of the log ``path`` on a timeline from :attr:`t0_s` to :attr:`t1_s` (s, vehicle time).

    ``topics``: what to read; ``window_s``: the charts' span, as the live dashboard's."""

    def __init__(self, path: str | os.PathLike[str], topics: Iterable[str], window_s: float = 30.0):
        self.path = os.fspath(path)
        self.window_s = float(window_s)
        topics = list(topics)
        msgs: list[tuple[float, int, str, object]] = []
        try:
            for topic, msg in read_log(self.path, list(topics)):
                t = getattr(msg, "t_s", None)
                if t is None:
                    continue
                msgs.append((float(t), len(msgs), topic, msg))
                if len(msgs) > MAX_MESSAGES:
                    raise ReplayError(f"{self.path}: more than {MAX_MESSAGES} messages to replay; "
                                      "cut the log first (ftground log)")
            if "camera/frame" in topics:
                for t, frame in _camera_images(self.path):
                    msgs.append((t, len(msgs), "camera/frame", frame))
        except LogError as exc:
            raise ReplayError(str(exc)) from None
        except OSError as exc:
            raise ReplayError(f"{self.path}: {exc.strerror or exc}") from None
        if not msgs:
            raise ReplayError(f"{self.path}: no message of the topics the dashboard draws")
        msgs.sort(key=lambda m: (m[0], m[1]))  # vehicle time; ties in log order
        self._times = [m[0] for m in msgs]
        self._msgs = [(m[2], m[3]) for m in msgs]
        self.t0_s, self.t1_s = self._times[0], self._times[-1]
        #: every event of the flight (t_s, kind, text), for the events list that jumps to its time
        self.events: list[tuple[float, str, str]] = [(t, str(m.kind), str(m.text)) for t, (topic, m)
                                                     in zip(self._times, self._msgs) if topic == "events"]
        self.state = DashboardState(window_s=self.window_s)
        self.state.link_up = True
        self._next = 0  # index of the first message not yet ingested
        self.t_s = self.t0_s
        self.rebuilds = 0  # times the state was rebuilt from the start (a step back)

    def __len__(self) -> int:
        return len(self._msgs)

    def seek(self, t_s: float) -> bool:
        """Make :attr:`state` the flight's up to ``t_s`` (clamped to the log); True when it was rebuilt from
        the start (a step back: the caller redraws everything and drops the notices raised on the way)."""
        t = min(max(float(t_s), self.t0_s), self.t1_s)
        rebuilt = False
        end = bisect.bisect_right(self._times, t)
        if end < self._next:
            self.state = DashboardState(window_s=self.window_s)
            self.state.link_up = True
            self._next = 0
            self.rebuilds += 1
            rebuilt = True
        for k in range(self._next, end):
            self.state.ingest(*self._msgs[k])
        self._next = max(self._next, end)
        self.t_s = t
        return rebuilt

    @property
    def at_end(self) -> bool:
        return self.t_s >= self.t1_s


def _camera_images(path: str) -> Iterator[tuple[float, CameraFrame]]:
    """``(t_s, camera/frame)`` of the log's camera view; nothing when it has none (or it cannot be read)."""
    try:
        summary = log_summary(path)
    except (LogError, OSError):
        return
    if IMAGE_VIEW not in summary.get("topics", {}):
        return
    epoch = int(summary.get("epoch_ns") or 0)
    try:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from mcap.reader import make_reader
    except ImportError:  # the decoder of the view is missing: replay without the camera
        return
    with open(path, "rb") as f:
        try:
            for _schema, _channel, message in make_reader(f).iter_messages(topics=[IMAGE_VIEW]):
                img = CompressedImage()
                img.ParseFromString(message.data)
                pix = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_REDUCED_COLOR_2)
                if pix is None:
                    continue
                h, w = pix.shape[:2]
                yield ((message.log_time - epoch) / 1e9,
                       CameraFrame((message.log_time - epoch) / 1e9, 2 * w, 2 * h,
                                   base64.b64encode(img.data).decode("ascii")))
        except Exception:  # noqa: BLE001 - a damaged view costs the pictures, never the replay
            return
