"""A campaign's folder: its spec, its meta data and its rows as Parquet part files.

::

    DIR/campaign.json            name, spec digest, number of flights, created, software version
    DIR/spec.yaml                the spec as it was given
    DIR/rows/part-000000.parquet one file per batch of finished flights, each written at once
    DIR/.lock                    held (flock) while a `campaign run` works on the folder

A part file appears whole or not at all (written beside, fsynced, renamed: ``onboard.files.write_atomic``);
the flights it holds are done. A campaign started again reads the flight ids of every part and flies the
others, so a stop at any moment (Ctrl-C, kill -9, a power cut) loses no flight and flies none twice.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
import re
import subprocess
import time
from pathlib import Path
from typing import Any, Iterable

import pyarrow as pa
import pyarrow.parquet as pq

from onboard.files import InputFileError, read_input_text, write_atomic

FORMAT = 1
_F, _I, _S, _B = pa.float64(), pa.int64(), pa.string(), pa.bool_()
#: one row per flight: its inputs, its outcome, and where and with what it flew
SCHEMA = pa.schema([
    ("flight_id", _I), ("seed", _I), ("scenario", _S), ("camera_mode", _S), ("duration_s", _F),
    ("wind_m_s", _F), ("gust_intensity", _F), ("fault_rotor", _I), ("fault_kind", _S), ("fault_factor", _F),
    ("fault_at_s", _F), ("fault_below_m", _F), ("camera_degradation", _S), ("blind_below_m", _F), ("blind_s", _F),
    ("pad_offset_n_m", _F), ("pad_offset_e_m", _F), ("airframe", _S), ("fdi", _B),
    ("outcome", _S), ("crashed", _B), ("on_pad", _B), ("safe", _B), ("crash_reason", _S),
    ("landing_error_m", _F), ("touchdown_speed_m_s", _F), ("touchdown_tilt_deg", _F), ("max_tilt_deg", _F),
    ("fault_t_s", _F), ("detection_latency_s", _F), ("identification_latency_s", _F), ("identified_rotor", _I),
    ("identified_correct", _B), ("false_alarms", _I), ("altitude_loss_m", _F), ("drift_m", _F),
    ("heading_error_deg", _F), ("max_position_error_after_fault_m", _F), ("waypoints_reached", _I),
    ("aborts", _I), ("restarts", _I), ("phases", _S),
    ("time_to_land_s", _F), ("vision_fraction", _F), ("sim_duration_s", _F), ("wind_used_m_s", _F),
    ("error", _S), ("replay", _S), ("worker", _S), ("host", _S), ("version", _S), ("git", _S),
    ("wall_s", _F), ("finished_unix_s", _F),
])
COLUMNS = SCHEMA.names
PART_RE = re.compile(r"part-(\d{6,})\.parquet")


class StoreError(ValueError):
    """A campaign folder that cannot be used (one line)."""


def git_version() -> str:
    """The checkout's commit (with -dirty for local changes), or '' outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


