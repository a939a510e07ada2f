"""The flight log: every topic of a flight in one MCAP file.

The file opens in the usual robotics viewers (Foxglove, ``mcap`` CLI): one MCAP
channel per topic, message encoding ``json`` (the compact text of
:func:`onboard.msgs.to_dict`), schema encoding ``jsonschema`` generated from the
message dataclass. The schema's *name* is the Python class
(``onboard.msgs.VehicleState``) so :func:`read_log` can rebuild the dataclass; the
schema's ``title`` is the bare class name.

Time
    Every message is stamped with its own ``t_s`` (seconds on the vehicle clock, sim
    time in simulation; see CONVENTIONS.md). MCAP ``log_time`` and ``publish_time``
    are Unix (epoch) time in integer nanoseconds: ``epoch_ns + round(t_s * 1e9)``,
    where ``epoch_ns`` is the Unix time of ``t_s = 0``, stored in the metadata record
    ``"onboard.log.clock"`` (``{"epoch_ns", "source"}``). The writer takes it as an
    argument (``ftground log import`` gives a PX4 log's own) or, by default, fixes it
    at the first message so that that message is stamped with the wall clock of the
    moment it was written (a lockstep simulation, faster than real time, then starts
    at the time the log was opened and runs on sim time). Logs of format version 1
    have no such record: their log time is ``round(t_s * 1e9)`` (``epoch_ns`` 0), and
    :func:`read_log` and :func:`log_summary` read both. Times a reader reports
    (``first_t_s``...) are on the vehicle clock, ``log_time - epoch_ns``.
    :class:`~onboard.msgs.FlightReport` has no ``t_s``; it is stamped with the
    ``t_s`` passed to :meth:`FlightLogWriter.write`, else with the latest log time
    written so far.

Foxglove's well-known schemas
    Beside the project's topics the log carries, on their own channels (topic names
    starting with ``/``), messages of Foxglove's published schemas made from them by
    :mod:`onboard.log_foxglove` with Foxglove's SDK (protobuf): the vehicle, truth and
    pad poses (``foxglove.FrameTransform``, ``foxglove.PoseInFrame``), the vehicle's
    ``foxglove.LocationFix`` when a home is known, events and faults as
    ``foxglove.Log``, camera frames as ``foxglove.CompressedImage`` (2 Hz by default;
    the project's own ``camera/frame`` topic is not logged) and the pad and waypoints
    as ``foxglove.SceneUpdate``; see that module for topics, frames and rates. Their
    timestamps are the same epoch time as their ``log_time``. :func:`read_log` leaves
    them out; ``foxglove=False`` does not write them.

Non-finite floats (NaN, +inf, -inf)
    JSON has no NaN or infinity, and ``json.dumps`` would otherwise write the invalid
    tokens ``NaN``/``Infinity``. They are written as JSON ``null`` (as JavaScript's
    ``JSON.stringify`` does) and counted in :attr:`FlightLogWriter.nonfinite_count`;
    the first such message on each topic issues a :class:`NonFiniteWarning` that names
    the fields. The schemas therefore allow ``null`` in every float. On reading,
    ``null`` in a plain ``float`` field (or vector element) becomes ``nan`` (the sign
    of an infinity is lost); in an ``Optional[float]`` field it is ``None``, as is a
    non-finite value inside ``FlightReport.extra``.

Crash safety (what a killed process loses)
    Messages are collected in an in-memory *chunk* that is compressed and written to
    the file (and flushed to the operating system) when it holds
    ``chunk_duration_s`` (default 1.0 s) of log time or ``chunk_bytes`` (default
    256 KiB) of message JSON, or when a message arrives ``chunk_duration_s`` of wall
    time (``time.monotonic``) after the chunk's first, whichever comes first. A
    process that dies without :meth:`FlightLogWriter.close` (``kill -9``, a crash)
    therefore loses only the open chunk: at most about ``chunk_duration_s`` of flight
    (messages written in log-time order), plus any channel first used within it;
    ``scripts/bench_log_crash.py`` measures it. Everything before is readable with
    :func:`read_log` and :func:`log_summary`, which fall back to a linear scan that
    stops cleanly at the cut and say so (:class:`IncompleteLogWarning`, ``problems``).
    Such a file has no summary section, so the mcap library's indexed reader
    (``make_reader(f).get_summary()``) cannot open it: :func:`repair_log`
    (``ftground log repair``) writes a complete copy of what it holds.
    fsync policy: the default (``fsync=False``) hands each chunk to the operating
    system (``flush``), which is enough for a killed process, whose written data the
    kernel keeps; an operating-system crash or power loss can lose more unless
    ``fsync=True`` (one ``fsync`` per chunk, i.e. about one a second, which can block
    the writing thread on a slow disk). Metadata records are flushed at once.

Compression
    ``zstd`` when the ``zstandard`` package is importable (the installed ``mcap``
    1.6.0 declares it, and ``lz4``, as dependencies), else ``lz4``, else none: see
    :data:`COMPRESSION`.
"""

from __future__ import annotations

import dataclasses
import enum
import io
import json
import math
import os
import sys
import threading
import time
import types
import typing
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from onboard.files import InputFileError, atomic_writer
from onboard.msgs import MESSAGE_TYPES, from_dict, to_dict
from onboard.topics import TOPICS

