"""The one exception of the mission package."""

from __future__ import annotations


class MissionError(ValueError):
    """A mission file is malformed, or a mission breaks the limits; the message names the item and the rule."""
