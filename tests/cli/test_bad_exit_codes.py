"""Issue 11, kind 8: exit codes. A usage error exits 2 before any work, with one line on stderr
naming what was wrong, nothing on stdout and no traceback; a finished run that failed exits 1."""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import rr_toolkit
from rr_toolkit.cli import EXIT_CODES, build_parser, main

# Each case: the CLI arguments ({tmp} is a scratch folder holding the files made below) and a
# fragment the one-line message must contain.
BAD_INVOCATIONS: list[tuple[list[str], str]] = [
    ([], "required: VERB"),
    (["nosuchverb"], "invalid choice: 'nosuchverb'"),
    (["kinematics", "ur5", "--theta", "0"], "unknown robot 'ur5'"),
    (["kinematics", "jaco2", "--theta", "nan,0,0,0,0,0"], "--theta has non-finite"),
    (["kinematics", "jaco2", "--theta", "0,0,0,0,0,0", "--params", "nan,1,1,1,1,1"], "--params"),
    (["kinematics", "jaco2", "--the", "0,0,0,0,0,0"], "required: --theta"),
    (["robots", "--jso"], "unrecognized arguments: --jso"),
    (["simulate", "--plant-p", "x"], "unrecognized arguments: --plant-p"),
    (["simulate", "--plant", "x"], "invalid choice: 'x'"),
    (["simulate", "--seed", "-1"], "seed must be an integer >= 0"),
    (["simulate", "--seed", "1.5"], "--seed: invalid int value"),
    (["simulate", "--duration", "0.01", "--dt", "0.5"], "shorter than one control period"),
    (["simulate", "--duration", "100000"], "GiB for its log"),
    (["simulate", "--dt", "1e300", "--duration", "1e300"], "dt_s must be at most 1 s"),
    (["simulate", "--gamma", "-1e9"], "gamma must be > 0"),
    (["simulate", "--solver", "nosuch"], "unknown solver 'nosuch'"),
    (["simulate", "--setting", "foo"], "key=value"),
    (["simulate", "--out", "/dev/null"], "--out /dev/null is a device"),
    (["simulate", "--out", "{tmp}"], "is a directory"),
    (["simulate", "--out", "/proc/rr-toolkit-x.csv"], "cannot write in /proc"),
    (["simulate", "--plot", "{tmp}/x.xyz"], "unknown extension '.xyz'"),
    (["simulate", "--out", "{tmp}/x.png", "--plot", "{tmp}/x.png"], "name the same file"),
    (["simulate", "--scenario", "{tmp}/ok.toml", "--out", "{tmp}/ok.toml"], "an input of this run"),
    (["simulate", "--scenario", "{tmp}/self.toml"], "cycle through 'base'"),
    (["simulate", "--scenario", "{tmp}"], "is a directory; give a .toml file"),
    (["simulate", "--scenario", "{tmp}/adapt.toml"], "adapt must be true or false"),
    (["export-qps", "--out", "/dev/null"], "is a device"),
    (["export-qps", "--out", "{tmp}/qps", "--every", "0"], "--every must be >= 1"),
    (["export-qps", "--out", "{tmp}/qps", "--scenario", "{tmp}/adapt.toml"], "adapt.toml"),
]


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bad-cli")
    (folder / "self.toml").write_text('base = "self.toml"\n')
    (folder / "adapt.toml").write_text('adapt = "no"\n')
    (folder / "ok.toml").write_text("k = 4.0\n")
    return folder


def run_cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rr_toolkit", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def bad_runs(scratch: Path) -> dict[str, subprocess.CompletedProcess[str]]:
    """Every bad invocation, run a few at a time (each is a fresh interpreter)."""
    argvs = {" ".join(a): [x.replace("{tmp}", str(scratch)) for x in a] for a, _ in BAD_INVOCATIONS}
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {key: pool.submit(run_cli, argv, scratch) for key, argv in argvs.items()}
        return {key: future.result() for key, future in futures.items()}


@pytest.mark.parametrize(("args", "fragment"), BAD_INVOCATIONS)
def test_usage_errors_exit_2_with_one_line_and_a_quiet_stdout(
    args: list[str], fragment: str, bad_runs: dict[str, subprocess.CompletedProcess[str]]
) -> None:
    done = bad_runs[" ".join(args)]
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""
    assert "Traceback" not in done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert fragment in lines[0]


def test_usage_errors_come_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # Had the run started, --out would be written before --plot fails.
    csv_path = tmp_path / "run.csv"
    argv = ["simulate", "--duration", "0.05", "--out", str(csv_path), "--plot", "x.xyz"]
    assert main(argv) == 2
    assert not csv_path.exists()
    assert capsys.readouterr().out == ""


def test_a_diverged_run_exits_1_and_says_why(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--gamma", "1e9", "--duration", "0.5"]) == 1
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["diverged"] is True and "a_hat" in summary["diverged_reason"]
    assert "diverged" in captured.err and "exit 1" in captured.err


def test_a_run_where_every_cycle_fell_back_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["simulate", "--solver", "exact", "--duration", "0.05", "--speed-limit", "0.01"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["fallback_count"] == 50
    assert "every cycle fell back" in captured.err


def test_reproduce_hands_its_arguments_to_the_study_unchanged(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from rr_toolkit.studies import reproduce_chapter

    seen: list[list[str]] = []

    def fake_main(argv: list[str]) -> int:
        seen.append(argv)
        return 7

    monkeypatch.setattr(reproduce_chapter, "main", fake_main)
    args = ["--solvers", "nosuch", "--duration", "-1", "--workers", "0", "--out", "x", "--q"]
    assert main(["reproduce", *args]) == 7
    assert seen == [args]


def test_help_lists_reproduce_and_the_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "reproduce" in out
    for code in EXIT_CODES:
        assert f"{code} " in out


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"rr-toolkit {rr_toolkit.__version__}"


def test_no_parser_accepts_abbreviations() -> None:
    def parsers(parser):  # noqa: ANN001, ANN202
        yield parser
        for action in parser._actions:
            choices = getattr(action, "choices", None)
            for child in choices.values() if isinstance(choices, dict) else ():
                if hasattr(child, "_actions"):
                    yield from parsers(child)

    found = list(parsers(build_parser()))
    assert len(found) >= 7
    assert all(p.allow_abbrev is False for p in found)


def test_refused_runs_left_their_input_alone(bad_runs: dict, scratch: Path) -> None:
    assert bad_runs  # every bad invocation above has run
    assert (scratch / "ok.toml").read_text() == "k = 4.0\n"
    assert sorted(p.name for p in scratch.iterdir()) == ["adapt.toml", "ok.toml", "self.toml"]
