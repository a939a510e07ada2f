"""Crash-safe flight logs: a writer killed with SIGKILL, `ftground log repair`, and `log summary` of `onboard run` logs.

A killed writer loses only its open chunk (at most about a second of flight, onboard/log.py "Crash safety"); what
it leaves is read by the project's reader (which says the log is cut) and, once repaired, by the mcap library's
indexed reader. The exact figures are measured by scripts/bench_log_crash.py, not asserted here.
"""

from __future__ import annotations

import json
import mmap
import os
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from cliproc import ftground, last_json, one_error_line, wait_for
from ftground.cli.main import app
from onboard.log import FlightLogWriter, IncompleteLogWarning, LogError, log_summary, read_log, repair_log
from onboard.msgs import ImuSample

REPO = Path(__file__).resolve().parents[1]
ONBOARD = str(Path(sys.executable).parent / "onboard")

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")

#: a real-time writer: IMU samples every 5 ms stamped with the seconds since its start; after each write it puts
#: the count and the stamp (ns) into a shared page, which survives the kill (the kernel keeps it)
WRITER = textwrap.dedent(
    """
    import mmap, os, sys, time
    from onboard.log import FlightLogWriter
    from onboard.msgs import ImuSample
    fd = os.open(sys.argv[2], os.O_RDWR)
    shared = mmap.mmap(fd, 16)
    w = FlightLogWriter(sys.argv[1], {"scenario": "kill -9"})
    t0 = time.monotonic()
    i = 0
    while True:
        t = time.monotonic() - t0
        w.write("sensors/imu", ImuSample(t, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81)))
        i += 1
        shared[0:16] = i.to_bytes(8, "little") + round(t * 1e9).to_bytes(8, "little")
        time.sleep(0.005)
    """
)


def flushed_until(path: Path) -> float:
    """Seconds of log time the file holds so far (0 before its first chunk)."""
    if not path.exists() or path.stat().st_size == 0:
        return 0.0
    try:
        return log_summary(path)["last_t_s"] or 0.0
    except LogError:  # caught inside the magic
        return 0.0


def kill_writer(tmp_path: Path, after_s: float) -> tuple[Path, int, float]:
    """Run :data:`WRITER`, SIGKILL it once its log holds ``after_s`` s; (log, messages written, last stamp in s)."""
    log = tmp_path / "killed.mcap"
    shared = tmp_path / "written"
    shared.write_bytes(bytes(16))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(log), str(shared)], env=env, cwd=REPO)
    try:
        def grown() -> bool:
            assert proc.poll() is None, "the writer stopped by itself"
            return flushed_until(log) >= after_s
        wait_for(grown, 120.0, f"the log to hold {after_s} s", 0.05)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    with open(shared, "rb") as f, mmap.mmap(f.fileno(), 16, access=mmap.ACCESS_READ) as m:
        written, stamp_ns = int.from_bytes(m[0:8], "little"), int.from_bytes(m[8:16], "little")
    return log, written, stamp_ns / 1e9


