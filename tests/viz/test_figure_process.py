"""The run figure drawn by a second process (``simulate --plot``) is the in-process figure.

The process path must write the same file, byte for byte, as :func:`plot_run` in the
caller's process; report a drawing error as an error naming it; fall back to drawing in the
caller when the process died; and leave no process or temporary file behind.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("matplotlib")

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError  # noqa: E402
from rr_toolkit.loop.scenarios import load_scenario, run_scenario  # noqa: E402
from rr_toolkit.viz import figure_process  # noqa: E402
from rr_toolkit.viz.figure_process import PROCESS_SWITCH, RunFigureProcess  # noqa: E402
from rr_toolkit.viz.figure_style import FIGURE_SUFFIXES  # noqa: E402
from rr_toolkit.viz.run_figure import (  # noqa: E402
    _frame_of,
    _planned_frame,
    _robot_inputs,
    _run_data,
    plot_run,
)


@pytest.fixture(scope="module")
def run() -> tuple[Any, Any]:
    """A 0.5 s chapter circle with ``exact`` and its robot."""
    scenario = load_scenario("circle").with_overrides(duration_s=0.5)
    log, _ = run_scenario(scenario, "exact")
    return log, scenario.build_robot()


@pytest.fixture(scope="module")
def in_process(run: tuple[Any, Any], tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The figure :func:`plot_run` writes in this process."""
    path = tmp_path_factory.mktemp("figure") / "here.png"
    plot_run(*run, path, "circle - exact")
    return path.read_bytes()


def test_the_process_writes_the_in_process_figure(
    run: tuple[Any, Any], in_process: bytes, tmp_path: Path
) -> None:
    path = tmp_path / "there.png"
    with RunFigureProcess.launch() as figure:
        figure.submit(*run, path, "circle - exact")
        figure.wait()
        folder = figure._folder
    assert path.read_bytes() == in_process
    assert folder is None  # the run's temporary pickle is gone once the figure is written


@pytest.mark.parametrize("cycles", [500, 900], ids=["the run's frame", "a longer run's"])
def test_a_process_told_the_frame_writes_the_in_process_figure(
    cycles: int, run: tuple[Any, Any], in_process: bytes, tmp_path: Path
) -> None:
    """Told the planned frame before the run, the process draws it ahead, and the file is the
    same; told a frame that is not the run's (it stopped early), it starts over, same file."""
    log, robot = run
    frame = _planned_frame(robot, log.m, cycles, 1e-3, "circle - exact")
    assert (frame == _frame_of(log, robot.parameter_names, "circle - exact")) == (cycles == 500)
    path = tmp_path / "told.png"
    with RunFigureProcess.launch() as figure:
        figure.prepare(frame)
        figure.submit(*run, path, "circle - exact")
        with pytest.raises(RRToolkitError, match="after submit"):
            figure.prepare(frame)
        figure.wait()
    assert path.read_bytes() == in_process


def test_a_process_that_died_leaves_the_drawing_to_the_caller(
    run: tuple[Any, Any], in_process: bytes, tmp_path: Path
) -> None:
    path = tmp_path / "fallback.png"
    with RunFigureProcess.launch() as figure:
        figure._process.kill()
        figure._process.wait()
        figure.submit(*run, path, "circle - exact")
        figure.wait()
    assert path.read_bytes() == in_process


