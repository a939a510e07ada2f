"""`onboard run --sim` as a process serving its API on a free 127.0.0.1 port, for the API's tests (test_api*.py)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from cliproc import free_port
from onboard.client import VehicleClient

ONBOARD = str(Path(sys.executable).parent / "onboard")


def self_signed_cert(folder: Path) -> tuple[Path, Path]:
    """(certificate, key): a fresh self-signed P-256 certificate for 127.0.0.1 and localhost, made with the
    openssl command line (skips the test where there is none)."""
    import pytest

    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command line to make a test certificate")
    cert, key = folder / "cert.pem", folder / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                    "-keyout", str(key), "-out", str(cert), "-days", "2", "-subj", "/CN=127.0.0.1",
                    "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost"], check=True, capture_output=True,
                   timeout=60)
    return cert, key


class RunnerProcess:
    """`onboard run --sim --json EXTRA...` on a free port with its own state folder; stopped with SIGINT.

    ``ca_file``: the certificate to trust when ``EXTRA`` serves TLS (``--tls-cert``)."""

    def __init__(self, tmp: Path, *extra: str, ca_file: Path | None = None, camera: str = "sim"):
        self.port = free_port()
        self.state = tmp / "state"
        self.ca_file = ca_file
        self.url = f"{'https' if ca_file else 'http'}://127.0.0.1:{self.port}"
        self.out = open(tmp / "runner.out", "w+")
        self.err = open(tmp / "runner.err", "w+")
        self.proc = subprocess.Popen([ONBOARD, "run", "--sim", "--camera", camera, "--api", f"127.0.0.1:{self.port}",
                                      "--state-dir", str(self.state), "--log", str(tmp / "flight.mcap"), "--json",
                                      *extra], stdout=self.out, stderr=self.err, env=dict(os.environ, COLUMNS="200"))
        try:
            self._wait_ready(tmp, 120.0)
        except BaseException:
            self.stop(timeout_s=5.0)  # never leave a runner behind
            raise
        self.token = (self.state / "api_token").read_text().strip()
        self.auth = {"Authorization": f"Bearer {self.token}"}

    def _wait_ready(self, tmp: Path, timeout_s: float) -> None:
        t_end = time.monotonic() + timeout_s
        while True:
            assert self.proc.poll() is None, f"runner exited early: {(tmp / 'runner.err').read_text()}"
            try:  # the runner writes the token's file before its API answers; every read needs it
                token = (self.state / "api_token").read_text().strip()
                if httpx.get(self.url + "/api/status", headers={"Authorization": f"Bearer {token}"}, timeout=1.0,
                             verify=self.verify()).status_code == 200:
                    return
            except (httpx.TransportError, FileNotFoundError):
                pass
            assert time.monotonic() < t_end, f"runner did not answer within {timeout_s:g} s"
            time.sleep(0.2)

    def verify(self):
        """httpx's ``verify`` for this runner: its own certificate when it serves TLS."""
        import ssl

        return ssl.create_default_context(cafile=str(self.ca_file)) if self.ca_file else True

    def client(self, token: str | None = "own") -> VehicleClient:
        return VehicleClient(self.url, self.token if token == "own" else token, ca_file=self.ca_file)

    def printed(self) -> tuple[str, str]:
        """What it printed so far on stdout and stderr."""
        self.out.flush()
        self.err.flush()
        return Path(self.out.name).read_text(), Path(self.err.name).read_text()

    def stop(self, timeout_s: float = 90.0) -> tuple[int, str, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.out, self.err):
            f.seek(0)
        out, err = self.out.read(), self.err.read()
        self.out.close()
        self.err.close()
        return self.proc.returncode, out, err
