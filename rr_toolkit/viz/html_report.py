"""A study's Markdown report as one self-contained HTML page (opens offline).

``write_html_report(results / "report.md")`` writes ``results/report.html`` beside it: the same
headings, tables and text (Python-Markdown with its ``tables`` extension, ``pip install
'rr-toolkit[viz]'``), every local image embedded as a ``data:`` URI, and under each figure
``figures/NAME.png`` a link to its 3-D animation ``figures/NAME.html`` when that file exists
(see :func:`rr_toolkit.viz.animation.write_animation`).  Every table sits in a box that scrolls
sideways (the page never does); a cell opening with ✓ or ✗ carries its row, column and value in
a ``title`` (shown on hover); a link to ``X.md`` goes to ``X.html`` when that page exists.
Links stay relative, so the page works from the results folder wherever it is copied.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Any

from rr_toolkit.core.errors import InvalidInputError, ModelFileError, RRToolkitError
from rr_toolkit.core.outputs import atomic_write_text, refuse_collisions

__all__ = ["animation_link", "markdown_to_html", "write_html_report"]

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}
# An image alone in its paragraph (how Markdown writes ``![alt](src)`` on its own line) becomes a
# <figure>; the <p> around it goes, since a <figure> cannot sit inside a <p>.
_IMG = re.compile(r'(?:<p>)?<img alt="(?P<alt>[^"]*)" src="(?P<src>[^"]+)"\s*/?>(?:</p>)?')

_STYLE = """
body { font: 15px/1.5 system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       color: #222; }
h1, h2, h3 { line-height: 1.25; }
.table-box { overflow-x: auto; max-width: 100%; margin: 1em 0; }
table { border-collapse: collapse; font-size: 13px; line-height: 1.3; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
tr:nth-child(even) td { background: #fafafa; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
figure { margin: 1em 0; }
figcaption { font-size: 13px; color: #555; }
code { background: #f4f4f4; padding: 0 3px; }
"""


def _markdown() -> Any:
    try:
        import markdown
    except ImportError as exc:
        raise RRToolkitError(
            "HTML reports need Markdown; install it with: pip install 'rr-toolkit[viz]'"
        ) from exc
    return markdown


def markdown_to_html(text: str, title: str = "") -> str:
    """A whole HTML page from Markdown ``text`` (tables included); images are left as links."""
    body = _markdown().markdown(text, extensions=["tables", "sane_lists"], output_format="html")
    if not title:
        heading = re.search(r"<h1>(.*?)</h1>", body)
        title = re.sub(r"<[^>]+>", "", heading.group(1)) if heading else "rr-toolkit report"
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title, quote=False)}</title>\n<style>{_STYLE}</style>\n"
        f"</head>\n<body>\n{body}\n</body>\n</html>\n"
    )


def animation_link(image_src: str, folder: Path) -> str | None:
    """The animation next to figure ``image_src`` (``figures/a.png`` -> ``figures/a.html``).

    Returns the relative link when that file exists under ``folder``, else ``None``.
    """
    candidate = Path(image_src).with_suffix(".html")
    return candidate.as_posix() if (folder / candidate).is_file() else None


def _embed(match: re.Match[str], folder: Path) -> str:
    alt, src = html.unescape(match["alt"]), html.unescape(match["src"])
    if re.match(r"^[a-z]+:", src):  # data:, http: ... nothing local to embed
        return match[0]
    image = folder / src
    mime = _MIME.get(image.suffix.lower())
    if mime is None:
        raise InvalidInputError(
            f"report image {src!r} has an unsupported type; supported: {', '.join(_MIME)}"
        )
    if not image.is_file():
        raise ModelFileError(f"report refers to image {src!r}, which is not in {folder}")
    data = base64.b64encode(image.read_bytes()).decode("ascii")
    tag = f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'
    link = animation_link(src, folder)
    caption = html.escape(alt)
    if link is not None:
        href = html.escape(link)
        caption += f' &middot; <a href="{href}">3-D animation ({href})</a>'
    return f"<figure>{tag}<figcaption>{caption}</figcaption></figure>"


_TABLE = re.compile(r"<table>.*?</table>", re.S)
_ROW = re.compile(r"<tr>(.*?)</tr>", re.S)
_CELL = re.compile(r"<(t[hd])([^>]*)>(.*?)</t[hd]>", re.S)
_LINK = re.compile(r'<a href="(?P<href>[^":]+)\.md">')
#: A cell opening with one of these is a verdict; its title (shown on hover) names it in full.
VERDICT_MARKS = ("✓", "✗")


def _text(cell: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", "", cell)).strip()


def _boxed(table: str) -> str:
    """``table`` in a box that scrolls sideways, verdict cells titled "row × column: value"."""
    rows = [_CELL.findall(row) for row in _ROW.findall(table)]
    heads = [_text(cell) for _, _, cell in rows[0]] if rows else []

    def titled(row: re.Match[str]) -> str:
        cells = _CELL.findall(row[1])
        out = []
        for index, (tag, attrs, cell) in enumerate(cells):
            text = _text(cell)
            if tag == "td" and text.startswith(VERDICT_MARKS) and index < len(heads):
                name = f"{_text(cells[0][2])} × {heads[index]}: {text}"
                attrs += f' title="{html.escape(name)}"'
            out.append(f"<{tag}{attrs}>{cell}</{tag}>")
        return "<tr>" + "".join(out) + "</tr>"

    return '<div class="table-box">' + _ROW.sub(titled, table) + "</div>"


def _html_link(match: re.Match[str], folder: Path) -> str:
    """A link to ``X.md`` goes to ``X.html`` where that page exists beside it."""
    target = match["href"] + ".html"
    return f'<a href="{target}">' if (folder / html.unescape(target)).is_file() else match[0]


def write_html_report(markdown_path: str | Path, html_path: str | Path | None = None) -> Path:
    """Write the Markdown report at ``markdown_path`` as one self-contained HTML file.

    Args:
        markdown_path: e.g. ``results/report.md``; its images are read relative to its folder.
        html_path: where to write (default: beside it, same stem, ``.html``; the animation
            links are relative to the Markdown's folder, so they work from there).

    Returns:
        The path written (atomically: :func:`rr_toolkit.core.outputs.atomic_write_text`).  A missing
        image is an error naming it (the page would be broken); an ``html_path`` that is the
        Markdown file itself is refused.
    """
    source = Path(markdown_path)
    if not source.is_file():
        raise ModelFileError(f"Markdown report not found: {source}")
    target = source.with_suffix(".html") if html_path is None else Path(html_path)
    refuse_collisions([("the Markdown report", source)], [("HTML report", target)])
    page = markdown_to_html(source.read_text(encoding="utf-8"))
    folder = source.parent
    page = _IMG.sub(lambda match: _embed(match, folder), page)
    page = _LINK.sub(lambda match: _html_link(match, folder), page)
    page = _TABLE.sub(lambda match: _boxed(match[0]), page)
    atomic_write_text(target, page, what="HTML report")
    return target