def test_no_temporary_folder_leaves_the_drawing_to_the_caller(
    run: tuple[Any, Any], in_process: bytes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def refuse(**_: Any) -> str:
        raise PermissionError(13, "Permission denied", "/tmp")

    path = tmp_path / "fallback.png"
    with RunFigureProcess.launch() as figure:
        monkeypatch.setattr(figure_process.tempfile, "mkdtemp", refuse)
        figure.submit(*run, path, "circle - exact")
        figure.wait()
    assert path.read_bytes() == in_process


def test_a_drawing_error_is_reported_with_its_reason(run: tuple[Any, Any], tmp_path: Path) -> None:
    with RunFigureProcess.launch() as figure:
        figure.submit(*run, tmp_path / "figure.nosuchformat", "")
        with pytest.raises(RRToolkitError, match="figure could not be drawn.*nosuchformat"):
            figure.wait()
    assert not (tmp_path / "figure.nosuchformat").exists()


def test_ctrl_c_is_left_to_the_parent() -> None:
    """A terminal's SIGINT reaches the whole process group: the figure process ignores it
    (no traceback of its own) and is ended by the parent's way out."""
    import signal
    import time

    with RunFigureProcess.launch() as figure:
        time.sleep(0.5)  # past the boot's first lines
        figure._process.send_signal(signal.SIGINT)
        time.sleep(0.3)
        assert figure._process.poll() is None
    assert figure._process.poll() is not None


def test_close_ends_a_process_that_was_given_nothing() -> None:
    figure = RunFigureProcess.launch()
    with figure:
        pass
    assert figure._process.poll() is not None


def test_out_of_order_calls_and_an_empty_log_are_refused(
    run: tuple[Any, Any], tmp_path: Path
) -> None:
    log, robot = run
    with RunFigureProcess.launch() as figure:
        with pytest.raises(RRToolkitError, match="before submit"):
            figure.wait()
        with pytest.raises(InvalidInputError, match="no cycles"):
            figure.submit(_empty(log), robot, tmp_path / "a.png")
        figure.submit(log, robot, tmp_path / "a.png")
        with pytest.raises(RRToolkitError, match="already been given"):
            figure.submit(log, robot, tmp_path / "b.png")
        figure.wait()


def _empty(log: Any) -> Any:
    """``log`` with no cycle (a run stopped before its first)."""
    empty = pickle.loads(pickle.dumps(log))
    empty.cycles = 0
    return empty.trimmed()


def test_start_draws_in_process_on_one_core_or_when_switched_off(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(figure_process, "_cores", lambda: 1)
    assert RunFigureProcess.start() is None
    monkeypatch.setattr(figure_process, "_cores", lambda: 2)
    monkeypatch.setenv(PROCESS_SWITCH, "0")
    assert RunFigureProcess.start() is None
    monkeypatch.delenv(PROCESS_SWITCH)
    figure = RunFigureProcess.start()
    assert figure is not None
    figure.close()


def test_the_process_side_answers_one_line(
    run: tuple[Any, Any], in_process: bytes, tmp_path: Path
) -> None:
    """:func:`figure_process.main` in this process: ``ok`` and the file; nothing read: exit."""
    log, robot = run
    data = tmp_path / "run.pickle"
    path = tmp_path / "main.png"
    data.write_bytes(
        pickle.dumps((_run_data(log), *_robot_inputs(log, robot), str(path), "circle - exact"))
    )
    out = io.StringIO()
    assert figure_process.main(io.StringIO(f"{data}\n"), out) == 0
    assert out.getvalue() == "ok\n"
    assert path.read_bytes() == in_process
    out = io.StringIO()
    assert figure_process.main(io.StringIO(""), out) == 0
    assert out.getvalue() == ""
    out = io.StringIO()  # a frame line it cannot read: the error is the answer
    assert figure_process.main(io.StringIO(f"frame {{not json\n{data}\n"), out) == 1
    assert out.getvalue().startswith("error: JSONDecodeError")


def test_a_failed_warm_up_is_answered_as_an_error_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken() -> None:
        raise ImportError("matplotlib is broken here")

    monkeypatch.setattr(figure_process, "_warm_up", broken)
    out = io.StringIO()
    assert figure_process.main(io.StringIO(f"{tmp_path / 'run.pickle'}\n"), out) == 1
    assert out.getvalue() == "error: ImportError: matplotlib is broken here\n"
    out = io.StringIO()
    assert figure_process.main(io.StringIO(""), out) == 0  # not asked: nothing to say
    assert out.getvalue() == ""


def test_the_suffixes_known_without_matplotlib_are_matplotlib_formats() -> None:
    from matplotlib.backend_bases import FigureCanvasBase

    formats = {f".{ext}" for ext in FigureCanvasBase.get_supported_filetypes()}
    assert set(FIGURE_SUFFIXES) <= formats


@pytest.mark.parametrize("switch", ["1", "0"], ids=["figure process", "in process"])
def test_simulate_plot_writes_the_figure_either_way(
    switch: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rr_toolkit.cli import main

    monkeypatch.setenv(PROCESS_SWITCH, switch)
    figure, table = tmp_path / "run.png", tmp_path / "run.csv"
    argv = ["simulate", "--duration", "0.05", "--out", str(table), "--plot", str(figure)]
    assert main(argv) == 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert table.read_text().count("\n") == 51  # the header and 50 cycles
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.csv.meta.json", "run.png"]


def test_a_format_beyond_the_known_suffixes_asks_the_installed_matplotlib(tmp_path: Path) -> None:
    from matplotlib.backend_bases import FigureCanvasBase

    from rr_toolkit.cli import main

    extra = sorted(
        set(FigureCanvasBase.get_supported_filetypes()) - {s[1:] for s in FIGURE_SUFFIXES}
    )
    if not extra:
        pytest.skip("this matplotlib writes only the known formats")
    figure = tmp_path / f"run.{extra[0]}"
    assert main(["simulate", "--duration", "0.05", "--plot", str(figure)]) == 0
    assert figure.stat().st_size > 0


# ------------------------------------------------------------- started ahead of the parser
@pytest.fixture
def launched(monkeypatch: pytest.MonkeyPatch) -> list[RunFigureProcess]:
    """Every figure process launched during the test, in order (switch on, two cores)."""
    monkeypatch.delenv(PROCESS_SWITCH, raising=False)
    monkeypatch.setattr(figure_process, "_cores", lambda: 2)
    made: list[RunFigureProcess] = []
    launch = RunFigureProcess.launch.__func__  # type: ignore[attr-defined]

    def recording(cls: type[RunFigureProcess]) -> RunFigureProcess:
        made.append(launch(cls))
        return made[-1]

    monkeypatch.setattr(RunFigureProcess, "launch", classmethod(recording))
    return made


def test_a_process_started_ahead_is_taken_once_and_ended_after(
    launched: list[RunFigureProcess],
) -> None:
    with figure_process.started_ahead():
        assert len(launched) == 1
        taken = RunFigureProcess.start()
        assert taken is launched[0]
        again = RunFigureProcess.start()  # a second start() starts its own
        assert again is not None and again is not taken
        again.close()
    assert taken._process.poll() is not None
    assert figure_process._ahead == []


def test_a_process_started_ahead_and_never_taken_is_ended(
    launched: list[RunFigureProcess],
) -> None:
    with figure_process.started_ahead():
        pass
    with figure_process.started_ahead(wanted=False):
        pass
    assert len(launched) == 1
    assert launched[0]._process.poll() is not None
    assert figure_process._ahead == []


def test_the_command_line_starts_the_figure_process_before_parsing(
    launched: list[RunFigureProcess], tmp_path: Path
) -> None:
    """``simulate --plot`` uses the process started before its parser ran; refused arguments
    end it; a command line without ``--plot`` starts none."""
    from rr_toolkit.cli import main

    figure = tmp_path / "run.png"
    assert main(["simulate", "--duration", "0.05", f"--plot={figure}"]) == 0
    assert len(launched) == 1 and figure.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit) as refused:
        main(["simulate", "--no-such-flag", "--plot", str(tmp_path / "b.png")])
    assert refused.value.code == 2
    assert main(["simulate", "--duration", "-3", "--plot", str(tmp_path / "c.png")]) == 2
    assert len(launched) == 3
    assert all(figure._process.poll() is not None for figure in launched)
    assert main(["simulate", "--duration", "0.05"]) == 0
    assert len(launched) == 3


def test_pgf_without_latex_is_refused_before_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    from rr_toolkit import cli

    monkeypatch.setattr(shutil, "which", lambda name: None)  # no LaTeX on PATH
    assert cli.main(["simulate", "--duration", "0.05", "--plot", str(tmp_path / "a.pgf")]) == 2
    err = capsys.readouterr().err
    assert "through LaTeX" in err and "xelatex, lualatex, pdflatex" in err
    assert list(tmp_path.iterdir()) == []
