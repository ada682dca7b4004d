"""The screenshots the docs show: PNGs, small enough for the repository, each on a page."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Largest screenshot committed under docs/ [bytes] (issue 28: "small PNGs, < 300 KB each").
MAX_BYTES = 300_000
SCREENSHOTS = ("report.png", "animation.png", "comparison.png")


@pytest.mark.parametrize("name", SCREENSHOTS)
def test_a_screenshot_is_a_small_png_shown_on_a_page(name: str) -> None:
    path = ROOT / "docs" / name
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) < MAX_BYTES, f"{name}: {len(data)} bytes"
    pages = [p for p in (ROOT / "docs").rglob("*.md") if f"{name})" in p.read_text("utf-8")]
    assert pages, f"no page of the docs shows {name}"
