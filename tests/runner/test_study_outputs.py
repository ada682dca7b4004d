"""Issue 23 (kinds 1, 2, 4, 5, 6, 7): a study never harms a file that is not its own.

The lock is opened without following links and never rewrites a file that is not a lock; every
destination (CSV, report, figure, folders) is checked before the first configuration runs; a
row that cannot be written leaves the previous rows byte for byte; ``--workers`` and
``--scheduler`` are bounded and checked first; ``--resume`` refuses a duplicated row and a row
whose columns contradict its run key; the progress bar shows only on a terminal.

Toy sweeps run in this process (``workers = 1``) unless a case needs worker processes.
"""

from __future__ import annotations

import dataclasses
import errno
import os
import signal
import stat
import types
from pathlib import Path
from typing import Any

import pytest

from rr_toolkit import runner
from rr_toolkit.core.outputs import OutputWriteError
from rr_toolkit.runner import results_file
from rr_toolkit.runner.exit_status import (
    EXIT_ALL_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    EXIT_WRITE_FAILED,
    UsageError,
)
from rr_toolkit.runner.flags import study_parser
from rr_toolkit.runner.study import run_study, study_main
from rr_toolkit.runner.study_files import LOCK_NAME, RECORD_NAME
from rr_toolkit.runner.sweep import RunRow, Sweep, run_sweep

PRECIOUS = b"the user's own file: every byte must stay\n"
#: Configurations the toy function ran in this process (cleared by the fixture).
RAN: list[int] = []


@dataclasses.dataclass(frozen=True)
class Config:
    """A toy configuration: the key is built from both fields."""

    x: int
    label: str


@dataclasses.dataclass(frozen=True, kw_only=True)
class Row(Config, RunRow):
    """A toy row: the configuration's columns, then a measurement and the worker's pid."""

    y: float
    pid: int


CONFIGS = [Config(i, f"l{i}") for i in range(4)]


def run_key(config: Config) -> str:
    return f"x={config.x}/{config.label}"


def compute(config: Config) -> Row:
    RAN.append(config.x)
    return runner.config_row(Row, config, status="ok", y=config.x / 2, pid=os.getpid())


def error_row(config: Config, key: str, message: str) -> Row:
    return runner.empty_row(Row, key, message, config, pid=0)


def toy(configs: list[Config] = CONFIGS) -> Sweep:
    return Sweep(compute, configs, run_key, Row, error_row, name="toy")


@pytest.fixture(autouse=True)
def _nothing_ran_yet() -> None:
    RAN.clear()


class Args:
    """What a study's parser gives :func:`run_study` (the shared flags)."""

    def __init__(self, out: Path, **flags: Any) -> None:
        self.out = out
        self.workers, self.scheduler, self.no_progress = 1, None, True
        self.resume, self.overwrite = False, False
        vars(self).update(flags)


def write_report(results: Path, rows: list[dict[str, str]]) -> Path:
    report = results.with_suffix(".md")
    runner.study_files.check_private_file(report, "report")  # the runner checked it already
    with open(report, "w", encoding="utf-8") as handle:
        handle.write(f"{len(rows)} rows\n")
    return report


def plot(results: Path, rows: list[dict[str, str]]) -> None:
    results.with_suffix(".png").write_bytes(b"\x89PNG not really\n")


def study(out: Path, **flags: Any) -> int:
    return run_study(toy(), Args(out, **flags), write_report, plot)


