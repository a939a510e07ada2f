"""The onboard API (API.md): FastAPI on top of a running :class:`onboard.rt.Runner`.

REST routes for status, missions, landing, faults and parameters; a WebSocket
stream of the bus's topics. Every call that changes anything needs the bearer
token (created on first start, stored owner-only); reads do not. Bad bodies and
values answer 4xx with one sentence naming what was wrong.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import math
import threading
import time
from collections import deque
from typing import Any, Callable, Optional

import uvicorn
from fastapi import Depends, FastAPI, HTTPException, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import PlainTextResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from onboard.commands import (Abort, ClearFault, Command, CommandError, Hold, InjectFault, Land, SetLandingParams,
                              StartMission, UploadMission)
from onboard.mission import FORMATS, MissionError, format_mission, parse_mission, sniff_format, validate
from onboard.msgs import to_dict
from onboard.params import ParamError
from onboard.rt import Runner
from onboard.topics import EVENT_TOPICS
MAX_RATE_HZ = 100.0
#: the largest request body (a mission file of the item limit is well under it)
MAX_BODY_BYTES = 1024 * 1024
#: landing parameters the API may change (the rest need a restart with another file)
SETTABLE_LANDING = ("gain_h_1_s", "gain_z_1_s", "max_speed_h_m_s", "align_radius_m", "align_time_s",
                    "max_descent_m_s", "min_descent_m_s", "final_speed_m_s", "abort_climb_m", "fallback")


class FaultInject(BaseModel):
    """The body of a fault injection; the values are checked by :class:`onboard.commands.InjectFault`."""

    model_config = ConfigDict(extra="forbid")
    rotor: Any = Field(description="Rotor number, 1..6 (CONVENTIONS.md)")
    kind: Any = Field("loss", description="loss: total loss; loe: loss of effectiveness")
    factor: Any = Field(None, description="Thrust left for loe, strictly between 0 and 1")


class FaultClear(BaseModel):
    """The body of a fault clearing; the rotor is checked by :class:`onboard.commands.ClearFault`."""

    model_config = ConfigDict(extra="forbid")
    rotor: Any = Field(None, description="Rotor 1..6, or null for all")


def _bad(status: int, detail: str) -> HTTPException:
    return HTTPException(status_code=status, detail=detail)


def create_app(runner: Runner, token: str) -> FastAPI:
    """The API of ``runner``; mutating routes need ``token``."""
    app = FastAPI(title="onboard API", version="1",
                  description="The onboard runner of the fault-tolerant hexarotor (API.md). Units: CONVENTIONS.md.")
    app.add_middleware(BodyLimit, max_bytes=MAX_BODY_BYTES)
    bearer = HTTPBearer(auto_error=False)

    def authorised(cred: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:
        # as bytes: a header is any latin-1 text, and compare_digest refuses non-ASCII str (a 500 before)
        if cred is None or cred.scheme.lower() != "bearer" or not hmac.compare_digest(
                cred.credentials.encode("utf-8", "surrogateescape"), token.encode("utf-8")):
            raise HTTPException(401, "a valid bearer token is needed (Authorization: Bearer <token>)",
                                headers={"WWW-Authenticate": "Bearer"})

    def run(cmd: Command | Callable[[], Command]) -> Any:
        try:
            return runner.command(cmd() if callable(cmd) else cmd)
        except CommandError as exc:
            raise _bad(exc.status, str(exc)) from None

    @app.get("/api/status")
    def status() -> dict:
        return runner.status()

    @app.put("/api/mission", dependencies=[Depends(authorised)])
    async def upload_mission(request: Request, format: Optional[str] = Query(
            None, description=f"Format of the body: {', '.join(FORMATS)} (default: sniffed from the text)")) -> dict:
        raw = await request.body()
        if not raw.strip():
            raise _bad(400, "the body is empty: send the mission file's text")
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise _bad(400, "the body is not UTF-8 text") from None
        if format is not None and format not in FORMATS:
            raise _bad(400, f"unknown mission format {format!r} (known: {', '.join(FORMATS)})")
        fmt = format or sniff_format(text)

        def parse():
            mission = parse_mission(text, fmt, "uploaded mission")
            validate(mission)
            return mission

        try:  # off the event loop: a large file must not stall the other calls and the stream
            mission = await run_in_threadpool(parse)
        except MissionError as exc:
            raise _bad(400, str(exc)) from None
        result = await run_in_threadpool(run, UploadMission(mission))
        return {**result, "format": fmt}

    @app.get("/api/mission", response_class=PlainTextResponse)
    def download_mission(format: str = Query("yaml", description=f"One of {', '.join(FORMATS)}")) -> str:
        if format not in FORMATS:
            raise _bad(400, f"unknown mission format {format!r} (known: {', '.join(FORMATS)})")
        if runner.mission is None:
            raise _bad(404, "no mission loaded")
        try:
            return format_mission(runner.mission, format)
        except MissionError as exc:
            raise _bad(400, str(exc)) from None

    @app.post("/api/mission/start", dependencies=[Depends(authorised)])
    def start_mission() -> dict:
        return run(StartMission())

    @app.post("/api/land", dependencies=[Depends(authorised)])
    def land() -> dict:
        return run(Land())

    @app.post("/api/abort", dependencies=[Depends(authorised)])
    def abort() -> dict:
        return run(Abort())

    @app.post("/api/hold", dependencies=[Depends(authorised)])
    def hold() -> dict:
        return run(Hold())

    @app.post("/api/fault/inject", dependencies=[Depends(authorised)])
    def inject(body: FaultInject) -> dict:
        return run(lambda: InjectFault.of(body.rotor, body.kind, body.factor))

    @app.post("/api/fault/clear", dependencies=[Depends(authorised)])
    def clear(body: FaultClear) -> dict:
        return run(lambda: ClearFault(body.rotor))

    def _params() -> dict:
        ps = runner.landing_params
        return {f"landing.{k}": {"value": ps[k], "unit": ps.specs[k].unit, "range": ps.specs[k].range_text(),
                                 "description": ps.specs[k].description} for k in SETTABLE_LANDING}

    @app.get("/api/params")
    def get_params() -> dict:
        return _params()

    @app.patch("/api/params", dependencies=[Depends(authorised)])
    def set_params(values: dict[str, Any]) -> dict:
        if not values:
            raise _bad(400, "no parameters given")
        landing = {}
        for key, value in values.items():
            kind, _, name = key.partition(".")
            if kind != "landing" or name not in SETTABLE_LANDING:
                raise _bad(400, f"parameter {key!r} cannot be set here (settable: "
                                f"{', '.join('landing.' + k for k in SETTABLE_LANDING)})")
            landing[name] = value
        try:
            runner.landing_params.with_values(**landing)  # all or nothing: check before sending
        except ParamError as exc:
            raise _bad(400, str(exc)) from None
        return run(SetLandingParams(landing))

    @app.websocket("/api/telemetry")
    async def telemetry(ws: WebSocket, topics: Optional[str] = None, rate_hz: float = 20.0) -> None:
        await ws.accept()
        if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
            await ws.close(code=1008, reason=f"rate_hz must be in (0, {MAX_RATE_HZ:g}]")
            return
        wanted = None if not topics else {t.strip() for t in topics.split(",") if t.strip()}
        stream = _Stream(asyncio.get_running_loop(), wanted)
        runner.bus.subscribe_all(stream.on_message)
        try:
            for topic in runner.bus.topics():  # the latest of each asked topic first
                if stream.wants(topic) and topic not in EVENT_TOPICS:
                    stream.latest[topic] = runner.bus.latest(topic)
            await stream.send_loop(ws, 1.0 / rate_hz)
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            runner.bus.unsubscribe(stream.on_message)

    return app


class _Stream:
    """One telemetry client: the newest message of each periodic topic, and every event, in order."""

    def __init__(self, loop: asyncio.AbstractEventLoop, wanted: set[str] | None):
        self.loop, self.wanted = loop, wanted
        self.latest: dict[str, Any] = {}
        self.events: deque[tuple[str, Any]] = deque(maxlen=10_000)
        self.wake = asyncio.Event()
        self._lock = threading.Lock()

    def wants(self, topic: str) -> bool:
        return self.wanted is None or topic in self.wanted

    def on_message(self, topic: str, msg: Any) -> None:  # on a runner thread
        if not self.wants(topic):
            return
        with self._lock:
            if topic in EVENT_TOPICS:
                self.events.append((topic, msg))
            else:
                self.latest[topic] = msg
                return
        try:
            self.loop.call_soon_threadsafe(self.wake.set)
        except RuntimeError:  # the event loop is closing
            pass

    async def send_loop(self, ws: WebSocket, period_s: float) -> None:
        next_t = time.monotonic()
        while True:
            timeout = max(0.0, next_t - time.monotonic())
            try:
                await asyncio.wait_for(self.wake.wait(), timeout)
            except asyncio.TimeoutError:
                pass
            self.wake.clear()
            with self._lock:
                events = list(self.events)
                self.events.clear()
                periodic = None
                if time.monotonic() >= next_t:
                    periodic, self.latest = self.latest, {}
                    next_t = max(next_t + period_s, time.monotonic() - period_s)
            for topic, msg in events + (list(periodic.items()) if periodic else []):
                await ws.send_text(json.dumps({"topic": topic, "msg": _jsonable(msg)}, allow_nan=False,
                                              default=str))


def _jsonable(msg: Any) -> Any:
    d = msg if isinstance(msg, dict) else to_dict(msg)
    return _finite(d)


def _finite(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


class BodyLimit:
    """ASGI middleware: a request body over ``max_bytes`` is answered 413 (by its Content-Length before it is
    read, or as soon as the bytes received pass the limit), so no route ever holds more than that."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers") or ()).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            await self._too_large(send)
            return
        seen = 0

        async def limited():
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.max_bytes:
                    raise _BodyTooLarge()
            return msg

        started = False

        async def tracking(msg):
            nonlocal started
            started = started or msg["type"] == "http.response.start"
            await send(msg)

        try:
            await self.app(scope, limited, tracking)
        except _BodyTooLarge:
            if not started:
                await self._too_large(send)

    async def _too_large(self, send) -> None:
        body = json.dumps({"detail": f"the request body is larger than {self.max_bytes // 1024} KiB"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


class _BodyTooLarge(Exception):
    pass


class ApiServer:
    """uvicorn serving the API in a thread; :attr:`port` is the bound port (useful with port 0)."""

    def __init__(self, app: FastAPI, host: str, port: int):
        self._server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning",
                                                     ws_ping_interval=5.0, ws_ping_timeout=10.0))
        self._server.install_signal_handlers = lambda: None  # the runner owns the signals
        self._thread = threading.Thread(target=self._server.run, name="onboard-api", daemon=True)
        self.host = host

    def start(self, timeout_s: float = 10.0) -> int:
        self._thread.start()
        t_end = time.monotonic() + timeout_s
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > t_end:
                raise OSError(f"the API could not start on {self.host} (is the port in use?)")
            time.sleep(0.02)
        return self.port

    @property
    def port(self) -> int:
        return self._server.servers[0].sockets[0].getsockname()[1]

    def stop(self) -> None:
        self._server.should_exit = True
        self._thread.join(timeout=5.0)
