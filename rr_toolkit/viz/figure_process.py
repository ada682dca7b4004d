"""A run's figure drawn by a second process, started before the run (``simulate --plot``).

A run figure's cost is mostly fixed: importing matplotlib (about 0.3 s) and building and
drawing its 11 panels (about 0.35 s), whatever the run's length.  :class:`RunFigureProcess`
starts a second Python process when the run starts; it imports matplotlib, builds the panels
and draws the figure's frame while the parent simulates, then draws the run's values from the
log the parent hands it, while the parent writes its CSV.  On two free cores the wait this
leaves is the values' drawing (about 0.15 s) minus the CSV's writing;
``studies/bench_plot.py`` measures it, wall and CPU time.
The command line starts the process before it even parses its arguments
(:func:`started_ahead`), so that matplotlib's import overlaps with the parent's own imports.

On a machine that gives this process one core, the second process could only compete with the
run: :meth:`RunFigureProcess.start` returns ``None`` there (and when
``RR_TOOLKIT_PLOT_PROCESS=0`` is set), and the caller draws in its own process with
:func:`rr_toolkit.viz.run_figure.plot_run`.  Both ways write the same file, byte for byte.

The protocol: the parent may first send the run's frame, known before the run (its time axis,
legends, titles: :func:`rr_toolkit.viz.run_figure._planned_frame`), as a line ``frame <JSON>``; the
process draws it while the run goes on.  Then the parent pickles ``(the log's arrays, arm
poses, parameter names, path, title)`` into a temporary file and writes that file's name as
one line to the process's standard input; the process answers one line on its standard
output, ``ok`` or ``error: <reason>``.  A process that finds its input closed without a line
(the parent gave up) exits at once.  The process imports the run figure's modules of the
parent's copy of the toolkit (the folder this module is in), whatever its ``sys.path`` holds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from rr_toolkit.core.errors import RRToolkitError

__all__ = ["PROCESS_SWITCH", "RunFigureProcess", "main", "started_ahead"]

#: Environment variable that turns the second process off when set to ``0``.
PROCESS_SWITCH = "RR_TOOLKIT_PLOT_PROCESS"
_OK = "ok"
#: How the line that gives the run's frame (:meth:`RunFigureProcess.prepare`) starts.
_FRAME = "frame "
#: The process's start: the package as a bare module over this folder, so that the process
#: imports the parent's copy of the figure modules and nothing else of the toolkit; then
#: :func:`main`.
_BOOT = """\
import os, signal, sys, types
signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it ends us
package = types.ModuleType("rr_toolkit")
package.__path__ = [{folder!r}]
sys.modules["rr_toolkit"] = package
from rr_toolkit.viz.figure_process import main
code = main()
sys.stdout.flush()
os._exit(code)  # the answer is out: skip the teardown of matplotlib's objects (0.1 s)
"""


#: The process :func:`started_ahead` started, until :meth:`RunFigureProcess.start` takes it.
_ahead: list[RunFigureProcess] = []


@contextlib.contextmanager
def started_ahead(wanted: bool = True) -> Iterator[None]:
    """Start the figure process now (if ``wanted``) for the first ``start()`` inside to take.

    The command line calls this before it builds its parser, when ``--plot`` is on the command
    line: the parser's imports (Pinocchio, the scenarios, the solvers: 0.2 s) overlap with the
    process's import of matplotlib.  A process no ``start()`` took (the arguments were refused,
    the run failed before its figure) is ended on the way out, as is one taken and left.
    """
    if not wanted or _ahead:
        yield
        return
    figure = RunFigureProcess.start()
    if figure is None:
        yield
        return
    _ahead.append(figure)
    try:
        yield
    finally:
        if figure in _ahead:
            _ahead.remove(figure)
        figure.close()


def _cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class RunFigureProcess:
    """A second process drawing one run's figure (:func:`~rr_toolkit.viz.run_figure.plot_run`).

    Use::

        figure = RunFigureProcess.start()      # before the run: it imports meanwhile
        ...                                    # the run
        if figure is None:
            plot_run(log, robot, path, title)
        else:
            with figure:                       # the process is ended on the way out
                figure.submit(log, robot, path, title)
                ...                            # other output, drawn beside it
                figure.wait()                  # the file is written when this returns
    """

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self._process = process
        self._folder: str | None = None
        self._submitted: tuple[Any, ...] | None = None

    @classmethod
    def start(cls) -> RunFigureProcess | None:
        """:meth:`launch` where it pays, else ``None``.

        ``None`` on one core, when switched off (:data:`PROCESS_SWITCH`), or when no process
        can be started: the caller then draws in its own process.  Inside
        :func:`started_ahead`, the process started there (once).
        """
        if _ahead:
            return _ahead.pop()
        if os.environ.get(PROCESS_SWITCH, "").strip() == "0" or _cores() < 2:
            return None
        try:
            return cls.launch()
        except OSError:
            return None

    @classmethod
    def launch(cls) -> RunFigureProcess:
        """Start the process whatever the machine (:meth:`start` decides whether to)."""
        boot = _BOOT.format(folder=str(Path(__file__).resolve().parent))
        process = subprocess.Popen(
            [sys.executable, "-c", boot], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        return cls(process)

    def prepare(self, frame: Any) -> None:
        """Tell the process the run's frame: it draws the time axes, legends and titles.

        The frame is known before the run (:func:`rr_toolkit.viz.run_figure._planned_frame`), and
        the process draws it while the run goes on.  Optional, once, before :meth:`submit`.
        A frame that turns out not to be the run's (a run that stopped early) costs the
        process a second start, not a wrong figure.
        """
        if self._submitted is not None:
            raise RRToolkitError("prepare() after submit(): the process is drawing already")
        try:
            stdin = self._process.stdin
            assert stdin is not None
            stdin.write(f"{_FRAME}{json.dumps(dataclasses.asdict(frame))}\n")
            stdin.flush()
        except OSError:  # the process has died: submit() and wait() draw here
            self._process.kill()

    def submit(self, log: Any, robot: Any, path: str | Path, title: str = "") -> None:
        """Hand the process the run: it draws ``plot_run(log, robot, path, title)``."""
        from rr_toolkit.viz.run_figure import _robot_inputs, _run_data

        if self._submitted is not None:
            raise RRToolkitError("this figure process has already been given its run")
        arm, names = _robot_inputs(log, robot)
        self._submitted = (_run_data(log), arm, names, str(path), title)
        try:
            self._folder = tempfile.mkdtemp(prefix="rr-toolkit-figure-")
            data = Path(self._folder) / "run.pickle"
            with data.open("wb") as handle:
                pickle.dump(self._submitted, handle, protocol=pickle.HIGHEST_PROTOCOL)
            stdin = self._process.stdin
            assert stdin is not None
            stdin.write(f"{data}\n")
            stdin.close()
        except OSError:  # no temporary file, or the process has died: wait() draws here
            self._process.kill()

    def wait(self) -> None:
        """Wait for the file; raise :class:`RRToolkitError` with the reason if it failed.

        A process that died without an answer (killed, out of memory) is not an answer about
        the figure: the figure is then drawn in this process.
        """
        if self._submitted is None:
            raise RRToolkitError("wait() before submit(): the figure process has no run")
        try:
            answer = self._finish()
        finally:
            self._remove_folder()
        answer = answer.strip().splitlines()[-1] if answer.strip() else ""
        if answer == _OK:
            return
        if answer.startswith("error: "):
            reason = answer[len("error: ") :]
            if reason.split(":", 1)[0] in _WRITE_ERRORS:  # a full disk...: the file is at fault
                from rr_toolkit.core.outputs import OutputWriteError

                raise OutputWriteError(f"the figure could not be written: {reason}")
            raise RRToolkitError(f"the figure could not be drawn: {reason}")
        from rr_toolkit.viz.run_figure import _draw_run

        _draw_run(*self._submitted)

    def close(self) -> None:
        """End the process if it still runs (nothing submitted, or an error on the way)."""
        if self._process.poll() is None:
            self._process.kill()
        self._finish()
        self._remove_folder()

    def _finish(self) -> str:
        """The process's answer, once it has exited (its pipes closed)."""
        process = self._process
        if process.stdin is not None and not process.stdin.closed:
            try:
                process.stdin.close()
            except OSError:
                pass
        answer = ""
        if process.stdout is not None and not process.stdout.closed:
            answer = process.stdout.read()
            process.stdout.close()
        process.wait()
        return answer

    def _remove_folder(self) -> None:
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None

    def __enter__(self) -> RunFigureProcess:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def _warm_up() -> None:
    """Import what a run figure needs: matplotlib, its Agg canvas and the 3-D axes.

    (The frame's drawing, :func:`_prepared`, then loads the fonts: a small figure drawn here
    to load them beforehand only added its own 0.04 s.)
    """
    from rr_toolkit.viz.figure_style import import_matplotlib

    import_matplotlib()
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import mpl_toolkits.mplot3d  # noqa: F401