__all__ = [
    "COMPRESSION",
    "FlightLogWriter",
    "IncompleteLogWarning",
    "LogError",
    "NonFiniteWarning",
    "flight_summary",
    "json_schema",
    "log_is_indexed",
    "log_summary",
    "nonfinite_to_null",
    "read_log",
    "repair_log",
    "schema_name",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
#: name of the metadata record that describes this log format
FORMAT_METADATA_NAME = "onboard.log"
FORMAT_VERSION = "2"
#: name of the metadata record holding the ``metadata`` given to :class:`FlightLogWriter`
FLIGHT_METADATA_NAME = "flight"
#: name of the metadata record holding ``epoch_ns``, the Unix time (ns) of ``t_s = 0`` (module docstring)
CLOCK_METADATA_NAME = "onboard.log.clock"

_NS_PER_S = 1_000_000_000
_MAX_NS = 2**64 - 1
_MSG_RECORD_OVERHEAD = 31  # opcode, length, channel id, sequence, two timestamps (bytes)


def _pick_compression() -> tuple[CompressionType, str]:
    import importlib.util

    if importlib.util.find_spec("zstandard") is not None:
        return CompressionType.ZSTD, "zstd"
    if importlib.util.find_spec("lz4") is not None:
        return CompressionType.LZ4, "lz4"
    return CompressionType.NONE, ""


_COMPRESSION_TYPE, COMPRESSION = _pick_compression()
#: ``COMPRESSION`` is the chunk compression used by new logs: "zstd", "lz4" or "" (none).


class LogError(ValueError):
    """A file that cannot be read as a flight log; the text names the file and the problem."""


class IncompleteLogWarning(UserWarning):
    """A log was not finalised (its writer never closed); only its complete chunks were read."""


class NonFiniteWarning(UserWarning):
    """A message held NaN or infinity; it was logged with ``null`` in those places."""


# ---------------------------------------------------------------- JSON schema


def schema_name(cls: type) -> str:
    """The MCAP schema name of a message class: its module and class, ``onboard.msgs.VehicleState``."""
    return f"{cls.__module__}.{cls.__qualname__}"


def _json_type_of_values(values: list[Any]) -> str:
    if all(isinstance(v, bool) for v in values):
        return "boolean"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "integer"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "number"
    return "string"


def _add_null(schema: dict) -> dict:
    out = dict(schema)
    t = out.get("type")
    if isinstance(t, list):
        if "null" not in t:
            out["type"] = [*t, "null"]
    elif t is not None:
        out["type"] = [t, "null"]
    if "enum" in out and None not in out["enum"]:
        out["enum"] = [*out["enum"], None]
    return out


def _type_schema(tp: Any, length: int | None = None) -> dict:
    """JSON schema of one annotated type; ``length`` fixes the length of a ``tuple[X, ...]``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        inner = [a for a in args if a is not type(None)]
        if len(inner) != 1 or len(args) != 2:
            raise TypeError(f"only Optional[X] unions can be logged, got {tp!r}")
        return _add_null(_type_schema(inner[0], length))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            out = {"type": "array", "items": _type_schema(args[0])}
            if length is not None:
                out["minItems"] = out["maxItems"] = length
            return out
        items = [_type_schema(a) for a in args]
        if all(i == items[0] for i in items):
            out = {"type": "array", "items": items[0]}
        else:
            out = {"type": "array", "prefixItems": items, "items": False}
        out["minItems"] = out["maxItems"] = len(args)
        return out
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        values = [m.value for m in tp]
        return {"type": _json_type_of_values(values), "enum": values}
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer"}
    if tp is float:
        # null: the value was NaN or infinite when it was written (module docstring)
        return {"type": ["number", "null"]}
    if tp is str:
        return {"type": "string"}
    if tp is dict or origin is dict:
        return {"type": "object"}
    raise TypeError(f"no JSON schema for type {tp!r}")


_SCHEMA_CACHE: dict[type, dict] = {}


def json_schema(cls: type) -> dict:
    """The JSON schema (draft 2020-12) of a message dataclass, as stored in the log.

    Field names and JSON types: ``number`` for floats (``null`` allowed: non-finite at
    write time), ``integer``, ``boolean``, ``string`` with the allowed values for enums,
    arrays of fixed length for fixed tuples (and for ``tuple[float, ...]`` fields
    whose length the class checks), ``null`` allowed for Optional fields. Every field
    is required (the writer always writes all of them); no other keys are allowed.
    """
    cached = _SCHEMA_CACHE.get(cls)
    if cached is not None:
        return cached
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a message dataclass")
    hints = typing.get_type_hints(cls)
    lengths = getattr(cls, "_lengths", {}) or {}
    props: dict[str, dict] = {}
    for f in dataclasses.fields(cls):
        prop = _type_schema(hints[f.name], lengths.get(f.name))
        if f.name == "t_s":
            prop = {"type": "number", "description": "vehicle clock, s (MCAP log_time = round(t_s*1e9) ns)"}
        if f.default is not dataclasses.MISSING and isinstance(f.default, (bool, int, float, str, type(None))):
            prop["default"] = f.default.value if isinstance(f.default, enum.Enum) else f.default
        props[f.name] = prop
    doc = (cls.__doc__ or "").strip()
    schema: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": cls.__name__,
        "type": "object",
        "properties": props,
        "required": list(props),
        "additionalProperties": False,
    }
    if doc and not doc.startswith(cls.__name__ + "("):  # not the dataclass's generated signature
        schema["description"] = doc
    _SCHEMA_CACHE[cls] = schema
    return schema


# ---------------------------------------------------------------- non-finite floats


def nonfinite_to_null(v: Any) -> Any:
    """``v`` (JSON-like: dicts, lists, floats) with NaN and infinities as None, the log's rule for them."""
    return _replace_nonfinite(v)


def _replace_nonfinite(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, list):
        return [_replace_nonfinite(x) for x in v]
    if isinstance(v, dict):
        return {k: _replace_nonfinite(x) for k, x in v.items()}
    return v


def _count_nonfinite(v: Any) -> int:
    if isinstance(v, float):
        return 0 if math.isfinite(v) else 1
    if isinstance(v, list):
        return sum(_count_nonfinite(x) for x in v)
    if isinstance(v, dict):
        return sum(_count_nonfinite(x) for x in v.values())
    return 0


def _null_fixer(tp: Any) -> Callable[[Any], Any] | None:
    """A function turning ``null`` back into ``nan`` where ``tp`` needs a float, or None if nothing to fix."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        fix = _null_fixer(inner[0]) if len(inner) == 1 else None
        if fix is None:
            return None
        return lambda v: None if v is None else fix(v)
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            fix = _null_fixer(args[0])
            if fix is None:
                return None
            return lambda v: v if v is None else [fix(x) for x in v]
        fixes = [_null_fixer(a) for a in args]
        if all(f is None for f in fixes):
            return None
        fixes = [f or (lambda x: x) for f in fixes]
        return lambda v: v if v is None else [f(x) for f, x in zip(fixes, v)]
    if tp is float:
        return lambda v: math.nan if v is None else v
    return None


_FIXER_CACHE: dict[type, dict[str, Callable[[Any], Any]]] = {}


def _null_fixers(cls: type) -> dict[str, Callable[[Any], Any]]:
    fixers = _FIXER_CACHE.get(cls)
    if fixers is None:
        hints = typing.get_type_hints(cls)
        fixers = {}
        for f in dataclasses.fields(cls):
            fix = _null_fixer(hints[f.name])
            if fix is not None:
                fixers[f.name] = fix
        _FIXER_CACHE[cls] = fixers
    return fixers


# ---------------------------------------------------------------- writer

_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode  # == json.dumps(..., separators=(",", ":"))


class FlightLogWriter:
    """Writes the messages of one flight to an MCAP file.

    ``FlightLogWriter(path, metadata=None)`` creates (or overwrites) ``path``. ``metadata``
    (e.g. scenario, seed, airframe file) is stored as the metadata record ``"flight"``;
    its keys must be strings, other values are stored as ``str(value)``.

    Use it as a context manager (closes, and so finalises the file, also on an
    exception) or call :meth:`close`, which is idempotent.

    ``chunk_duration_s`` (s of log time, and of wall time) and ``chunk_bytes`` (bytes
    of uncompressed message records) bound the open chunk, i.e. what a killed process
    loses; see the module docstring. ``fsync=True`` also makes each written chunk durable against an
    operating-system crash or power loss (slower: one ``fsync`` per chunk).

    ``epoch_ns`` is the Unix time (int ns) of ``t_s = 0``; None fixes it at the first
    message (module docstring, "Time"). ``home`` (:class:`onboard.mission.Home`: the
    take-off point's latitude, longitude in degrees and altitude above sea level in m)
    places the flight on the globe for the ``foxglove.LocationFix`` topic; it can also
    be given later with :meth:`set_home`. ``foxglove=False`` writes only the project's
    topics; ``pose_rate_hz``, ``location_rate_hz`` and ``image_rate_hz`` (Hz of log
    time, at most) thin the Foxglove poses, locations and camera images
    (:mod:`onboard.log_foxglove`).

    Not thread-safe: write from one thread (or hold a lock around the calls).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: dict | None = None,
        *,
        chunk_duration_s: float = 1.0,
        chunk_bytes: int = 256 * 1024,
        fsync: bool = False,
        epoch_ns: int | None = None,
        home: Any = None,
        foxglove: bool = True,
        pose_rate_hz: float = 10.0,
        location_rate_hz: float = 5.0,
        image_rate_hz: float = 2.0,
    ) -> None:
        if not chunk_duration_s > 0 or not chunk_bytes > 0:
            raise ValueError("chunk_duration_s and chunk_bytes must be positive")
        if epoch_ns is not None and not (isinstance(epoch_ns, int) and 0 <= epoch_ns <= _MAX_NS):
            raise ValueError(f"epoch_ns must be a whole number of ns since 1970 (>= 0), got {epoch_ns!r}")
        self._views = None
        if foxglove:
            from onboard.log_foxglove import FoxgloveViews

            self._views = FoxgloveViews(home=home, pose_rate_hz=pose_rate_hz, location_rate_hz=location_rate_hz,
                                        image_rate_hz=image_rate_hz)
        self.path = os.fspath(path)
        self._chunk_ns = int(round(chunk_duration_s * _NS_PER_S))
        self._chunk_wall_s = float(chunk_duration_s)
        self._chunk_start_wall = 0.0  # time.monotonic() at the first message of the open chunk
        self._chunk_bytes = int(chunk_bytes)
        self._fsync = bool(fsync)
        self._closed = True
        self._file: BinaryIO = open(self.path, "wb")
        # The mcap Writer ends a chunk only by size. Where it has Writer.flush (the
        # installed 1.6.0 does; older releases may not) we end chunks ourselves, by
        # size *and* time; otherwise we let it end them by size and push each one to
        # the OS as soon as it is written.
        self._own_chunking = hasattr(Writer, "flush")
        try:
            self._writer = Writer(
                self._file,
                chunk_size=2**62 if self._own_chunking else self._chunk_bytes,
                compression=_COMPRESSION_TYPE,
            )
            self._writer.start(profile="", library=f"onboard.log/{FORMAT_VERSION}; {LIBRARY_IDENTIFIER}")
            self._closed = False
            self._writer.add_metadata(
                FORMAT_METADATA_NAME,
                {
                    "format_version": FORMAT_VERSION,
                    "message_encoding": MESSAGE_ENCODING,
                    "schema_encoding": SCHEMA_ENCODING,
                    "time": "log_time = publish_time = epoch_ns + round(t_s * 1e9) ns, Unix time; "
                            f"epoch_ns in the metadata record {CLOCK_METADATA_NAME!r}",
                    "nonfinite_floats": "written as null",
                    "foxglove": "views in Foxglove's well-known schemas on the '/' topics" if foxglove else "none",
                },
            )
            if metadata:
                self._writer.add_metadata(FLIGHT_METADATA_NAME, _str_dict(metadata))
            self._epoch_ns: int | None = None
            if epoch_ns is not None:
                self._set_epoch(epoch_ns, "given by the writer's caller")
            self._sync()
        except BaseException:
            self._closed = True
            self._file.close()
            raise
        self._schema_ids: dict[type, int] = {}
        self._channels: dict[str, tuple[int, type]] = {}  # topic -> (channel id, message class)
        self._sequence: dict[int, int] = {}
        self._pending_bytes = 0  # message bytes in the open chunk
        self._chunk_start_ns = 0  # log time of the first message of the open chunk
        self._last_ns = 0  # latest log time written (ns)
        self._file_pos = self._file.tell()  # only used when the mcap Writer ends chunks itself
        self._warned_topics: set[str] = set()
        self._view_channels: dict[str, int] = {}  # Foxglove topic -> channel id
        self._view_schemas: dict[str, int] = {}  # Foxglove schema name -> schema id
        #: number of NaN/inf values written as null so far
        self.nonfinite_count = 0
        #: number of messages written so far
        self.message_count = 0
        #: number of chunks written to the file so far
        self.chunk_count = 0

    # -- context manager

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    # -- time and place

    @property
    def epoch_ns(self) -> int | None:
        """Unix time (ns) of ``t_s = 0``: log_time = epoch_ns + t_s ns; None until fixed (module docstring)."""
        return self._epoch_ns

    def _set_epoch(self, epoch_ns: int, source: str) -> None:
        self._epoch_ns = epoch_ns
        self._writer.add_metadata(CLOCK_METADATA_NAME, {"epoch_ns": str(epoch_ns), "source": source})

    def set_home(self, home: Any) -> None:
        """Place the flight on the globe from now on (:class:`onboard.mission.Home`), for ``foxglove.LocationFix``."""
        if self._views is not None:
            self._views.home = home

    # -- writing

    def _register(self, topic: str, msg: Any) -> int:
        cls = type(msg)
        known = self._channels.get(topic)
        if known is not None:
            raise TypeError(
                f"topic {topic!r} carries {known[1].__name__}, cannot also log {cls.__name__} on it"
            )
        if MESSAGE_TYPES.get(cls.__name__) is not cls:
            raise TypeError(f"{cls!r} is not a message type of onboard.msgs (MESSAGE_TYPES)")
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic must be a non-empty string, got {topic!r}")
        schema_id = self._schema_ids.get(cls)
        if schema_id is None:
            data = json.dumps(json_schema(cls), separators=(",", ":")).encode()
            schema_id = self._writer.register_schema(schema_name(cls), SCHEMA_ENCODING, data)
            self._schema_ids[cls] = schema_id
        channel_id = self._writer.register_channel(topic, MESSAGE_ENCODING, schema_id)
        self._channels[topic] = (channel_id, cls)
        self._sequence[channel_id] = 0
        return channel_id

    def write(self, topic: str, msg: Any, t_s: float | None = None) -> None:
        """Log one message on ``topic``, stamped with ``msg.t_s`` (s, vehicle clock).

        ``t_s`` (s) overrides the stamp; it is needed only for messages without a
        ``t_s`` field (FlightReport), which otherwise take the latest log time
        written. A topic carries one message type. Raises ``ValueError`` for a
        negative or non-finite stamp, ``TypeError`` for something that is not a
        message or cannot be serialised.
        """
        if self._closed:
            raise ValueError(f"{self.path}: flight log is closed")
        spec = TOPICS.get(topic)
        if spec is not None and not spec.logged and type(msg) is spec.type:
            self._write_views_only(topic, msg)  # camera frames: only their Foxglove image
            return
        channel = self._channels.get(topic)
        if channel is not None and channel[1] is type(msg):
            channel_id = channel[0]
        else:
            channel_id = self._register(topic, msg)
        ns = self._stamp(topic, msg, t_s)

        try:
            d = to_dict(msg)
        except (TypeError, ValueError) as e:
            raise TypeError(
                f"{topic}: cannot serialise {type(msg).__name__} ({e}); vectors must be tuples of floats"
            ) from e
        try:
            text = _ENCODE(d)
        except ValueError:  # NaN or infinity somewhere
            text = self._encode_nonfinite(topic, d)
        except TypeError as e:
            raise TypeError(f"{topic}: cannot serialise {type(msg).__name__} as JSON: {e}") from e
        data = text.encode()

        seq = self._sequence[channel_id]
        self._sequence[channel_id] = seq + 1
        self._add(channel_id, ns, data, seq)
        if self._views is not None:
            self._write_views(topic, msg, ns)

    def _stamp(self, topic: str, msg: Any, t_s: float | None) -> int:
        """The log time (Unix ns) of a message: its ``t_s`` (or the one given) on the log's clock."""
        if t_s is None:
            t_s = getattr(msg, "t_s", None)
        if t_s is None:
            ns = None
        else:
            try:
                ns = round(t_s * 1e9)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"{topic}: time stamp must be a finite number of seconds, got {t_s!r}") from None
            if not 0 <= ns <= _MAX_NS:
                raise ValueError(f"{topic}: time stamp {t_s!r} s is negative or too large")
        if self._epoch_ns is None:
            self._set_epoch(max(0, time.time_ns() - (ns or 0)), "the wall clock at the first message")
        if ns is None:
            return self._last_ns if self.message_count else self._epoch_ns
        ns += self._epoch_ns
        if ns > _MAX_NS:
            raise ValueError(f"{topic}: time stamp {t_s!r} s is too large")
        return ns

    def _write_views_only(self, topic: str, msg: Any) -> None:
        if self._views is not None:
            self._write_views(topic, msg, self._stamp(topic, msg, None))

    def _write_views(self, topic: str, msg: Any, ns: int) -> None:
        for view_topic, view in self._views.views(topic, msg, ns):
            channel_id = self._view_channels.get(view_topic)
            if channel_id is None:
                schema = view.get_schema()
                schema_id = self._view_schemas.get(schema.name)
                if schema_id is None:
                    schema_id = self._writer.register_schema(schema.name, schema.encoding, schema.data)
                    self._view_schemas[schema.name] = schema_id
                channel_id = self._writer.register_channel(view_topic, schema.encoding, schema_id)
                self._view_channels[view_topic] = channel_id
                self._sequence[channel_id] = 0
            seq = self._sequence[channel_id]
            self._sequence[channel_id] = seq + 1
            self._add(channel_id, ns, view.encode(), seq)

    def _add(self, channel_id: int, ns: int, data: bytes, seq: int) -> None:
        if self._pending_bytes == 0:
            self._chunk_start_ns = ns
            self._chunk_start_wall = time.monotonic()
        self._writer.add_message(channel_id, ns, data, ns, seq & 0xFFFFFFFF)
        self.message_count += 1
        if ns > self._last_ns:
            self._last_ns = ns
        self._pending_bytes += len(data) + _MSG_RECORD_OVERHEAD
        if self._own_chunking:
            if (self._pending_bytes >= self._chunk_bytes or ns - self._chunk_start_ns >= self._chunk_ns
                    or time.monotonic() - self._chunk_start_wall >= self._chunk_wall_s):
                self.flush()
        elif self._file.tell() != self._file_pos:  # the mcap Writer has just written a chunk
            self._file_pos = self._file.tell()
            self._pending_bytes = 0
            self.chunk_count += 1
            self._sync()

    def _encode_nonfinite(self, topic: str, d: dict) -> str:
        bad = [k for k, v in d.items() if _count_nonfinite(v)]
        self.nonfinite_count += sum(_count_nonfinite(d[k]) for k in bad)
        if topic not in self._warned_topics:
            self._warned_topics.add(topic)
            warnings.warn(
                f"{self.path}: {topic}: non-finite value(s) in {bad} logged as null"
                " (reported once per topic)",
                NonFiniteWarning,
                stacklevel=3,
            )
        try:
            return _ENCODE(_replace_nonfinite(d))
        except ValueError as e:  # pragma: no cover - only if to_dict returns something exotic
            raise ValueError(f"{topic}: cannot encode message as JSON: {e}") from e

    def write_metadata(self, name: str, data: dict[str, str]) -> None:
        """Store a named metadata record (e.g. ``"scenario"``, ``{"seed": "42"}``); flushed to the file at once.

        Keys must be strings; other values are stored as ``str(value)``.
        """
        if self._closed:
            raise ValueError(f"{self.path}: flight log is closed")
        if not isinstance(name, str):
            raise TypeError(f"metadata name must be a string, got {name!r}")
        self._writer.add_metadata(name, _str_dict(data))
        self._sync()
        self._file_pos = self._file.tell()

    def flush(self) -> None:
        """End the open chunk (if it holds a message), write it and hand it to the OS (``fsync`` if asked).

        Called automatically at the chunk bounds; call it yourself to secure an
        important moment (e.g. right after a fault). With an mcap release that lacks
        ``Writer.flush`` it can only push chunks already written by size.
        """
        if self._closed:
            return
        if self._pending_bytes and self._own_chunking:
            self._writer.flush()
            self.chunk_count += 1
            self._pending_bytes = 0
        self._sync()

    def _sync(self) -> None:
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Write the open chunk and the MCAP summary (index, statistics) and close the file; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
        finally:
            self._file.close()


