"""Typed client of the onboard API (API.md): REST calls and the telemetry WebSocket.

Everything on the operator's side that talks to a vehicle (the `ftground` vehicle
commands, the dashboard) goes through :class:`VehicleClient`. Failures come back as
:class:`VehicleError` with one sentence naming what went wrong (the API's own
``detail`` when it answered, else why it could not be reached).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlencode, urlsplit

import httpx

from onboard.statedir import TOKEN_FILE_NAME, state_dir

DEFAULT_URL = "http://127.0.0.1:8765"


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


class VehicleClient:
    """The onboard API of one vehicle at ``url`` (http://host:port)."""

    def __init__(self, url: str = DEFAULT_URL, token: str | None = None, timeout_s: float = 5.0):
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise VehicleError(f"vehicle URL must look like http://HOST:PORT, got {url!r}")
        self.url = url.rstrip("/")
        self.token = token
        self._http = httpx.Client(base_url=self.url, timeout=timeout_s)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> VehicleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ plumbing
    def _call(self, method: str, path: str, *, mutating: bool, json_body: Any = None, content: str | None = None,
              params: dict | None = None) -> httpx.Response:
        headers = {}
        if mutating:
            if not self.token:
                raise VehicleError("no API token: give --token, or run on the vehicle's machine where the runner "
                                   f"stored it ({state_dir() / TOKEN_FILE_NAME})")
            headers["Authorization"] = f"Bearer {self.token}"
        try:
            resp = self._http.request(method, path, json=json_body, content=content, params=params, headers=headers)
        except httpx.TransportError as exc:
            raise VehicleError(f"cannot reach the vehicle at {self.url}: {exc.__class__.__name__}"
                               f"{': ' + str(exc) if str(exc) else ''}") from None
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

    def inject_fault(self, rotor: int, kind: str = "loss", factor: float | None = None) -> dict:
        body: dict[str, Any] = {"rotor": rotor, "kind": kind}
        if factor is not None:
            body["factor"] = factor
        return self._post("/api/fault/inject", body)

    def clear_fault(self, rotor: int | None = None) -> dict:
        return self._post("/api/fault/clear", {"rotor": rotor})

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
                  open_timeout_s: float = 5.0, idle_timeout_s: float | None = None) -> Iterator[dict]:
        """Messages of the stream as ``{"topic": ..., "msg": {...}}``, until the vehicle closes it.

        Raises :class:`VehicleError` when the stream cannot be opened or drops, or when nothing
        arrives for ``idle_timeout_s`` seconds (None: wait for ever)."""
        from websockets.exceptions import ConnectionClosedOK, InvalidStatus, WebSocketException
        from websockets.sync.client import connect

        url = self.telemetry_url(topics, rate_hz)
        try:
            ws = connect(url, open_timeout=open_timeout_s, max_size=8 * 2 ** 20)
        except InvalidStatus as exc:
            raise VehicleError(f"telemetry at {url} refused: HTTP {exc.response.status_code}",
                               exc.response.status_code) from None
        except (OSError, WebSocketException, TimeoutError) as exc:
            raise VehicleError(f"cannot open the telemetry stream at {url}: {exc}") from None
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
                yield json.loads(text)
