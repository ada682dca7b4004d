"""A study's results file: refused when it is not ours, never cut before it is checked, one
writer at a time, and a killed run resumed without a row lost or written twice.

The table cases are run through :func:`rr_toolkit.runner.sweep.run_sweep` (every study's
path); the kill and the race run a real study (``rnn_timescale --quick``) in subprocesses.
"""

from __future__ import annotations

import math
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rr_toolkit.studies import rnn_timescale
from study_runs import ToyRow

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.runner.exit_status import EXIT_ALL_FAILED, UsageError
from rr_toolkit.runner.results_file import read_rows
from rr_toolkit.runner.study import open_output, run_study
from rr_toolkit.runner.study_files import LOCK_NAME
from rr_toolkit.runner.sweep import Sweep, run_sweep
from rr_toolkit.viz.reporting import write_rows, write_text_atomic

Row = ToyRow


def compute(config: int) -> Row:
    return Row("", "ok", "", config, config / 2, config % 2 == 0, f"label {config}")


def fail(config: int) -> Row:
    raise ValueError(f"config {config} cannot run, by design")


def error_row(config: int, key: str, message: str) -> Row:
    return Row(key, "error", message, config, math.nan, False, "")


def toy(fn=compute) -> Sweep:
    return Sweep(fn, list(range(4)), lambda c: f"c{c}", Row, error_row, name="toy")


HEADER = b"run_key,status,message,x,y,flag,label\n"
GOOD = b"c0,ok,,0,0.0,True,label 0\n"
#: Files that are not results files of the toy study: --resume must leave each byte as it was.
NOT_OURS = {
    "unrelated csv": b"name,value\nalpha,1\nbeta,2\n",
    "random bytes": bytes((i * 7919 + 13) % 256 for i in range(2000)),
    "random bytes after our header": HEADER + bytes((i * 31) % 256 for i in range(300)),
    "utf-16 text": HEADER.decode().encode("utf-16"),
    "header only, no newline, not ours": b"name,value",
    "right header, garbage row": HEADER + GOOD + b"this is not a row\n",
    "right header, open quote": HEADER + GOOD + b'c1,ok,"never closed,1,0.5,False,x\n',
    "too many fields": HEADER + b"c0,ok,,0,0.0,True,label 0,extra\n",
    "too few fields": HEADER + b"c0,ok,,0\n",
    "no run_key": HEADER + b",ok,,0,0.0,True,label 0\n",
    "a run_key of another grid": HEADER + b"c99,ok,,0,0.0,True,label 0\n",
    "a run written twice": HEADER + GOOD + b"c1,ok,,1,0.5,False,label 1\n" + GOOD,
    "a number that is not one": HEADER + b"c0,ok,,0,zero,True,label 0\n",
    "a count that is not whole": HEADER + b"c0,ok,,0.5,0.0,True,label 0\n",
    "a flag that is not one": HEADER + b"c0,ok,,0,0.0,yes,label 0\n",
    "a blank line": HEADER + GOOD + b"\n" + b"c1,ok,,1,0.5,False,label 1\n",
    "a field spanning lines": HEADER + b'c0,ok,"two\nlines",0,0.0,True,label 0\n',
    "another study's header": b"run_key,status,message,x,y\nc0,ok,,0,0.0\n",
}


@pytest.mark.parametrize("content", list(NOT_OURS.values()), ids=list(NOT_OURS))
def test_resume_leaves_a_file_that_is_not_ours_byte_for_byte(
    tmp_path: Path, content: bytes
) -> None:
    out = tmp_path / "toy.csv"
    out.write_bytes(content)
    stamp = out.stat().st_mtime_ns
    with pytest.raises(UsageError, match="cannot resume .*left untouched"):
        run_sweep(toy(), out, progress=False, resume=True)
    assert out.read_bytes() == content
    assert out.stat().st_mtime_ns == stamp