def _prepared(built: Any, text: str) -> Any:
    """The built panels with the frame that ``text`` (JSON) gives drawn."""
    from rr_toolkit.viz.run_figure import _prepare, _RunFrame

    fields: dict[str, Any] = {
        key: tuple(value) if isinstance(value, list) else value
        for key, value in json.loads(text).items()
    }
    return _prepare(built, _RunFrame(**fields))


#: The figure process's answers (``error: TYPE: ...``) that say the file could not be written.
_WRITE_ERRORS = frozenset(
    cls.__name__ for cls in (OSError, PermissionError, FileNotFoundError, IsADirectoryError)
)


def main(stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> int:
    """The process's side: warm up and build the panels, read the run's file, draw, answer.

    Any failure, the warm-up's included (a broken matplotlib), is answered as one ``error:``
    line once the run's file name is read, never as a traceback of this process's own.
    """
    stdin = sys.stdin if stdin is None else stdin
    stdout = sys.stdout if stdout is None else stdout
    ready: Any = None
    failure: Exception | None = None
    try:
        from rr_toolkit.viz.run_figure import run_axes

        _warm_up()
        ready = run_axes()  # the panels without data, ready before the run ends
    except Exception as exc:  # noqa: BLE001 - reported when the parent asks for its figure
        failure = exc
    name = stdin.readline()
    if name.startswith(_FRAME):
        if failure is None:
            try:
                ready = _prepared(ready, name[len(_FRAME) :])
            except Exception as exc:  # noqa: BLE001 - as above
                failure = exc
        name = stdin.readline()
    name = name.strip()
    if not name:
        return 0  # the parent closed the pipe without a run
    try:
        if failure is not None:
            raise failure
        from rr_toolkit.viz.run_figure import _draw_run

        with open(name, "rb") as handle:
            log, arm, names, path, title = pickle.load(handle)
        _draw_run(log, arm, names, path, title, ready)
    except Exception as exc:  # noqa: BLE001 - the reason goes back to the parent
        print(f"error: {type(exc).__name__}: {exc}".replace("\n", " "), file=stdout, flush=True)
        return 1
    print(_OK, file=stdout, flush=True)
    return 0
