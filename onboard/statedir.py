"""Where the onboard runner keeps its state: the API token (API.md "Authentication").

Light on purpose: the operator's tools import it to find the local runner's token.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

TOKEN_FILE_NAME = "api_token"


def state_dir() -> Path:
    """Where the token lives (API.md "Authentication"): $ONBOARD_STATE_DIR, $XDG_STATE_HOME/onboard, or
    ~/.local/state/onboard."""
    if os.environ.get("ONBOARD_STATE_DIR"):
        return Path(os.environ["ONBOARD_STATE_DIR"])
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "onboard"


def load_or_create_token(directory: Path) -> tuple[str, bool]:
    """(token, created): the stored token, or a new one written with mode 0600 (a new state folder: 0700).

    Written atomically (a temporary file of mode 0600 in the same folder, then renamed over the name), so
    that a reader never sees a half-written token and no instant exists where the file is readable by
    others."""
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    path = directory / TOKEN_FILE_NAME
    if path.exists():
        token = path.read_text(encoding="utf-8").strip()
        if len(token) >= 16:
            if path.stat().st_mode & 0o077:
                os.chmod(path, 0o600)
            return token, False
    token = secrets.token_urlsafe(24)
    tmp = directory / f".{TOKEN_FILE_NAME}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)  # left by a process of the same id that died
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(token + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return token, True
