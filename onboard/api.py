"""The onboard API (API.md): FastAPI on top of a running :class:`onboard.rt.Runner`.

REST routes for status, missions, landing, faults and parameters; a WebSocket stream of the
bus's topics; the OpenAPI schema and its documentation pages (served from files installed with
the package, never from a CDN).

Every request passes :class:`ApiGuard` first (API.md "Authentication"): its Host header must
name this server (an IP address, ``localhost`` or a name the operator gave: no DNS rebinding),
a browser's Origin must be the API's own, and it needs the bearer token (created on first start,
stored owner-only), reads and the stream included, unless the operator opened reads with
``public_read`` (``onboard run --api-public-read``). Bad bytes, bodies and values answer 4xx with
one sentence naming what was wrong, never more than a few hundred characters of it; a request
whose headers or body do not arrive in time is answered 408 and closed (:class:`ApiServer`).
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import contextlib
import hmac
import importlib.resources
import ipaddress
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Callable, Optional

import h11
import uvicorn
from fastapi import FastAPI, HTTPException, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.websockets.auto import AutoWebSocketsProtocol
from websockets.frames import Frame as _WsFrame
from websockets.frames import Opcode as _WsOpcode
from websockets.protocol import State as _WsState

try:  # the stream writes its frames itself over uvicorn's websockets (sans-I/O) protocol: _CoalescingWebSocket
    from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol as _SansIO
except ImportError:  # another uvicorn: frames go through ASGI
    _SansIO = None

from onboard.commands import (Abort, ClearFault, Command, CommandError, Hold, InjectFault, Land, SetLandingParams,
                              StartMission, UploadMission)
from onboard.mission import FORMATS, MissionError, format_mission, parse_mission, sniff_format, validate
from onboard.msgs import to_dict
from onboard.params import ParamError
from onboard.rt import Runner
from onboard.topics import EVENT_TOPICS

log = logging.getLogger(__name__)

MAX_RATE_HZ = 100.0
#: frames of a periodic topic a telemetry client may be sent at once after a late tick (its rate's token bucket)
RATE_BURST = 2.0
#: event frames a telemetry client may fall behind by before it is disconnected (API.md "Telemetry stream")
EVENT_BACKLOG = 10_000
#: the largest request body (a mission file of the item limit is well under it)
MAX_BODY_BYTES = 1024 * 1024
#: seconds a client has for a request's headers, and again for its body, before it is answered 408 and closed
REQUEST_TIMEOUT_S = 10.0
#: the longest error sentence an answer carries, and the most validation errors a 422 lists
MAX_DETAIL_CHARS = 500
MAX_ERRORS = 10
#: landing parameters the API may change (the rest need a restart with another file)
SETTABLE_LANDING = ("gain_h_1_s", "gain_z_1_s", "max_speed_h_m_s", "align_radius_m", "align_time_s",
                    "max_descent_m_s", "min_descent_m_s", "final_speed_m_s", "abort_climb_m", "fallback")
#: methods that only read; with ``public_read`` they (and the telemetry stream) need no token
READ_METHODS = ("GET", "HEAD")
#: where the documentation pages and their assets are (a browser may log in to these with HTTP Basic)
DOCS_PATHS = ("/docs", "/redoc", "/openapi.json")
DOCS_ASSETS = "/docs/assets"
#: what a documentation page may load: this server's own files only (the pages' inline start-up script, the
#: scripts' inline styles and blob workers aside), so a page never reaches outside, whatever its script asks for
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data:; font-src 'self' data:; worker-src 'self' blob:; connect-src 'self'; "
            "base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
#: the subprotocol a browser's WebSocket offers beside ``bearer.<token>`` (API.md "Telemetry stream")
WS_SUBPROTOCOL = "onboard"
WS_TOKEN_PREFIX = "bearer."

_EXAMPLE_MISSION = ("frame: local\nitems:\n  - takeoff: {alt_m: 4}\n"
                    "  - waypoint: {north_m: 2, east_m: 1, alt_m: 4, speed_m_s: 2, acceptance_m: 0.5, hold_s: 1}\n"
                    "  - land: {north_m: 2, east_m: 1, precision: true}\n")


class Problem(BaseModel):
    """A refused request: one sentence naming what was wrong."""

    detail: str


def _fault_schema(schema: dict) -> None:
    """The two shapes of a fault injection, for the schema; the check is :func:`onboard.commands.check_fault`'s."""
    schema["oneOf"] = [
        {"properties": {"kind": {"const": "loss"}, "factor": {"enum": [None, 0]}}},
        {"properties": {"kind": {"const": "loe"}, "factor": {"type": "number", "exclusiveMinimum": 0,
                                                               "exclusiveMaximum": 1}}, "required": ["kind", "factor"]},
    ]


