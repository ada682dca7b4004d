"""Values as text, parsed the same way wherever a command line or a table gives them.

``KEY=VALUE`` settings (:func:`parse_setting`) and parameter-set names (:func:`is_set_name`);
no numpy here, so that the command line's parser can use them before the heavy imports.
"""

from __future__ import annotations

import re
from typing import Any

from rr_toolkit.core.errors import RRToolkitError

__all__ = ["is_set_name", "parse_setting"]


def parse_setting(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (value: int, float, true/false, none, or a string)."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise RRToolkitError(f"settings are key=value, got {text!r}")
    lowered = raw.strip().lower()
    if lowered in ("true", "false"):
        return key, lowered == "true"
    if lowered in ("none", "null"):
        return key, None
    for kind in (int, float):
        try:
            return key, kind(raw)
        except ValueError:
            pass
    return key, raw


def is_set_name(text: str) -> bool:
    """A parameter-set name (``nominal``, ``firmware``...), not a number like ``nan`` or ``inf``."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", text):
        return False
    try:
        float(text)
    except ValueError:
        return True
    return False