@pytest.mark.parametrize("content", list(NOT_OURS.values())[:3], ids=list(NOT_OURS)[:3])
def test_without_resume_an_existing_file_is_left_alone(tmp_path: Path, content: bytes) -> None:
    out = tmp_path / "toy.csv"
    out.write_bytes(content)
    with pytest.raises(UsageError, match="--overwrite replaces them"):
        run_sweep(toy(), out, progress=False)
    assert out.read_bytes() == content


@pytest.mark.parametrize("content", [HEADER, HEADER[:-1], HEADER[:10]])
@pytest.mark.parametrize("resume", [False, True], ids=["plain rerun", "--resume"])
def test_a_file_holding_only_our_header_holds_no_results(
    tmp_path: Path, content: bytes, resume: bool
) -> None:
    """A study killed before its first row left its header (or part of it): nothing to lose,
    so a plain rerun starts afresh instead of refusing a file that "already holds results"."""
    out = tmp_path / "toy.csv"
    out.write_bytes(content)
    rows = run_sweep(toy(), out, progress=False, resume=resume)
    assert [r["run_key"] for r in rows] == ["c0", "c1", "c2", "c3"]
    assert out.read_bytes().startswith(HEADER + GOOD)
    other = tmp_path / "other.csv"
    other.write_bytes(b"run_key,status,message,x,y\n")  # a shorter header line: not ours
    with pytest.raises(UsageError, match="--overwrite replaces them"):
        run_sweep(toy(), other, progress=False)


def test_a_partial_last_line_is_repaired_only_after_the_rest_checks(tmp_path: Path) -> None:
    out = tmp_path / "toy.csv"
    out.write_bytes(HEADER + GOOD + b"c1,ok,,1,0.")  # a run killed while writing c1
    rows = run_sweep(toy(), out, progress=False, resume=True)
    assert [r["run_key"] for r in rows] == ["c0", "c1", "c2", "c3"]
    assert out.read_bytes().startswith(HEADER + GOOD + b"c1,ok,,1,0.5,False,label 1\n")


@pytest.mark.parametrize("resume", [False, True], ids=["plain run", "--resume"])
def test_a_results_file_that_is_a_link_is_refused_and_its_target_untouched(
    tmp_path: Path, resume: bool
) -> None:
    """A study never writes through a symbolic or a hard link (issue 23, kind 2)."""
    target = tmp_path / "elsewhere.csv"
    target.write_bytes(HEADER + GOOD)
    link = tmp_path / "toy.csv"
    link.symlink_to(target)
    with pytest.raises(UsageError, match="is a symbolic link"):
        run_sweep(toy(), link, progress=False, resume=resume, overwrite=not resume)
    link.unlink()
    os.link(target, link)
    with pytest.raises(UsageError, match="is a hard link"):
        run_sweep(toy(), link, progress=False, resume=resume, overwrite=not resume)
    assert target.read_bytes() == HEADER + GOOD


def test_a_results_path_that_is_a_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "toy.csv").mkdir()
    with pytest.raises(UsageError, match="not a regular file"):
        run_sweep(toy(), tmp_path / "toy.csv", progress=False, resume=True)


def test_a_study_in_which_every_configuration_failed_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    class Args:
        out = tmp_path
        workers, scheduler, resume, overwrite, no_progress = 1, None, False, False, True

    def report(results: Path, rows: list[dict[str, str]]) -> Path:
        return results

    assert run_study(toy(fail), Args(), report, lambda results, rows: None) == EXIT_ALL_FAILED
    assert "every configuration failed" in capsys.readouterr().err
    assert {r["status"] for r in read_rows(tmp_path / "toy.csv")} == {"error"}


