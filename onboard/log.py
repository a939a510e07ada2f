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
    are ``round(t_s * 1e9)`` integer nanoseconds on that same clock (not Unix time).
    :class:`~onboard.msgs.FlightReport` has no ``t_s``; it is stamped with the
    ``t_s`` passed to :meth:`FlightLogWriter.write`, else with the latest log time
    written so far.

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
    256 KiB) of message JSON, whichever comes first. A process that dies without
    :meth:`FlightLogWriter.close` therefore loses only the open chunk: less than
    ``chunk_duration_s`` of flight (messages written in log-time order), plus any
    channel first used within it. Everything before is readable with
    :func:`read_log`, which falls back to a linear scan that stops cleanly at the
    truncated end. An operating-system crash or power loss can lose more unless
    ``fsync=True`` (one ``fsync`` per chunk). Metadata records are flushed at once.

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

from onboard.msgs import MESSAGE_TYPES, from_dict, to_dict

__all__ = [
    "COMPRESSION",
    "FlightLogWriter",
    "IncompleteLogWarning",
    "LogError",
    "NonFiniteWarning",
    "json_schema",
    "log_summary",
    "read_log",
    "schema_name",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
#: name of the metadata record that describes this log format
FORMAT_METADATA_NAME = "onboard.log"
FORMAT_VERSION = "1"
#: name of the metadata record holding the ``metadata`` given to :class:`FlightLogWriter`
FLIGHT_METADATA_NAME = "flight"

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

    ``chunk_duration_s`` (s of log time) and ``chunk_bytes`` (bytes of uncompressed
    message records) bound the open chunk, i.e. what a killed process loses; see the
    module docstring. ``fsync=True`` also makes each written chunk durable against an
    operating-system crash or power loss (slower: one ``fsync`` per chunk).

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
    ) -> None:
        if not chunk_duration_s > 0 or not chunk_bytes > 0:
            raise ValueError("chunk_duration_s and chunk_bytes must be positive")
        self.path = os.fspath(path)
        self._chunk_ns = int(round(chunk_duration_s * _NS_PER_S))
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
                    "time": "log_time = publish_time = round(t_s * 1e9) ns on the vehicle clock",
                    "nonfinite_floats": "written as null",
                },
            )
            if metadata:
                self._writer.add_metadata(FLIGHT_METADATA_NAME, _str_dict(metadata))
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
        channel = self._channels.get(topic)
        if channel is not None and channel[1] is type(msg):
            channel_id = channel[0]
        else:
            channel_id = self._register(topic, msg)

        if t_s is None:
            t_s = getattr(msg, "t_s", None)
        if t_s is None:
            ns = self._last_ns
        else:
            try:
                ns = round(t_s * 1e9)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"{topic}: time stamp must be a finite number of seconds, got {t_s!r}") from None
            if not 0 <= ns <= _MAX_NS:
                raise ValueError(f"{topic}: time stamp {t_s!r} s is negative or too large")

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
        if self._pending_bytes == 0:
            self._chunk_start_ns = ns
        self._writer.add_message(channel_id, ns, data, ns, seq & 0xFFFFFFFF)
        self.message_count += 1
        if ns > self._last_ns:
            self._last_ns = ns
        self._pending_bytes += len(data) + _MSG_RECORD_OVERHEAD
        if self._own_chunking:
            if self._pending_bytes >= self._chunk_bytes or ns - self._chunk_start_ns >= self._chunk_ns:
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


def _decoder(path: str, topic: str, cls: type) -> Callable[[Message], Any]:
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
                f"{path}: topic {topic!r} message at {message.log_time / 1e9:.9f} s"
                f" is not a valid {cls.__name__}: {type(e).__name__}: {e}"
            ) from e

    return decode


def _iter_finalised(path: str, f: BinaryIO, topics: set[str] | None) -> Iterator[tuple[str, Any]]:
    f.seek(0)
    reader = make_reader(f, validate_crcs=True)
    reader.get_summary()  # raises on a damaged summary (caller falls back)
    decoders: dict[int, tuple[str, Callable[[Message], Any]]] = {}
    for schema, channel, message in reader.iter_messages(
        topics=None if topics is None else sorted(topics), log_time_order=True
    ):
        dec = decoders.get(channel.id)
        if dec is None:
            cls = _message_class(path, channel.topic, schema, channel.message_encoding)
            dec = decoders[channel.id] = (channel.topic, _decoder(path, channel.topic, cls))
        yield dec[0], dec[1](message)


def _iter_scanned(path: str, f: BinaryIO, size: int, topics: set[str] | None, finalised: bool) -> Iterator[tuple[str, Any]]:
    scan = _Scan(f, size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    kept: list[Message] = []
    for rec in scan:
        if isinstance(rec, Message):
            channel = channels.get(rec.channel_id)
            if channel is None:
                raise LogError(f"{path}: message on unknown channel {rec.channel_id}")
            if topics is None or channel.topic in topics:
                kept.append(rec)
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
    problems = []
    if not scan.clean:
        problems.append(f"stopped at byte {scan.stopped_at} of {size}: {scan.reason}")
    if scan.damaged:
        problems.append(f"skipped {len(scan.damaged)} damaged record(s): {'; '.join(scan.damaged[:3])}")
    if problems or finalised:
        what = (
            "has an unreadable index, read by scanning"
            if finalised
            else "was not finalised (writer not closed?)"
        )
        warnings.warn(
            f"{path}: log {what}; read {len(kept)} message(s); {'; '.join(problems) or 'no data lost'}",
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
            dec = decoders[message.channel_id] = (ch.topic, _decoder(path, ch.topic, cls))
        yield dec[0], dec[1](message)


def read_log(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[tuple[str, Any]]:
    """Yield ``(topic, message)`` from a flight log in log-time order (ties in write order).

    ``topics`` limits the output to those topics. Messages are rebuilt as the
    ``onboard.msgs`` dataclasses named by their schemas. A finalised file is read
    through its index; a file whose writer never closed (killed process, copy taken
    mid-flight, truncated tail) is scanned linearly up to its last complete chunk,
    with an :class:`IncompleteLogWarning` (the scan holds the file's messages in
    memory to sort them). The scan skips a chunk whose CRC or compression is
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
    "first_t_s", "last_t_s", "topics", "metadata"}`` where ``topics`` maps each
    topic to ``{"type": schema name, "count", "first_t_s", "last_t_s"}`` (s, from
    the log times, i.e. rounded to 1 ns; None for a topic without messages),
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
    topics: dict[str, dict] = {}
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        count, first, last = stats.get(cid, (0, None, None))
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
    problems += [f"damaged {d}" for d in scan.damaged]
    return {
        "path": p,
        "complete": not problems,
        "problems": problems,
        "size_bytes": size,
        "message_count": sum(t["count"] for t in topics.values()),
        "first_t_s": min(firsts) if firsts else None,
        "last_t_s": max(lasts) if lasts else None,
        "topics": dict(sorted(topics.items())),
        "metadata": metadata,
    }