def _str_dict(data: dict) -> dict[str, str]:
    out = {}
    for k, v in dict(data).items():
        if not isinstance(k, str):
            raise TypeError(f"metadata keys must be strings, got {k!r}")
        out[k] = v if isinstance(v, str) else str(v)
    return out


# ---------------------------------------------------------------- reading


def _open_log(path: str | os.PathLike[str]) -> tuple[str, BinaryIO, int]:
    """Open ``path`` and check that it starts like an MCAP file; LogError otherwise."""
    p = os.fspath(path)
    f = open(p, "rb")
    try:
        size = os.fstat(f.fileno()).st_size
        head = f.read(len(MCAP_MAGIC))
        if size == 0:
            raise LogError(f"{p}: empty file (0 bytes), not an MCAP flight log")
        if head != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(head):
                raise LogError(f"{p}: only {size} bytes, cut off inside the MCAP magic")
            raise LogError(f"{p}: not an MCAP file (starts with {head!r}, MCAP files start with {MCAP_MAGIC!r})")
    except BaseException:
        f.close()
        raise
    return p, f, size


def _is_finalised(f: BinaryIO, size: int) -> bool:
    """True if the file ends with a footer record and the closing magic (its writer was closed)."""
    footer_len = 1 + 8 + 8 + 8 + 4
    if size < 2 * len(MCAP_MAGIC) + footer_len:
        return False
    f.seek(size - len(MCAP_MAGIC) - footer_len)
    tail = f.read(len(MCAP_MAGIC) + footer_len)
    return tail[-len(MCAP_MAGIC):] == MCAP_MAGIC and tail[0] == Opcode.FOOTER and tail[1:9] == (20).to_bytes(8, "little")


