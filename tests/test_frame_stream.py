"""The frame stream (onboard.sources.stream): JPEG frames over real UDP sockets on 127.0.0.1, the
receiver's reassembly against reordered, repeated, truncated and corrupted datagrams, and the one-line
errors of the CLI options that name a stream."""

from __future__ import annotations

import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from cliproc import wait_for
from onboard.sources import open_source
from onboard.sources.stream import (
    HEADER,
    MAGIC_HELLO,
    VERSION,
    EncodedFrame,
    FrameStreamError,
    FrameStreamServer,
    FrameStreamSource,
    pack_frame,
    parse_stream_url,
)

BIN = Path(sys.executable).parent


def _jpeg(seed: int, w: int = 320, h: int = 240) -> tuple[bytes, np.ndarray]:
    img = np.random.default_rng(seed).integers(0, 255, (h, w), dtype=np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 2.0)
    buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
    return buf, cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_GRAYSCALE)


def _receiver(size=None) -> FrameStreamSource:
    """A source whose socket is not used: datagrams are handed to feed()."""
    return FrameStreamSource("127.0.0.1", 9, clock=lambda: 100.0, size=size)


def test_frames_cross_loopback_udp_and_are_stamped_on_the_receivers_clock():
    jpeg, img = _jpeg(1)
    produced = []
    lock = threading.Lock()

    def produce():
        with lock:
            produced.append(time.monotonic())
        # the vehicle clock read 12.5 s 30 ms ago: the frame is 30 ms old when it leaves (plus sending)
        return EncodedFrame(jpeg, 12.5, time.monotonic() - 0.030, 320, 240)

    server = FrameStreamServer(produce, 50.0, bind=("127.0.0.1", 0), chunk_bytes=4000).start()
    try:
        wait_for(lambda: server.idle_passes >= 2, 5.0, "the sender to find nobody listening twice")
        assert produced == []  # nobody listens: nothing is rendered
        t0 = time.monotonic()
        src = FrameStreamSource(*server.address, clock=lambda: time.monotonic() - t0, size=(320, 240))
        frames = [src.read() for _ in range(10)]
        src.close()
        assert [f.index for f in frames] == list(range(10))
        for f in frames:
            assert np.array_equal(f.image, img)
            # stamped as (arrival - age): 30 ms and a little before it was read
            assert -0.2 < f.t_s < time.monotonic() - t0 - 0.029
        assert len(jpeg) > 4000 and src.stats.frames == 10 and src.stats.bad_datagrams == 0
        wait_for(lambda: server.subscribers == [], 5.0, "the receiver's goodbye")
        idle = server.idle_passes
        wait_for(lambda: server.idle_passes > idle, 5.0, "the sender to go idle")
        n = len(produced)
        wait_for(lambda: server.idle_passes > idle + 2, 5.0, "two more idle passes")
        assert len(produced) == n  # the receiver said goodbye: the server stops rendering
        assert server.frames_sent >= 10 and server.subscribers == []
    finally:
        server.stop()


def test_reordered_and_repeated_chunks_give_each_frame_once():
    rx = _receiver()
    frames = []
    rng = random.Random(3)
    for i in range(20):
        jpeg, img = _jpeg(i)
        dgs = pack_frame(i, EncodedFrame(jpeg, i * 0.05, 0.0, 320, 240), 0.01, chunk_bytes=1000)
        assert len(dgs) > 3
        rng.shuffle(dgs)
        dgs += dgs[:2]  # repeated chunks after the frame is complete
        got = [f for d in dgs if (f := rx.feed(d)) is not None]
        assert len(got) == 1 and np.array_equal(got[0].image, img)
        frames += got
    assert [f.index for f in frames] == list(range(20))
    assert all(f.t_s == pytest.approx(100.0 - 0.01) for f in frames)
    assert rx.stats.late == 40 and rx.stats.bad_datagrams == 0 and rx.stats.incomplete == 0


def test_a_newer_frame_wins_over_an_incomplete_one_and_late_chunks_are_dropped():
    rx = _receiver()
    a = pack_frame(5, EncodedFrame(_jpeg(1)[0], 1.0, 0.0, 320, 240), 0.0, chunk_bytes=1000)
    b_jpeg, b_img = _jpeg(2)
    b = pack_frame(6, EncodedFrame(b_jpeg, 1.1, 0.0, 320, 240), 0.0, chunk_bytes=1000)
    for d in a[:-1]:
        assert rx.feed(d) is None
    got = [f for d in b for f in [rx.feed(d)] if f is not None]
    assert len(got) == 1 and np.array_equal(got[0].image, b_img)
    assert rx.feed(a[-1]) is None  # the rest of frame 5 comes too late
    assert rx.stats.incomplete == 1 and rx.stats.late == 1


