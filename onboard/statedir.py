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
    """(token, created): the stored token, or a new one written with mode 0600."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / TOKEN_FILE_NAME
    if path.exists():
        token = path.read_text(encoding="utf-8").strip()
        if len(token) >= 16:
            if path.stat().st_mode & 0o077:
                os.chmod(path, 0o600)
            return token, False
    token = secrets.token_urlsafe(24)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(token + "\n")
    os.chmod(path, 0o600)
    return token, True
