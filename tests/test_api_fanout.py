"""The telemetry stream's fan-out over real WebSockets on 127.0.0.1 (API.md "Telemetry stream").

The API serves a runner built as `onboard run --sim` builds it, not started: nothing flies, and the test
publishes on the runner's bus itself, as the runner's threads do, so that every message is known. Clients are
real WebSocket clients (websockets) reading in threads of the test.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time

import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from cliproc import wait_for
from onboard.api import ApiServer, create_app
from onboard.bus import Bus
from onboard.msgs import Event, FlightMode, VehicleState
from onboard.sim.realtime import build_sim_runner

TOKEN = "fanout-test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BACKLOG = 20  # event frames (the small-backlog API)


@pytest.fixture(scope="module")
def runner():
    _world, runner = build_sim_runner(Bus(), camera_source="none")
    return runner


def serve(runner, request_timeout_s: float = 10.0, **options):
    """(the runner's bus, the fan-out, the stream's URL without a query, the server) of an API made with
    ``options``."""
    app = create_app(runner, TOKEN, **options)
    server = ApiServer(app, "127.0.0.1", 0, request_timeout_s=request_timeout_s)
    port = server.start()
    return runner.bus, app.state.fanout, f"ws://127.0.0.1:{port}/api/telemetry", server


@pytest.fixture(scope="module")
def api(runner):
    """An API with the default event backlog."""
    *parts, server = serve(runner)
    yield parts
    server.stop()


@pytest.fixture()
def api_small_backlog(runner):
    """Another API of the same runner, whose clients may fall only ``BACKLOG`` event frames behind."""
    *parts, server = serve(runner, event_backlog=BACKLOG)
    yield parts
    server.stop()


def read_events(ws, n: int, out: list[str]) -> None:
    """Append the first ``n`` event frames' texts of ``ws`` to ``out`` (periodic frames are skipped)."""
    while len(out) < n:
        text = ws.recv(timeout=60)
        if json.loads(text)["topic"] == "events":
            out.append(text)


def state(t_s: float) -> VehicleState:
    return VehicleState(t_s, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True,
                        FlightMode.POSITION, False)


def test_every_client_gets_every_event_in_order_serialised_once(api) -> None:
    bus, fanout, url = api
    n, k = 300, 3
    with connect(url + "?topics=events&rate_hz=100", additional_headers=AUTH) as a, \
            connect(url + "?topics=events", additional_headers=AUTH) as b, \
            connect(url + "?topics=events,fc/vehicle_state&rate_hz=5", additional_headers=AUTH) as c:
        wait_for(lambda: len(fanout.clients) == k, 30, "three clients on the stream")
        encoded = fanout.frames_encoded
        got: list[list[str]] = [[] for _ in range(k)]
        readers = [threading.Thread(target=read_events, args=(ws, n, out)) for ws, out in zip((a, b, c), got)]
        for r in readers:
            r.start()
        for i in range(n):  # as a runner thread publishes them
            bus.publish("events", Event(float(i), "test", f"event {i}"))
        for r in readers:
            r.join(timeout=120)
        assert not any(r.is_alive() for r in readers)
    texts = [json.loads(t)["msg"]["text"] for t in got[0]]
    assert texts == [f"event {i}" for i in range(n)]  # every one, in order
    assert got[0] == got[1] == got[2]  # the same frames, byte for byte, whatever each client's rate
    assert fanout.frames_encoded - encoded == n  # each serialised once for the three clients
    wait_for(lambda: not fanout.clients, 30, "the clients to leave")


def test_a_periodic_topic_goes_out_newest_first_in_order(api) -> None:
    """Published faster than the client's rate, a periodic topic skips messages but never goes back in time,
    and the newest one always arrives."""
    bus, fanout, url = api
    n = 400
    with connect(url + "?topics=fc/vehicle_state,events&rate_hz=50", additional_headers=AUTH) as ws:
        wait_for(lambda: len(fanout.clients) == 1, 30, "the client on the stream")
        for i in range(n):
            bus.publish("fc/vehicle_state", state(float(i)))
        bus.publish("events", Event(float(n), "test", "done"))
        seen, done = [], False
        while not (done and seen and seen[-1] == n - 1):
            m = json.loads(ws.recv(timeout=60))
            if m["topic"] == "events":
                done = True
            else:
                seen.append(m["msg"]["t_s"])
    assert seen == sorted(set(seen)) and seen[-1] == n - 1


