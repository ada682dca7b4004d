"""Issue 23, kind 3: a study stops cleanly.

SIGINT and SIGTERM end the study with one line and exit 130 / 143, its workers ended too; SIGKILL
of the study leaves no worker alive (they die with it); the rows written stay resumable.  A real
study (``rnn_timescale --quick``, ≈ 0.3 s a configuration) runs in a subprocess with
``--workers 2``; its processes are followed with psutil.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from rr_toolkit.studies import rnn_timescale

from rr_toolkit.runner.results_file import read_rows
from rr_toolkit.runner.study import open_output
from rr_toolkit.runner.sweep import Sweep

ROOT = Path(__file__).resolve().parents[2]
DURATION_S = "2"
#: Long enough for a loaded 2-core machine to start the study and its workers [s]; a guard
#: against a hang, not a measurement.
PATIENCE_S = 120.0
#: How long workers may take to notice that the study is gone (watchdog period 0.5 s) [s].
ORPHAN_PATIENCE_S = 15.0

needs_two_cores = pytest.mark.skipif(
    len(os.sched_getaffinity(0)) < 2, reason="--workers 2 is capped at 1 on a single core"
)


def _start(out: Path, *extra: str, script: bool = False) -> subprocess.Popen[str]:
    """The study in a new session (its own process group), with ``--workers 2``."""
    if script:
        head = [str(ROOT / "studies" / "rnn_timescale.py")]
    else:
        head = ["-m", "rr_toolkit.studies.rnn_timescale"]
    argv = [sys.executable, *head, "--quick", "--no-progress", "--out", str(out)]
    argv += ["--duration", DURATION_S, "--workers", "2", *extra]
    return subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _wait_for_rows(process: subprocess.Popen[str], out: Path, workers: int) -> list[int]:
    """Wait until the study wrote a row and runs ``workers`` workers; their process ids."""
    results = out / "rnn_timescale.csv"
    deadline = time.monotonic() + PATIENCE_S
    parent = psutil.Process(process.pid)
    while True:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the study did not start its workers in time"
        children = [c.pid for c in parent.children(recursive=True)]
        if len(children) >= workers and results.exists() and results.read_bytes().count(b"\n") >= 2:
            return children
        time.sleep(0.05)


def _gone(pids: list[int]) -> list[int]:
    """The process ids among ``pids`` still alive after :data:`ORPHAN_PATIENCE_S`."""
    deadline = time.monotonic() + ORPHAN_PATIENCE_S
    alive = pids
    while alive and time.monotonic() < deadline:
        alive = [
            p for p in alive if psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"
        ]
        time.sleep(0.1)
    return alive


def _sweep() -> Sweep:
    configs = rnn_timescale.configurations(
        rnn_timescale.QUICK_SCENARIOS,
        rnn_timescale.QUICK_INTEGRATORS,
        rnn_timescale.QUICK_EPSILONS_S,
        rnn_timescale.QUICK_STEPS_PER_PERIOD,
        rnn_timescale.QUICK_OTHER_DT_S,
        float(DURATION_S),
        0,
    )
    return Sweep(
        rnn_timescale.run_one,
        configs,
        rnn_timescale.run_key,
        rnn_timescale.Row,
        rnn_timescale.error_row,
    )


def _resumable(out: Path) -> int:
    """The rows already written check as this study's (``--resume`` would keep them)."""
    with open_output(out, _sweep(), resume=True) as output:
        assert output.done
        return len(output.done)


@needs_two_cores
@pytest.mark.parametrize(
    ("signum", "status", "script"),
    [
        (signal.SIGTERM, 143, False),
        (signal.SIGINT, 130, False),
        (signal.SIGINT, 130, True),
        (signal.SIGTERM, 143, True),
    ],
    ids=["SIGTERM", "SIGINT", "SIGINT to python studies/X.py", "SIGTERM to python studies/X.py"],
)
def test_a_stop_signal_ends_the_study_and_its_workers_with_one_line(
    tmp_path: Path, signum: int, status: int, script: bool
) -> None:
    out = tmp_path / "out"
    study = _start(out, script=script)
    workers = _wait_for_rows(study, out, 2)
    if signum == signal.SIGINT:
        os.killpg(study.pid, signum)  # Ctrl-C at a terminal reaches the whole process group
    else:
        study.send_signal(signum)
    _, err = study.communicate(timeout=PATIENCE_S)
    assert study.returncode == status, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"stopped by {signal.Signals(signum).name}" in lines[0] and "--resume" in lines[0]
    assert _gone(workers) == []
    done = _resumable(out)
    rows = read_rows(out / "rnn_timescale.csv")
    assert len(rows) == done and len({r["run_key"] for r in rows}) == len(rows)


@needs_two_cores
def test_sigkill_of_the_study_leaves_no_orphan_and_a_resume_finishes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    study = _start(out)
    workers = _wait_for_rows(study, out, 2)
    study.kill()
    study.wait(timeout=PATIENCE_S)
    assert _gone(workers) == []
    before = (out / "rnn_timescale.csv").read_bytes()
    _resumable(out)
    again = _start(out, "--resume")
    _, err = again.communicate(timeout=10 * PATIENCE_S)
    assert again.returncode == 0, err
    after = (out / "rnn_timescale.csv").read_bytes()
    assert after.startswith(before[: before.rfind(b"\n") + 1])
    keys = [r["run_key"] for r in read_rows(out / "rnn_timescale.csv")]
    assert sorted(keys) == sorted(_sweep().key(c) for c in _sweep().configs)


def _file_size_limit(limit: int) -> None:
    """In the child: files may not grow past ``limit`` bytes (a full disk, for one file)."""
    import resource

    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead


def test_a_results_file_that_cannot_grow_keeps_its_whole_rows_and_resumes(tmp_path: Path) -> None:
    """The kernel refuses the write part-way (RLIMIT_FSIZE): one line, exit 74, whole rows."""
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "rr_toolkit.studies.rnn_timescale", "--quick", "--no-progress"]
    argv += ["--out", str(out), "--duration", "0.2"]
    limit = 1500  # the header and a few rows; the next row is cut by the kernel
    done = subprocess.run(
        argv,
        capture_output=True,
        text=True,
        timeout=10 * PATIENCE_S,
        check=False,
        preexec_fn=lambda: _file_size_limit(limit),
    )
    assert done.returncode == 74, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "cannot write a row" in lines[0] and "File too large" in lines[0]
    data = (out / "rnn_timescale.csv").read_bytes()
    assert 0 < len(data) <= limit and data.endswith(b"\n")  # the partial row was cut back
    assert not (out / "rnn_timescale.md").exists()  # no report from a study that failed
    again = subprocess.run(
        [*argv, "--resume"], capture_output=True, text=True, timeout=10 * PATIENCE_S, check=False
    )
    assert again.returncode == 0, again.stderr
    assert (out / "rnn_timescale.csv").read_bytes().startswith(data)
