"""A writer of PX4 ULog files (``.ulg``), for flight logs made from simulated flights.

pyulog (1.3) reads ULog and can write back a ULog it has read (``ULog.write_ulog``), but has no public
way to build one from data; this module writes the format itself, as PX4's "ULog File Format" page
defines it (little-endian throughout), and the tests read every file back with pyulog:

- the 16-byte header: the magic ``ULog`` 0x01 0x12 0x35, the version (1), the start time (us);
- the definitions: the flag bits (``B``, first), one format (``F``: ``name:type field;...``) per topic,
  information (``I``: ``char[n] sys_name`` ...) and initial parameters (``P``: ``int32_t`` or ``float``);
- the data: a subscription (``A``: multi id, message id, topic name) per topic, then every sample
  (``D``: message id and the packed fields) and logged text (``L``: level, time, text), in time order.

Each message is a 3-byte header (uint16 size of the body, uint8 type) and its body.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field

import numpy as np

from onboard.files import atomic_writer

__all__ = ["UlogTopic", "write_ulog"]

_MAGIC = b"ULog\x01\x12\x35"
_TYPES = {"uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "int32_t": "i", "uint16_t": "H", "int16_t": "h",
          "uint8_t": "B", "int8_t": "b", "float": "f", "double": "d", "bool": "?"}


@dataclass
class UlogTopic:
    """One logged topic: ``fields`` are (type, name, array length or 0) after ``uint64_t timestamp``;
    ``data`` maps ``timestamp`` (us) and each field to an array (rows = samples; (samples, length) for
    arrays)."""

    name: str
    fields: list[tuple[str, str, int]]
    data: dict[str, np.ndarray]
    multi_id: int = 0
    _rows: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        t = np.asarray(self.data["timestamp"])
        self._rows = len(t)
        for typ, name, count in self.fields:
            if typ not in _TYPES:
                raise ValueError(f"ULog topic {self.name}: unsupported field type {typ!r}")
            v = np.asarray(self.data[name])
            want = (self._rows, count) if count else (self._rows,)
            if v.shape != want:
                raise ValueError(f"ULog topic {self.name}: field {name} has shape {v.shape}, expected {want}")

    def format_text(self) -> str:
        parts = ["uint64_t timestamp"] + [f"{t}[{c}] {n}" if c else f"{t} {n}" for t, n, c in self.fields]
        return f"{self.name}:" + "".join(p + ";" for p in parts)

    def records(self) -> bytes:
        """Every sample packed (timestamp first), one after the other."""
        dtype = [("timestamp", "<u8")] + [(n, f"<{np.dtype(_TYPES[t]).str[1:]}", (c,)) if c
                                          else (n, f"<{np.dtype(_TYPES[t]).str[1:]}") for t, n, c in self.fields]
        rec = np.zeros(self._rows, dtype=np.dtype(dtype))  # packed: no alignment padding
        rec["timestamp"] = np.asarray(self.data["timestamp"], dtype=np.uint64)
        for _, n, _ in self.fields:
            rec[n] = self.data[n]
        return rec.tobytes()

    @property
    def size(self) -> int:
        return 8 + sum(np.dtype(_TYPES[t]).itemsize * (c or 1) for t, _, c in self.fields)


def _msg(kind: str, body: bytes) -> bytes:
    if len(body) > 0xFFFF:
        raise ValueError(f"a ULog message holds at most 65535 bytes, got {len(body)}")
    return struct.pack("<HB", len(body), ord(kind)) + body


def _key_value(key: str, typ: str, value) -> bytes:
    if typ == "string":
        raw = str(value).encode("utf-8")
        k = f"char[{len(raw)}] {key}".encode()
        return struct.pack("<B", len(k)) + k + raw
    k = f"{typ} {key}".encode()
    return struct.pack("<B", len(k)) + k + struct.pack("<" + _TYPES[typ], value)


def write_ulog(path: str | os.PathLike, topics: list[UlogTopic], *, params: dict[str, float | int] | None = None,
               info: dict[str, str] | None = None, messages: list[tuple[int, int, str]] | None = None) -> None:
    """Write a ULog with ``topics``, initial ``params`` (int: int32, float: float), ``info`` strings and
    logged text ``messages`` (time us, level 0..7, text), atomically."""
    items: list[tuple[int, int, bytes]] = []  # (timestamp, order, message) of the data section
    subs = bytearray()
    for msg_id, topic in enumerate(topics):
        subs += _msg("A", struct.pack("<BH", topic.multi_id, msg_id) + topic.name.encode())
        rec = topic.records()
        size = topic.size
        head = struct.pack("<H", msg_id)
        for i, ts in enumerate(np.asarray(topic.data["timestamp"], dtype=np.uint64).tolist()):
            items.append((int(ts), len(items), _msg("D", head + rec[i * size:(i + 1) * size])))
    for ts, level, text in messages or ():
        items.append((int(ts), len(items), _msg("L", struct.pack("<BQ", ord(str(level)), int(ts)) + text.encode())))
    items.sort(key=lambda it: (it[0], it[1]))
    start = items[0][0] if items else 0
    with atomic_writer(path) as f:
        f.write(_MAGIC + struct.pack("<BQ", 1, start))
        f.write(_msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0)))
        for topic in topics:
            f.write(_msg("F", topic.format_text().encode()))
        for key, value in (info or {}).items():
            f.write(_msg("I", _key_value(key, "string", value)))
        for key, value in (params or {}).items():
            typ = "int32_t" if isinstance(value, (int, np.integer)) and not isinstance(value, bool) else "float"
            f.write(_msg("P", _key_value(key, typ, int(value) if typ == "int32_t" else float(value))))
        f.write(bytes(subs))
        for _, _, m in items:
            f.write(m)