def test_sigkilled_writer_loses_about_a_second_and_its_repaired_log_opens_in_the_indexed_reader(tmp_path: Path) -> None:
    log, written, last_written_s = kill_writer(tmp_path, after_s=2.5)

    # the project's reader: every message up to the cut, in order, and a warning that the log is cut
    with pytest.warns(IncompleteLogWarning, match=r"is cut.*read \d+ message\(s\) up to t = "):
        back = list(read_log(log))
    assert [m.gyro_frd_rad_s[2] for _, m in back] == [float(i) for i in range(len(back))]
    last_read_s = back[-1][1].t_s
    # at most about a second of flight lost (a chunk per second; generous margin for a loaded machine's scheduling;
    # scripts/bench_log_crash.py measures it)
    assert 2.5 <= last_read_s <= last_written_s and last_written_s - last_read_s < 1.5, (last_read_s, last_written_s)
    assert len(back) <= written
    summary = log_summary(log)
    assert summary["complete"] is False and summary["metadata"]["flight"] == {"scenario": "kill -9"}

    # `ftground log repair`: a complete file the mcap library's indexed reader opens, with the same messages
    repaired = tmp_path / "repaired.mcap"
    before = log.read_bytes()
    done = ftground("log", "repair", str(log), "-o", str(repaired), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    result = last_json(done)
    assert result["messages"] == len(back) and result["clean"] is False and abs(result["last_t_s"] - last_read_s) < 1e-6
    assert log.read_bytes() == before  # the input is left as it was
    with open(repaired, "rb") as g:  # seekable: make_reader gives the indexed reader, which needs the summary
        reader = make_reader(g)
        s = reader.get_summary()
        assert s is not None and s.statistics.message_count == len(back) and s.chunk_indexes
        indexed = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=True)]
    assert [t for t, _, _ in indexed] == ["sensors/imu"] * len(back)
    assert [json.loads(d)["gyro_frd_rad_s"][2] for _, _, d in indexed] == [float(i) for i in range(len(back))]
    with warnings.catch_warnings():
        warnings.simplefilter("error", IncompleteLogWarning)  # complete now: read through its index, silently
        assert list(read_log(repaired)) == back
    again = log_summary(repaired)
    assert again["complete"] is True and again["metadata"]["flight"] == {"scenario": "kill -9"}
    assert again["metadata"]["onboard.log.repair"]["messages"] == str(len(back))

    # `log summary` of the cut log: what its topics say, and that it is cut
    done = invoke("log", "summary", str(log), "--json")
    assert done.exit_code == 0, done.stderr
    d = json.loads(done.stdout.strip().splitlines()[-1])
    assert d["complete"] is False and "cut" in d["cut"] and f"{len(back)} message(s) recovered" in d["cut"]
    # a repaired log needs no repair
    done = invoke("log", "repair", str(repaired))
    assert done.exit_code == 0 and "nothing to repair" in done.stdout


def invoke(*args: str):
    """`ftground ARGS` in this process (the installed command starts slowly on a loaded machine)."""
    return CliRunner().invoke(app, list(args), env={"COLUMNS": "200", "NO_COLOR": "1"})


def write_unclosed(path: Path, n: int) -> FlightLogWriter:
    """A log of ``n`` IMU samples (100 Hz) whose writer is still open: what a killed process leaves."""
    w = FlightLogWriter(path, {"scenario": "open"}, chunk_duration_s=0.25)
    for i in range(n):
        w.write("sensors/imu", ImuSample(i * 0.01, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81)))
    return w


def test_a_chunk_is_written_after_a_second_of_wall_time_even_when_log_time_stands_still(tmp_path: Path) -> None:
    import time

    path = tmp_path / "still.mcap"
    w = FlightLogWriter(path, chunk_duration_s=1.0, chunk_bytes=2**40)  # neither log time nor size ends a chunk
    t_end = time.monotonic() + 60.0
    n = 0
    while w.chunk_count == 0 and time.monotonic() < t_end:  # a vehicle clock that stopped (or a very slow sim)
        w.write("sensors/imu", ImuSample(0.5, (0.0, 0.0, float(n)), (0.0, 0.0, -9.81)))
        n += 1
    assert w.chunk_count >= 1, "no chunk written within 60 s of wall time"
    with pytest.warns(IncompleteLogWarning):
        back = list(read_log(path))
    assert 0 < len(back) <= n
    w.close()


