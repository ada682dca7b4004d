"""report.md -> report.html: the same tables, the figures embedded, links to the animations."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest

pytest.importorskip("markdown", reason="HTML reports need markdown (pip install 'rr-toolkit[viz]')")

from rr_toolkit.core.errors import ModelFileError  # noqa: E402
from rr_toolkit.viz.html_report import write_html_report  # noqa: E402

# The 8-byte PNG signature and an IHDR chunk: enough for the converter, which never decodes it.
PNG = b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\rIHDR" + bytes(17)

REPORT = """# Reproduction

Every number was *measured*.

| claim | measured |
|---|---|
| converges in 0.5 s | 0.59 s |
| max \\|u\\| at the start | 2 rad/s |

![circle](figures/circle-exact.png)

![square](figures/square-exact.png)
"""


@pytest.fixture
def results(tmp_path: Path) -> Path:
    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "circle-exact.png").write_bytes(PNG)
    (figures / "square-exact.png").write_bytes(PNG + b"other")
    (figures / "circle-exact.html").write_text("<html></html>", encoding="utf-8")
    (tmp_path / "report.md").write_text(REPORT, encoding="utf-8")
    return tmp_path


def test_tables_and_text_carry_over(results: Path) -> None:
    page = write_html_report(results / "report.md").read_text(encoding="utf-8")
    assert (results / "report.html").is_file()
    assert "<title>Reproduction</title>" in page
    assert "<em>measured</em>" in page
    cells = re.findall(r"<td>(.*?)</td>", page)
    assert cells == ["converges in 0.5 s", "0.59 s", "max |u| at the start", "2 rad/s"]


def test_figures_are_embedded_and_animations_linked(results: Path) -> None:
    page = write_html_report(results / "report.md").read_text(encoding="utf-8")
    sources = re.findall(r'<img alt="[^"]*" src="([^"]+)"', page)
    assert sources == [
        "data:image/png;base64," + base64.b64encode(PNG).decode(),
        "data:image/png;base64," + base64.b64encode(PNG + b"other").decode(),
    ]
    assert "figures/circle-exact.png" not in page  # nothing left to fetch
    links = re.findall(r'<a href="([^"]+)"', page)
    assert links == ["figures/circle-exact.html"]  # square has no animation beside it
    assert "<p><figure>" not in page  # a figure cannot sit in a paragraph


def test_missing_files_are_named(results: Path, tmp_path: Path) -> None:
    (results / "figures" / "square-exact.png").unlink()
    with pytest.raises(ModelFileError, match="figures/square-exact.png"):
        write_html_report(results / "report.md")
    with pytest.raises(ModelFileError, match="not found"):
        write_html_report(tmp_path / "nope.md")


def test_html_path_can_be_chosen(results: Path) -> None:
    target = write_html_report(results / "report.md", results / "out" / "index.html")
    assert target == results / "out" / "index.html" and target.is_file()


def test_tables_scroll_in_boxes_and_verdicts_carry_titles(tmp_path: Path) -> None:
    text = (
        "# R\n\n| chapter's claim | exact | rnn |\n|---|---|---|\n"
        "| converges | ✓ 0.591 s | ✗ never < 1 mm |\n\n"
        "[solver_comparison.md](solver_comparison.md) and [notes.md](notes.md)\n"
    )
    (tmp_path / "report.md").write_text(text, encoding="utf-8")
    (tmp_path / "solver_comparison.html").write_text("<html></html>", encoding="utf-8")
    page = write_html_report(tmp_path / "report.md").read_text(encoding="utf-8")
    assert page.count('<div class="table-box"><table>') == 1 and "</table></div>" in page
    assert ".table-box { overflow-x: auto;" in page
    titles = re.findall(r'<td title="([^"]+)">', page)
    assert titles == ["converges × exact: ✓ 0.591 s", "converges × rnn: ✗ never &lt; 1 mm"]
    assert "<td>converges</td>" in page  # a cell that is no verdict has no title
    links = re.findall(r'<a href="([^"]+)">', page)
    assert links == ["solver_comparison.html", "notes.md"]  # .html only where it exists