def test_a_client_that_does_not_read_is_dropped_and_holds_up_nobody(api_small_backlog) -> None:
    """A client that stops reading fills its socket; its event frames then pile up to the backlog and it is
    disconnected. The others receive every event, in order, meanwhile (the events are published as fast as
    the two readers take them, so that only the one that does not read falls behind)."""
    bus, fanout, url = api_small_backlog
    big = "x" * 65536  # 64 KiB a frame: the slow client's socket buffers fill within a few dozen
    # enough to fill the kernel's largest send buffer, the server's and the backlog, twice over
    wmem_max = int(open("/proc/sys/net/ipv4/tcp_wmem").read().split()[2]) if os.path.exists(
        "/proc/sys/net/ipv4/tcp_wmem") else 4 * 2 ** 20
    n = max(200, 2 * (wmem_max // len(big) + 2 + BACKLOG))
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    port = int(url.split(":")[2].split("/")[0])
    sock.connect(("127.0.0.1", port))
    slow = connect(url + "?topics=events", sock=sock, additional_headers=AUTH, max_size=2 ** 20)
    try:
        with connect(url + "?topics=events", additional_headers=AUTH, max_size=2 ** 20) as a, \
                connect(url + "?topics=events&rate_hz=1", additional_headers=AUTH, max_size=2 ** 20) as b:
            wait_for(lambda: len(fanout.clients) == 3, 30, "three clients on the stream")
            got: list[list[str]] = [[], []]
            readers = [threading.Thread(target=read_events, args=(ws, n, out)) for ws, out in zip((a, b), got)]
            for r in readers:
                r.start()
            for i in range(n):
                bus.publish("events", Event(float(i), "test", f"{i} {big}"))
                wait_for(lambda: min(len(out) for out in got) > i - BACKLOG // 2, 60, "the readers to keep up",
                         step_s=0.001)
            for r in readers:
                r.join(timeout=120)
            assert not any(r.is_alive() for r in readers)
            for out in got:
                assert [int(json.loads(t)["msg"]["text"].split()[0]) for t in out] == list(range(n))
            wait_for(lambda: len(fanout.clients) == 2, 30, "the slow client to be dropped")
        # what had reached the slow client's socket is there, in order; then the stream ends, short of the rest
        seen = []
        with pytest.raises(ConnectionClosed):
            while True:
                seen.append(int(json.loads(slow.recv(timeout=60))["msg"]["text"].split()[0]))
        assert seen == list(range(len(seen))) and len(seen) < n
    finally:
        slow.close()


def test_a_stream_outlives_the_request_deadline(runner) -> None:
    """The deadline a request's headers have (408 past it) is not the stream's: a WebSocket stays open past it.
    (After the upgrade the HTTP side read the connection as idle and closed it at the header deadline.)"""
    deadline_s = 0.3
    bus, fanout, url, server = serve(runner, request_timeout_s=deadline_s)
    try:
        with connect(url + "?topics=events", additional_headers=AUTH) as ws:
            wait_for(lambda: len(fanout.clients) == 1, 30, "the client on the stream")
            t_end = time.monotonic() + 5 * deadline_s
            i = 0
            while time.monotonic() < t_end or i < 3:
                bus.publish("events", Event(float(i), "test", f"event {i}"))
                assert json.loads(ws.recv(timeout=30))["msg"]["text"] == f"event {i}"
                i += 1
    finally:
        server.stop()


def test_the_writes_of_one_turn_of_the_event_loop_go_to_the_socket_as_one():
    """The stream's frames of one tick reach the socket in one write (one segment), whole and in order, and a close
    sends what is pending first. A real socket pair under a real event loop, the transport's writes counted."""
    import asyncio

    from onboard.api import _CoalescedWrites

    class Peer(asyncio.Protocol):
        pass

    async def scenario() -> tuple[bytes, int, bytes]:
        loop = asyncio.get_running_loop()
        ours, theirs = socket.socketpair()
        theirs.setblocking(False)
        transport, _ = await loop.create_connection(Peer, sock=ours)
        sends = []
        w = _CoalescedWrites(transport, loop)
        original = transport.write

        def counted(data: bytes) -> None:
            sends.append(len(data))
            original(data)
        transport.write = counted  # the real transport, its writes counted
        for part in (b"one,", b"two,", b"", b"three"):
            w.write(part)
        assert w.get_write_buffer_size() == len(b"one,two,three")
        await asyncio.sleep(0)  # the turn ends: one write
        got = b""
        while len(got) < len(b"one,two,three"):
            got += await loop.sock_recv(theirs, 100)
        w.write(b"|last")
        w.close()  # flushed before the close
        tail = b""
        while True:
            chunk = await loop.sock_recv(theirs, 100)
            if not chunk:
                break
            tail += chunk
        theirs.close()
        return got, len(sends), tail

    got, writes, tail = asyncio.run(scenario())
    assert got == b"one,two,three"
    assert writes == 2  # "one,two,three", then "|last" at the close
    assert tail == b"|last"