def test_repair_of_a_tail_cut_inside_a_chunk_and_of_a_damaged_chunk(tmp_path: Path) -> None:
    src = tmp_path / "open.mcap"
    w = write_unclosed(src, 400)
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 100])  # the last chunk cut off in its middle
    with pytest.warns(IncompleteLogWarning):
        back = list(read_log(cut))
    result = repair_log(cut, tmp_path / "cut.repaired.mcap")
    assert result["messages"] == len(back) > 0 and "cut off" in result["reason"]
    with open(tmp_path / "cut.repaired.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(back)

    w.close()
    full = bytearray(src.read_bytes())
    with open(src, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    bad = chunks[len(chunks) // 2]
    full[bad.chunk_start_offset + bad.chunk_length // 2] ^= 0xFF
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(full))
    out = tmp_path / "damaged.repaired.mcap"
    done = ftground("log", "repair", str(damaged), "-o", str(out), cwd=tmp_path)  # finalised, but its data is bad
    assert done.returncode == 0, done.stderr
    assert "1 damaged record(s) left out" in done.stdout
    with open(out, "rb") as f:
        n = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    assert 0 < n < 400


def test_repair_in_place_keeps_the_original_as_a_backup(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    write_unclosed(log, 300)
    original = log.read_bytes()
    done = ftground("log", "repair", str(log), "--in-place", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "flight.mcap.bak").read_bytes() == original
    with open(log, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.mcap", "flight.mcap.bak"]  # no temporary left


def test_repair_refuses_bad_input_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "notes.mcap").write_text("not a flight log\n")
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "folder.mcap").mkdir()
    cut = tmp_path / "cut.mcap"
    write_unclosed(cut, 200)
    (tmp_path / "taken.mcap").write_bytes(b"keep me")
    cases = {
        ("notes.mcap",): "not an MCAP file",
        ("empty.mcap",): "empty file",
        ("folder.mcap",): "is a folder",
        ("missing.mcap",): "no such log file",
        ("cut.mcap", "-o", "taken.mcap"): "exists (give --force",
        ("cut.mcap", "-o", "cut.mcap"): "would overwrite the log it repairs",
        ("cut.mcap", "-o", "out.txt"): "must be a .mcap file",
        ("cut.mcap", "-o", "nowhere/out.mcap"): "no such folder",
        ("cut.mcap", "--in-place", "-o", "x.mcap"): "exclude each other",
    }
    done = ftground("log", "repair", "notes.mcap", cwd=tmp_path)  # the installed command: one line, no traceback
    assert done.returncode == 2 and "not an MCAP file" in one_error_line(done), done.stderr
    for args, reason in cases.items():  # the same command in this process (start-up is slow on a loaded machine)
        argv = [a if a.startswith("-") else str(tmp_path / a) for a in args]
        done = invoke("log", "repair", *argv)
        assert done.exit_code == 2, (args, done.stdout, done.stderr)
        assert reason in one_error_line(done), (args, done.stderr)
    assert (tmp_path / "taken.mcap").read_bytes() == b"keep me"
    assert not (tmp_path / "out.txt").exists() and not (tmp_path / "x.mcap").exists()


MISSION = "frame: local\nitems:\n  - takeoff: {alt_m: 3}\n  - land: {north_m: 0, east_m: 0}\n"


def start_runner(tmp_path: Path, log: Path, *extra: str) -> subprocess.Popen:
    """`onboard run --sim` flying a take-off and landing, logging to ``log``."""
    (tmp_path / "mission.yaml").write_text(MISSION)
    return subprocess.Popen([ONBOARD, "run", "--sim", "--no-api", "--state-dir", str(tmp_path / "state"),
                             "--log", str(log), "--mission", str(tmp_path / "mission.yaml"), "--start", "--json",
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)


@pytest.mark.slow  # two real-time `onboard run --sim` flights (about 20-40 s on a loaded machine)
def test_onboard_run_logs_complete_and_killed_give_a_summary(tmp_path: Path) -> None:
    # a complete log: the runner stopped by itself
    complete = tmp_path / "complete.mcap"
    proc = start_runner(tmp_path, complete, "--duration-s", "4")
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out
    done = ftground("log", "summary", str(complete), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    d = last_json(done)
    assert d["runner"] == "onboard run" and d["complete"] is True and d["cut"] is None
    assert d["state"]["samples"] > 10 and d["truth"]["samples"] > 10 and d["duration_s"] > 1.0
    done = ftground("log", "summary", str(complete), cwd=tmp_path)
    assert done.returncode == 0 and "onboard run" in done.stdout and "max_height_m" in done.stdout, done.stderr

    # killed with SIGKILL mid-flight, once 3 s of flight are in the file
    killed = tmp_path / "killed.mcap"
    proc = start_runner(tmp_path, killed)
    try:
        wait_for(lambda: proc.poll() is None and flushed_until(killed) >= 3.0 or proc.poll() is not None, 120.0,
                 "the runner's log to hold 3 s", 0.1)
        assert proc.poll() is None, proc.communicate()[0]
    finally:
        proc.kill()
        proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    with pytest.warns(IncompleteLogWarning, match="is cut"):
        back = list(read_log(killed))
    assert back and back[-1][1].t_s >= 3.0 - 1e-6
    done = ftground("log", "summary", str(killed), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    d = last_json(done)
    assert d["complete"] is False and "cut" in d["cut"] and d["state"]["samples"] > 10
    repaired = tmp_path / "killed.repaired.mcap"
    done = ftground("log", "repair", str(killed), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with open(repaired, "rb") as f:
        reader = make_reader(f)
        total = reader.get_summary().statistics.message_count
        project = sum(1 for _ in reader.iter_messages(topics=sorted({t for t, _ in back})))
    assert project == len(back) and total >= project  # the Foxglove views are in it too
    done = ftground("log", "summary", str(repaired), "--json", cwd=tmp_path)
    assert done.returncode == 0 and last_json(done)["complete"] is True, done.stderr


def test_flight_summary_of_a_log_without_a_report(tmp_path: Path) -> None:
    import math

    from onboard.log import RUNNER_REPORT_METADATA_NAME, flight_summary
    from onboard.msgs import FaultEvent, FaultKind, FdiStatus, FlightMode, LandingPhase, LandingStatus, PadTruth, \
        VehicleState

    path = tmp_path / "run.mcap"
    tilt = math.radians(10.0)
    with FlightLogWriter(path, {"runner": "onboard run"}) as w:
        w.write("truth/pad", PadTruth(0.0, (2.0, 1.0, 0.0), 0.0, 0.5))
        for i in range(101):  # up to 3 m and back down, 2 m north, tilted 10 deg about x at the top
            t = 0.1 * i
            h = 3.0 * math.sin(math.pi * i / 100)
            q = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0) if i == 50 else (1.0, 0.0, 0.0, 0.0)
            s = VehicleState(t, (0.02 * i, 1.1, -0.2 - h), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), i < 100,
                             FlightMode.LAND if i == 100 else FlightMode.POSITION, i in (0, 100))
            w.write("truth/vehicle_state", s)
            w.write("fc/vehicle_state", s)
        w.write("faults", FaultEvent(4.0, 3, FaultKind.LOSS, 0.0))
        w.write("fdi/status", FdiStatus(4.1, True, None, None, (0.0,) * 7, (1.0,) * 7))
        w.write("fdi/status", FdiStatus(4.2, True, 3, 3, (0.0,) * 7, (1.0,) * 7))
        w.write("landing/status", LandingStatus(9.0, LandingPhase.DESCEND, None, None, 1))
        w.write("landing/status", LandingStatus(10.0, LandingPhase.DISARM, None, None, 1))
        w.write_metadata(RUNNER_REPORT_METADATA_NAME, {"json": json.dumps({"mission_state": "landed"})})
    d = flight_summary(path)
    assert d["runner"] == "onboard run" and d["complete"] and d["cut"] is None
    assert d["runner_report"] == {"mission_state": "landed"}
    assert abs(d["duration_s"] - 10.0) < 1e-9
    assert abs(d["truth"]["max_height_m"] - 3.0) < 1e-9 and abs(d["truth"]["max_tilt_deg"] - 10.0) < 1e-6
    assert d["truth"]["on_ground"] and not d["truth"]["armed"] and d["truth"]["mode"] == "land"
    assert d["faults"] == [{"t_s": 4.0, "rotor": 3, "kind": "loss", "cleared": False}]
    assert d["fdi"] == {"detected_t_s": 4.1, "identified_rotor": 3, "handled_rotor": 3}
    assert d["landing"]["phase"] == "disarm" and d["landing"]["retries"] == 1
    assert abs(d["landing"]["landing_error_m"] - math.hypot(0.0, 0.1)) < 1e-9  # ended at (2.0, 1.1), pad (2, 1)


def test_the_runners_log_pump_keeps_order_and_bounds_its_queue_when_the_writer_stalls(tmp_path: Path) -> None:
    """`onboard run` writes its log on a thread of its own; a writer that stalls (here: its lock held, as a hung disk
    would hold it) costs the log the messages that find the queue full, never the runner's memory, and what was
    queued is written in the order it was published once the writer goes on."""
    import threading

    from onboard.log import LogPump

    path = tmp_path / "pump.mcap"
    writer = FlightLogWriter(str(path), {"scenario": "stalled log"})
    lock = threading.Lock()
    lock.acquire()  # the stall: the pump's thread waits for the writer
    pump = LogPump(writer, lock, max_queued=10)
    for i in range(50):
        pump.put("sensors/imu", ImuSample(i * 0.005, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81)))
    # one message may be in the pump's hands (waiting on the lock), ten in the queue: the rest are dropped
    assert 39 <= pump.dropped <= 40
    lock.release()
    pump.close(timeout_s=30.0)
    with lock:
        writer.close()
    got = [int(m.gyro_frd_rad_s[2]) for _, m in read_log(path, ["sensors/imu"])]
    assert len(got) == 50 - pump.dropped
    # in the order they were published (which ones were dropped depends on when the pump's thread took the first)
    assert got[0] == 0 and all(a < b for a, b in zip(got, got[1:]))


def test_the_runners_log_keeps_fdi_status_at_50_hz_and_every_decision(tmp_path: Path) -> None:
    """`onboard run` logs fdi/status (one a FDI sample, 250 Hz) at 50 Hz of vehicle time, and every sample whose
    decision differs from the one before (detection, identification, handling each at its own sample, not up to
    20 ms late) and the first after the flight computer's clock went back; other topics are logged whole."""
    import threading

    from onboard.log import LogPump
    from onboard.msgs import FdiStatus

    path = tmp_path / "fdi.mcap"
    writer = FlightLogWriter(str(path), {"scenario": "fdi thinning"})
    lock = threading.Lock()
    pump = LogPump(writer, lock)

    def status(t: float, i: int) -> FdiStatus:
        rotor = 3 if i >= 313 else None
        return FdiStatus(t, i >= 301, rotor, 3 if i >= 327 else None, (float(i),) + (0.0,) * 6, (1.0,) + (0.0,) * 6)

    for i in range(500):  # 2 s at 250 Hz; detected at sample 301 (t 1.204 s), identified 313, handled 327
        pump.put("fdi/status", status(i * 0.004, i))
        pump.put("sensors/imu", ImuSample(i * 0.004, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81)))
    for i in range(10):  # the flight computer restarted: its clock starts again
        pump.put("fdi/status", status(0.5 + i * 0.004, 1000 + i))
    pump.close(timeout_s=30.0)
    with lock:
        writer.close()
    fdi = [m for _, m in read_log(path, ["fdi/status"])]
    samples = [int(m.residuals[0]) for m in fdi]
    assert len(list(read_log(path, ["sensors/imu"]))) == 500
    first = [i for i in samples if i < 1000]  # (the log reads in log time: the restarted clock's lie among them)
    fdi = [m for m in fdi if m.residuals[0] < 1000]
    for i in (301, 313, 327):  # each change of the decision at its own sample
        assert i in first
    assert [m.detected for m in fdi] == [i >= 301 for i in first]
    periodic = [i for i in first if i not in (301, 313, 327)]
    assert periodic[0] == 0 and 95 <= len(periodic) <= 101
    assert max(b - a for a, b in zip(first, first[1:])) <= 5  # never more than 20 ms (5 samples) between two
    assert [i for i in samples if i >= 1000] == [1000, 1005]  # after the restart: at once, then 50 Hz again