class _Scan:
    """Linear scan of the records of a possibly truncated MCAP file.

    Yields Schema, Channel, Message and Metadata records in file order (chunks
    opened and CRC-checked) and stops cleanly at the data end, at the end of the
    file, at a record that is cut off or at an invalid record header. A complete
    record whose content is damaged (CRC mismatch, bad compression) is skipped and
    listed in ``damaged``. Afterwards ``clean`` tells whether the data section ended
    properly, ``stopped_at`` is the byte offset where reading stopped and ``reason``
    says why.
    """

    def __init__(self, f: BinaryIO, size: int) -> None:
        self._f = f
        self._size = size
        self.clean = False
        self.stopped_at = len(MCAP_MAGIC)
        self.reason = ""
        self.damaged: list[str] = []

    def __iter__(self) -> Iterator[Any]:
        f, size = self._f, self._size
        pos = len(MCAP_MAGIC)
        f.seek(pos)
        while True:
            self.stopped_at = pos
            head = f.read(9)
            if len(head) < 9:
                self.reason = "file ends" if not head else "file ends inside a record header"
                return
            opcode = head[0]
            length = int.from_bytes(head[1:], "little")
            if opcode == 0:
                self.reason = f"invalid record (opcode 0) at byte {pos}"
                return
            if pos + 9 + length > size:
                self.reason = f"record at byte {pos} is cut off ({size - pos - 9} of {length} bytes)"
                return
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                self.clean = True
                self.reason = "data end"
                return
            wanted = opcode in (Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK, Opcode.METADATA)
            if not wanted:
                f.seek(length, io.SEEK_CUR)
                pos += 9 + length
                continue
            body = f.read(length)
            try:
                stream = ReadDataStream(io.BytesIO(body))
                if opcode == Opcode.CHUNK:
                    records = breakup_chunk(Chunk.read(stream), validate_crc=True)
                elif opcode == Opcode.MESSAGE:
                    records = [Message.read(stream, length)]
                elif opcode == Opcode.SCHEMA:
                    records = [Schema.read(stream)]
                elif opcode == Opcode.CHANNEL:
                    records = [Channel.read(stream)]
                elif opcode == Opcode.METADATA:
                    records = [Metadata.read(stream)]
                else:
                    records = [Header.read(stream)]
            except Exception as e:  # damaged content, intact length: skip the record
                self.damaged.append(f"{Opcode(opcode).name} record at byte {pos} ({type(e).__name__}: {e})")
                records = []
            pos += 9 + length
            yield from records


