"""Typed client of the onboard API (API.md): REST calls and the telemetry WebSocket.

The API's own client, beside :mod:`onboard.api`: everything on the operator's side that talks to a
vehicle (the `ftground` vehicle commands, the dashboard) goes through :class:`VehicleClient`. It talks
HTTP only, so it imports none of the runner (``onboard.rt``, ``onboard.api``, ``onboard.sim``) and
nothing of the operator's tools (``ftground``, ``web``).

The telemetry stream yields typed messages (:mod:`onboard.msgs`, decoded by
:func:`onboard.topics.decode`), and a fault injection or clearing answers the
:class:`onboard.msgs.FaultEvent`; the other REST answers are the API's JSON objects (dicts).
Failures come back as :class:`VehicleError` with one sentence naming what went wrong (the API's
own ``detail`` when it answered, else why it could not be reached).

The token goes with every call, reads and the stream included (the API refuses them without it
unless the runner serves reads publicly, API.md "Authentication"). An ``https://`` vehicle is
verified against the system's certificates (``SSL_CERT_FILE`` names another bundle, e.g. the
runner's self-signed certificate) or against ``ca_file``.
"""

from __future__ import annotations

import json
import logging
import ssl
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlencode, urlsplit

import httpx

from onboard.msgs import FaultEvent, from_dict
from onboard.statedir import TOKEN_FILE_NAME, state_dir
from onboard.topics import TOPICS, TopicError, decode

__all__ = ["DEFAULT_URL", "TOKEN_FILE_NAME", "VehicleClient", "VehicleError", "decode_frame", "read_token"]

DEFAULT_URL = "http://127.0.0.1:8765"

log = logging.getLogger(__name__)


class VehicleError(RuntimeError):
    """A call to the vehicle failed; ``status`` is the HTTP status when the API answered (else None)."""

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        self.status = status


def read_token(path: Path | None = None) -> str | None:
    """The stored token of the local runner, or None when there is none."""
    path = path or state_dir() / TOKEN_FILE_NAME
    try:
        text = path.read_text(encoding="utf-8").strip()
    except (FileNotFoundError, NotADirectoryError, PermissionError):
        return None
    return text or None


def _detail(resp: httpx.Response) -> str:
    try:
        d = resp.json().get("detail")
    except (ValueError, AttributeError):
        d = None
    if isinstance(d, list):  # FastAPI's validation errors
        d = "; ".join(f"{'.'.join(str(x) for x in e.get('loc', [])[1:])}: {e.get('msg')}" for e in d)
    return str(d) if d else (resp.text.strip()[:200] or resp.reason_phrase)


def _ws_detail(body: bytes) -> str:
    try:
        d = json.loads(body).get("detail")
    except (ValueError, AttributeError):
        d = None
    return str(d)[:200] if d else body[:200].decode("utf-8", "replace")


def decode_frame(text: str | bytes) -> tuple[str, Any]:
    """``(topic, message)`` of one telemetry frame (``{"topic": ..., "msg": {...}}``, API.md), the message typed.

    Raises :class:`onboard.topics.TopicError` for a topic this side does not know (a newer vehicle's),
    ValueError naming what is wrong for any other frame that does not decode."""
    try:
        frame = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"telemetry frame is not JSON: {exc}") from None
    topic, data = (frame.get("topic"), frame.get("msg")) if isinstance(frame, dict) else (None, None)
    if not isinstance(topic, str) or not isinstance(data, dict):
        raise ValueError('telemetry frame is not {"topic": "...", "msg": {...}}')
    if topic not in TOPICS:
        raise TopicError(f"unknown topic {topic!r}")
    try:
        return topic, decode(topic, data)
    except (KeyError, TypeError, IndexError, AttributeError) as exc:  # decode names the rest (ValueError)
        raise ValueError(f"{topic}: {exc.__class__.__name__}: {exc}") from None