def _one_line(capsys: pytest.CaptureFixture[str], *words: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    return err


# ------------------------------------------------------------------------------ the lock
def _user_file(tmp_path: Path) -> Path:
    user = tmp_path / "user.txt"
    user.write_bytes(PRECIOUS)
    return user


@pytest.mark.parametrize(
    ("make", "named"),
    [
        (lambda lock, user: lock.symlink_to(user), "symbolic link"),
        (lambda lock, user: lock.symlink_to(user.parent / "missing"), "symbolic link"),
        (lambda lock, user: os.link(user, lock), "hard link"),
        (lambda lock, user: lock.mkdir(), "is a folder"),
        (lambda lock, user: os.mkfifo(lock), "a FIFO"),
        (lambda lock, user: lock.write_bytes(b"notes of mine\n"), "something else than"),
        (lambda lock, user: lock.write_bytes(b"1234" * 10), "something else than"),
    ],
    ids=["symlink", "dangling symlink", "hard link", "folder", "fifo", "text", "long digits"],
)
def test_a_lock_that_is_not_the_toolkits_is_refused_and_left_as_it_was(
    tmp_path: Path, make: Any, named: str
) -> None:
    user = _user_file(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    lock = out / LOCK_NAME
    make(lock, user)
    before = os.lstat(lock)
    content = lock.read_bytes() if stat.S_ISREG(before.st_mode) and not lock.is_symlink() else b""
    with pytest.raises(UsageError, match=named):
        run_sweep(toy(), out / "toy.csv", progress=False)
    assert user.read_bytes() == PRECIOUS
    assert not (tmp_path / "missing").exists()  # a dangling link's target is not created
    after = os.lstat(lock)
    assert (after.st_ino, after.st_mode, after.st_mtime_ns) == (
        before.st_ino,
        before.st_mode,
        before.st_mtime_ns,
    )
    if content:
        assert lock.read_bytes() == content
    assert RAN == [] and not (out / "toy.csv").exists()


@pytest.mark.parametrize("stale", [b"", b"12345\n", b"99"])
def test_a_lock_left_by_an_earlier_run_is_taken_and_names_this_process(
    tmp_path: Path, stale: bytes
) -> None:
    (tmp_path / LOCK_NAME).write_bytes(stale)
    run_sweep(toy(), tmp_path / "toy.csv", progress=False)
    assert (tmp_path / LOCK_NAME).read_bytes() == f"{os.getpid()}\n".encode()


# ------------------------------------------------------------------------ the destinations
def _special(kind: str, path: Path, tmp_path: Path) -> None:
    if kind == "folder":
        path.mkdir()
    elif kind == "device":
        path.symlink_to("/dev/null")
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "symlink to a user file":
        path.symlink_to(_user_file(tmp_path))
    elif kind == "hard link to a user file":
        os.link(_user_file(tmp_path), path)


KINDS = ["folder", "device", "fifo", "symlink to a user file", "hard link to a user file"]


@pytest.mark.parametrize("name", ["toy.md", "toy.png", "toy.csv"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("overwrite", [False, True], ids=["", "--overwrite"])
def test_a_destination_that_is_no_file_of_the_study_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, kind: str, overwrite: bool
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    _special(kind, out / name, tmp_path)
    assert study(out, overwrite=overwrite) == EXIT_USAGE
    _one_line(capsys, str(out / name))
    assert RAN == []  # found before the first configuration, not after the rows
    if (tmp_path / "user.txt").exists():
        assert (tmp_path / "user.txt").read_bytes() == PRECIOUS


def test_a_file_the_study_did_not_write_is_replaced_only_with_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "toy.png").write_bytes(PRECIOUS)
    assert study(tmp_path) == EXIT_USAGE
    _one_line(capsys, "toy.png", "was not written by this study", "--overwrite")
    assert (tmp_path / "toy.png").read_bytes() == PRECIOUS and RAN == []
    assert study(tmp_path, overwrite=True) == EXIT_OK
    assert (tmp_path / "toy.png").read_bytes() != PRECIOUS
    # Written by the study now: a resume may replace it, a plain rerun stops at the CSV.
    assert study(tmp_path, resume=True) == EXIT_OK
    capsys.readouterr()
    assert study(tmp_path) == EXIT_USAGE
    _one_line(capsys, "--resume")


def test_a_report_replaced_by_the_user_after_the_run_is_no_longer_the_studys(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert study(tmp_path) == EXIT_OK
    (tmp_path / "toy.md").unlink()
    (tmp_path / "toy.md").write_bytes(PRECIOUS)  # a new file of the user's under the name
    assert study(tmp_path, resume=True) == EXIT_USAGE
    _one_line(capsys, "toy.md", "was not written by this study")
    assert (tmp_path / "toy.md").read_bytes() == PRECIOUS


def test_a_folder_destination_is_checked_inside_and_must_be_the_studys(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep, names = toy(), ("toy.md", "runs/")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "runs").symlink_to(elsewhere)
    with pytest.raises(UsageError, match="runs is a symbolic link"):
        runner.open_output(out, sweep, outputs=names)
    (out / "runs").unlink()
    (out / "runs").mkdir()  # a folder of the user's
    with pytest.raises(UsageError, match="was not written by this study"):
        runner.open_output(out, sweep, outputs=names)
    with runner.open_output(out, sweep, overwrite=True, outputs=names):
        pass  # now recorded as the study's
    (out / "runs" / "a.csv").symlink_to(_user_file(tmp_path))
    with pytest.raises(UsageError, match="a.csv is a symbolic link"):
        runner.open_output(out, sweep, outputs=names)
    (out / "runs" / "a.csv").unlink()
    with runner.open_output(out, sweep, outputs=names) as output:
        assert output.folder == out
    fresh = tmp_path / "fresh"
    with runner.open_output(fresh, sweep, outputs=names):
        assert (fresh / "runs").is_dir()  # created (and recorded) before any configuration


@pytest.mark.parametrize(
    "content", [b"not json", b"[1, 2]", b'{"toy": {"toy.md": "x"}}'], ids=["text", "list", "shape"]
)
def test_a_record_that_is_not_the_toolkits_is_refused(tmp_path: Path, content: bytes) -> None:
    (tmp_path / RECORD_NAME).write_bytes(content)
    with pytest.raises(UsageError, match="is not the toolkit's record"):
        runner.open_output(tmp_path, toy(), outputs=("toy.md",))
    assert (tmp_path / RECORD_NAME).read_bytes() == content


def test_a_record_that_is_a_link_is_refused(tmp_path: Path) -> None:
    (tmp_path / RECORD_NAME).symlink_to(_user_file(tmp_path))
    with pytest.raises(UsageError, match="is a symbolic link"):
        runner.open_output(tmp_path, toy(), outputs=("toy.md",))
    assert (tmp_path / "user.txt").read_bytes() == PRECIOUS


def test_a_destination_that_turns_into_a_link_during_the_run_is_not_written_through(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    user = _user_file(tmp_path)

    def sneaky(results: Path, rows: list[dict[str, str]]) -> Path:
        raise AssertionError("the report writer must not run")

    def plant_then_run(config: Config) -> Row:
        if not (tmp_path / "toy.md").is_symlink():
            (tmp_path / "toy.md").symlink_to(user)
        return compute(config)

    sweep = Sweep(plant_then_run, CONFIGS, run_key, Row, error_row, name="toy")
    code = study_main(
        study_parser("toy", "", str(tmp_path)),
        ["--out", str(tmp_path), "--no-progress"],
        lambda args: run_study(sweep, args, sneaky, plot),
    )
    assert code == EXIT_WRITE_FAILED
    _one_line(capsys, "toy.md is a symbolic link", "--resume")
    assert user.read_bytes() == PRECIOUS
    assert len(runner.read_rows(tmp_path / "toy.csv")) == len(CONFIGS)  # the rows are kept


# ------------------------------------------------------------------------- a full disk
class _FullDisk:
    """``os`` as the results file sees it: ``write`` fails once ``budget`` bytes are written."""

    def __init__(self, budget: int, code: int = errno.ENOSPC) -> None:
        self.budget, self.code = budget, code

    def __getattr__(self, name: str) -> Any:
        return getattr(os, name)

    def write(self, fd: int, data: bytes) -> int:
        if len(data) > self.budget:
            written = os.write(fd, data[: self.budget]) if self.budget else 0
            self.budget = 0
            if written:
                return written  # a partial write first, as a filling disk gives
            raise OSError(self.code, os.strerror(self.code))
        self.budget -= len(data)
        return os.write(fd, data)


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT, errno.EIO])
@pytest.mark.parametrize("budget", [0, 10, 40])
def test_a_full_disk_while_writing_a_row_is_one_line_and_the_rows_before_stay(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    code: int,
    budget: int,
) -> None:
    assert study(tmp_path, overwrite=True) == EXIT_OK
    results = tmp_path / "toy.csv"
    full = results.read_bytes()
    lines = full.splitlines(keepends=True)
    results.write_bytes(b"".join(lines[:2]))  # header + the first configuration's row
    before = results.read_bytes()
    capsys.readouterr()
    monkeypatch.setattr(results_file, "os", _FullDisk(budget, code))
    parser = study_parser("toy", "", str(tmp_path))
    argv = ["--out", str(tmp_path), "--no-progress", "--resume"]
    assert study_main(parser, argv, lambda args: study(tmp_path, resume=True)) == EXIT_WRITE_FAILED
    _one_line(capsys, "cannot write a row", os.strerror(code), "--resume")
    kept = results.read_bytes()
    assert kept.startswith(before) and kept.endswith(b"\n")
    assert full.startswith(kept)  # whole rows only: nothing partial, nothing foreign
    monkeypatch.undo()
    assert study(tmp_path, resume=True) == EXIT_OK  # and the study resumes once there is room
    assert results.read_bytes().count(b"\n") == len(lines)


class _InterruptedWrite(_FullDisk):
    """``os.write`` writes part of a row, then a Ctrl-C lands before the rest."""

    def write(self, fd: int, data: bytes) -> int:
        if len(data) > self.budget:
            os.write(fd, data[: max(1, len(data) // 2)])
            raise KeyboardInterrupt
        return super().write(fd, data)


def test_a_stop_signal_between_two_partial_writes_leaves_whole_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert study(tmp_path) == EXIT_OK
    results = tmp_path / "toy.csv"
    lines = results.read_bytes().splitlines(keepends=True)
    results.write_bytes(b"".join(lines[:2]))
    capsys.readouterr()
    monkeypatch.setattr(results_file, "os", _InterruptedWrite(len(lines[2])))  # one more row, then
    parser = study_parser("toy", "", str(tmp_path))
    argv = ["--out", str(tmp_path), "--no-progress", "--resume"]
    assert study_main(parser, argv, lambda args: study(tmp_path, resume=True)) == 130
    _one_line(capsys, "stopped by SIGINT", "--resume")
    assert results.read_bytes() == b"".join(lines[:3])  # the half row was cut back


@pytest.mark.parametrize("raised", ["OSError", "OutputWriteError"])
def test_a_full_disk_while_writing_the_report_keeps_the_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], raised: str
) -> None:
    def full(results: Path, rows: list[dict[str, str]]) -> Path:
        report = results.with_suffix(".md")
        if raised == "OutputWriteError":  # what rr_toolkit.core.outputs' atomic writers raise
            raise OutputWriteError(f"{report}: cannot be written (No space left on device)")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(report))

    parser = study_parser("toy", "", str(tmp_path))
    body = lambda args: run_study(toy(), args, full, plot)  # noqa: E731
    assert study_main(parser, ["--out", str(tmp_path), "--no-progress"], body) == EXIT_WRITE_FAILED
    _one_line(capsys, "No space left on device", "toy.md", "--resume")
    assert len(runner.read_rows(tmp_path / "toy.csv")) == len(CONFIGS)


# ---------------------------------------------------------------- workers and the scheduler
def test_workers_are_capped_at_the_cores_and_the_configurations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cores = len(os.sched_getaffinity(0))
    rows = run_sweep(toy(), tmp_path / "toy.csv", progress=False, workers=64)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--workers 64 capped at {cores}" in err
    pids = {r["pid"] for r in rows}
    assert len(rows) == len(CONFIGS) and str(os.getpid()) not in pids
    assert len(pids) <= min(cores, len(CONFIGS))
    rows = run_sweep(toy(CONFIGS[:1]), tmp_path / "one.csv", progress=False, workers=cores)
    assert capsys.readouterr().err == ""
    assert [r["pid"] for r in rows] == [str(os.getpid())]  # one configuration: no pool at all


@pytest.mark.parametrize(
    ("address", "named"),
    [
        ("not a url", "is not a scheduler address"),
        ("127.0.0.1:8786", "is not a scheduler address"),
        ("nosuch://h:1", "is not a scheduler address"),
        ("tcp://127.0.0.1:9", "no Dask scheduler could be reached"),
        ("inproc://nowhere", "no Dask scheduler could be reached"),
    ],
)
def test_a_bad_or_unreachable_scheduler_is_refused_before_the_results_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], address: str, named: str
) -> None:
    pytest.importorskip("distributed", reason="--scheduler needs Dask distributed")
    parser = study_parser("toy", "", str(tmp_path))
    argv = ["--out", str(tmp_path), "--no-progress", "--scheduler", address]
    body = lambda args: run_study(toy(), args, write_report, plot)  # noqa: E731
    assert study_main(parser, argv, body) == EXIT_USAGE
    _one_line(capsys, named, "--scheduler")
    assert not (tmp_path / "toy.csv").exists() and RAN == []


def compute_or_die(config: Config) -> Row:
    """The worker running configuration 2 is killed (as the kernel's OOM killer would)."""
    if config.x == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return compute(config)


@pytest.mark.skipif(
    len(os.sched_getaffinity(0)) < 2, reason="one core: --workers 2 runs in this process"
)
def test_a_worker_killed_under_a_configuration_is_one_line_and_the_rows_stay(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = Sweep(compute_or_die, CONFIGS, run_key, Row, error_row, name="toy")
    parser = study_parser("toy", "", str(tmp_path))
    argv = ["--out", str(tmp_path), "--no-progress", "--workers", "2"]
    body = lambda args: run_study(sweep, args, write_report, plot)  # noqa: E731
    assert study_main(parser, argv, body) == EXIT_ALL_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert [line for line in err if "capped" not in line] == [err[-1]]  # one error line
    assert "a worker process died" in err[-1] and "--resume" in err[-1]
    rows = runner.read_rows(tmp_path / "toy.csv")
    assert "x=2/l2" not in {r["run_key"] for r in rows}
    with runner.open_output(tmp_path, toy(), resume=True) as output:
        assert output.done == {r["run_key"] for r in rows}  # what was written resumes


# ------------------------------------------------------------------------------ resume
def _complete(tmp_path: Path) -> tuple[Path, list[bytes]]:
    results = tmp_path / "toy.csv"
    run_sweep(toy(), results, progress=False)
    return results, results.read_bytes().splitlines(keepends=True)


def test_resume_refuses_a_duplicated_row_naming_the_line(tmp_path: Path) -> None:
    results, lines = _complete(tmp_path)
    content = b"".join([*lines[:3], lines[2], *lines[3:]])
    results.write_bytes(content)
    with pytest.raises(UsageError, match="line 4 is a copy of line 3.*left untouched"):
        run_sweep(toy(), results, progress=False, resume=True)
    assert results.read_bytes() == content


@pytest.mark.parametrize(
    ("column", "value"), [("x", b"7"), ("x", b"2"), ("label", b"l9"), ("x", b"one")]
)
def test_resume_refuses_a_row_whose_columns_contradict_its_run_key(
    tmp_path: Path, column: str, value: bytes
) -> None:
    results, lines = _complete(tmp_path)
    header = lines[0].decode().strip().split(",")
    cells = lines[1].rstrip(b"\n").split(b",")
    cells[header.index(column)] = value
    content = b"".join([lines[0], b",".join(cells) + b"\n", *lines[2:]])
    results.write_bytes(content)
    with pytest.raises(UsageError, match="line 2: .*left untouched"):
        run_sweep(toy(), results, progress=False, resume=True)
    assert results.read_bytes() == content


def test_resume_accepts_a_column_its_run_key_does_not_depend_on(tmp_path: Path) -> None:
    """A row may show a setting its run does not use, as long as its key stays the same."""

    def loose_key(config: Config) -> str:
        return f"x={config.x}"

    sweep = Sweep(compute, CONFIGS, loose_key, Row, error_row, name="toy")
    results = tmp_path / "toy.csv"
    run_sweep(sweep, results, progress=False)
    content = results.read_bytes().replace(b",l1,", b",other,")
    results.write_bytes(content)
    rows = run_sweep(sweep, results, progress=False, resume=True)
    assert len(rows) == len(CONFIGS) and RAN.count(1) == 1  # kept, not rerun


# ------------------------------------------------------------------------ progress bars
def test_the_progress_bar_shows_only_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("tqdm", reason="the progress bar needs tqdm")
    run_sweep(toy(), tmp_path / "a.csv", progress=True)
    assert capsys.readouterr().err == ""  # stderr captured: not a terminal, no bar
    import sys

    class Terminal(types.SimpleNamespace):
        def __init__(self) -> None:
            super().__init__(text="")

        def isatty(self) -> bool:
            return True

        def write(self, text: str) -> int:
            self.text += text
            return len(text)

        def flush(self) -> None:
            pass

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    run_sweep(toy(), tmp_path / "b.csv", progress=True)
    monkeypatch.undo()
    assert f"{len(CONFIGS)}/{len(CONFIGS)}" in terminal.text