def _is_view(channel: Channel, schema: Schema | None) -> bool:
    """A channel of Foxglove's well-known schemas (:mod:`onboard.log_foxglove`): a view, not a project topic."""
    return schema is not None and schema.name.startswith("foxglove.") and channel.topic.startswith("/")


def _epoch_of(metadata: Iterable[Metadata]) -> int:
    """``epoch_ns`` of a log from its metadata records (0: a version 1 log, whose log time is ``t_s``)."""
    epoch = 0
    for m in metadata:
        if m.name == CLOCK_METADATA_NAME:
            try:
                epoch = int(m.metadata.get("epoch_ns", "0"))
            except ValueError:
                epoch = 0
    return epoch


def _message_class(path: str, topic: str, schema: Schema | None, message_encoding: str) -> type:
    if message_encoding != MESSAGE_ENCODING:
        raise LogError(f"{path}: topic {topic!r} has message encoding {message_encoding!r}, expected 'json'")
    if schema is None:
        raise LogError(f"{path}: topic {topic!r} has no schema, cannot tell its message type")
    module, _, name = schema.name.rpartition(".")
    cls = MESSAGE_TYPES.get(name)
    if cls is None or (module and module != cls.__module__):
        raise LogError(f"{path}: topic {topic!r} has schema {schema.name!r}, not a message type of onboard.msgs")
    return cls


def _decoder(path: str, topic: str, cls: type, epoch_ns: int = 0) -> Callable[[Message], Any]:
    fixers = _null_fixers(cls)

    def decode(message: Message) -> Any:
        data = message.data
        try:
            d = json.loads(data)
            if fixers and b"null" in data:
                for name, fix in fixers.items():
                    if name in d:
                        d[name] = fix(d[name])
            return from_dict(cls, d)
        except Exception as e:
            raise LogError(
                f"{path}: topic {topic!r} message at {(message.log_time - epoch_ns) / 1e9:.9f} s"
                f" is not a valid {cls.__name__}: {type(e).__name__}: {e}"
            ) from e

    return decode


def _iter_finalised(path: str, f: BinaryIO, topics: set[str] | None) -> Iterator[tuple[str, Any]]:
    f.seek(0)
    reader = make_reader(f, validate_crcs=True)
    summary = reader.get_summary()  # raises on a damaged summary (caller falls back)
    if summary is None:
        raise ValueError("no summary")
    views = {c.topic for c in summary.channels.values() if _is_view(c, summary.schemas.get(c.schema_id))}
    wanted = {c.topic for c in summary.channels.values()} if topics is None else set(topics)
    epoch = _epoch_of(reader.iter_metadata())
    decoders: dict[int, tuple[str, Callable[[Message], Any]]] = {}
    for schema, channel, message in reader.iter_messages(topics=sorted(wanted - views), log_time_order=True):
        dec = decoders.get(channel.id)
        if dec is None:
            cls = _message_class(path, channel.topic, schema, channel.message_encoding)
            dec = decoders[channel.id] = (channel.topic, _decoder(path, channel.topic, cls, epoch))
        yield dec[0], dec[1](message)


def _iter_scanned(path: str, f: BinaryIO, size: int, topics: set[str] | None, finalised: bool) -> Iterator[tuple[str, Any]]:
    scan = _Scan(f, size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    views: set[int] = set()
    metadata: list[Metadata] = []
    kept: list[Message] = []
    for rec in scan:
        if isinstance(rec, Message):
            channel = channels.get(rec.channel_id)
            if channel is None:
                raise LogError(f"{path}: message on unknown channel {rec.channel_id}")
            if (topics is None or channel.topic in topics) and rec.channel_id not in views:
                kept.append(rec)
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
            if _is_view(rec, schemas.get(rec.schema_id)):
                views.add(rec.id)
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Metadata):
            metadata.append(rec)
    epoch = _epoch_of(metadata)
    problems = []
    if not scan.clean:
        problems.append(f"stopped at byte {scan.stopped_at} of {size}: {scan.reason}")
    if scan.damaged:
        problems.append(f"skipped {len(scan.damaged)} damaged record(s): {'; '.join(scan.damaged[:3])}")
    if problems or finalised:
        what = (
            "has an unreadable index, read by scanning"
            if finalised
            else "is cut: it was not finalised (writer killed or not closed?)"
        )
        last = max((m.log_time for m in kept), default=None)
        upto = "" if last is None else f" up to t = {(last - epoch) / 1e9:.3f} s"
        warnings.warn(
            f"{path}: log {what}; read {len(kept)} message(s){upto}; {'; '.join(problems) or 'no data lost'}"
            + ("" if finalised and not problems else "; `ftground log repair` writes a complete copy"),
            IncompleteLogWarning,
            stacklevel=3,
        )
    kept.sort(key=lambda m: m.log_time)  # stable: ties stay in file order
    decoders: dict[int, tuple[str, Callable[[Message], Any]]] = {}
    for message in kept:
        dec = decoders.get(message.channel_id)
        if dec is None:
            ch = channels[message.channel_id]
            cls = _message_class(path, ch.topic, schemas.get(ch.schema_id), ch.message_encoding)
            dec = decoders[message.channel_id] = (ch.topic, _decoder(path, ch.topic, cls, epoch))
        yield dec[0], dec[1](message)