class Store:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.rows_dir = self.root / "rows"
        self._lock_fd: int | None = None

    # ------------------------------------------------------------------ meta
    @property
    def meta_path(self) -> Path:
        return self.root / "campaign.json"

    def exists(self) -> bool:
        return self.meta_path.is_file()

    def meta(self) -> dict[str, Any]:
        if not self.exists():
            raise StoreError(f"{self.root}: not a campaign folder (no campaign.json)")
        try:
            m = json.loads(read_input_text(self.meta_path, 1024 * 1024, "campaign file"))
        except (InputFileError, json.JSONDecodeError) as exc:
            raise StoreError(f"{self.meta_path}: not a campaign file ({exc})") from None
        if not isinstance(m, dict) or m.get("format") != FORMAT or "digest" not in m:
            raise StoreError(f"{self.meta_path}: not a campaign file of format {FORMAT}")
        return m

    def create_or_check(self, spec, spec_text: str, version: str) -> dict[str, Any]:
        """Start the folder for ``spec``, or check that it holds the same campaign (to go on with it)."""
        if self.root.exists() and not self.root.is_dir():
            raise StoreError(f"{self.root}: exists and is not a folder")
        if self.exists():
            m = self.meta()
            if m["digest"] != spec.digest():
                raise StoreError(f"{self.root} holds campaign '{m.get('name')}' of another spec (digest "
                                 f"{m['digest']}, this spec {spec.digest()}); give another --out folder")
            return m
        if self.root.is_dir() and any(p.name != ".lock" for p in self.root.iterdir()):
            raise StoreError(f"{self.root}: folder is not empty and holds no campaign; give a new or empty folder")
        self.rows_dir.mkdir(parents=True, exist_ok=True)
        write_atomic(self.root / "spec.yaml", spec_text)
        m = {"format": FORMAT, "name": spec.name, "digest": spec.digest(), "flights": spec.n_flights,
             "camera_mode": spec.camera_mode, "confidence": spec.confidence, "risk": spec.risk,
             "created_unix_s": time.time(), "version": version}
        write_atomic(self.meta_path, json.dumps(m, indent=1) + "\n")
        return m

    # ------------------------------------------------------------------ the lock of a running campaign
    def lock(self) -> None:
        """Hold the folder for this process; StoreError when another `campaign run` holds it."""
        self.root.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.root / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(f"{self.root}: another `ftground campaign run` is working on this folder") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    # ------------------------------------------------------------------ rows
    def parts(self) -> list[Path]:
        if not self.rows_dir.is_dir():
            return []
        return sorted(p for p in self.rows_dir.iterdir() if PART_RE.fullmatch(p.name))

    def next_part(self) -> int:
        ns = [int(PART_RE.fullmatch(p.name).group(1)) for p in self.parts()]
        return max(ns) + 1 if ns else 0

    def append(self, rows: Iterable[dict[str, Any]]) -> Path | None:
        """Write ``rows`` as the next part file, all at once; None if there are none."""
        rows = list(rows)
        if not rows:
            return None
        table = pa.Table.from_pylist([{k: r.get(k) for k in COLUMNS} for r in rows], schema=SCHEMA)
        buf = io.BytesIO()
        pq.write_table(table, buf, compression="zstd")
        return write_atomic(self.rows_dir / f"part-{self.next_part():06d}.parquet", buf.getvalue(), overwrite=False)

    def table(self, columns: list[str] | None = None) -> pa.Table:
        """Every row written so far (the parts in order)."""
        parts = self.parts()
        if not parts:
            return SCHEMA.empty_table() if columns is None else SCHEMA.empty_table().select(columns)
        tables = []
        for p in parts:
            try:
                tables.append(pq.read_table(p, columns=columns, schema=SCHEMA))
            except (pa.ArrowException, OSError) as exc:
                raise StoreError(f"{p}: not a readable part file ({exc})") from None
        return pa.concat_tables(tables)

    def done_ids(self) -> set[int]:
        return set(self.table(["flight_id"]).column("flight_id").to_pylist())

    def rows(self) -> list[dict[str, Any]]:
        return self.table().to_pylist()

    def status(self) -> dict[str, Any]:
        m = self.meta()
        t = self.table(["flight_id", "outcome", "safe", "wall_s", "finished_unix_s"])
        ids = t.column("flight_id").to_pylist()
        outcomes: dict[str, int] = {}
        for o in t.column("outcome").to_pylist():
            outcomes[o] = outcomes.get(o, 0) + 1
        done = len(set(ids))
        return {"name": m["name"], "flights": m["flights"], "done": done, "left": m["flights"] - done,
                "duplicates": len(ids) - done, "outcomes": outcomes,
                "safe": sum(bool(x) for x in t.column("safe").to_pylist()),
                "parts": len(self.parts()), "flight_wall_s": round(sum(x or 0.0 for x in t.column("wall_s").to_pylist()), 1),
                "camera_mode": m.get("camera_mode"), "complete": done >= m["flights"]}
