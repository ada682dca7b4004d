"""The animation and the HTML report opened in a real browser: headless Chromium.

Chromium is driven over the Chrome DevTools protocol on a pipe (``--remote-debugging-pipe``:
JSON messages ending in NUL on file descriptors 3 and 4), with the standard library only.  The
test skips when Chromium is not installed (``.ci/run`` installs Debian's ``chromium``).
Screenshots are kept in the test's ``tmp_path``: ``arm-t0.png`` and ``arm-tmid.png`` (the arm
at the start and half way), ``no-arm.png`` (the same view with the arm hidden: the background
it is compared with) and ``report.png`` (the report's first screen).  The main job's report
(``reproduce --quick``) is opened at 1400 x 1000: its first screen holds the claim × controller
matrix and the ranking, no table is wider than the page outside a box that scrolls, no number
there shows more than four significant digits, and the console stays clean.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import select
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="headless Chromium not installed (Debian: apt-get install -y chromium; .ci/run does)",
)

# What headless Chromium needs here as root, without network or GPU; WebGL then runs on
# SwiftShader (software), which Chromium only allows with --enable-unsafe-swiftshader.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-pipe",
]
WIDTH, HEIGHT = 900, 600
TIMEOUT_S = 60.0  # one page load or evaluation; a healthy run takes well under a second
# A pixel "differs" when a channel changes by more than this (0-255): above PNG/antialiasing
# noise, far below the contrast of the grey arm on the blue background.
PIXEL_THRESHOLD = 30
# The jaco2 arm covers about 1 % of a 900x600 view (the camera frames the whole workspace, and
# moving it half way changes about 2 %); 0.2 % (~1000 px) is well below both and well above
# antialiasing noise along edges.
MIN_ARM_FRACTION = 0.002

# Text and lines cover a few percent of a table's or a figure's box (about 4 % of the whole
# first screen of the test's report); an empty box, or an image that failed to load, none.
MIN_INK_FRACTION = 0.01


class DevTools:
    """A Chromium process and one page, driven over the DevTools protocol on a pipe."""

    def __init__(self, profile: Path) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def wire_pipes() -> None:  # the child reads commands on fd 3, writes replies on fd 4
            os.dup2(to_browser_r, 3)
            os.dup2(from_browser_w, 4)

        assert CHROMIUM is not None
        self._proc = subprocess.Popen(
            [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(3, 4, to_browser_r, from_browser_w),
            preexec_fn=wire_pipes,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        self._session: str | None = None
        try:
            self._attach()
        except BaseException:
            self.close()
            raise

    def _attach(self) -> None:
        """Open one page and subscribe to its console, errors and network requests."""
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self._session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
            "sessionId"
        ]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )

    def _read_message(self) -> dict[str, Any]:
        while b"\0" not in self._buffer:
            ready, _, _ = select.select([self._from_browser], [], [], TIMEOUT_S)
            assert ready, f"Chromium sent nothing for {TIMEOUT_S} s"
            chunk = os.read(self._from_browser, 1 << 20)
            assert chunk, "Chromium closed the DevTools pipe"
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        """Send one command, keep the events that arrive meanwhile, return its result."""
        self._next_id += 1
        command: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if self._session is not None:
            command["sessionId"] = self._session
        os.write(self._to_browser, json.dumps(command).encode() + b"\0")
        while True:
            message = self._read_message()
            if message.get("id") == self._next_id:
                assert "error" not in message, f"{method}: {message['error']}"
                return message["result"]
            self.events.append(message)

    def open(self, url: str) -> None:
        """Navigate and wait for the load event."""
        self.call("Page.navigate", url=url)
        while not any(e.get("method") == "Page.loadEventFired" for e in self.events):
            self.events.append(self._read_message())

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression (promises awaited)."""
        result = self.call(
            "Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True
        )
        assert "exceptionDetails" not in result, result["exceptionDetails"]
        return result["result"].get("value")

    def screenshot(self, path: Path) -> np.ndarray:
        """Save a PNG screenshot of the view and return it as an (H, W, 3) uint8 array."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        path.write_bytes(data)
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def errors(self) -> list[str]:
        """Uncaught exceptions, console.error calls and error log entries seen so far."""
        found = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                found.append(str(params["exceptionDetails"]))
            elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
                found.append(str(params.get("args")))
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
                found.append(params["entry"]["text"])
        return found

    def requested_urls(self) -> list[str]:
        """Every URL the page asked for."""
        return [
            e["params"]["request"]["url"]
            for e in self.events
            if e.get("method") == "Network.requestWillBeSent"
        ]

    def close(self) -> None:
        """Stop Chromium and close the pipes."""
        self._proc.kill()
        self._proc.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)


@pytest.fixture
def browser(tmp_path: Path) -> Iterator[DevTools]:
    tools = DevTools(tmp_path / "profile")
    try:
        yield tools
    finally:
        tools.close()


@pytest.fixture(scope="module")
def run_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4 s chapter circle: its animation, its figure and a report using both."""
    pytest.importorskip("meshcat", reason="animations need meshcat (rr-toolkit[viz])")
    pytest.importorskip("markdown", reason="HTML reports need markdown (rr-toolkit[viz])")
    from rr_toolkit.loop.scenarios import load_scenario, run_scenario
    from rr_toolkit.viz.animation import write_animation
    from rr_toolkit.viz.html_report import write_html_report
    from rr_toolkit.viz.run_figure import plot_run

    folder = tmp_path_factory.mktemp("results")
    scenario = load_scenario("circle").with_overrides(duration_s=4.0)
    log, _ = run_scenario(scenario, "exact")
    robot = scenario.build_robot()
    write_animation(log, robot, folder / "figures" / "circle-exact.html")
    plot_run(log, robot, folder / "figures" / "circle-exact.png", "circle - exact")
    (folder / "report.md").write_text(
        "# A report\n\nSome claims.\n\n| claim | value |\n|---|---|\n| converges | yes |\n"
        "| peak error | 3 mm |\n\n![circle](figures/circle-exact.png)\n",
        encoding="utf-8",
    )
    write_html_report(folder / "report.md")
    return folder


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels where some channel differs by more than PIXEL_THRESHOLD."""
    diff = np.abs(a.astype(int) - b.astype(int)).max(axis=2)
    return float(np.mean(diff > PIXEL_THRESHOLD))


_SEEK = """
new Promise(resolve => {
  const a = viewer.animator;
  const wait = () => a.duration > 0 ? resolve(a.duration) : setTimeout(wait, 20);
  wait();
})
"""


def _show_at(browser: DevTools, t_s: float, arm_visible: bool = True) -> None:
    """Pause at ``t_s`` (the page's own ``#t=`` link), arm shown or hidden, and render."""
    browser.evaluate(f"window.location.hash = 't={t_s}'")
    visible = "true" if arm_visible else "false"
    browser.evaluate(
        f"""new Promise(resolve => setTimeout(() => {{
          viewer.scene_tree.find(["meshcat", "arm"]).set_property("visible", {visible});
          viewer.set_dirty();
          requestAnimationFrame(() => requestAnimationFrame(resolve));
        }}, 100))"""
    )


def test_animation_shows_the_arm_moving(browser: DevTools, run_files: Path, tmp_path: Path) -> None:
    page = run_files / "figures" / "circle-exact.html"
    browser.open(page.as_uri())
    duration = browser.evaluate(_SEEK)
    assert duration == pytest.approx(4.0, abs=0.1)
    _show_at(browser, 0.0)
    start = browser.screenshot(tmp_path / "arm-t0.png")
    _show_at(browser, 0.0, arm_visible=False)
    background = browser.screenshot(tmp_path / "no-arm.png")
    _show_at(browser, duration / 2)
    middle = browser.screenshot(tmp_path / "arm-tmid.png")
    assert start.shape == (HEIGHT, WIDTH, 3)
    assert _changed(start, background) > MIN_ARM_FRACTION, "the arm is not drawn"
    assert _changed(start, middle) > MIN_ARM_FRACTION, "the arm did not move with time"
    assert browser.evaluate("viewer.animator.time") == pytest.approx(duration / 2)
    assert browser.evaluate("document.getElementById('rr-errors').textContent") == ""
    assert browser.errors() == []
    offline = [u for u in browser.requested_urls() if not u.startswith(("file:", "data:"))]
    assert offline == [], "the animation must not need the network"


def test_report_shows_tables_images_and_links(
    browser: DevTools, run_files: Path, tmp_path: Path
) -> None:
    browser.open((run_files / "report.html").as_uri())
    page = browser.evaluate(
        """({
          tables: document.querySelectorAll("table").length,
          cells: Array.from(document.querySelectorAll("td")).map(td => td.textContent),
          images: Array.from(document.images).map(i => i.complete && i.naturalWidth > 0),
          links: Array.from(document.querySelectorAll("figcaption a")).map(a => a.href),
        })"""
    )
    boxes = browser.evaluate(
        """["table", "img"].map(tag => {
          const r = document.querySelector(tag).getBoundingClientRect();
          return [r.left, r.top, r.right, Math.min(r.bottom, window.innerHeight)].map(Math.round);
        })"""
    )
    shot = browser.screenshot(tmp_path / "report.png")
    assert page["tables"] == 1
    assert page["cells"] == ["converges", "yes", "peak error", "3 mm"]
    assert page["images"] == [True], "the figure must load from its data: URI"
    assert page["links"] == [(run_files / "figures" / "circle-exact.html").as_uri()]
    for left, top, right, bottom in boxes:  # the table and the figure, as drawn on screen
        region = shot[top:bottom, left:right]
        assert region.size > 0, "the table or the figure is not on the first screen"
        assert _changed(region, np.full_like(region, 255)) > MIN_INK_FRACTION
    assert browser.errors() == []
    assert all(u.startswith(("file:", "data:")) for u in browser.requested_urls())


# ------------------------------------------------------------------- the main job's report
#: The first screen a reader sees of the report (issue 28: 1400 x 1000 CSS pixels).
REPORT_WIDTH, REPORT_HEIGHT = 1400, 1000
#: Significant digits a number on the first screen may show (three, or four as in "1230").
MAX_DIGITS = 4


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``reproduce --quick`` (0.5 s runs of rnn, exact, jmpi), as the test suite runs it."""
    pytest.importorskip("markdown", reason="HTML reports need markdown (rr-toolkit[viz])")
    from rr_toolkit.studies import reproduce_chapter

    out = tmp_path_factory.mktemp("reproduce")
    assert reproduce_chapter.main(["--quick", "--no-progress", "--out", str(out)]) == 0
    return out


def _resize(browser: DevTools, width: int, height: int) -> None:
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        width=width,
        height=height,
        deviceScaleFactor=1,
        mobile=False,
    )


#: Every table: on screen, inside a box that scrolls sideways, or wider than the page.
_TABLES = """Array.from(document.querySelectorAll("table")).map(t => {
  const box = t.parentElement, page = document.documentElement.clientWidth;
  const r = t.getBoundingClientRect(), b = box.getBoundingClientRect();
  const scrolls = ["auto", "scroll"].includes(getComputedStyle(box).overflowX);
  return {top: r.top, bottom: r.bottom, fits: r.right <= page + 1,
          boxed: scrolls && b.right <= page + 1, wide: t.scrollWidth > box.clientWidth,
          head: t.rows[0].cells[0].textContent};
})"""

#: The text of every text node whose box starts on the first screen.
_FIRST_SCREEN_TEXT = """(() => {
  const walk = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  const seen = [];
  for (let n = walk.nextNode(); n; n = walk.nextNode()) {
    const range = document.createRange();
    range.selectNodeContents(n);
    const r = range.getBoundingClientRect();
    if (r.height > 0 && r.top < window.innerHeight && r.bottom > 0) seen.push(n.textContent);
  }
  return seen.join(" ");
})()"""


def _significant(number: str) -> int:
    return len(number.split("e")[0].replace(".", "").lstrip("0"))


def test_the_reports_first_screen_is_the_answer(
    browser: DevTools, reproduced: Path, tmp_path: Path
) -> None:
    _resize(browser, REPORT_WIDTH, REPORT_HEIGHT)
    browser.open((reproduced / "report.html").as_uri())
    tables = browser.evaluate(_TABLES)
    shot = browser.screenshot(tmp_path / "report-first-screen.png")
    assert shot.shape == (REPORT_HEIGHT, REPORT_WIDTH, 3)
    matrix, ranking = tables[0], tables[1]
    assert matrix["head"] == "chapter's claim" and ranking["head"] == "rank: controller"
    for table in (matrix, ranking):  # both whole on the first screen
        assert 0 <= table["top"] and table["bottom"] <= REPORT_HEIGHT, table
    for table in tables:
        assert table["fits"] or table["boxed"], table  # never wider than the page unboxed
    assert browser.evaluate("document.documentElement.scrollWidth") <= REPORT_WIDTH
    titled = browser.evaluate(
        "Array.from(document.querySelectorAll('td[title]')).map(td => td.title)"
    )
    # "claim × controller: ✓ value" on every verdict cell
    assert titled and all(t.rsplit(" × ", 1)[1].split(": ", 1)[1][0] in "✓✗" for t in titled)
    text = browser.evaluate(_FIRST_SCREEN_TEXT)
    assert "Recommendation:" in text
    numbers = re.findall(r"\d+(?:\.\d+)?(?:e[+-]?\d+)?", text)
    assert numbers, "no number on the first screen"
    long = [n for n in numbers if _significant(n) > MAX_DIGITS]
    assert long == [], f"numbers with more than {MAX_DIGITS} significant digits: {long}"
    assert browser.errors() == []


def test_a_wide_table_scrolls_in_its_own_box(browser: DevTools, tmp_path: Path) -> None:
    """Thirty columns: the table's box scrolls sideways, the page does not."""
    pytest.importorskip("markdown", reason="HTML reports need markdown (rr-toolkit[viz])")
    from rr_toolkit.viz.html_report import write_html_report

    heads = [f"a rather long column header {i}" for i in range(30)]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * 30, "| " + " | ".join("1" * 30) + " |"]
    (tmp_path / "wide.md").write_text("# Wide\n\n" + "\n".join(lines) + "\n", encoding="utf-8")
    _resize(browser, REPORT_WIDTH, REPORT_HEIGHT)
    browser.open(write_html_report(tmp_path / "wide.md").as_uri())
    (table,) = browser.evaluate(_TABLES)
    assert table["wide"] and table["boxed"] and not table["fits"]
    assert browser.evaluate("document.documentElement.scrollWidth") <= REPORT_WIDTH
    assert browser.errors() == []