def read_log(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[tuple[str, Any]]:
    """Yield ``(topic, message)`` from a flight log in log-time order (ties in write order).

    ``topics`` limits the output to those topics. Messages are rebuilt as the
    ``onboard.msgs`` dataclasses named by their schemas. A finalised file is read
    through its index; a file whose writer never closed (killed process, copy taken
    mid-flight, truncated tail) is scanned linearly up to its last complete chunk,
    with an :class:`IncompleteLogWarning` (the scan holds the file's messages in
    memory to sort them). The Foxglove views (channels of ``foxglove.*`` schemas on
    ``/`` topics, :mod:`onboard.log_foxglove`) are left out. The scan skips a chunk whose CRC or compression is
    damaged and names it in the warning; so does a finalised file whose index or
    first chunk is damaged, while damage met later in a finalised file raises
    :class:`LogError`. A file that is not an MCAP log raises :class:`LogError` at
    once; a message that cannot be rebuilt raises :class:`LogError` when reached.
    """
    if isinstance(topics, str):
        topics = [topics]
    wanted = None if topics is None else set(topics)
    p, f, size = _open_log(path)
    return _read(p, f, size, wanted)


def _read(path: str, f: BinaryIO, size: int, topics: set[str] | None) -> Iterator[tuple[str, Any]]:
    with f:
        finalised = _is_finalised(f, size)
        if finalised:
            it: Iterator[tuple[str, Any]] | None = _iter_finalised(path, f, topics)
            try:
                first = next(it, None)
            except LogError:
                raise
            except Exception:  # damaged summary, index or first chunk: scan the data section instead
                first, it = None, None
            if it is not None:
                if first is not None:
                    yield first
                try:
                    yield from it
                except LogError:
                    raise
                except Exception as e:  # damage found after messages were already yielded
                    raise LogError(f"{path}: damaged MCAP file: {type(e).__name__}: {e}") from e
                return
        yield from _iter_scanned(path, f, size, topics, finalised)


def log_summary(path: str | os.PathLike[str]) -> dict:
    """Summary of a flight log (finalised or not) without rebuilding the messages.

    Returns ``{"path", "complete", "problems", "size_bytes", "message_count",
    "first_t_s", "last_t_s", "epoch_ns", "topics", "metadata"}`` where ``topics`` maps each
    topic (the Foxglove views' too) to ``{"type": schema name, "count", "first_t_s",
    "last_t_s"}`` (s on the vehicle clock, from the log times less ``epoch_ns``, i.e.
    rounded to 1 ns; None for a topic without messages), ``epoch_ns`` is the Unix time
    (ns) of ``t_s = 0`` (0 for a version 1 log, whose log time is ``t_s``),
    ``metadata`` maps each metadata record name to its dict (a repeated name: later
    keys win), ``complete`` is False for a file whose writer never closed or that
    has damaged records, and ``problems`` lists why (empty when complete). Counts
    cover what is readable. Raises :class:`LogError` for a file that is not MCAP.
    """
    p, f, size = _open_log(path)
    with f:
        complete = _is_finalised(f, size)
        scan = _Scan(f, size)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        stats: dict[int, list[int]] = {}  # channel id -> [count, first ns, last ns]
        metadata: dict[str, dict[str, str]] = {}
        for rec in scan:
            if isinstance(rec, Message):
                s = stats.get(rec.channel_id)
                if s is None:
                    stats[rec.channel_id] = [1, rec.log_time, rec.log_time]
                else:
                    s[0] += 1
                    if rec.log_time < s[1]:
                        s[1] = rec.log_time
                    if rec.log_time > s[2]:
                        s[2] = rec.log_time
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Metadata):
                metadata.setdefault(rec.name, {}).update(rec.metadata)
    epoch = 0
    clock = metadata.get(CLOCK_METADATA_NAME, {})
    try:
        epoch = int(clock.get("epoch_ns", "0"))
    except ValueError:
        problems_clock = [f"metadata {CLOCK_METADATA_NAME!r}: epoch_ns {clock.get('epoch_ns')!r} is not a number"]
    else:
        problems_clock = []
    topics: dict[str, dict] = {}
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        count, first, last = stats.get(cid, (0, None, None))
        if first is not None:
            first, last = first - epoch, last - epoch
        entry = topics.setdefault(
            ch.topic,
            {"type": schema.name if schema else None, "count": 0, "first_t_s": None, "last_t_s": None},
        )
        entry["count"] += count
        if first is not None:
            entry["first_t_s"] = first / 1e9 if entry["first_t_s"] is None else min(entry["first_t_s"], first / 1e9)
            entry["last_t_s"] = last / 1e9 if entry["last_t_s"] is None else max(entry["last_t_s"], last / 1e9)
    firsts = [t["first_t_s"] for t in topics.values() if t["first_t_s"] is not None]
    lasts = [t["last_t_s"] for t in topics.values() if t["last_t_s"] is not None]
    problems = [] if complete else ["not finalised (writer not closed?)"]
    if not scan.clean:
        problems.append(f"data stops at byte {scan.stopped_at} of {size}: {scan.reason}")
    problems += [f"damaged {d}" for d in scan.damaged] + problems_clock
    return {
        "path": p,
        "complete": not problems,
        "problems": problems,
        "size_bytes": size,
        "message_count": sum(t["count"] for t in topics.values()),
        "first_t_s": min(firsts) if firsts else None,
        "last_t_s": max(lasts) if lasts else None,
        "epoch_ns": epoch,
        "topics": dict(sorted(topics.items())),
        "metadata": metadata,
    }



# ---------------------------------------------------------------- repair

#: name of the metadata record that a repaired log carries (what was read from the cut file)
REPAIR_METADATA_NAME = "onboard.log.repair"