class VehicleClient:
    """The onboard API of one vehicle at ``url`` (http://host:port)."""

    def __init__(self, url: str = DEFAULT_URL, token: str | None = None, timeout_s: float = 5.0,
                 ca_file: Path | None = None):
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise VehicleError(f"vehicle URL must look like http://HOST:PORT, got {url!r}")
        self.url = url.rstrip("/")
        if token is not None and not (token.isascii() and token.isprintable() and " " not in token):
            raise VehicleError("the API token must be printable ASCII without spaces (a header cannot carry it)")
        self.token = token
        #: telemetry frames skipped since this client was made: ones that did not decode, ones of unknown topics
        self.bad_frames = 0
        self.unknown_frames = 0
        self._tls: ssl.SSLContext | None = None
        if parts.scheme == "https":  # one context for REST and the stream; SSL_CERT_FILE works through OpenSSL
            try:
                self._tls = ssl.create_default_context(cafile=str(ca_file) if ca_file else None)
            except (OSError, ssl.SSLError) as exc:
                raise VehicleError(f"cannot read the certificate file {ca_file}: {exc}") from None
        self._http = httpx.Client(base_url=self.url, timeout=timeout_s, verify=self._tls or True)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> VehicleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ plumbing
    def _headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def _no_token(self) -> str:
        return ("no API token: give --token, or run on the vehicle's machine where the runner stored it "
                f"({state_dir() / TOKEN_FILE_NAME})")

    def _call(self, method: str, path: str, *, mutating: bool, json_body: Any = None, content: str | None = None,
              params: dict | None = None) -> httpx.Response:
        if mutating and not self.token:
            raise VehicleError(self._no_token())
        try:
            resp = self._http.request(method, path, json=json_body, content=content, params=params,
                                      headers=self._headers())
        except httpx.TransportError as exc:
            raise VehicleError(f"cannot reach the vehicle at {self.url}: {exc.__class__.__name__}"
                               f"{': ' + str(exc) if str(exc) else ''}") from None
        if resp.status_code == 401 and not self.token:  # a runner that does not serve reads publicly
            raise VehicleError(f"{method} {path}: 401: the vehicle needs its token for reads too; {self._no_token()}",
                               401)
        if resp.status_code >= 400:
            raise VehicleError(f"{method} {path}: {resp.status_code} {_detail(resp)}", resp.status_code)
        return resp

    def _get(self, path: str, **params: Any) -> Any:
        return self._call("GET", path, mutating=False, params={k: v for k, v in params.items() if v is not None}
                          ).json()

    def _post(self, path: str, body: Any = None) -> Any:
        return self._call("POST", path, mutating=True, json_body=body).json()

    # ------------------------------------------------------------------ the routes of API.md
    def status(self) -> dict:
        return self._get("/api/status")

    def upload_mission(self, text: str, fmt: str | None = None) -> dict:
        params = {"format": fmt} if fmt else None
        return self._call("PUT", "/api/mission", mutating=True, content=text, params=params).json()

    def download_mission(self, fmt: str = "yaml") -> str:
        return self._call("GET", "/api/mission", mutating=False, params={"format": fmt}).text

    def start_mission(self) -> dict:
        return self._post("/api/mission/start")

    def land(self) -> dict:
        return self._post("/api/land")

    def abort(self) -> dict:
        return self._post("/api/abort")

    def hold(self) -> dict:
        return self._post("/api/hold")

    def inject_fault(self, rotor: int, kind: str = "loss", factor: float | None = None) -> FaultEvent:
        """The fault event of the injection (``onboard.msgs.to_dict`` gives the API's JSON back)."""
        body: dict[str, Any] = {"rotor": rotor, "kind": kind}
        if factor is not None:
            body["factor"] = factor
        return self._fault_event(self._post("/api/fault/inject", body))

    def clear_fault(self, rotor: int | None = None) -> FaultEvent:
        """The fault event of the clearing (``rotor`` None: every rotor)."""
        return self._fault_event(self._post("/api/fault/clear", {"rotor": rotor}))

    def _fault_event(self, answer: Any) -> FaultEvent:
        try:
            return from_dict(FaultEvent, answer)
        except (ValueError, TypeError, AttributeError) as exc:
            raise VehicleError(f"the vehicle at {self.url} answered a fault command with no fault event: {exc}"
                               ) from None

    def params(self) -> dict:
        return self._get("/api/params")

    def set_params(self, values: dict[str, Any]) -> dict:
        return self._call("PATCH", "/api/params", mutating=True, json_body=values).json()

    # ------------------------------------------------------------------ telemetry
    def telemetry_url(self, topics: list[str] | None = None, rate_hz: float | None = None) -> str:
        parts = urlsplit(self.url)
        scheme = "wss" if parts.scheme == "https" else "ws"
        query = {}
        if topics:
            query["topics"] = ",".join(topics)
        if rate_hz is not None:
            query["rate_hz"] = f"{rate_hz:g}"
        return f"{scheme}://{parts.netloc}/api/telemetry" + (f"?{urlencode(query)}" if query else "")

    def telemetry(self, topics: list[str] | None = None, rate_hz: float | None = None,
                  open_timeout_s: float = 5.0, idle_timeout_s: float | None = None) -> Iterator[tuple[str, Any]]:
        """The stream's messages as ``(topic, message)``, typed (:func:`decode_frame`), until the vehicle closes it.

        A frame that does not decode is skipped and counted in :attr:`bad_frames` (the first one of
        each stream logged), one of a topic unknown here in :attr:`unknown_frames`: neither ends the
        stream. Raises :class:`VehicleError` when the stream cannot be opened or drops, or when
        nothing arrives for ``idle_timeout_s`` seconds (None: wait for ever)."""
        from websockets.exceptions import ConnectionClosedOK, InvalidStatus, WebSocketException
        from websockets.sync.client import connect

        url = self.telemetry_url(topics, rate_hz)
        try:
            ws = connect(url, open_timeout=open_timeout_s, max_size=8 * 2 ** 20, additional_headers=self._headers(),
                         ssl=self._tls)
        except InvalidStatus as exc:
            status = exc.response.status_code
            why = f": {self._no_token()}" if status == 401 and not self.token else (
                f": {_ws_detail(exc.response.body)}" if exc.response.body else "")
            raise VehicleError(f"telemetry at {url} refused: HTTP {status}{why}", status) from None
        except (OSError, WebSocketException, TimeoutError) as exc:
            raise VehicleError(f"cannot open the telemetry stream at {url}: {exc}") from None
        logged = False
        with ws:
            while True:
                try:
                    text = ws.recv(timeout=idle_timeout_s)
                except ConnectionClosedOK:
                    return
                except TimeoutError:
                    raise VehicleError(f"no telemetry from {self.url} for {idle_timeout_s:g} s") from None
                except (OSError, WebSocketException) as exc:
                    raise VehicleError(f"telemetry stream from {self.url} dropped: {exc}") from None
                try:
                    item = decode_frame(text)
                except TopicError:
                    self.unknown_frames += 1
                    continue
                except ValueError as exc:
                    self.bad_frames += 1
                    if not logged:
                        log.warning("telemetry frame from %s skipped: %s", self.url, exc)
                        logged = True
                    continue
                yield item
