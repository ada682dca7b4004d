"""Issue 11, kind 6: stdout carries only the documented output. A reader that leaves early
(``| head``) ends no verb in a traceback; importing the CLI changes no global state."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rr_toolkit.cli import main

THETA = "0.5,0,1.5,0,0,0"

VERBS = [
    ["robots"],
    ["robots", "--json"],
    ["solvers"],
    ["kinematics", "jaco2", "--theta", THETA],
    ["kinematics", "jaco2", "--theta", THETA, "--u", "1,0,0,0,0,1"],
    ["simulate", "--duration", "0.01"],
]


@pytest.mark.parametrize("argv", VERBS, ids=" ".join)
def test_a_closed_pipe_is_no_traceback(argv: list[str], tmp_path: Path) -> None:
    # The read end is closed before the CLI has started: its first write meets EPIPE.
    process = subprocess.Popen(
        [sys.executable, "-m", "rr_toolkit", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
    )
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()
    err = process.stderr.read().decode()
    process.stderr.close()
    assert process.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err
    assert err == ""


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--duration", "0.05"],
        ["simulate", "--duration", "0.5", "--solver", "exact"],
        ["kinematics", "jaco2", "--theta", THETA],
        ["robots", "--json"],
        ["solvers", "--json"],
    ],
    ids=" ".join,
)
def test_stdout_is_exactly_one_json_document(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)
    assert captured.err == ""


def test_export_prints_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export-qps", "--duration", "0.01", "--out", str(tmp_path / "qps")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("wrote 1 QPs")


def test_importing_the_cli_leaves_numpy_print_options_alone() -> None:
    code = (
        "import numpy as np; before = np.get_printoptions(); import rr_toolkit.cli; "
        "print(before == np.get_printoptions())"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert done.stdout.strip() == "True"


@pytest.mark.parametrize("argv", VERBS[:4], ids=" ".join)
def test_a_closed_stdout_is_no_traceback(argv: list[str], tmp_path: Path) -> None:
    command = " ".join([sys.executable, "-m", "rr_toolkit", *argv]) + " >&-"
    done = subprocess.run(
        ["sh", "-c", command],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    # With fd 1 closed (sys.stdout is None) the output would be lost: refused, one line, 74.
    assert "Traceback" not in done.stderr and len(done.stderr.splitlines()) == 1
    assert "stdout is closed" in done.stderr
    assert done.returncode == 74