# ------------------------------------------------------------- a real study, killed and raced
#: Long enough (≈ 0.5 s a run) that the first racer still holds the lock when the second starts.
DURATION_S = 2.0
QUICK = rnn_timescale.configurations(
    rnn_timescale.QUICK_SCENARIOS,
    rnn_timescale.QUICK_INTEGRATORS,
    rnn_timescale.QUICK_EPSILONS_S,
    rnn_timescale.QUICK_STEPS_PER_PERIOD,
    rnn_timescale.QUICK_OTHER_DT_S,
    DURATION_S,
    0,
)
QUICK_SWEEP = Sweep(
    rnn_timescale.run_one, QUICK, rnn_timescale.run_key, rnn_timescale.Row, rnn_timescale.error_row
)


def _study(out: Path, *extra: str) -> subprocess.Popen[str]:
    argv = ["-m", "rr_toolkit.studies.rnn_timescale", "--quick", "--no-progress", "--out", str(out)]
    argv += ["--duration", str(DURATION_S)]
    return subprocess.Popen(
        [sys.executable, *argv, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _holder(out: Path) -> str:
    """The process id the lock file names (the holder writes it once it has the lock)."""
    path = out / LOCK_NAME
    return path.read_text().strip() if path.exists() else ""


def _every_row_once(out: Path) -> None:
    """The whole results file checks (header, fields, keys, values) and holds each run once."""
    with open_output(out, QUICK_SWEEP, resume=True) as output:
        assert output.done == {QUICK_SWEEP.key(c) for c in QUICK}
    rows = read_rows(out / "rnn_timescale.csv")
    assert sorted(r["run_key"] for r in rows) == sorted(QUICK_SWEEP.key(c) for c in QUICK)
    assert [r for r in rows if r["status"] == "error"] == []


def test_a_killed_study_resumes_and_two_studies_race_on_one_output(tmp_path: Path) -> None:
    out = tmp_path / "out"
    results = out / "rnn_timescale.csv"
    first = _study(out)
    deadline = time.monotonic() + 120
    while not (results.exists() and results.read_bytes().count(b"\n") >= 3):  # header + 2 runs
        assert first.poll() is None, "the study ended before it could be killed"
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.kill(first.pid, signal.SIGKILL)
    first.wait()
    assert first.returncode == -signal.SIGKILL
    written = results.read_bytes()
    assert 3 <= written.count(b"\n") < len(QUICK) + 1
    with results.open("ab") as handle:  # as if the kill had come in the middle of a write
        handle.write(b"regulation/rnn/euler/eps=0.0004/dt=0.0")
    # Two resumes race: the lock admits one; the other stops at once, naming the holder.
    winner = _study(out, "--resume")
    while _holder(out) != str(winner.pid):
        assert winner.poll() is None, winner.communicate()
        time.sleep(0.02)
    loser = _study(out, "--resume")
    assert loser.wait(timeout=300) == 2
    error = loser.communicate()[1]
    assert winner.poll() is None  # the loser did not wait for the winner
    assert "in use by another run" in error and f"process {winner.pid}" in error
    assert "Traceback" not in error and len(error.strip().splitlines()) == 1
    assert winner.wait(timeout=300) == 0, winner.communicate()
    assert results.read_bytes().startswith(written)  # the rows before the kill kept as they were
    _every_row_once(out)


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_whole_files_respect_the_umask_and_follow_links(tmp_path: Path, umask: int) -> None:
    previous = os.umask(umask)
    try:
        written = write_rows(tmp_path / "table.csv", [compute(1)], Row)
        run_sweep(toy(), tmp_path / "toy.csv", progress=False)
    finally:
        os.umask(previous)
    for path in (written, tmp_path / "toy.csv"):
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    target = tmp_path / "target.md"
    target.write_text("old\n")
    (tmp_path / "link.md").symlink_to(target)
    write_text_atomic(tmp_path / "link.md", "new\n")
    assert (tmp_path / "link.md").is_symlink() and target.read_text() == "new\n"
    with pytest.raises(InvalidInputError, match="is a directory; give a regular file"):
        write_text_atomic(tmp_path, "a folder is not overwritten\n")