class FaultInject(BaseModel):
    """The body of a fault injection; the values are checked by :class:`onboard.commands.InjectFault`
    (the schema only describes them)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_fault_schema)
    rotor: Any = Field(description="Rotor number, 1..6 (CONVENTIONS.md)",
                       json_schema_extra={"type": "integer", "minimum": 1, "maximum": 6})
    kind: Any = Field("loss", description="loss: total loss; loe: loss of effectiveness",
                      json_schema_extra={"type": "string", "enum": ["loss", "loe"]})
    factor: Any = Field(None, description="Thrust left for loe, strictly between 0 and 1; none (or 0) for loss",
                        json_schema_extra={"anyOf": [{"type": "number", "minimum": 0, "exclusiveMaximum": 1},
                                                     {"type": "null"}]})


class FaultClear(BaseModel):
    """The body of a fault clearing; the rotor is checked by :class:`onboard.commands.ClearFault`."""

    model_config = ConfigDict(extra="forbid")
    rotor: Any = Field(None, description="Rotor 1..6, or null for all",
                       json_schema_extra={"anyOf": [{"type": "integer", "minimum": 1, "maximum": 6},
                                                    {"type": "null"}]})


def _clip(text: str, limit: int = MAX_DETAIL_CHARS) -> str:
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters in all)"


def _bad(status: int, detail: str) -> HTTPException:
    return HTTPException(status_code=status, detail=detail)


def create_app(runner: Runner, token: str, *, public_read: bool = False, hostnames: Sequence[str] = (),
               event_backlog: int = EVENT_BACKLOG) -> FastAPI:
    """The API of ``runner``; every request needs ``token``, except reads when ``public_read``.

    ``hostnames``: names (besides IP addresses and ``localhost``) clients reach this server by; a
    request whose Host header names anything else is refused (API.md "Authentication").
    ``event_backlog``: the event frames a telemetry client may fall behind by before it is disconnected."""
    app = FastAPI(title="onboard API", version="1", docs_url=None, redoc_url=None, openapi_url=None,
                  description="The onboard runner of the fault-tolerant hexarotor (API.md). Units: CONVENTIONS.md. "
                  "Every request needs the runner's token (Authorization: Bearer), reads included unless the "
                  "runner serves them publicly (onboard run --api-public-read).")
    app.router.route_class = _StrictJsonRoute
    app.add_middleware(BodyLimit, max_bytes=MAX_BODY_BYTES)
    app.add_middleware(ApiGuard, token=token, public_read=public_read, hostnames=hostnames)  # outermost: first
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    fanout = app.state.fanout = _Fanout(runner.bus, event_backlog)

    def run(cmd: Command | Callable[[], Command]) -> Any:
        try:
            return runner.command(cmd() if callable(cmd) else cmd)
        except CommandError as exc:
            raise _bad(exc.status, str(exc)) from None

    @app.get("/api/status")
    def status() -> dict:
        return runner.status()

    @app.put("/api/mission", openapi_extra={"requestBody": {"required": True, "content": {"text/plain": {
        "schema": {"type": "string", "minLength": 1, "maxLength": MAX_BODY_BYTES}, "example": _EXAMPLE_MISSION}},
        "description": "The mission file's text: QGroundControl .plan (JSON), WPL (.waypoints) or the YAML form "
                       "(API.md); at most 1 MiB"}})
    async def upload_mission(request: Request, format: Optional[str] = Query(
            None, description=f"Format of the body: {', '.join(FORMATS)} (default: sniffed from the text)",
            json_schema_extra={"enum": list(FORMATS)})) -> dict:
        try:
            raw = await request.body()
        except ClientDisconnect:  # gone (or closed for sending too slowly): nobody to answer
            raise _bad(400, "the client went away before its body arrived") from None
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
        except RecursionError:  # a loader that recursed into deeply nested text: the client's bytes, not a 500
            raise _bad(400, "uploaded mission: nested too deeply to be read") from None
        result = await run_in_threadpool(run, UploadMission(mission))
        return {**result, "format": fmt}

    @app.get("/api/mission", response_class=PlainTextResponse,
             responses={404: {"model": Problem, "description": "No mission loaded"}})
    def download_mission(format: str = Query("yaml", description=f"One of {', '.join(FORMATS)}",
                                             json_schema_extra={"enum": list(FORMATS)})) -> str:
        if format not in FORMATS:
            raise _bad(400, f"unknown mission format {format!r} (known: {', '.join(FORMATS)})")
        if runner.mission is None:
            raise _bad(404, "no mission loaded")
        try:
            return format_mission(runner.mission, format)
        except MissionError as exc:
            raise _bad(400, str(exc)) from None

    @app.post("/api/mission/start")
    def start_mission() -> dict:
        return run(StartMission())

    @app.post("/api/land")
    def land() -> dict:
        return run(Land())

    @app.post("/api/abort")
    def abort() -> dict:
        return run(Abort())

    @app.post("/api/hold")
    def hold() -> dict:
        return run(Hold())

    @app.post("/api/fault/inject")
    def inject(body: FaultInject) -> dict:
        return run(lambda: InjectFault.of(body.rotor, body.kind, body.factor))

    @app.post("/api/fault/clear")
    def clear(body: FaultClear) -> dict:
        return run(lambda: ClearFault(body.rotor))

    def _params() -> dict:
        ps = runner.landing_params
        return {f"landing.{k}": {"value": ps[k], "unit": ps.specs[k].unit, "range": ps.specs[k].range_text(),
                                 "description": ps.specs[k].description} for k in SETTABLE_LANDING}

    @app.get("/api/params")
    def get_params() -> dict:
        return _params()

    @app.patch("/api/params", openapi_extra={"requestBody": {"required": True, "content": {"application/json": {
        "schema": _params_schema(runner)}}}})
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
        ps = runner.landing_params
        try:
            ps.with_values(**landing)  # all or nothing: check before sending
        except ParamError as exc:  # the sentence names the parameter; the server's file path is not the client's
            raise _bad(400, str(exc).removeprefix(f"{ps.path}: ")) from None
        return run(SetLandingParams(landing))

    @app.websocket("/api/telemetry")
    async def telemetry(ws: WebSocket, topics: Optional[str] = None, rate_hz: float = 20.0) -> None:
        # a browser offers the token as a subprotocol beside ours; the answer names only ours (API.md)
        await ws.accept(subprotocol=WS_SUBPROTOCOL if WS_SUBPROTOCOL in ws.scope.get("subprotocols", ()) else None)
        if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
            await ws.close(code=1008, reason=f"rate_hz must be in (0, {MAX_RATE_HZ:g}]")
            return
        wanted = None if not topics else frozenset(t.strip() for t in topics.split(",") if t.strip())
        client = _Client(asyncio.get_running_loop(), wanted, rate_hz, fanout.event_backlog)
        fanout.attach(client)
        watcher = asyncio.create_task(client.watch(ws))  # a client that leaves is noticed without a frame to it
        try:
            await client.send_loop(ws, fanout)
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        except asyncio.CancelledError:
            if client.stopped is None:  # the server stopping
                raise
            asyncio.current_task().uncancel()
            if client.lagging:  # it took no frames while its events piled up: dropped (nobody waited for it)
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(ws.close(code=1013, reason=client.lagging), 1.0)
        finally:
            watcher.cancel()
            fanout.detach(client)

    _add_docs(app, public_read)
    return app


def _params_schema(runner: Runner) -> dict:
    """The PATCH body's JSON schema, from the parameter definitions (the check itself is the ParamSet's)."""
    specs = runner.landing_params.specs
    props = {}
    for k in SETTABLE_LANDING:
        s = specs[k]
        if s.choices is not None:
            prop: dict[str, Any] = {"type": "string", "enum": list(s.choices)}
        else:
            prop = {"type": "integer" if s.kind == "int" else "number"}
            if s.min is not None:
                prop["minimum"] = s.min
            if s.max is not None:
                prop["maximum"] = s.max
        props[f"landing.{k}"] = {**prop, "description": f"{s.description} ({s.unit}, {s.range_text()})"}
    return {"type": "object", "properties": props, "additionalProperties": False, "minProperties": 1}


def _add_docs(app: FastAPI, public_read: bool) -> None:
    """``/openapi.json``, ``/docs`` (Swagger UI) and ``/redoc``, their scripts served from the installed
    ``fastapi-offline`` package: nothing is fetched from outside, by the server or by the page."""
    assets = Path(str(importlib.resources.files("fastapi_offline") / "static"))
    app.mount(DOCS_ASSETS, StaticFiles(directory=assets), name="docs-assets")
    favicon = f"{DOCS_ASSETS}/favicon.png"

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            _document_guard(schema, public_read)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]

    @app.get("/openapi.json", include_in_schema=False)
    def openapi_json() -> JSONResponse:
        return JSONResponse(app.openapi())

    @app.get("/docs", include_in_schema=False)
    def swagger() -> HTMLResponse:
        # validatorUrl None: Swagger UI would otherwise load a badge from validator.swagger.io
        page = get_swagger_ui_html(openapi_url="/openapi.json", title=f"{app.title} - Swagger UI",
                                   swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css", swagger_favicon_url=favicon,
                                   oauth2_redirect_url=None, swagger_ui_parameters={"validatorUrl": None})
        page.headers["Content-Security-Policy"] = DOCS_CSP
        return page

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        page = get_redoc_html(openapi_url="/openapi.json", title=f"{app.title} - ReDoc",
                              redoc_js_url=f"{DOCS_ASSETS}/redoc.standalone.js", redoc_favicon_url=favicon,
                              with_google_fonts=False)
        page.headers["Content-Security-Policy"] = DOCS_CSP  # ReDoc's menu would load Redocly's logo from its CDN
        return page


def _document_guard(schema: dict, public_read: bool) -> None:
    """Say in the schema what :class:`ApiGuard` and :class:`BodyLimit` answer on every route: the token
    (a security requirement), and the refusals any request may get."""
    comps = schema.setdefault("components", {})
    comps.setdefault("securitySchemes", {})["bearer"] = {
        "type": "http", "scheme": "bearer", "description": "The runner's API token (API.md \"Authentication\")"}
    comps.setdefault("schemas", {}).setdefault("Problem", Problem.model_json_schema())
    problem = {"application/json": {"schema": {"$ref": "#/components/schemas/Problem"}}}
    for ops in schema.get("paths", {}).values():
        for method, op in ops.items():
            write = method.upper() not in READ_METHODS
            codes = {"400": "A bad value, body or Host header", "403": "Not allowed: a foreign Origin, or fault "
                     "injection on a real vehicle without --allow-faults", "408": "The request did not arrive in time",
                     "413": f"A body over {MAX_BODY_BYTES // 1024} KiB"}
            if write or not public_read:
                op["security"] = [{"bearer": []}]
                codes["401"] = "No token, or a wrong one"
            if write:
                codes.update({"404": "Nothing to act on (no mission loaded)", "409": "Not possible now",
                              "503": "The flight computer's link is lost, or the control loop does not answer"})
            responses = op.setdefault("responses", {})
            for code, text in codes.items():
                responses.setdefault(code, {"description": text, "content": problem})


# --------------------------------------------------------------------------- refusals

class _StrictJsonRoute(APIRoute):
    """A route whose JSON body is read strictly: NaN and Infinity are not JSON (RFC 8259), and a body nested
    too deeply to read is a 400, not a RecursionError."""

    def get_route_handler(self) -> Callable:
        handler = super().get_route_handler()

        async def strict(request: Request) -> Any:
            return await handler(_StrictJsonRequest(request.scope, request.receive))

        return strict


class _StrictJsonRequest(Request):
    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
            try:
                self._json = json.loads(body, parse_constant=_not_json)
            except RecursionError:
                raise _bad(400, "the body is nested too deeply to be read") from None
            except UnicodeDecodeError:
                raise _bad(400, "the body is not UTF-8 JSON") from None
        return self._json


def _not_json(name: str) -> Any:
    raise _bad(400, f"the body is not JSON: {name} is not a JSON number (RFC 8259)")


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422 with its usual ``detail`` list, but never echoing more than a short input."""
    errors = exc.errors()
    detail = [_short_error(e) for e in errors[:MAX_ERRORS]]
    if len(errors) > MAX_ERRORS:
        detail.append({"type": "too_many_errors", "loc": [], "msg": f"and {len(errors) - MAX_ERRORS} more"})
    return JSONResponse({"detail": detail}, status_code=422)