def log_is_indexed(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` is a finalised MCAP file whose summary section the mcap library's indexed reader reads.

    Raises :class:`LogError` for a file that is not MCAP at all.
    """
    p, f, size = _open_log(path)
    with f:
        if not _is_finalised(f, size):
            return False
        try:
            f.seek(0)
            summary = make_reader(f, validate_crcs=True).get_summary()
        except Exception:  # a damaged summary: the indexed reader fails on it
            return False
        return summary is not None


def repair_log(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> dict:
    """Write to ``dst`` a complete MCAP file (data, summary and index sections) of what the log ``src`` holds.

    For a log whose writer never closed (``kill -9``, a crash, a copy taken
    mid-flight) or whose tail or index is damaged: ``src`` is read linearly up to
    the first record that is cut off or invalid, complete records whose content is
    damaged (CRC, compression) are skipped, and every schema, channel, metadata
    record and message read is written again, unchanged (times, sequence numbers,
    data), with the same compression as new logs, plus the metadata record
    :data:`REPAIR_METADATA_NAME` saying what was recovered. The result opens in the
    mcap library's indexed reader, in :func:`read_log` without a warning, and in
    Foxglove. ``dst`` is written atomically (a temporary file in its folder, then
    renamed) and must not be ``src``; it is replaced if it exists (callers decide
    whether that is allowed).

    Returns ``{"src", "dst", "messages", "channels", "schemas", "metadata",
    "first_t_s", "last_t_s", "epoch_ns", "source_size_bytes", "read_bytes",
    "clean", "reason", "damaged", "skipped_messages"}`` (``read_bytes``: where the
    scan stopped; ``clean``: the data section ended properly; ``skipped_messages``:
    messages on a channel the file never defined). Raises :class:`LogError` for a
    file that is not MCAP or an output that cannot be written (the output is written
    through :func:`onboard.files.atomic_writer`), ``OSError`` (with its filename) for
    an input that cannot be read.
    """
    p, f, size = _open_log(src)
    out = os.fspath(dst)
    with f:
        if os.path.exists(out) and os.path.samefile(p, out):
            raise LogError(f"{out}: the repaired log would overwrite the log it is read from")
        try:
            with atomic_writer(out, mode=os.fstat(f.fileno()).st_mode & 0o666) as g:  # the source's permissions
                result = _rewrite(p, f, size, g)
        except InputFileError as exc:
            raise LogError(str(exc)) from None
    result["dst"] = out
    return result


def _rewrite(path: str, f: BinaryIO, size: int, g: BinaryIO) -> dict:
    scan = _Scan(f, size)
    writer: Writer | None = None
    schema_ids: dict[int, int] = {}  # source id -> id in the repaired file
    channel_ids: dict[int, int] = {}
    counts = {"messages": 0, "channels": 0, "schemas": 0, "metadata": 0, "skipped_messages": 0}
    first_ns = last_ns = None
    epoch = 0

    def start(header: Header | None) -> Writer:
        w = Writer(g, chunk_size=1024 * 1024, compression=_COMPRESSION_TYPE)
        library = header.library if header is not None and header.library else f"onboard.log/{FORMAT_VERSION}"
        w.start(profile=header.profile if header is not None else "", library=library)
        return w

    for rec in scan:
        if writer is None:
            if isinstance(rec, Header):
                writer = start(rec)
                continue
            writer = start(None)
        if isinstance(rec, Schema):
            if rec.id not in schema_ids:
                schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data) if rec.id else 0
                counts["schemas"] += 1
        elif isinstance(rec, Channel):
            if rec.id not in channel_ids:
                sid = schema_ids.get(rec.schema_id, 0)
                channel_ids[rec.id] = writer.register_channel(rec.topic, rec.message_encoding, sid, dict(rec.metadata))
                counts["channels"] += 1
        elif isinstance(rec, Message):
            cid = channel_ids.get(rec.channel_id)
            if cid is None:
                counts["skipped_messages"] += 1
                continue
            writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            counts["messages"] += 1
            if first_ns is None or rec.log_time < first_ns:
                first_ns = rec.log_time
            if last_ns is None or rec.log_time > last_ns:
                last_ns = rec.log_time
        elif isinstance(rec, Metadata):
            writer.add_metadata(rec.name, dict(rec.metadata))
            counts["metadata"] += 1
            if rec.name == CLOCK_METADATA_NAME:
                epoch = _epoch_of([rec])
        elif isinstance(rec, Header):
            pass  # a second header: not valid MCAP, nothing to keep
    if writer is None:
        writer = start(None)
    reason = "data end" if scan.clean else scan.reason
    result = {
        "src": path,
        **counts,
        "first_t_s": None if first_ns is None else (first_ns - epoch) / 1e9,
        "last_t_s": None if last_ns is None else (last_ns - epoch) / 1e9,
        "epoch_ns": epoch,
        "source_size_bytes": size,
        "read_bytes": scan.stopped_at,
        "clean": scan.clean,
        "reason": reason,
        "damaged": list(scan.damaged),
    }
    writer.add_metadata(REPAIR_METADATA_NAME, {
        "source": os.path.basename(path),
        "messages": str(counts["messages"]),
        "read_bytes": str(scan.stopped_at),
        "source_size_bytes": str(size),
        "stopped": reason,
        "damaged_records": str(len(scan.damaged)),
        "last_t_s": "" if result["last_t_s"] is None else f"{result['last_t_s']:.9f}",
    })
    writer.finish()
    return result


# ---------------------------------------------------------------- a flight's summary from its topics

#: name of the metadata record a runner may store its final report in (``{"json": the report as JSON}``), written
#: just before the log is closed; :func:`flight_summary` returns it as ``runner_report``
RUNNER_REPORT_METADATA_NAME = "onboard.run.report"

_SUMMARY_TOPICS = ("fc/vehicle_state", "truth/vehicle_state", "faults", "fdi/status", "landing/status", "events",
                   "truth/pad")


def _tilt_deg(q: tuple[float, ...]) -> float:
    """Angle (deg) between the body's down axis and the local down of a unit quaternion (w, x, y, z), NED->FRD."""
    w, x, y, z = q
    c = 1.0 - 2.0 * (x * x + y * y)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def flight_summary(path: str | os.PathLike[str]) -> dict:
    """What a flight log says about its flight, from its topics, for logs without a flight report.

    ``onboard run`` logs (and cut logs, whose report was never written) have no
    ``report`` topic; this reads the state, fault, FDI, landing and event topics
    (through :func:`read_log`, so a cut log is scanned up to its cut) and returns
    ``{"runner_report", "source", "runner", "complete", "cut", "messages",
    "first_t_s", "last_t_s", "duration_s", "state", "truth", "faults", "fdi",
    "landing", "events", "last_event"}``: ``runner_report`` is the runner's own
    final report where it stored one (:data:`RUNNER_REPORT_METADATA_NAME`; a cut
    log has none), else None; ``state`` and ``truth`` (the flight computer's estimate and,
    in simulation, the true state; None when not logged) hold ``samples``,
    ``max_height_m`` (above the start, m), ``max_tilt_deg``, ``max_speed_m_s`` and
    the final ``pos_ned_m``, ``armed``, ``mode``, ``on_ground``; ``faults`` lists the
    injected faults ``{"t_s", "rotor", "kind", "cleared"}``; ``fdi`` the first
    detection time (s), the identified and the handled rotor; ``landing`` the last
    phase, retries and, in simulation when the vehicle ended on the ground, the
    true ``landing_error_m`` (horizontal distance to the pad, m); ``cut`` is None
    for a finalised log, else what the reader said about the cut. Times are s on
    the vehicle clock. Raises :class:`LogError` as :func:`read_log` does.
    """
    summary = log_summary(path)
    cut = None
    with warnings.catch_warnings(record=True) as caught:  # the cut is reported once, from the summary
        warnings.simplefilter("always", IncompleteLogWarning)
        it = read_log(path, topics=_SUMMARY_TOPICS)
        states: dict[str, dict] = {}
        faults: list[dict] = []
        fdi = {"detected_t_s": None, "identified_rotor": None, "handled_rotor": None}
        landing: dict[str, Any] = {"phase": None, "retries": 0}
        events = 0
        last_event = None
        pad = None
        n = 0
        first = last = None
        for topic, m in it:
            n += 1
            t = getattr(m, "t_s", None)
            if t is not None:
                first = t if first is None else min(first, t)
                last = t if last is None else max(last, t)
            if topic in ("fc/vehicle_state", "truth/vehicle_state"):
                s = states.get(topic)
                z = m.pos_ned_m[2]
                speed = math.sqrt(sum(v * v for v in m.vel_ned_m_s))
                if s is None:
                    s = states[topic] = {"samples": 0, "start_z": z, "max_height_m": 0.0, "max_tilt_deg": 0.0,
                                         "max_speed_m_s": 0.0}
                s["samples"] += 1
                if math.isfinite(z):
                    s["max_height_m"] = max(s["max_height_m"], s["start_z"] - z)
                tilt = _tilt_deg(m.q_ned_frd)
                if math.isfinite(tilt):
                    s["max_tilt_deg"] = max(s["max_tilt_deg"], tilt)
                if math.isfinite(speed):
                    s["max_speed_m_s"] = max(s["max_speed_m_s"], speed)
                s.update(pos_ned_m=list(m.pos_ned_m), armed=m.armed, mode=m.mode.value, on_ground=m.on_ground)
            elif topic == "faults":
                faults.append({"t_s": m.t_s, "rotor": m.rotor, "kind": None if m.kind is None else m.kind.value,
                               "cleared": m.cleared})
            elif topic == "fdi/status":
                if m.detected and fdi["detected_t_s"] is None:
                    fdi["detected_t_s"] = m.t_s
                if m.detected_rotor is not None and fdi["identified_rotor"] is None:
                    fdi["identified_rotor"] = m.detected_rotor
                if m.handled_rotor is not None:
                    fdi["handled_rotor"] = m.handled_rotor
            elif topic == "landing/status":
                landing["phase"] = m.phase.value
                landing["retries"] = max(landing["retries"], m.retries)
            elif topic == "events":
                events += 1
                last_event = {"t_s": m.t_s, "kind": m.kind, "text": m.text}
            elif topic == "truth/pad":
                pad = m
    for w in caught:
        if not issubclass(w.category, IncompleteLogWarning):  # said below, in "cut"; others are not ours to swallow
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if not summary["complete"]:
        upto = "" if summary["last_t_s"] is None else f" up to t = {summary['last_t_s']:.3f} s"
        cut = (f"the log is cut ({'; '.join(summary['problems'])}): {summary['message_count']} message(s) "
               f"recovered{upto}; `ftground log repair` writes a complete copy")
    truth = states.get("truth/vehicle_state")
    if truth is not None and pad is not None and landing["phase"] is not None and truth["on_ground"]:
        landing["landing_error_m"] = math.hypot(truth["pos_ned_m"][0] - pad.pos_ned_m[0],
                                                truth["pos_ned_m"][1] - pad.pos_ned_m[1])
    for s in states.values():
        s.pop("start_z", None)
    runner_report = None
    stored = summary["metadata"].get(RUNNER_REPORT_METADATA_NAME, {}).get("json")
    if stored is not None:
        try:
            runner_report = json.loads(stored)
        except ValueError:
            runner_report = None
    return {
        "runner_report": runner_report,
        "source": "the log's topics (the log holds no flight report)",
        "runner": summary["metadata"].get(FLIGHT_METADATA_NAME, {}).get("runner"),
        "complete": summary["complete"],
        "cut": cut,
        "messages": n,
        "first_t_s": first,
        "last_t_s": last,
        "duration_s": None if first is None else last - first,
        "state": states.get("fc/vehicle_state"),
        "truth": truth,
        "faults": faults,
        "fdi": fdi,
        "landing": landing,
        "events": events,
        "last_event": last_event,
    }


class LogPump:
    """A flight log written on a thread of its own (``onboard run``'s): a bus subscriber only queues the message, so that no thread
    that publishes (the control thread and the simulated world's, holding the flight core; the vision thread) waits
    for the log's JSON, its Foxglove views or a chunk's compression (up to tens of ms on a loaded machine), nor holds
    the bus for them. Messages are written in the order they were published. A write that fails stops the log
    (said once on stderr); the runner flies on. The queue is bounded (``max_queued`` messages, most of a
    minute of a flight's traffic): a writer that stalls (a hung disk) costs the log the messages that find it full, said once
    on stderr and counted (``dropped``), never the runner's memory.

    ``fdi/status`` (one message per FDI sample, 250 Hz on a flight computer's link) is logged at most
    ``FDI_STATUS_LOG_HZ`` of vehicle time, and always where its decision (detected, identified rotor, handled rotor)
    differs from the sample before, or its clock went back (a restarted flight computer): the log keeps every
    decision at its own sample, and the residuals at 50 Hz. Every other topic is logged whole."""

    MAX_QUEUED = 20_000
    FDI_STATUS_LOG_HZ = 50.0  # Hz of vehicle time

    def __init__(self, writer, lock: threading.Lock, max_queued: int = MAX_QUEUED):
        import queue

        self.writer, self.lock = writer, lock
        self._queue: queue.Queue = queue.Queue(maxsize=max_queued)
        self._failed = False
        self.dropped = 0
        self._fdi_period_s = 1.0 / self.FDI_STATUS_LOG_HZ
        self._fdi_logged_t = -math.inf  # vehicle time of the last fdi/status logged
        self._fdi_decision: tuple | None = None  # the decision of the last fdi/status seen
        self._thread = threading.Thread(target=self._run, name="onboard-log", daemon=True)
        self._thread.start()

    def put(self, topic: str, msg) -> None:
        import queue

        if topic == "fdi/status" and not self._fdi_due(msg):
            return
        try:
            self._queue.put_nowait((topic, msg))
        except queue.Full:
            self.dropped += 1
            if self.dropped == 1:
                print(f"warning: the flight log is {self._queue.maxsize} messages behind (is the disk stalled?);"
                      " messages are dropped from the log until it catches up", file=sys.stderr)

    def _fdi_due(self, st) -> bool:
        """Whether this fdi/status is logged (the class docstring); called on the publisher's thread (the bus
        serialises its publishers)."""
        decision = (st.detected, st.detected_rotor, st.handled_rotor)
        changed, self._fdi_decision = decision != self._fdi_decision, decision
        t = st.t_s
        if changed or t - self._fdi_logged_t >= self._fdi_period_s - 1e-9 or t < self._fdi_logged_t:
            self._fdi_logged_t = t
            return True
        return False

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            self._write(item)

    def _write(self, item) -> None:
        if self._failed:
            return
        with self.lock:
            if self.writer.closed:
                return
            try:
                self.writer.write(*item)
            except Exception as exc:  # noqa: BLE001 (a full disk must not stop the flight)
                self._failed = True
                print(f"warning: the flight log stopped: {type(exc).__name__}: {exc}", file=sys.stderr)

    def close(self, timeout_s: float = 2.0) -> None:
        """Write what is queued (on the pump's thread, then here what came after), and stop the thread."""
        import queue

        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            return  # the writer is stuck: the log is closed without the rest
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            return  # the writer is stuck (a hung disk): the log is closed without the rest
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if item is not None:
                self._write(item)
