"""Issue 23, the output part: nothing the user owns is harmed.

An output naming an input of the same run is refused before the run; ``export-qps`` writes only
its own files (never through a link inside its folder, never over a file it did not write unless
``--overwrite``); an I/O failure is one line on stderr with a non-zero exit and the previous
file intact; a stray ``./jaco2`` is not a URDF path; JSON is strict.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np
import pytest

from rr_toolkit import InvalidInputError, VelocityQP
from rr_toolkit.analysis.qp_export import TEST_SET_MODULE, export_qps, load_exported
from rr_toolkit.analysis.recording import RecordedQP
from rr_toolkit.cli import EXIT_OUTPUT_FAILED, json_text, looks_like_path, main
from rr_toolkit.core.outputs import (
    OutputWriteError,
    _temporary,
    atomic_output,
    atomic_write_text,
    check_output_file,
    refuse_collisions,
    same_file,
)
from rr_toolkit.model.registry import robot_definition

#: A short run: enough cycles to write every output, fast enough for many cases.
SHORT = ["--duration", "0.01"]
PRECIOUS = b"the user's own bytes\n"


def _strict_json(text: str) -> object:
    """``json.loads`` that refuses the NaN/Infinity tokens (RFC 8259)."""

    def refuse(token: str) -> None:
        raise ValueError(f"non-strict JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _snapshot(folder: Path) -> dict[str, bytes | str]:
    """Every entry under ``folder``: file bytes, or the target of a link."""
    out: dict[str, bytes | str] = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        if path.is_symlink():
            out[key] = f"-> {os.readlink(path)}"
        elif path.is_file():
            out[key] = path.read_bytes()
    return out


# ------------------------------------------------------------------ 1. outputs over inputs
def _toml_chain(tmp: Path) -> tuple[list[str], Path]:
    """``--scenario child.toml`` whose base is ``sub/parent.toml``; the output a hard link to it."""
    (tmp / "sub").mkdir()
    (tmp / "sub" / "parent.toml").write_bytes(b"k = 4.0\n")
    (tmp / "child.toml").write_text('base = "sub/parent.toml"\n')
    os.link(tmp / "sub" / "parent.toml", tmp / "alias.csv")
    argv = ["--scenario", str(tmp / "child.toml"), "--out", str(tmp / "alias.csv")]
    return argv, tmp / "alias.csv"


def _scenario_by_symlink(tmp: Path) -> tuple[list[str], Path]:
    (tmp / "run.toml").write_bytes(b"k = 5.0\n")
    (tmp / "latest.csv").symlink_to(tmp / "run.toml")
    return ["--scenario", str(tmp / "run.toml"), "--out", str(tmp / "latest.csv")], tmp / "run.toml"


def _waypoint_csv(tmp: Path) -> tuple[list[str], Path]:
    (tmp / "points.csv").write_text("x,y,z,duration_s\n0.3,0.4,0.4,1.0\n0.3,0.35,0.4,\n")
    (tmp / "wp.toml").write_text('[trajectory]\nkind = "csv"\npath = "points.csv"\n')
    argv = ["--scenario", str(tmp / "wp.toml"), "--out", str(tmp / "points.csv")]
    return argv, tmp / "points.csv"


def _trajectory_module(tmp: Path) -> tuple[list[str], Path]:
    (tmp / "mytraj.py").write_text(
        "import numpy as np\n\ndef path(t):\n    return np.array([0.3, 0.4, 0.4]), np.zeros(3)\n"
    )
    (tmp / "py.toml").write_text('[trajectory]\nkind = "python"\nfunction = "mytraj.py:path"\n')
    os.link(tmp / "mytraj.py", tmp / "module.html")
    return ["--scenario", str(tmp / "py.toml"), "--animate", str(tmp / "module.html")], (
        tmp / "mytraj.py"
    )


def _urdf_by_path(tmp: Path) -> tuple[list[str], Path]:
    shutil.copy(robot_definition("jaco2").urdf(), tmp / "arm.urdf")
    os.link(tmp / "arm.urdf", tmp / "arm-copy.csv")
    argv = ["--robot", str(tmp / "arm.urdf"), "--frame", "end_effector"]
    return [*argv, "--out", str(tmp / "arm-copy.csv")], tmp / "arm.urdf"


def _two_outputs_one_file(tmp: Path) -> tuple[list[str], Path]:
    (tmp / "a.csv").write_bytes(PRECIOUS)
    os.link(tmp / "a.csv", tmp / "b.html")
    return ["--out", str(tmp / "a.csv"), "--animate", str(tmp / "b.html")], tmp / "a.csv"


COLLISIONS: dict[str, tuple[Callable[[Path], tuple[list[str], Path]], str]] = {
    "base file by hard link": (_toml_chain, "the 'base' file of child.toml"),
    "scenario by symlink": (_scenario_by_symlink, "the scenario file (--scenario)"),
    "waypoint csv": (_waypoint_csv, "the trajectory's path file"),
    "trajectory module by hard link": (_trajectory_module, "the trajectory's function file"),
    "urdf by hard link": (_urdf_by_path, "the URDF (--robot)"),
    "two outputs, one inode": (_two_outputs_one_file, "name the same file"),
}


@pytest.mark.parametrize("case", COLLISIONS)
def test_an_output_naming_an_input_is_refused_before_the_run(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make, fragment = COLLISIONS[case]
    argv, victim = make(tmp_path)
    before = _snapshot(tmp_path)
    assert main(["simulate", *SHORT, *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert fragment in _one_line(captured.err)
    assert _snapshot(tmp_path) == before and victim.read_bytes() == before[victim.name]


def test_a_registered_robots_own_urdf_is_an_input_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = robot_definition("jaco2").urdf()
    (tmp_path / "jaco2-run.csv").symlink_to(urdf)  # the package's file, through a link
    content = urdf.read_bytes()
    assert main(["simulate", *SHORT, "--out", str(tmp_path / "jaco2-run.csv")]) == 2
    assert "robot jaco2's URDF" in _one_line(capsys.readouterr().err)
    assert urdf.read_bytes() == content


def test_same_file_by_path_link_and_inode(tmp_path: Path) -> None:
    (tmp_path / "a").write_text("a")
    (tmp_path / "other").write_text("a")  # equal content is not the same file
    os.link(tmp_path / "a", tmp_path / "hard")
    (tmp_path / "soft").symlink_to("a")
    assert same_file(tmp_path / "a", tmp_path / "hard")
    assert same_file(tmp_path / "soft", tmp_path / "a")
    assert same_file(tmp_path / "new.csv", tmp_path / "sub" / ".." / "new.csv")
    assert not same_file(tmp_path / "a", tmp_path / "other")
    assert not same_file(tmp_path / "new.csv", tmp_path / "a")
    refuse_collisions([("x", tmp_path / "other")], [("--out", tmp_path / "a"), ("--plot", None)])
    with pytest.raises(InvalidInputError, match="--out .* would overwrite x"):
        refuse_collisions([("x", tmp_path / "hard")], [("--out", tmp_path / "soft")])


# ----------------------------------------------------------------------------- 2. export-qps
def _records(scenario: str = "s", cycles: tuple[int, ...] = (0, 1)) -> list[RecordedQP]:
    qp = VelocityQP(np.eye(3, 6), np.ones(3), -2 * np.ones(6), 2 * np.ones(6))
    return [RecordedQP(scenario, "jaco2", c, c * 1e-3, qp) for c in cycles]


def test_export_leaves_a_users_problem_files_alone(tmp_path: Path) -> None:
    problems = tmp_path / "problems"
    problems.mkdir()
    (problems / "mine.npz").write_bytes(PRECIOUS)
    export_qps(_records(), tmp_path)
    assert (problems / "mine.npz").read_bytes() == PRECIOUS
    assert [name for name, _ in load_exported(tmp_path)] == ["s-jaco2-000000", "s-jaco2-000001"]
    # A second export replaces only what the first wrote (and removes its stale problems).
    export_qps(_records("t", (5,)), tmp_path, overwrite=True)
    assert (problems / "mine.npz").read_bytes() == PRECIOUS
    assert sorted(p.name for p in problems.iterdir()) == ["mine.npz", "t-jaco2-000005.npz"]
    assert [name for name, _ in load_exported(tmp_path)] == ["t-jaco2-000005"]


def test_export_refuses_to_replace_files_without_overwrite(tmp_path: Path) -> None:
    export_qps(_records(), tmp_path)
    before = _snapshot(tmp_path)
    with pytest.raises(InvalidInputError, match="already holds index.csv.*--overwrite"):
        export_qps(_records(), tmp_path)
    assert _snapshot(tmp_path) == before


def test_a_problem_file_it_would_write_is_refused_even_in_a_fresh_folder(tmp_path: Path) -> None:
    (tmp_path / "problems").mkdir()
    (tmp_path / "problems" / "s-jaco2-000001.npz").write_bytes(PRECIOUS)
    with pytest.raises(InvalidInputError, match="problems/s-jaco2-000001.npz"):
        export_qps(_records(), tmp_path)
    assert _snapshot(tmp_path) == {"problems/s-jaco2-000001.npz": PRECIOUS}


@pytest.mark.parametrize("inside", ["problems", "results", "index.csv", "README.md"])
def test_export_never_writes_through_a_link_inside_its_folder(inside: str, tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "mine.npz").write_bytes(PRECIOUS)
    out = tmp_path / "out"
    out.mkdir()
    (out / inside).symlink_to(elsewhere if "." not in inside else elsewhere / "mine.npz")
    for overwrite in (False, True):
        with pytest.raises(InvalidInputError, match="is a symbolic link"):
            export_qps(_records(), out, overwrite=overwrite)
    assert _snapshot(elsewhere) == {"mine.npz": PRECIOUS}
    assert sorted(p.name for p in out.iterdir()) == [inside]


def test_the_cli_refuses_an_existing_export_before_the_run_and_documents_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "qps"
    argv = ["export-qps", "--duration", "0.01", "--out", str(out)]
    assert main(argv) == 0
    before = _snapshot(out)
    capsys.readouterr()
    assert main(argv) == 2
    assert "--overwrite" in _one_line(capsys.readouterr().err)
    assert _snapshot(out) == before
    assert main([*argv, "--overwrite"]) == 0
    assert _snapshot(out) == before  # the same run again: the same bytes
    with pytest.raises(SystemExit):
        main(["export-qps", "--help"])
    assert "--overwrite" in capsys.readouterr().out


def test_the_generated_test_set_reads_only_the_listed_problems(tmp_path: Path) -> None:
    export_qps(_records(), tmp_path)
    source = (tmp_path / f"{TEST_SET_MODULE}.py").read_text()
    assert "index.csv" in source and "os.listdir" not in source


# ----------------------------------------------------------------------------- 3. I/O failures
def _enospc(*args: object, **kwargs: object) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("stage", ["replace", "fsync"])
def test_a_full_disk_is_one_error_and_the_old_file_stays(
    stage: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "results.csv"
    path.write_bytes(PRECIOUS)
    monkeypatch.setattr(os, stage, _enospc)
    with pytest.raises(OutputWriteError, match="No space left on device"):
        atomic_write_text(path, "new content\n")
    assert path.read_bytes() == PRECIOUS
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]


def test_a_full_disk_after_the_run_exits_74_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "run.csv"
    path.write_bytes(PRECIOUS)
    monkeypatch.setattr(os, "replace", _enospc)
    assert main(["simulate", *SHORT, "--out", str(path)]) == EXIT_OUTPUT_FAILED
    captured = capsys.readouterr()
    assert captured.out == "" and "No space left on device" in _one_line(captured.err)
    assert path.read_bytes() == PRECIOUS and [p.name for p in tmp_path.iterdir()] == ["run.csv"]


def test_a_trailing_slash_is_a_folder_not_a_file_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(InvalidInputError, match="ends with '/'"):
        check_output_file(f"{tmp_path}/results/")
    with pytest.raises(SystemExit) as exc:  # a usage error: argparse's exit 2
        main(["simulate", *SHORT, "--out", f"{tmp_path}/results/"])
    assert exc.value.code == 2
    assert "ends with '/'" in _one_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("length", [245, 250, 255])
def test_a_long_name_gets_a_temporary_name_within_name_max(length: int, tmp_path: Path) -> None:
    target = tmp_path / ("r" * (length - 4) + ".csv")
    fd, tmp = _temporary(target, ".tmp")
    os.close(fd)
    assert len(Path(tmp).name) <= os.pathconf(tmp_path, "PC_NAME_MAX")
    os.unlink(tmp)
    with atomic_output(target) as handle:
        handle.write("ok\n")
    assert target.read_text() == "ok\n" and len(list(tmp_path.iterdir())) == 1


def test_a_read_only_target_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "keep.csv"
    path.write_bytes(PRECIOUS)
    path.chmod(0o444)
    with pytest.raises(InvalidInputError, match="is not writable"):
        check_output_file(path, what="--out")
    assert main(["simulate", *SHORT, "--out", str(path)]) == 2
    assert "not writable (read-only" in _one_line(capsys.readouterr().err)
    assert path.read_bytes() == PRECIOUS


@pytest.mark.parametrize(
    ("flag", "fragment"), [("i", "not writable .*immutable"), ("a", "is append-only")]
)
def test_an_immutable_or_append_only_target_is_refused(
    flag: str, fragment: str, tmp_path: Path
) -> None:
    path = tmp_path / "frozen.csv"
    path.write_bytes(PRECIOUS)
    if shutil.which("chattr") is None:
        pytest.skip("chattr is not installed")
    done = subprocess.run(["chattr", f"+{flag}", str(path)], capture_output=True, check=False)
    if done.returncode != 0:
        pytest.skip(f"chattr +{flag} not permitted here: {done.stderr.decode().strip()}")
    try:
        with pytest.raises(InvalidInputError, match=fragment):
            check_output_file(path, what="--out")
        with pytest.raises(InvalidInputError, match=fragment):
            atomic_write_text(path, "new\n")
    finally:
        subprocess.run(["chattr", f"-{flag}", str(path)], check=True)
    assert path.read_bytes() == PRECIOUS


def test_a_folder_removed_during_the_run_is_not_made_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import rr_toolkit.loop.scenarios as scenarios

    folder = tmp_path / "results"
    folder.mkdir()
    real = scenarios.run_scenario

    def run_then_remove(*args: object, **kwargs: object) -> object:
        folder.rmdir()
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(scenarios, "run_scenario", run_then_remove)
    assert main(["simulate", *SHORT, "--out", str(folder / "run.csv")]) == EXIT_OUTPUT_FAILED
    assert "was removed during the run" in _one_line(capsys.readouterr().err)
    assert not folder.exists()


def test_an_export_folder_removed_during_the_runs_is_not_made_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import rr_toolkit.analysis.qp_export as qp_export

    out = tmp_path / "qps"
    out.mkdir()
    real = qp_export.record_qps

    def record_then_remove(*args: object, **kwargs: object) -> list[RecordedQP]:
        out.rmdir()
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(qp_export, "record_qps", record_then_remove)
    argv = ["export-qps", "--duration", "0.01", "--out", str(out)]
    assert main(argv) == EXIT_OUTPUT_FAILED
    assert "was removed during the run" in _one_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def _cli_to(args: list[str], stdout: IO[bytes], cwd: Path) -> subprocess.CompletedProcess[bytes]:
    """The CLI in a fresh interpreter, its stdout on ``stdout``, its stderr captured."""
    return subprocess.run(
        [sys.executable, "-m", "rr_toolkit", *args],
        stdout=stdout,
        stderr=subprocess.PIPE,
        cwd=cwd,
        timeout=120,
        check=False,
    )


def test_a_removed_working_folder_is_one_line(tmp_path: Path) -> None:
    gone = tmp_path / "gone"
    gone.mkdir()
    code = (
        "import os, sys; os.chdir(sys.argv[1]); os.rmdir(sys.argv[1]); "
        "sys.argv = ['rr-toolkit', 'simulate', '--duration', '0.01', '--out', 'run.csv']; "
        "from rr_toolkit.cli import main; raise SystemExit(main())"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(gone)], capture_output=True, timeout=120, check=False
    )
    assert done.returncode == 2 and done.stdout == b""
    assert "current folder was removed" in _one_line(done.stderr.decode())


@pytest.mark.parametrize(
    "argv",
    [["robots", "--json"], ["simulate", *SHORT], ["--version"], ["export-qps", "--help"]],
    ids=" ".join,
)
def test_stdout_on_dev_full_is_one_line_and_exit_74(argv: list[str], tmp_path: Path) -> None:
    with open("/dev/full", "wb") as full:
        done = _cli_to(argv, full, tmp_path)
    assert done.returncode == EXIT_OUTPUT_FAILED
    assert "cannot write to stdout" in _one_line(done.stderr.decode())


# --------------------------------------------------------------------------- 4. CLI odds and ends
@pytest.mark.parametrize("stray", ["file", "folder"])
def test_a_stray_jaco2_in_the_cwd_is_not_a_urdf_path(
    stray: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    if stray == "file":
        Path("jaco2").write_text("not a URDF")
    else:
        Path("jaco2").mkdir()
    assert main(["kinematics", "jaco2", "--theta", "0.5,0,1.5,0,0,0"]) == 0
    assert _strict_json(capsys.readouterr().out)["robot"] == "jaco2"  # type: ignore[index]
    assert main(["simulate", *SHORT, "--robot", "jaco2"]) == 0


def test_a_name_that_is_neither_a_robot_nor_a_path_says_how_to_give_a_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("arm").write_text("<robot/>")
    assert main(["kinematics", "arm", "--theta", "0"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "unknown robot 'arm'" in line and "./arm" in line
    assert looks_like_path("./arm") and looks_like_path("ARM.URDF")
    assert not looks_like_path("arm") and not looks_like_path("jaco2")


def test_a_joint_locked_twice_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shutil.copy(robot_definition("jaco2").urdf(), tmp_path / "arm.urdf")
    argv = ["--robot", str(tmp_path / "arm.urdf"), "--frame", "end_effector"]
    argv += ["--lock-joint", "joint_2", "--lock-joint", "joint_2"]
    assert main(["simulate", *SHORT, *argv]) == 2
    assert "--lock-joint joint_2 is given twice" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize(
    "params", ["1e308,1e308,1e308,1e308,1e308,1e308", "1e300,1e300,0,0,0,0", "-1.7e308,0,0,0,0,0"]
)
def test_kinematics_overflow_is_refused_not_printed_as_infinity(
    params: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["kinematics", "jaco2", "--theta", "0.5,0.3,1.5,0.2,0.1,0", "--params", params]
    code = main([*argv, "--u", "2,2,2,2,2,2"])
    captured = capsys.readouterr()
    if code == 0:  # finite after all: then it is strict JSON
        _strict_json(captured.out)
    else:
        assert code == 2 and captured.out == ""
        assert "not finite" in _one_line(captured.err)
    assert "Infinity" not in captured.out and "NaN" not in captured.out


def test_json_is_strict_with_null_for_non_finite_values() -> None:
    payload = {"a": float("nan"), "b": [1.0, float("inf"), {"c": -float("inf")}], "d": (2.5,)}
    text = json_text(payload)
    assert _strict_json(text) == {"a": None, "b": [1.0, None, {"c": None}], "d": [2.5]}


def test_the_simulate_summary_is_strict_json(capsys: pytest.CaptureFixture[str]) -> None:
    # No adaptation and a large k: values such as a never-reached convergence time stay strict.
    assert main(["simulate", "--duration", "0.005", "--no-adapt"]) == 0
    summary = _strict_json(capsys.readouterr().out)
    assert isinstance(summary, dict) and summary["cycles"] == 5


def test_a_stray_print_during_the_run_goes_to_stderr_not_into_the_json(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import rr_toolkit.loop.scenarios as scenarios

    real = scenarios.run_scenario

    def chatty(*args: object, **kwargs: object) -> object:
        print("a plugin says hello")  # what a third-party solver might do
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(scenarios, "run_scenario", chatty)
    assert main(["simulate", *SHORT]) == 0
    captured = capsys.readouterr()
    assert isinstance(_strict_json(captured.out), dict)
    assert captured.err == "a plugin says hello\n"


def test_ctrl_c_during_the_run_is_130_one_line_and_the_old_file_intact(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import rr_toolkit.loop.scenarios as scenarios

    path = tmp_path / "run.csv"
    path.write_bytes(PRECIOUS)

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(scenarios, "run_scenario", interrupted)
    assert main(["simulate", *SHORT, "--out", str(path)]) == 130
    captured = capsys.readouterr()
    assert captured.out == "" and _one_line(captured.err) == "rr-toolkit: interrupted"
    assert path.read_bytes() == PRECIOUS and [p.name for p in tmp_path.iterdir()] == ["run.csv"]


def test_ctrl_c_while_writing_leaves_no_temporary_and_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_bytes(PRECIOUS)
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(path) as handle:
            handle.write("half")
            raise KeyboardInterrupt
    assert path.read_bytes() == PRECIOUS and [p.name for p in tmp_path.iterdir()] == ["run.csv"]


# ---------------------------------------------------------------------------- 5. progress bars
def test_no_progress_bar_when_stderr_is_not_a_terminal(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from rr_toolkit.core.progress import progress_bar, terminal_progress

    with tempfile.TemporaryFile("w+") as not_a_tty:
        monkeypatch.setattr(sys, "stderr", not_a_tty)
        assert progress_bar(10, "x", "cycle") is None
        with terminal_progress(10, "x") as update:
            assert update is None
    monkeypatch.undo()
    assert main(["simulate", *SHORT]) == 0
    assert capsys.readouterr().err == ""