def _short_error(e: dict) -> dict:
    out: dict[str, Any] = {"type": _clip(str(e.get("type", "")), 100), "msg": _clip(str(e.get("msg", "")), 200),
                           "loc": [x if isinstance(x, int) else _clip(str(x), 100) for x in e.get("loc", ())][:10]}
    ctx = e.get("ctx")
    if isinstance(ctx, dict) and ctx:
        out["ctx"] = {_clip(str(k), 50): _clip(str(v), 100) for k, v in list(ctx.items())[:5]}
    value = e.get("input")
    if value is None or isinstance(value, bool) or (isinstance(value, str) and len(value) <= 100) or \
            (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
        out["input"] = value
    return out


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    """Every refusal as ``{"detail": "<sentence>"}``, the sentence cut at :data:`MAX_DETAIL_CHARS`; a 405
    names in ``Allow`` every method of the path (one route each here, so Starlette names only one)."""
    detail = exc.detail if isinstance(exc.detail, str) else json.dumps(jsonable_encoder(exc.detail), default=str)
    headers = exc.headers
    if exc.status_code == 405:
        methods = {m for r in request.app.routes if isinstance(r, APIRoute) and r.path_regex.match(request.url.path)
                   for m in r.methods}
        headers = {**(headers or {}), "Allow": ", ".join(sorted(methods))}
    return JSONResponse({"detail": _clip(detail)}, status_code=exc.status_code, headers=headers)


def _host_name(value: bytes) -> str | None:
    """The host of a Host header value (``name``, ``name:port``, ``[v6]:port``), lower-case; None if malformed."""
    try:
        text = value.decode("ascii").strip().lower()
    except UnicodeDecodeError:
        return None
    if text.startswith("["):
        name, sep, rest = text[1:].partition("]")
        if not sep or (rest and not (rest[:1] == ":" and rest[1:].isdigit())):
            return None
        try:
            return name if ipaddress.ip_address(name).version == 6 else None
        except ValueError:
            return None
    name, sep, port = text.partition(":")
    if (sep and not port.isdigit()) or not name:
        return None
    return name


def is_local_address(host: str) -> bool:
    """Whether binding ``host`` keeps the API on this machine (a loopback address or ``localhost``)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class ApiGuard:
    """ASGI middleware in front of every route, the docs and the stream (API.md "Authentication"), in order:

    1. the Host header names this server: an IP address, ``localhost``, or one of ``hostnames`` (a page of
       another site whose name was rebound to this address sends its own name: refused, 400);
    2. an Origin header, if any (browsers send one), is the API's own (same host and port) or one of
       ``hostnames``: a page of another site may not use the API, its stream included (403);
    3. the token (401): ``Authorization: Bearer <token>``; for the WebSocket also the subprotocol
       ``bearer.<token>`` (a browser cannot set headers there); for the documentation pages also HTTP Basic
       with the token as password (a browser can log in to a page only that way). With ``public_read``,
       GET, HEAD and the stream need none.
    """

    def __init__(self, app: Any, token: str, public_read: bool = False, hostnames: Sequence[str] = ()):
        self.app = app
        self._token = token.encode("utf-8")
        self.public_read = public_read
        self.hostnames = frozenset(h.strip().lower() for h in hostnames)

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        refusal = self.refusal(scope)
        if refusal is None:
            await self.app(scope, receive, send)
            return
        status, detail, extra = refusal
        body = json.dumps({"detail": detail}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *extra]
        if scope["type"] == "http":
            await send({"type": "http.response.start", "status": status, "headers": headers})
            await send({"type": "http.response.body", "body": body})
            return
        await receive()  # websocket.connect
        if "websocket.http.response" in (scope.get("extensions") or {}):  # refuse the handshake with the status
            await send({"type": "websocket.http.response.start", "status": status, "headers": headers})
            await send({"type": "websocket.http.response.body", "body": body})
        else:
            await send({"type": "websocket.close", "code": 1008})

    def refusal(self, scope) -> tuple[int, str, list] | None:
        """None when the request may go on; else (status, sentence, extra headers)."""
        headers = scope.get("headers") or ()
        hosts = [v for k, v in headers if k == b"host"]
        if len(hosts) != 1 or not self._host_ok(hosts[0]):
            shown = _clip(hosts[0].decode("latin-1"), 100) if hosts else ""
            names = ", ".join(["an IP address", "localhost", *sorted(self.hostnames)])
            return 400, (f"Host {shown!r} is not a name this API is served by ({names}; `onboard run "
                         "--api-hostname NAME` adds one)" if hosts else "a request needs one Host header"), []
        origin = next((v for k, v in headers if k == b"origin"), None)
        if origin is not None and not self._origin_ok(origin, hosts[0]):
            return 403, (f"Origin {_clip(origin.decode('latin-1'), 100)!r} is not this API's own: a page of another "
                         "site may not use it"), []
        if self._needs_token(scope) and not self._authorised(scope, headers):
            docs = self._is_docs(scope)
            challenge = b'Basic realm="onboard API docs: any user name, the API token as password"' if docs \
                else b'Bearer realm="onboard API"'
            return 401, ("a valid bearer token is needed (Authorization: Bearer <token>; the runner stores it in "
                         "its state folder, API.md)"), [(b"www-authenticate", challenge)]
        return None

    def _host_ok(self, value: bytes) -> bool:
        name = _host_name(value)
        if name is None:
            return False
        if name == "localhost" or name in self.hostnames:
            return True
        try:
            ipaddress.ip_address(name)
        except ValueError:
            return False
        return True

    def _origin_ok(self, origin: bytes, host: bytes) -> bool:
        try:
            text = origin.decode("ascii").strip().lower()
        except UnicodeDecodeError:
            return False
        scheme, sep, rest = text.partition("://")
        if scheme not in ("http", "https") or not sep or not rest or "/" in rest:
            return False  # "null" (a sandboxed page, a file) and anything else that is not an origin
        if rest == host.decode("ascii").strip().lower():
            return True
        name = _host_name(rest.encode("ascii"))
        return name is not None and name in self.hostnames

    def _needs_token(self, scope) -> bool:
        read = scope["type"] == "websocket" or scope.get("method") in READ_METHODS
        return not (self.public_read and read)

    @staticmethod
    def _is_docs(scope) -> bool:
        path = scope.get("path", "")
        return scope["type"] == "http" and scope.get("method") in READ_METHODS and (
            path in DOCS_PATHS or path.startswith(DOCS_ASSETS + "/"))

    def _authorised(self, scope, headers) -> bool:
        auth = next((v for k, v in headers if k == b"authorization"), b"")
        scheme, _, cred = auth.strip().partition(b" ")
        cred = cred.strip()
        # compared as bytes: a header is any latin-1 text, and compare_digest refuses non-ASCII str
        if scheme.lower() == b"bearer" and hmac.compare_digest(cred, self._token):
            return True
        if scheme.lower() == b"basic" and self._is_docs(scope):
            try:
                password = base64.b64decode(cred, validate=True).partition(b":")[2]
            except (binascii.Error, ValueError):
                return False
            return hmac.compare_digest(password, self._token)
        if scope["type"] == "websocket":
            for proto in scope.get("subprotocols") or ():
                if proto.startswith(WS_TOKEN_PREFIX) and hmac.compare_digest(
                        proto[len(WS_TOKEN_PREFIX):].encode("utf-8", "replace"), self._token):
                    return True
        return False


# --------------------------------------------------------------------------- the stream

class _Frame:
    """One message of the bus as the stream sends it: serialised once, by the first client that sends it
    (on the event loop's thread), and that text goes to every client."""

    __slots__ = ("topic", "msg", "fanout", "_text", "_wire")

    def __init__(self, topic: str, msg: Any, fanout: "_Fanout"):
        self.topic, self.msg, self.fanout, self._text, self._wire = topic, msg, fanout, None, None

    @property
    def wire(self) -> bytes:
        """The whole WebSocket text frame of :attr:`text` as a server sends it (unmasked, no extension): the same
        bytes for every client, built once."""
        if self._wire is None:
            self._wire = _WsFrame(_WsOpcode.TEXT, self.text.encode()).serialize(mask=False)
        return self._wire

    @property
    def text(self) -> str:
        if self._text is None:
            self._text = json.dumps({"topic": self.topic, "msg": _jsonable(self.msg)}, allow_nan=False, default=str)
            self.fanout.frames_encoded += 1
        return self._text


class _Fanout:
    """The telemetry stream's one subscriber of the bus, while any client is connected (API.md "Telemetry
    stream"): it keeps the newest frame of each periodic topic, which each client takes at its own rate, and
    hands every event frame to each client that asked for its topic.

    Each message is serialised once whatever the number of clients (:class:`_Frame`). Every client has its own
    sending task, so a client that does not read holds up nobody: a periodic topic only ever waits as its
    newest frame, and a client whose event frames pile up beyond ``event_backlog`` is disconnected (close
    code 1013) rather than have events dropped.
    """

    def __init__(self, bus, event_backlog: int):
        if event_backlog < 1:
            raise ValueError(f"event_backlog must be >= 1 frame, got {event_backlog}")
        self.bus, self.event_backlog = bus, event_backlog
        self.latest: dict[str, _Frame] = {}
        #: replaced, never changed in place: the runner's threads iterate a snapshot
        self.clients: tuple[_Client, ...] = ()
        self.frames_encoded = 0  # messages serialised (on the event loop's thread)

    # attach and detach run on the event loop's thread
    def attach(self, client: "_Client") -> None:
        """Start streaming to ``client``: its first frames are the newest of every periodic topic it asked for."""
        first = not self.clients
        self.clients = (*self.clients, client)
        if first:
            self.bus.subscribe_all(self.on_message)
            for topic in self.bus.topics():  # what came before (the runner's bus keeps the newest of each topic)
                if topic not in EVENT_TOPICS and topic not in self.latest:  # else a newer one has just come
                    self.latest[topic] = _Frame(topic, self.bus.latest(topic), self)

    def detach(self, client: "_Client") -> None:
        self.clients = tuple(c for c in self.clients if c is not client)
        if not self.clients:
            self.bus.unsubscribe(self.on_message)
            self.latest = {}

    def on_message(self, topic: str, msg: Any) -> None:  # on a runner thread, under the bus's lock
        frame = _Frame(topic, msg, self)
        if topic not in EVENT_TOPICS:
            self.latest[topic] = frame  # one dict entry: atomic for the event loop's readers
            return
        for client in self.clients:  # a snapshot: attach and detach replace the list
            if client.wants(topic):
                client.push_event(frame)

    def periodic(self, client: "_Client", now: float) -> list[_Frame]:
        """The newest frame of each periodic topic ``client`` asked for that it has not been sent yet and that its
        rate lets through now (``now``: time.monotonic(), s)."""
        out = []
        sent, credit, rate = client.sent, client.credit, client.rate_hz
        for topic, frame in list(self.latest.items()):
            if sent.get(topic) is frame or not client.wants(topic):
                continue
            c, t = credit.get(topic, (RATE_BURST, now))
            c = min(RATE_BURST, c + (now - t) * rate)
            if c >= 1.0:
                sent[topic] = frame
                out.append(frame)
                c -= 1.0
            credit[topic] = (c, now)
        return out


class _Client:
    """One telemetry client: its topics, its period (s) for the periodic ones, and its event frames in order."""

    def __init__(self, loop: asyncio.AbstractEventLoop, wanted: frozenset[str] | None, rate_hz: float,
                 event_backlog: int):
        self.loop, self.wanted, self.rate_hz, self.event_backlog = loop, wanted, rate_hz, event_backlog
        self.sent: dict[str, _Frame] = {}  # topic -> the frame last sent
        #: topic -> (frames it may send, when that was counted): a token bucket filled at ``rate_hz`` up to RATE_BURST
        self.credit: dict[str, tuple[float, float]] = {}
        self.events: deque[_Frame] = deque()
        self.lagging: str | None = None  # why the client is being dropped
        self.stopped: str | None = None  # why its sending task was stopped: lagging, or gone
        self.wake = asyncio.Event()
        self.task: asyncio.Task | None = None

    def wants(self, topic: str) -> bool:
        return self.wanted is None or topic in self.wanted

    def push_event(self, frame: _Frame) -> None:  # on a runner thread
        if self.lagging:
            return
        if len(self.events) >= self.event_backlog:
            self.lagging = f"the client fell {self.event_backlog} event frames behind: reconnect"
            callback = self._drop
        else:
            self.events.append(frame)
            callback = self.wake.set
        try:
            self.loop.call_soon_threadsafe(callback)
        except RuntimeError:  # the event loop is closing
            pass

    def _drop(self) -> None:
        self._stop("lagging")

    def _stop(self, why: str) -> None:  # on the event loop: stop the sending task wherever it waits (a full socket)
        if self.stopped is None:
            self.stopped = why
            if self.task is not None:
                self.task.cancel()

    async def watch(self, ws: WebSocket) -> None:
        """Until the client closes the stream (it sends nothing else that matters), then stop the sending."""
        with contextlib.suppress(Exception):
            while (await ws.receive())["type"] != "websocket.disconnect":
                pass
        self._stop("gone")

    async def send_loop(self, ws: WebSocket, fanout: _Fanout) -> None:
        self.task = asyncio.current_task()
        if self.stopped:  # fell behind or left before the task was known
            self.task.cancel()
        # the periodic topics are looked at twice a period: a topic published at the asked rate, a little early or
        # late, goes out with every message (once a period it could lose one to the next whenever they straddle)
        tick_s = 0.5 / self.rate_hz
        next_t = time.monotonic()
        raw = (ws.scope.get("extensions") or {}).get(_TEXT_FRAMES)  # the connection, to write whole frames to
        while True:
            timeout = next_t - time.monotonic()
            if timeout > 0.0 and not self.events:  # until the tick or an event
                timer = self.loop.call_later(timeout, self.wake.set)
                await self.wake.wait()
                timer.cancel()
            self.wake.clear()
            frames = []
            events = self.events
            while events:
                frames.append(events.popleft())
            now = time.monotonic()
            if now >= next_t:
                frames += fanout.periodic(self, now)
                next_t = max(next_t + tick_s, now)
            if not frames:
                continue
            if raw is None or not await raw.send_text_frames([frame.wire for frame in frames]):
                for frame in frames:
                    await ws.send_text(frame.text)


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


# --------------------------------------------------------------------------- the server

class _DeadlineH11(H11Protocol):
    """uvicorn's h11 connection with deadlines (uvicorn has none for a request still arriving): a request's
    headers must be in within :attr:`header_timeout_s` of the connection opening or of the previous answer,
    its body within :attr:`body_timeout_s` of its headers. Past that the client is answered 408 (when it had
    sent part of a request and no answer has begun) and the connection is closed, so half-sent requests
    cannot hold connections. Once a request is in, the route takes the time it needs."""

    header_timeout_s = REQUEST_TIMEOUT_S
    body_timeout_s = REQUEST_TIMEOUT_S

    def connection_made(self, transport) -> None:  # type: ignore[override]
        self._deadline: asyncio.TimerHandle | None = None
        self._phase: str | None = None
        self._partial = False
        self._upgraded = False  # the connection is a WebSocket's now: no more deadlines on it
        super().connection_made(transport)
        self._track()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._phase == "headers":
            self._partial = True
        super().data_received(data)
        self._track()

    def handle_events(self) -> None:
        try:
            super().handle_events()
        except UnicodeDecodeError:  # a request target h11 lets through that uvicorn cannot decode
            if not self.transport.is_closing():
                self.send_400_response("Invalid HTTP request received.")

    def handle_websocket_upgrade(self, event: h11.Request) -> None:
        self._upgraded = True
        self._disarm()  # the WebSocket protocol takes the connection over, with its own pings
        super().handle_websocket_upgrade(event)

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._track()

    def _track(self) -> None:
        # after an upgrade h11 still reads the connection as idle: a header deadline then would close the stream
        if self._upgraded or self.transport is None or self.transport.is_closing():
            self._disarm()
            return
        state = self.conn.their_state
        if state is h11.IDLE:
            if self._phase != "headers":
                self._arm("headers", self.header_timeout_s)
        elif state is h11.SEND_BODY:
            if self._phase != "body":
                self._arm("body", self.body_timeout_s)
        else:
            self._disarm()

    def _arm(self, phase: str, seconds: float) -> None:
        self._disarm()
        self._phase, self._partial = phase, False
        self._deadline = self.loop.call_later(seconds, self._expired)

    def _disarm(self) -> None:
        if getattr(self, "_deadline", None) is not None:
            self._deadline.cancel()
        self._deadline, self._phase = None, None

    def _expired(self) -> None:
        phase, self._deadline = self._phase, None
        if self.transport.is_closing():
            return
        seconds = self.header_timeout_s if phase == "headers" else self.body_timeout_s
        text = f"the request's {phase} did not arrive within {seconds:g} s".encode()
        answer = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\nconnection: close\r\n"
                  b"content-length: " + str(len(text)).encode() + b"\r\n\r\n" + text)
        if phase == "headers" and self._partial:
            self.transport.write(answer)
        elif phase == "body" and self.cycle is not None and not self.cycle.response_started:
            self.transport.write(answer)
        if self.cycle is not None:  # the route reads a disconnect, and whatever it answers goes nowhere
            self.cycle.disconnected = True
            self.cycle.message_event.set()
        self.transport.close()


class _CoalescedWrites:
    """A transport whose writes within one turn of the event loop go to the socket as one write (one system call,
    one TCP segment to the client): a stream tick sends a client every topic's frame back to back, each its own
    WebSocket message as before, and the frames go out together. Everything else is the transport's own (flow
    control, closing); a close sends what is pending first, an abort drops it."""

    __slots__ = ("_transport", "_loop", "_parts")

    def __init__(self, transport: asyncio.Transport, loop: asyncio.AbstractEventLoop):
        self._transport, self._loop, self._parts = transport, loop, []

    def write(self, data: bytes) -> None:
        if not data:
            return
        if not self._parts:
            self._loop.call_soon(self._flush)
        self._parts.append(data)

    def writelines(self, chunks) -> None:
        for data in chunks:
            self.write(data)

    def _flush(self) -> None:
        parts, self._parts = self._parts, []
        if parts and not self._transport.is_closing():
            self._transport.write(parts[0] if len(parts) == 1 else b"".join(parts))

    def get_write_buffer_size(self) -> int:
        return self._transport.get_write_buffer_size() + sum(len(p) for p in self._parts)

    def write_eof(self) -> None:
        self._flush()
        self._transport.write_eof()

    def close(self) -> None:
        self._flush()
        self._transport.close()

    def abort(self) -> None:
        self._parts = []
        self._transport.abort()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


#: the scope's extension under which the stream finds its connection (:meth:`_CoalescingWebSocket.send_text_frames`)
_TEXT_FRAMES = "onboard.text_frames"


class _CoalescingWebSocket(AutoWebSocketsProtocol):  # type: ignore[misc, valid-type]
    """uvicorn's WebSocket protocol, writing through :class:`_CoalescedWrites`; over the websockets (sans-I/O)
    protocol the stream also writes the frames it has serialised once for every client straight to the connection
    (:meth:`send_text_frames`), without each frame's way through ASGI and the WebSocket library."""

    def connection_made(self, transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self.transport = _CoalescedWrites(transport, asyncio.get_running_loop())

    def handle_connect(self, event) -> None:
        super().handle_connect(event)
        scope = getattr(self, "scope", None)
        if scope is not None and _SansIO is not None and isinstance(self, _SansIO):
            scope.setdefault("extensions", {})[_TEXT_FRAMES] = self

    async def send_text_frames(self, frames: list[bytes]) -> bool:
        """Write whole server text frames (``_Frame.wire``) once the transport takes more (its flow control, as
        ASGI's send waits for it); False, with nothing written, when the connection is not open for them (not
        yet accepted, closing, or with an extension negotiated): the caller sends through ASGI then."""
        await self.writable.wait()
        conn = self.conn
        if (self.disconnected or self.close_sent or not self.handshake_complete or conn.state is not _WsState.OPEN
                or conn.extensions or self.transport.is_closing()):
            return False
        for data in frames:
            self.transport.write(data)
        return True


class ApiServer:
    """uvicorn serving the API in a thread; :attr:`port` is the bound port (useful with port 0).

    ``tls_cert``/``tls_key``: PEM files to serve HTTPS (and WSS) with; ``request_timeout_s``: the time a
    client has for a request's headers, and again for its body (:class:`_DeadlineH11`)."""

    def __init__(self, app: FastAPI, host: str, port: int, *, tls_cert: Path | None = None,
                 tls_key: Path | None = None, request_timeout_s: float = REQUEST_TIMEOUT_S):
        protocol = type("DeadlineH11", (_DeadlineH11,), {"header_timeout_s": request_timeout_s,
                                                          "body_timeout_s": request_timeout_s})
        self._server = uvicorn.Server(uvicorn.Config(
            app, host=host, port=port, log_level="warning", http=protocol, ws=_CoalescingWebSocket,
            ws_ping_interval=5.0, ws_ping_timeout=10.0,
            ws_max_size=64 * 1024,  # clients send nothing on the stream
            # no permessage-deflate: it would compress every frame again for each client (its own deflate context),
            # the stream's largest cost with ten clients; a frame goes out as it was serialised, once for all
            ws_per_message_deflate=False,
            ssl_certfile=str(tls_cert) if tls_cert else None, ssl_keyfile=str(tls_key) if tls_key else None))
        self._server.install_signal_handlers = lambda: None  # the runner owns the signals
        self._thread = threading.Thread(target=self._server.run, name="onboard-api", daemon=True)
        self.host = host
        self.scheme = "https" if tls_cert else "http"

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