def test_garbage_and_corrupted_datagrams_never_raise_or_make_a_frame():
    rx = _receiver()
    rng = random.Random(11)
    jpeg, img = _jpeg(4)
    good = pack_frame(0, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0, chunk_bytes=2000)
    index = 1
    made = 0
    for trial in range(3000):
        kind = trial % 6
        if kind == 0:  # random bytes
            d = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 200)))
        elif kind == 1:  # a truncated header
            d = good[0][:rng.randrange(0, HEADER.size + 1)]
        else:  # a real header with one field spoiled, or flipped payload bytes
            d = bytearray(pack_frame(index, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0, chunk_bytes=2000)[0])
            index += 1
            if kind == 2:
                d[rng.randrange(0, 5)] ^= 0xFF  # magic or version
            elif kind == 3:
                d[34:38] = (10_000_000).to_bytes(4, "little")  # the chunk's offset past the JPEG's end
            elif kind == 4:
                d[30:34] = (0).to_bytes(4, "little")  # a JPEG of no length
            else:  # the count says one chunk: a (partial) JPEG that does not match its CRC
                d[10:12] = (0).to_bytes(2, "little")
                d[12:14] = (1).to_bytes(2, "little")
                d[30:34] = (len(d) - HEADER.size).to_bytes(4, "little")
            d = bytes(d)
        f = rx.feed(d)
        made += f is not None
    assert made == 0
    assert rx.stats.bad_datagrams + rx.stats.bad_frames + rx.stats.late >= 2500
    # and a good frame after all that still comes through
    got = [f for d in pack_frame(index + 10, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0, chunk_bytes=2000)
           if (f := rx.feed(d)) is not None]
    assert len(got) == 1 and np.array_equal(got[0].image, img)


def test_hello_from_another_protocol_version_is_ignored():
    calls = []
    server = FrameStreamServer(lambda: calls.append(1), 20.0, bind=("127.0.0.1", 0)).start()
    try:
        import socket
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(MAGIC_HELLO + bytes([VERSION + 1]), server.address)
            s.sendto(b"hello", server.address)
            wait_for(lambda: server.bad_requests == 2, 5.0, "the server to read both requests")
            idle = server.idle_passes
            wait_for(lambda: server.idle_passes > idle, 5.0, "the sender to look for listeners again")
        assert server.subscribers == [] and calls == [] and server.bad_requests == 2
    finally:
        server.stop()


def test_frames_of_another_size_than_the_camera_model_are_refused():
    rx = _receiver(size=(1280, 720))
    jpeg, _ = _jpeg(5)
    with pytest.raises(FrameStreamError, match="320x240 frames but the camera model is 1280x720"):
        for d in pack_frame(0, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0):
            rx.feed(d)


@pytest.mark.parametrize("url", ["udp://", "udp://127.0.0.1", "udp://127.0.0.1:0", "udp://h:99999", "tcp://h:1",
                                 "udp://:5600"])
def test_malformed_stream_urls_are_refused(url):
    with pytest.raises(FrameStreamError, match="udp://HOST:PORT"):
        parse_stream_url(url)


def test_open_source_makes_a_stream_for_udp_urls():
    src = open_source("udp://127.0.0.1:5600", clock=time.monotonic, size=(640, 480))
    try:
        assert isinstance(src, FrameStreamSource) and src.server == ("127.0.0.1", 5600) and src.size == (640, 480)
    finally:
        src.close()
    assert open_source("none", clock=time.monotonic) is None


@pytest.mark.parametrize("args, problem", [
    (["run", "--link", "mavlink://udpin:127.0.0.1:14540", "--camera", "udp://127.0.0.1"], "udp://HOST:PORT"),
    (["sitl", "--camera-fps", "0"], "--camera-fps must be in (0, 120]"),
    (["sitl", "--camera-port", "70000"], "--camera-port must be a UDP port"),
    (["sitl", "--pad-ne-m", "three"], "--pad-ne-m must be two numbers"),
])
def test_cli_refuses_bad_stream_options_in_one_line(args, problem):
    proc = subprocess.run([str(BIN / "onboard"), *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and problem in lines[0], proc.stderr


def test_a_restarted_server_counting_from_zero_is_followed(monkeypatch):
    import onboard.sources.stream as stream

    monkeypatch.setattr(stream, "RESTART_GAP_S", 0.05)
    rx = _receiver()
    jpeg, img = _jpeg(6)
    for index in (500, 501):
        assert sum(rx.feed(d) is not None for d in pack_frame(index, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0)) == 1
    assert all(rx.feed(d) is None for d in pack_frame(3, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0))  # late
    time.sleep(0.1)  # the stream falls silent, then starts again from frame 0
    assert sum(rx.feed(d) is not None for d in pack_frame(0, EncodedFrame(jpeg, 0.0, 0.0, 320, 240), 0.0)) == 1
    assert rx.stats.frames == 3 and rx.stats.late == 1
